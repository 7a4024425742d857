"""Benchmark: hand forward kinematics plus all surface points for 1000 hands (target <= 20 ms, CPU).

Prints a table and writes benchmarks/results/hand.json. Run: `python benchmarks/bench_hand.py`.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

import torch

from fingan.geometry import random_rotations
from fingan.hand import load_hand
from fingan.runtime import atomic_write_text

B = 1000
REPEATS = 30


def _time(fn, repeats=REPEATS, warmup=3) -> dict:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return {"median_ms": 1e3 * statistics.median(ts), "min_ms": 1e3 * min(ts)}


def main() -> dict:
    rows = []
    default_threads = torch.get_num_threads()
    # Both thread counts: on a shared 2-core machine one thread is often faster (no oversubscription).
    for threads, name, dtype in (
        (1, "bh280", torch.float32),
        (default_threads, "bh280", torch.float32),
        (1, "bh280", torch.float64),
    ):
        torch.set_num_threads(threads)
        hand = load_hand(name, dtype=dtype)
        gen = torch.Generator().manual_seed(0)
        t = torch.randn(B, 3, generator=gen, dtype=dtype) * 0.1
        r = random_rotations(B, generator=gen, dtype=dtype)
        pose = torch.zeros(B, 4, 4, dtype=dtype)
        pose[:, :3, :3], pose[:, :3, 3], pose[:, 3, 3] = r, t, 1.0
        u = torch.rand(B, 7, generator=gen, dtype=dtype)
        q = hand.joint_lower + u * (hand.joint_upper - hand.joint_lower)

        def fk():
            with torch.no_grad():
                hand.link_transforms(pose, q)

        def fk_surface():
            with torch.no_grad():
                hand.surface_positions(pose, q)

        def fk_surface_normals():
            with torch.no_grad():
                hand.surface_points(pose, q)

        def fk_surface_grad():
            qq = q.clone().requires_grad_(True)
            tt = t.clone().requires_grad_(True)
            rr = torch.randn(B, 3, dtype=dtype, generator=gen).requires_grad_(True)
            p, n = hand.surface_points((tt, rr), qq)
            (p.sum() + n.sum()).backward()

        def interior():
            with torch.no_grad():
                hand.interior_points(pose, q)

        for label, fn in (
            ("fk", fk),
            ("fk+surface", fk_surface),
            ("fk+surface+normals", fk_surface_normals),
            ("fk+surface fwd+bwd", fk_surface_grad),
            ("fk+interior", interior),
        ):
            res = _time(fn)
            rows.append(
                {
                    "hand": name,
                    "threads": threads,
                    "dtype": str(dtype).replace("torch.", ""),
                    "op": label,
                    "batch": B,
                    "surface_points": len(hand.surface_area),
                    "interior_points": len(hand.interior_volume),
                    **res,
                }
            )
    torch.set_num_threads(default_threads)
    print(
        f"{'hand':8} {'thr':>3} {'dtype':8} {'op':22} {'B':>5} {'N':>5} {'M':>5} {'median ms':>10} {'min ms':>8}"
    )
    for row in rows:
        print(
            f"{row['hand']:8} {row['threads']:3d} {row['dtype']:8} {row['op']:22} {row['batch']:5d} {row['surface_points']:5d} "
            f"{row['interior_points']:5d} {row['median_ms']:10.2f} {row['min_ms']:8.2f}"
        )
    out = {
        "benchmark": "hand",
        "target": "fk+surface (all surface points) float32 no_grad <= 20 ms for 1000 hands",
        "torch_threads_default": default_threads,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor(),
        "torch": torch.__version__,
        "rows": rows,
    }
    path = Path(__file__).resolve().parent / "results" / "hand.json"
    atomic_write_text(path, json.dumps(out, indent=2))
    print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
