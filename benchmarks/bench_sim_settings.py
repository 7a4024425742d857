"""Benchmark: what PyBullet settings cost and whether they change outcomes, on stored grasps.

Replays the PyBullet rows of `fingan.simulate` result tables (`grasps_sim.parquet`: each row's object,
palm pose, joints and stored outcome) under setting variants (Hydra overrides of the `sim` group) and
prints, per variant: grasps, mean and median wall time per grasp, ms per physics step, success rate,
and how many outcomes (success or not) differ from the reference variant and from the default
settings. Halving the time step is one of the variants, so its flips give the noise floor a change of
settings should be compared with.

The grasps are dealt out in chunks and every chunk is run under every variant in turn by `--jobs`
worker processes (one PyBullet client each), so each variant sees the same machine load.

Writes benchmarks/results/sim_settings.json (or `--out`).
Run: `python benchmarks/bench_sim_settings.py --input RUN[:ROOT] [--input ...] [--protocol lift_rotate]
[--variants default,half_step,...] [--every N] [--out PATH]` (`--every N`: every N-th stored grasp)
(RUN: a `fingan.simulate` output folder or its grasps_sim.parquet; ROOT: the dataset root, default the
shared data's datasets/<dataset>).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from fingan.paths import shared_dir
from fingan.runtime import atomic_write_text, compose

# name -> `sim` overrides. "before": the settings until the thinned geometry (full hulls, Bullet's
# 2 cm contact-breaking threshold).
VARIANTS = {
    "before": ["sim.hull_tolerance=0", "sim.contact_breaking_threshold=0.02"],
    "default": [],
    "thin_only": ["sim.contact_breaking_threshold=0.02"],
    "half_step": ["sim.time_step=0.0005"],
}
REFERENCE = "before"

_WORKER: dict = {}  # per worker process: (dataset, root, variant) -> (objects, settings, hand)


def _setup(dataset: str, root: str, variant: str, protocol: str, names: list[str]):
    from fingan.sim.assets import HandSpec
    from fingan.sim.command import resolve_objects
    from fingan.sim.settings import SimSettings

    key = (dataset, root, variant)
    if key not in _WORKER:
        over = [
            f"dataset={dataset}",
            f"dataset.root={root}",
            "input=x",
            f"sim={protocol}",
            *VARIANTS[variant],
        ]
        cfg = compose("simulate", over)
        objs = resolve_objects(cfg.dataset, sorted(set(names)))
        _WORKER[key] = (objs, SimSettings.from_cfg(cfg.sim), HandSpec.from_cfg(cfg.hand))
    return _WORKER[key]


def _run_chunk(variant: str, protocol: str, chunk: pd.DataFrame, names: dict) -> pd.DataFrame:
    """Simulate `chunk` (rows: id, dataset, root, object, pose_t, pose_r, q) under `variant`, in this
    process, with the simulate command's own batch runner (`simulate_table`)."""
    from fingan.sim import simulate_table

    out = []
    for (dataset, root), g in chunk.groupby(["dataset", "root"], sort=False):
        objs, s, hand = _setup(dataset, root, variant, protocol, names[dataset])
        res = simulate_table(g[["object", "pose_t", "pose_r", "q"]], objs, hand, s, n_jobs=1)
        out.append(
            pd.DataFrame(
                {
                    "id": g["id"].to_numpy(),
                    "variant": variant,
                    "reason": res["sim_reason"].to_numpy(),
                    "steps": res["sim_steps"].to_numpy(),
                    "wall_s": res["sim_time_s"].to_numpy(),
                }
            )
        )
    return pd.concat(out, ignore_index=True)


def load_rows(specs: list[str], protocol: str) -> pd.DataFrame:
    frames = []
    for spec in specs:
        path, _, root = spec.partition(":")
        p = Path(path)
        p = p / "grasps_sim.parquet" if p.is_dir() else p
        if not p.is_file():
            raise SystemExit(f"--input {spec}: no grasps_sim.parquet there (a fingan.simulate output folder)")
        d = pd.read_parquet(p)
        d = d[(d["sim_engine"] == "pybullet") & (d["sim_protocol"] == protocol)].copy()
        ds = d["dataset"].astype(str)
        d["root"] = [root or str(shared_dir() / "datasets" / x) for x in ds]
        d["source"] = str(p)
        frames.append(d)
    rows = pd.concat(frames, ignore_index=True)
    rows["id"] = np.arange(len(rows))
    return rows


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--input", action="append", required=True, help="RUN[:ROOT], repeatable")
    ap.add_argument("--protocol", default="lift_rotate", choices=["lift_rotate", "disturbance"])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=4)
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names (default: all)")
    ap.add_argument("--every", type=int, default=1, help="replay every N-th stored grasp")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "sim_settings.json"))
    args = ap.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or "default" not in variants:
        raise SystemExit(f"--variants: need 'default' and names from {sorted(VARIANTS)}; got {variants}")
    reference = REFERENCE if REFERENCE in variants else "default"
    rows = load_rows(args.input, args.protocol).iloc[:: max(args.every, 1)]
    if rows.empty:
        raise SystemExit(f"no PyBullet {args.protocol} rows in the inputs")
    names = {ds: sorted(g["object"].astype(str).unique()) for ds, g in rows.groupby("dataset")}
    cols = ["id", "dataset", "root", "object", "pose_t", "pose_r", "q"]
    chunks = [rows[cols].iloc[i : i + args.chunk] for i in range(0, len(rows), args.chunk)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(_run_chunk, v, args.protocol, c, names) for c in chunks for v in variants]
        res = pd.concat([f.result() for f in futures], ignore_index=True)
    ok = res.assign(success=res["reason"] == "success").pivot(index="id", columns="variant", values="success")
    stored = rows.set_index("id")["sim_reason"].eq("success")
    table = []
    for v, g in res.groupby("variant", sort=False):
        table.append(
            {
                "variant": v,
                "overrides": " ".join(VARIANTS[v]) or "(defaults)",
                "grasps": len(g),
                "mean_wall_s": round(float(g["wall_s"].mean()), 3),
                "median_wall_s": round(float(g["wall_s"].median()), 3),
                "ms_per_step": round(1000 * float(g["wall_s"].sum()) / max(int(g["steps"].sum()), 1), 3),
                "success": round(float(ok[v].mean()), 3),
                f"flips_vs_{reference}": int((ok[v] != ok[reference]).sum()),
                "flips_vs_default": int((ok[v] != ok["default"]).sum()),
                "flips_vs_stored": int((ok[v] != stored.loc[ok.index]).sum()),
            }
        )
    table = pd.DataFrame(table)
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg": os.getloadavg()},
        "protocol": args.protocol,
        # the run folders by name (their location is this machine's)
        "inputs": sorted(f"{Path(x).parent.name}/{Path(x).name}" for x in rows["source"].unique()),
        "jobs": args.jobs,
        "variants": table.to_dict("records"),
    }
    out = Path(args.out)
    atomic_write_text(out, json.dumps(result, indent=2, default=str))
    print(f"{len(rows)} stored PyBullet {args.protocol} grasps, {args.jobs} worker processes -> {out}\n")
    print(table.to_string(index=False))
    return result


if __name__ == "__main__":
    main()
