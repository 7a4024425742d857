"""Benchmark: score 1000 grasps on one YCB object: close + contacts + epsilon + interpenetration.

Target (issue 3): <= 3 s on this 2-core CPU, timed (best of 3) after one untimed first call.
The grasps are pre-grasps like the planner's (see `palm_facing_poses`): palm facing the object
from random directions, just clear of it. Prints the split per stage and writes
benchmarks/results/grasp.json. Run: `python benchmarks/bench_grasp.py [--n 1000] [--object NAME]`.
Uses ../shared's YCB mustard bottle when present, else a generated cylinder.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import torch
import trimesh

from fingan.geometry import random_rotations
from fingan.grasp import evaluate_grasps
from fingan.hand import load_hand
from fingan.objects import build_object, load_object
from fingan.paths import shared_dir
from fingan.runtime import atomic_write_text


def palm_facing_poses(hand, obj, n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """n pre-grasps like the planner's: palm facing the centre of mass from a random direction,
    random spread, fingers at GraspIt's eigengrasp origin (0.79 rad), backed off along the
    approach to the first of 40 standoffs (0-20 cm) at which no hand sample is inside the object."""
    g = torch.Generator().manual_seed(seed)
    R = random_rotations(n, generator=g)
    approach = R[:, :, 2]
    com = obj.center_of_mass.float()
    q = torch.zeros(n, 7)
    q[:, 0] = torch.rand(n, generator=g) * 3.14
    q[:, 1:4] = 0.79
    q[:, 4:] = 0.79 * 0.344
    standoffs = torch.linspace(0.0, 0.2, 40)
    free_at = torch.full((n,), len(standoffs) - 1)
    for i in reversed(range(len(standoffs))):
        T = torch.eye(4).repeat(n, 1, 1)
        T[:, :3, :3] = R
        T[:, :3, 3] = com - approach * (obj.max_radius * 0.5 + standoffs[i] + 0.0795)
        free = obj.sdf.query(hand.surface_points(T, q)[0])[0].min(-1).values > 0.001
        free_at = torch.where(free, torch.full_like(free_at, i), free_at)
    T = torch.eye(4).repeat(n, 1, 1)
    T[:, :3, :3] = R
    T[:, :3, 3] = com - approach * (obj.max_radius * 0.5 + standoffs[free_at] + 0.0795)[:, None]
    return T, q


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--object", default="006_mustard_bottle")
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    ycb = shared_dir() / "datasets" / "ycb" / args.object / "google_16k" / "textured.obj"
    if ycb.exists():
        obj = load_object(ycb, name=args.object, dataset="ycb")
    else:
        m = trimesh.creation.cylinder(radius=0.035, height=0.15, sections=64)
        obj = build_object(m.vertices, m.faces, name="cylinder")
    hand = load_hand("bh280")
    pose, q = palm_facing_poses(hand, obj, args.n)
    # The first full-size call builds the sample tables, the native kernel and starts the hull
    # worker in the background; it is reported, and the steady state is timed after it.
    t0 = time.perf_counter()
    evaluate_grasps(hand, obj, pose, q)
    first_call = time.perf_counter() - t0
    from fingan.grasp.quality import wait_for_hull_worker

    wait_for_hull_worker()  # a hull worker started by the warm-up: let it finish booting
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        rec = evaluate_grasps(hand, obj, pose, q)
        total = time.perf_counter() - t0
        runs.append({"total_s": total, **rec.timings})
    best = min(runs, key=lambda r: r["total_s"])
    stats = {
        "force_closure_fraction": float((rec.epsilon > 0).float().mean()),
        "mean_contacts": float(rec.n_contacts.float().mean()),
        "mean_interpenetration_cm3": float(rec.interpenetration_cm3.mean()),
    }
    print(
        f"{args.n} grasps on {obj.name} ({len(obj.mesh.faces)} faces), torch threads {torch.get_num_threads()}"
    )
    print(f"{'stage':<22}{'seconds':>10}")
    for k, v in best.items():
        print(f"{k:<22}{v:>10.3f}")
    for k, v in stats.items():
        print(f"{k:<28}{v:.3f}")
    print(f"first call (tables, kernel build, worker start): {first_call:.3f} s")
    out = {
        "n": args.n,
        "object": obj.name,
        "faces": len(obj.mesh.faces),
        "threads": torch.get_num_threads(),
        "best": best,
        "runs": runs,
        "first_call_s": first_call,
        "stats": stats,
        "machine": platform.processor() or platform.machine(),
        "target_s": 3.0,
    }
    path = Path(__file__).parent / "results" / "grasp.json"
    atomic_write_text(path, json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
