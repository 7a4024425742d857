"""Find and load evaluation outputs (`grasps.parquet` + `run.json`) with their provenance.

A *run* is the folder holding one `grasps.parquet` (the evaluation stage writes `run.json` and,
under Hydra, `.hydra/overrides.yaml` beside it). Rows get a `run` column naming their run folder
relative to a common root, so reports do not depend on where the results live on disk. A parquet
that cannot be read skips its run with a warning naming it (`RunInfo.skipped`), the others are
reported.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from ..paths import resolve

GRASPS_FILE = "grasps.parquet"
SIM_FILE = "grasps_sim.parquet"  # written by `python -m fingan.simulate`

REQUIRED_COLUMNS = (
    "method",
    "dataset",
    "object",
    "view",
    "epsilon",
    "legacy_epsilon",
    "interpenetration_cm3",
    "time_s",
)
# Optional columns and the value a missing one means.
OPTIONAL_DEFAULTS = {
    "split": "",
    "variant": "none",
    "rank": -1,
    "n_contacts": np.nan,
    "class": "",
    "friction": np.nan,
    "volume": np.nan,
}
# Ablation names: the evaluation stage may write the full model as "none", "full", "" or nothing.
FULL_VARIANT_ALIASES = {"", "none", "full", "nan", "None"}


@dataclass(frozen=True)
class RunInfo:
    """Provenance of one evaluation run: `run` (folder relative to the common root),
    `git_revision`, `overrides` (Hydra overrides of the evaluation command, [] when unknown),
    `command` (recorded command line or ""), `n_rows`; `skipped`: why the run is not in the report
    ("" when it is), e.g. its grasps.parquet is unreadable."""

    run: str
    git_revision: str
    overrides: tuple[str, ...] = field(default_factory=tuple)
    command: str = ""
    n_rows: int = 0
    skipped: str = ""


def _files_named(item, filename: str, key: str, hint: str) -> list[Path]:
    """The `filename` files one input names (resolved): the file itself, the one directly in a
    run folder, or every one under a folder."""
    path = resolve(item, must_exist=False)
    if path.is_file():
        return [path.resolve()]
    if (path / filename).is_file():
        return [(path / filename).resolve()]
    if path.is_dir():
        hits = sorted(path.rglob(filename))
        if not hits:
            raise FileNotFoundError(f"{key} {path} holds no {filename}; {hint}")
        return [h.resolve() for h in hits]
    raise FileNotFoundError(f"{key} {path} does not exist; {hint}")


def find_grasp_files(
    inputs: Iterable[str | os.PathLike] = (), sweep_dir: str | os.PathLike | None = None
) -> list[Path]:
    """All `grasps.parquet` files: each input is a run folder or a parquet file; `sweep_dir` is
    searched recursively. Returns resolved, de-duplicated paths in sorted order."""
    found: set[Path] = set()
    for item in inputs or ():
        found.update(
            _files_named(item, GRASPS_FILE, "report input", "pass evaluation run folders (report.inputs)")
        )
    if sweep_dir:
        root = resolve(sweep_dir, must_exist=False)
        if not root.is_dir():
            raise FileNotFoundError(f"report.sweep_dir {root} is not a folder")
        found.update(_files_named(root, GRASPS_FILE, "report.sweep_dir", "did the evaluation jobs finish?"))
    if not found:
        raise ValueError(
            "nothing to report: set report.inputs=[run folders] or report.sweep_dir=<sweep folder>"
        )
    return sorted(found)


def find_sim_files(inputs: Iterable[str | os.PathLike]) -> list[Path]:
    """`grasps_sim.parquet` files: each input is the file or a folder searched recursively."""
    found: set[Path] = set()
    for item in inputs or ():
        found.update(
            _files_named(
                item,
                SIM_FILE,
                "report.sim_inputs",
                f"run `python -m fingan.simulate input=<evaluation run>` to write {SIM_FILE}",
            )
        )
    return sorted(found)


def _common_root(paths: list[Path]) -> Path:
    dirs = [p.parent for p in paths]
    if len(dirs) == 1:
        return dirs[0].parent
    return Path(os.path.commonpath([str(d) for d in dirs]))


def _read_provenance(run_dir: Path) -> tuple[str, tuple[str, ...], str]:
    rev, overrides, command = "unknown", (), ""
    record = run_dir / "run.json"
    if record.is_file():
        try:
            data = json.loads(record.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"{record} is not valid JSON ({exc}); re-run the evaluation or remove it"
            ) from exc
        rev = str(data.get("git_revision", "unknown"))
        cfg = data.get("config") or {}
        command = str(data.get("command", "") or (cfg.get("command", "") if isinstance(cfg, dict) else ""))
        recorded = data.get("overrides") or (cfg.get("overrides") if isinstance(cfg, dict) else None)
        if isinstance(recorded, (list, tuple)):
            overrides = tuple(str(o) for o in recorded)
    hydra_overrides = run_dir / ".hydra" / "overrides.yaml"
    if not overrides and hydra_overrides.is_file():
        loaded = OmegaConf.to_container(OmegaConf.load(hydra_overrides))
        if isinstance(loaded, list):
            overrides = tuple(str(o) for o in loaded)
    return rev, overrides, command


def normalize_variant(v) -> str:
    s = "none" if v is None or (isinstance(v, float) and np.isnan(v)) else str(v)
    return "none" if s in FULL_VARIANT_ALIASES else s


def run_folders(files: list[Path], root: Path | None = None) -> dict[str, Path]:
    """The `run` name (folder relative to `root`, default the files' common parent) of each
    grasps.parquet's folder -> that folder."""
    files = sorted(Path(f) for f in files)
    root = Path(root) if root is not None else _common_root(files)
    out = {}
    for f in files:
        run_dir = f.parent
        try:
            name = run_dir.relative_to(root).as_posix() or run_dir.name
        except ValueError:
            name = run_dir.name
        out[run_dir.name if name == "." else name] = run_dir
    return out


def read_parquet_or_reason(path: Path) -> tuple[pd.DataFrame | None, str]:
    """(frame, "") or (None, why it cannot be read), warning with the file named."""
    try:
        return pd.read_parquet(path), ""
    except Exception as exc:  # noqa: BLE001 - a truncated or foreign file must not sink the report
        first = (str(exc).strip().splitlines() or [""])[0]
        why = f"{path.name} unreadable ({type(exc).__name__}{': ' + first if first else ''})"
        warnings.warn(f"report: skipping {path}: {why}", stacklevel=2)
        return None, why


def load_results(files: list[Path], root: Path | None = None) -> tuple[pd.DataFrame, list[RunInfo]]:
    """Concatenate `grasps.parquet` files into one DataFrame (one row per grasp) plus run provenance.

    Adds `run` (run folder relative to `root`, default their common parent) and `git_revision`
    columns, fills optional columns (`split` "", `variant` "none", ...) and normalises the full
    model's variant name to "none". Raises ValueError naming the file and the missing columns.
    An unreadable parquet skips its run with a warning; it comes back as a RunInfo with `skipped`
    set (n_rows 0), so the report can list it. ValueError when no run is readable.
    """
    frames, runs = [], []
    for run_name, run_dir in run_folders(files, root).items():
        f = (
            run_dir / "grasps.parquet"
            if (run_dir / "grasps.parquet").exists()
            else next(x for x in sorted(Path(y) for y in files) if Path(x).parent == run_dir)
        )
        df, why = read_parquet_or_reason(f)
        if df is None:
            rev, overrides, command = _read_provenance(run_dir)
            runs.append(
                RunInfo(run=run_name, git_revision=rev, overrides=overrides, command=command, skipped=why)
            )
            continue
        missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
        if missing:
            raise ValueError(
                f"{f} lacks columns {missing}; it must follow the evaluation schema "
                f"(docs/conventions.md, 'Results')"
            )
        rev, overrides, command = _read_provenance(run_dir)
        df = load_frame(df)
        df["run"] = run_name
        df["git_revision"] = rev
        frames.append(df)
        runs.append(
            RunInfo(run=run_name, git_revision=rev, overrides=overrides, command=command, n_rows=len(df))
        )
    if not frames:
        raise ValueError(
            "no readable grasps.parquet among the report inputs: "
            + "; ".join(f"{r.run}: {r.skipped}" for r in runs)
        )
    return pd.concat(frames, ignore_index=True), runs


def mu_text(friction) -> str:
    """The `mu` column: a friction coefficient as reports print it ("0.5"), "" when not recorded."""
    try:
        f = float(friction)
    except (TypeError, ValueError):
        return ""
    return "" if not np.isfinite(f) else f"{f:g}"


def load_frame(df: pd.DataFrame) -> pd.DataFrame:
    """Fill the optional columns and normalise types of one results frame (a copy)."""
    df = df.copy()
    for col, default in OPTIONAL_DEFAULTS.items():
        if col not in df.columns:
            df[col] = default
    df["variant"] = [normalize_variant(v) for v in df["variant"]]
    for col in ("method", "dataset", "object", "split", "class"):
        df[col] = df[col].fillna("").astype(str)
    df["view"] = df["view"].astype(np.int64)
    df["mu"] = [mu_text(f) for f in df["friction"]]  # results at different μ are never pooled
    if "run" not in df.columns:
        df["run"] = "run"
    if "git_revision" not in df.columns:
        df["git_revision"] = "unknown"
    return df
