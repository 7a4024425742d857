"""Simulating a table of grasps: chunked per object, in parallel with joblib, with outcome columns.

`simulate_table(df, objects, hand, settings)` takes rows with `object`, `pose_t` (3,), `pose_r` (3,)
and `q` (dof,) and returns the same rows with the `sim_*` columns of `OUTCOME_COLUMNS` added.
A row that could not be simulated (NaN pose, unknown object, short `q`, joints outside the hand's
limits) is kept with `sim_error` True, `sim_reason` "error" and the message in `sim_detail`; it is no
outcome, so success rates leave it out of their denominator and count it apart (`errors`).
Work is split into chunks of one object's grasps, so a worker builds (or reads) an object's collision
geometry once; each grasp resets the scene, so a grasp's outcome does not depend on which worker ran
it or what ran before (the determinism the tests check). `success_table` gives, per dataset, method
and protocol, n (simulated rows, errors excluded), successes, the rate and its 95% Wilson interval,
and the errored rows.
"""

from __future__ import annotations

import math
import time
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from tqdm import tqdm

from ..report.stats import wilson_interval
from ..results import error_rows
from .assets import HandSpec, SimObject, collision_file
from .protocols import SimResult, simulate_grasp
from .settings import DIRECTION_COLUMNS, ERROR, SimSettings

OUTCOME_COLUMNS = (
    "sim_success",
    "sim_error",
    "sim_reason",
    "sim_detail",
    "sim_protocol",
    "sim_engine",
    "sim_time_s",
    "sim_duration_s",
    "sim_steps",
    "sim_translation",
    "sim_rotation",
    "sim_penetration",
    "sim_contact_links",
    "sim_mass",
    "sim_collision",
    "sim_squeeze_force",
    "sim_friction",
    "sim_n_resisted",
    *(f"sim_resist_{c}" for c in DIRECTION_COLUMNS),
)
GRASP_COLUMNS = ("object", "pose_t", "pose_r", "q")  # what simulate_table reads from each row


def require_columns(df: pd.DataFrame, source: str = "the grasp table") -> None:
    """ValueError naming the missing columns when `df` lacks any of GRASP_COLUMNS."""
    missing = [c for c in GRASP_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(
            f"{source} lacks columns {missing}; it needs {', '.join(GRASP_COLUMNS)} "
            "(a grasps.parquet from evaluation or planning)"
        )


def _vector(x: Any, n: int, what: str) -> np.ndarray:
    v = np.asarray(x, dtype=np.float64).reshape(-1)
    if v.shape != (n,):
        raise ValueError(f"{what} must have {n} values, got {v.shape[0]}")
    return v


def _simulate_chunk(
    hand: HandSpec,
    obj: SimObject,
    rows: Sequence[tuple[int, Any, Any, Any]],
    settings: SimSettings,
    seed: int,
) -> list[tuple[int, SimResult]]:
    """Worker task: the grasps (index, pose_t, pose_r, q) of one object."""
    out = []
    for index, t, r, q in rows:
        start = time.perf_counter()
        try:
            res = simulate_grasp(
                hand,
                obj,
                _vector(t, 3, "pose_t"),
                _vector(r, 3, "pose_r"),
                _vector(q, hand.dof, "q"),
                settings,
                seed=seed,
                index=index,
            )
        except Exception as exc:  # noqa: BLE001 - malformed rows become error outcomes
            res = SimResult(
                False,
                ERROR,
                settings.protocol,
                f"{type(exc).__name__}: {exc}",
                time_s=time.perf_counter() - start,
            )
        out.append((index, res))
    return out


def _prepare_collision(obj: SimObject, settings: SimSettings) -> str | None:
    """Worker task: make (or find) the cached decomposition file; returns an error message or None."""
    if settings.collision == "hull":
        return None
    try:
        collision_file(obj, settings)
        return None
    except Exception as exc:  # noqa: BLE001
        return f"{type(exc).__name__}: {exc}"


def result_columns(res: SimResult, friction: float, engine: str = "pybullet") -> dict[str, Any]:
    """The `sim_*` values of one outcome (per-direction columns are <NA> outside the disturbance test);
    `engine` is the physics engine that produced it (`sim.engine`)."""
    row = {
        "sim_success": bool(res.success),
        "sim_error": res.reason == ERROR,
        "sim_reason": res.reason,
        "sim_detail": res.detail,
        "sim_protocol": res.protocol,
        "sim_engine": str(engine),
        "sim_time_s": float(res.time_s),
        "sim_duration_s": float(res.sim_time_s),
        "sim_steps": int(res.steps),
        "sim_translation": float(res.translation),
        "sim_rotation": float(res.rotation),
        "sim_penetration": float(res.penetration),
        "sim_contact_links": int(res.n_contact_links),
        "sim_mass": float(res.mass),
        "sim_collision": res.collision,
        "sim_squeeze_force": float(res.squeeze_force),
        "sim_friction": float(friction),
        "sim_n_resisted": int(sum(res.resisted)) if res.resisted is not None else pd.NA,
    }
    for i, c in enumerate(DIRECTION_COLUMNS):
        row[f"sim_resist_{c}"] = bool(res.resisted[i]) if res.resisted is not None else pd.NA
    return row


def _chunks(indices: list[int], size: int) -> Iterable[list[int]]:
    for i in range(0, len(indices), size):
        yield indices[i : i + size]


def simulate_table(
    df: pd.DataFrame,
    objects: Mapping[str, SimObject | str],
    hand: HandSpec,
    settings: SimSettings | None = None,
    *,
    seed: int = 0,
    n_jobs: int | None = None,
    progress: bool = False,
    chunk_size: int | None = None,
) -> pd.DataFrame:
    """Simulate every row of `df` and return a copy with the outcome columns (`OUTCOME_COLUMNS`).

    df: columns `object`, `pose_t` (3,) m, `pose_r` (3,) axis-angle, `q` (dof,) rad (palm in the
    object frame). objects: object name -> SimObject, or -> an error message for objects that could
    not be loaded (their rows get reason "error" with that message). n_jobs: joblib processes
    (default `settings.n_jobs`; 1 = in process). The grasp index used to seed pose jitter is the row's
    position in `df`, so results do not depend on n_jobs or chunking."""
    s = settings or SimSettings()
    require_columns(df)
    n_jobs = int(n_jobs if n_jobs is not None else s.n_jobs)
    if s.gui:
        n_jobs = 1  # one window
    df = df.reset_index(drop=True)
    results: dict[int, SimResult] = {}
    by_object: dict[str, list[int]] = {}
    for i, name in enumerate(df["object"].astype(str)):
        by_object.setdefault(name, []).append(i)
    usable: dict[str, SimObject] = {}
    for name, idx in by_object.items():
        obj = objects.get(name)
        if not isinstance(obj, SimObject):
            why = obj if isinstance(obj, str) else f"object {name!r} is not in the dataset"
            for i in idx:
                results[i] = SimResult(False, ERROR, s.protocol, why)
        else:
            usable[name] = obj

    par = Parallel(n_jobs=n_jobs, return_as="generator") if n_jobs != 1 else None
    # Decompositions first (one task per object), so chunks of one object never race to build it.
    if s.collision != "hull" and usable:
        names = sorted(usable)
        errs = (
            par(delayed(_prepare_collision)(usable[n], s) for n in names)
            if par is not None
            else (_prepare_collision(usable[n], s) for n in names)
        )
        for name, err in zip(names, errs):
            if err is not None:
                for i in by_object[name]:
                    results[i] = SimResult(False, ERROR, s.protocol, f"collision geometry failed: {err}")
                usable.pop(name)

    n_todo = sum(len(by_object[n]) for n in usable)
    if chunk_size is None:  # about 4 chunks per worker keeps the processes busy to the end
        chunk_size = max(1, math.ceil(n_todo / max(1, 4 * max(n_jobs, 1)))) if n_jobs != 1 else max(1, n_todo)
    tasks = []
    for name in sorted(usable):
        for chunk in _chunks(by_object[name], chunk_size):
            rows = [(i, df.at[i, "pose_t"], df.at[i, "pose_r"], df.at[i, "q"]) for i in chunk]
            tasks.append((usable[name], rows))
    bar = None
    if progress and n_todo:
        bar = tqdm(total=n_todo, desc=f"sim[{s.protocol}]", unit="grasp")
    outs = (
        par(delayed(_simulate_chunk)(hand, obj, rows, s, seed) for obj, rows in tasks)
        if par is not None
        else (_simulate_chunk(hand, obj, rows, s, seed) for obj, rows in tasks)
    )
    for chunk_out in outs:
        for i, res in chunk_out:
            results[i] = res
        if bar is not None:
            bar.update(len(chunk_out))
    if bar is not None:
        bar.close()
    cols = pd.DataFrame(
        [result_columns(results[i], s.friction, s.engine) for i in range(len(df))], index=df.index
    )
    for c in (f"sim_resist_{c}" for c in DIRECTION_COLUMNS):
        cols[c] = cols[c].astype("boolean")
    cols["sim_n_resisted"] = cols["sim_n_resisted"].astype("Int64")
    out = df.drop(columns=[c for c in OUTCOME_COLUMNS if c in df.columns])
    return pd.concat([out, cols], axis=1)


def success_table(df: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per dataset, method (and variant when present), protocol and engine: objects, n (simulated rows), successes,
    rate, the Wilson interval (ci_low, ci_high), `errors` (rows that could not be simulated: not in n),
    mean wall time per simulated grasp, and the failure reasons with counts."""
    if "sim_success" not in df.columns:
        raise ValueError("no sim_success column: run simulate_table first")
    work = df.copy()
    for c in ("dataset", "method"):
        if c not in work.columns:
            work[c] = ""
    keys = ["dataset", "method"] + (["variant"] if "variant" in work.columns else []) + ["sim_protocol"]
    if "sim_engine" in work.columns:  # tables from before the column: one engine, PyBullet
        keys.append("sim_engine")
    rows = []
    work["_error"] = error_rows(work)
    for key, g_all in work.groupby(keys, sort=True, dropna=False):
        g = g_all[~g_all["_error"]]
        n, k = len(g), int(g["sim_success"].astype(bool).sum())
        lo, hi = wilson_interval(k, n, confidence)
        fails = g.loc[~g["sim_success"].astype(bool), "sim_reason"].value_counts()
        rows.append(
            {
                **dict(zip(keys, key if isinstance(key, tuple) else (key,))),
                "objects": int(g["object"].nunique()) if "object" in g else 0,
                "n": n,
                "successes": k,
                "rate": k / n if n else math.nan,
                "ci_low": lo,
                "ci_high": hi,
                "errors": int(g_all["_error"].sum()),
                "time_per_grasp_s": float(g["sim_time_s"].mean()) if n else math.nan,
                "failures": ";".join(f"{r}:{c}" for r, c in fails.items()),
            }
        )
    return pd.DataFrame(rows)
