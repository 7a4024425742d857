"""Benchmark: the annealing planner with the default budget (75000 steps from K0 = 30000, i.e.
45000 energy evaluations) on a generated box and, when the shared data is present, two YCB
objects; both energies.  GraspIt on a 2-core machine: 12-14 s (potential quality), 17-28 s
(hand contacts) per run (DESIGN.md).

Prints a table and writes benchmarks/results/planner.json.  Run: `python benchmarks/bench_planner.py`
(`--quick` for one object and a 10x smaller budget).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import torch

from fingan.hand import load_hand
from fingan.paths import shared_dir
from fingan.schemas import group_config
from fingan.baseline.planning import plan_grasps
from fingan.runtime import atomic_write_text

YCB = ("005_tomato_soup_can", "006_mustard_bottle")


def objects(quick: bool):
    import trimesh

    from fingan.objects.core import build_object, load_object

    cache = Path(tempfile.gettempdir()) / "fingan-bench-sdf"
    box = trimesh.creation.box(extents=(0.06, 0.06, 0.10))
    out = [
        build_object(
            box.vertices, box.faces, name="box_6x6x10cm", dataset="generated", units="m", cache_dir=cache
        )
    ]
    root = shared_dir() / "datasets" / "ycb"
    if not quick and root.is_dir():
        for name in YCB:
            path = root / name / "google_16k" / "textured.obj"
            if path.exists():
                out.append(load_object(path, name=name, dataset="ycb", cache_dir=cache))
    return out


def main(quick: bool = False) -> dict:
    torch.set_num_threads(1)
    hand = load_hand("bh280")
    base = group_config("baseline", "annealing")
    if quick:
        base.steps = 30000 + 4500
    rows = []
    for obj in objects(quick):
        for energy in ("potential_quality", "hand_contacts"):
            cfg = base.copy()
            cfg.energy = energy
            res = plan_grasps(hand, obj, cfg, seed=0)
            eps = res.terms.get("epsilon")
            rows.append(
                {
                    "object": obj.name,
                    "energy": energy,
                    "seconds": round(res.wall_time_s, 2),
                    "evaluations": res.n_evaluations,
                    "evals_per_s": round(res.n_evaluations / res.wall_time_s),
                    "n_chains": res.n_chains,
                    "iterations": res.n_iterations,
                    "candidates": len(res),
                    "best_energy": round(float(res.energies[0]), 4) if len(res) else None,
                    "acceptance": round(res.acceptance_rate, 3),
                    "pq_force_closure_candidates": int((eps > 0).sum()) if eps is not None else None,
                }
            )
            print(rows[-1], flush=True)
    hdr = [
        "object",
        "energy",
        "seconds",
        "evals_per_s",
        "candidates",
        "best_energy",
        "acceptance",
        "pq_force_closure_candidates",
    ]
    print("\n| " + " | ".join(hdr) + " |\n|" + "---|" * len(hdr))
    for r in rows:
        print("| " + " | ".join(str(r[h]) for h in hdr) + " |")
    result = {
        "benchmark": "planner",
        "budget_steps": int(base.steps),
        "k0": int(base.k0),
        "rows": rows,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "torch": torch.__version__},
        "note": "open-hand candidates (before the close-hand primitive); timings inflated by CPU contention",
    }
    out = Path(__file__).resolve().parent / "results" / "planner.json"
    atomic_write_text(out, json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
