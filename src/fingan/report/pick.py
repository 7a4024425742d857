"""The pick test's report (`python -m fingan.pick`'s runs): Table III in the paper's form, Figure 1, the
rows, and a README naming the runs. `fingan.pick` writes one per run; `python -m fingan.report
report.pick_inputs=[run, ...] report.out_dir=...` joins several runs (datasets) into one.

Files: pick_table.md / pick_table.tex (`tables.pick_table`), pick.csv (every row), figure1.png
(`figures.figure1`: the first objects of each run with a stored view), README.md (when joining runs).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..hand import cached_hand
from ..paths import display_path, safe_filename
from ..results import ranking_text
from ..runtime import atomic_path, atomic_write_text, git_revision
from ..schemas import PickConfig, RankingLimits, SimSettings, settings
from . import figures, tables

PICK_FILE = "pick.parquet"


def pick_texts(cfg: Any) -> tuple[str, str]:
    """(how the executed grasp was chosen, the setup) in words, from a pick run's composed config
    (the command's, or the `config` of its run.json): the table notes of `tables.pick_table`."""
    get = cfg.get if hasattr(cfg, "get") else (lambda k, d=None: d)
    pick = settings(PickConfig, get("pick"))
    limits = settings(RankingLimits, get("ranking"))
    sim = SimSettings.from_cfg(get("sim") or {})
    r = pick.reach
    where = ", the palm on the camera's side" if r.workspace == "camera" else ""
    fit = (
        f", each grasp first fitted above the table (slid back {'/'.join(f'{100 * b:g}' for b in r.fit_backoffs)}"
        " cm along its approach, the fingers opened and closed against the object and the table, the "
        "best fit kept)"
        if r.fit_backoffs
        else ""
    )
    ranking = (
        f"the best reachable grasp (hand ≥ {1000 * r.table_clearance:g} mm above the table over a "
        f"{100 * r.pregrasp_distance:g} cm approach and the closing{where}{fit}) under "
        f"{ranking_text(pick.rank_by, limits)}"
    )
    steps = (get("baseline") or {}).get("steps")
    budget = f", the planner at {int(steps)} steps" if "annealing" in pick.methods and steps else ""
    start = (
        f" Both start from approaches at most {r.sample_max_tilt_deg:g}° from straight down"
        + (" on the camera's side" if r.workspace == "camera" else "")
        + " (Multi-FinGAN's r0, the planner's initial poses)."
        if r.sample_in_workspace
        else " Both start from uniformly random approaches."
    )
    how = (
        " after a guarded move (the open hand from the pre-grasp along the approach, stopped at its first"
        " contact with the true object or at the plan; each finger from open toward the planned closure,"
        " stopped before its first contact)"
        # a run from before `pick.execution` existed executed the plan
        if ((get("pick") or {}).get("execution") or "planned") == "guarded"
        else " from the planned pose and joints"
    )
    setup = (
        f"{int(pick.grasps)} grasps per object and method{budget}; executed on the true object on the "
        f"table{how}: {sim.protocol} in {sim.engine}, μ = {sim.friction:g}.{start}"
    )
    return ranking, setup


def stored_views(run_dir: Path, names: list[str], shape: str, limit: int) -> dict[str, dict]:
    """name -> {rgb, mask, vertices, faces} of the first `limit` of `names` whose view the run stored
    (objects/<name>.view.npz) with the `shape` completed mesh."""
    views: dict[str, dict] = {}
    for name in names:
        if len(views) >= limit:
            break
        f = Path(run_dir) / "objects" / f"{safe_filename(name)}.view.npz"
        if f.is_file():
            with np.load(f) as z:
                if f"{shape}_vertices" in z:
                    views[name] = {
                        "rgb": z["rgb"],
                        "mask": z["mask"],
                        "vertices": z[f"{shape}_vertices"],
                        "faces": z[f"{shape}_faces"],
                    }
    return views


def write_pick_report(
    df: pd.DataFrame,
    out_dir: str | os.PathLike,
    *,
    ranking: str,
    setup: str,
    hand,
    views: dict[str, dict] | None = None,
    figure_shape: str = "cnn",
    figure_method: str = "multifingan",
) -> list[Path]:
    """pick_table.md / .tex (Table III and the outcomes paired by object), pick.csv and (with `views`)
    figure1.png in `out_dir`; returns the files."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = tables.pick_table(df, ranking=ranking, setup=setup)
    pairs = tables.pick_pairs_table(df)
    written = []
    for name, text in (
        ("pick_table.md", tables.to_markdown(table) + "\n" + tables.to_markdown(pairs)),
        ("pick_table.tex", tables.to_latex(table) + "\n" + tables.to_latex(pairs)),
    ):
        atomic_write_text(out / name, text)
        written.append(out / name)
    with atomic_path(out / "pick.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.10g", lineterminator="\n")
    written.append(out / "pick.csv")
    fig = figures.figure1(df, views, hand, shape=figure_shape, method=figure_method) if views else None
    if fig is not None:
        written.append(figures.save_png(fig, out / "figure1.png"))
    return written


def run_pick_report(inputs: list[str], out_dir: str | os.PathLike, figures_per_run: int = 2) -> list[Path]:
    """Join the pick runs `inputs` (run folders holding pick.parquet and run.json) into one report in
    `out_dir`: the table over all their rows (a block per dataset and one for all), Figure 1 with the
    first `figures_per_run` stored views of each run, and a README with the runs' revisions and the
    command that rebuilds it."""
    frames, runs, views = [], [], {}
    ranking = setup = None
    hand = None
    shape, method = "cnn", "multifingan"
    for item in inputs:
        run = Path(item)
        if not (run / PICK_FILE).is_file():
            raise FileNotFoundError(
                f"report.pick_inputs: {run} holds no {PICK_FILE} (a `python -m fingan.pick` run folder)"
            )
        df = pd.read_parquet(run / PICK_FILE)
        record = json.loads((run / "run.json").read_text()) if (run / "run.json").is_file() else {}
        cfg = record.get("config", {})
        texts = pick_texts(cfg)
        if ranking is None:
            ranking, setup = texts
        elif texts != (ranking, setup) and "(the runs differ" not in setup:
            setup = f"{setup} (the runs differ in these settings: see each run's run.json)"
        pick = cfg.get("pick") or {}
        shape = next((s for s in pick.get("shapes", []) if s != "true_mesh"), shape)
        method = (pick.get("methods") or [method])[0]
        if hand is None and cfg.get("hand"):
            hand = cached_hand(cfg["hand"])
        views.update(stored_views(run, df["object"].drop_duplicates().tolist(), shape, figures_per_run))
        frames.append(df)
        runs.append((display_path(run), record.get("git_revision", "not recorded"), len(df)))
    df = pd.concat(frames, ignore_index=True)
    files = write_pick_report(
        df,
        out_dir,
        ranking=ranking or "",
        setup=setup or "",
        hand=hand,
        views=views if hand is not None else None,
        figure_shape=shape,
        figure_method=method,
    )
    lines = [
        "# fingan pick report",
        "",
        "Generated by `python -m fingan.report` from the `python -m fingan.pick` runs below; do not edit by hand.",
        "",
        f"- Command: `python -m fingan.report report.pick_inputs=[{','.join(r[0] for r in runs)}] "
        f"report.out_dir={display_path(out_dir)}`",
        f"- Report code revision: `{git_revision()}`",
        "",
        "| run | git revision | rows |",
        "|:---|:---|---:|",
        *(f"| {r} | `{rev}` | {n} |" for r, rev, n in runs),
        "",
        (Path(out_dir) / "pick_table.md").read_text(),
        "",
        "Files: [`pick_table.md`](pick_table.md), [`pick_table.tex`](pick_table.tex), [`pick.csv`](pick.csv)"
        + (", Figure 1: [`figure1.png`](figure1.png)" if (Path(out_dir) / "figure1.png") in files else ""),
        "",
    ]
    if (Path(out_dir) / "figure1.png") in files:
        lines += ["![Figure 1](figure1.png)", ""]
    atomic_write_text(Path(out_dir) / "README.md", "\n".join(lines))
    return [*files, Path(out_dir) / "README.md"]
