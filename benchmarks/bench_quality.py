"""Benchmark: wrench-space quality (epsilon + volume) and the legacy metric for 1000 grasps.

1000 random grasps with 3-12 contacts on random ellipsoids (mu = 0.5, 8-edge cones, GraspIt
settings) -- a hard case: most such grasps are force-closure, so nearly every one needs a
full 6-D qhull.  Prints serial vs parallel timings and writes benchmarks/results/quality.json.

    python benchmarks/bench_quality.py [--n 1000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

from fingan.grasp.legacy import legacy_epsilon_batch
from fingan.grasp.quality import epsilon_quality_batch, wrench_space_quality
from fingan.runtime import atomic_write_text


def random_grasps(n: int, rng: np.random.Generator, cmin: int = 3, cmax: int = 12):
    pts, nrm = [], []
    for _ in range(n):
        C = int(rng.integers(cmin, cmax + 1))
        axes = rng.uniform(0.03, 0.08, 3)
        d = rng.normal(size=(C, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        p = d * axes
        nn = p / axes**2
        pts.append(p)
        nrm.append(nn / np.linalg.norm(nn, axis=1, keepdims=True))
    return pts, nrm


def timed(fn, repeats: int = 1):
    best, out = np.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    pts, nrm = random_grasps(args.n, rng)
    kw = dict(friction=0.5, torque_radius=0.088, cone_edges=8)
    counts = np.array([len(p) for p in pts])

    rows = {}
    rows["serial, eps+volume"], (e_s, v_s) = timed(lambda: epsilon_quality_batch(pts, nrm, n_jobs=1, **kw))
    rows["2 processes, eps+volume (cold pool)"], (e_p, v_p) = timed(
        lambda: epsilon_quality_batch(pts, nrm, n_jobs=2, **kw)
    )
    rows["2 processes, eps+volume (warm pool)"], _ = timed(
        lambda: epsilon_quality_batch(pts, nrm, n_jobs=2, **kw)
    )
    rows["auto (n_jobs=None), eps+volume"], _ = timed(lambda: epsilon_quality_batch(pts, nrm, **kw))
    rows["serial, eps + force-closure volumes"], (e_f, _) = timed(
        lambda: epsilon_quality_batch(pts, nrm, n_jobs=1, volume="force_closure", **kw)
    )
    rows["serial, eps only (nearest-facet search)"], (e_o, _) = timed(
        lambda: epsilon_quality_batch(pts, nrm, n_jobs=1, volume="none", **kw)
    )
    rows["2 processes, eps only"], _ = timed(
        lambda: epsilon_quality_batch(pts, nrm, n_jobs=2, volume="none", **kw)
    )
    kw4 = dict(kw, cone_edges=4)
    rows["serial, eps+volume, 4-edge cones (not GraspIt)"], _ = timed(
        lambda: epsilon_quality_batch(pts, nrm, n_jobs=1, **kw4)
    )
    assert (
        np.allclose(e_s, e_p, atol=1e-9)
        and np.allclose(v_s, v_p, rtol=1e-7)
        and np.allclose(e_s, e_o, atol=1e-9)
        and np.allclose(e_s, e_f, atol=1e-9)
    )

    # half the grasps one-sided (contacts within 30 deg of one pole: never force-closure),
    # closer to what a sampler produces; eps-only skips their hulls
    pts2, nrm2 = [list(x) for x in (pts, nrm)]
    for i in range(0, args.n, 2):
        C = len(pts2[i])
        th = np.deg2rad(rng.uniform(0, 30, C))
        ph = rng.uniform(0, 2 * np.pi, C)
        d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], 1)
        pts2[i], nrm2[i] = 0.05 * d, d
    rows["half one-sided: serial, eps+volume"], _ = timed(
        lambda: epsilon_quality_batch(pts2, nrm2, n_jobs=1, **kw)
    )
    rows["half one-sided: serial, eps only"], _ = timed(
        lambda: epsilon_quality_batch(pts2, nrm2, n_jobs=1, volume="none", **kw)
    )
    rows["half one-sided: 2 processes, eps only"], _ = timed(
        lambda: epsilon_quality_batch(pts2, nrm2, n_jobs=2, volume="none", **kw)
    )

    # one qhull per contact count (the cost driver)
    per_c = {}
    for C in (3, 6, 9, 12):
        sel = [i for i in range(args.n) if counts[i] == C][:20]
        t, _ = timed(lambda: [wrench_space_quality(pts[i], nrm[i], **kw) for i in sel])
        per_c[C] = 1e3 * t / max(len(sel), 1)

    # legacy metric, torch batch (padded, C = 12)
    Cm = int(counts.max())
    N = torch.zeros(args.n, Cm, 3, dtype=torch.float64)
    M = torch.zeros(args.n, Cm, dtype=torch.bool)
    for i, n in enumerate(nrm):
        N[i, : len(n)] = torch.as_tensor(n)
        M[i, : len(n)] = True
    rows["legacy_epsilon_batch (torch, exact)"], _ = timed(lambda: legacy_epsilon_batch(N, M), repeats=3)

    print(
        f"{args.n} grasps, contacts {counts.min()}-{counts.max()} (mean {counts.mean():.1f}), mu=0.5, 8 edges; "
        f"force-closure {np.mean(e_s > 0):.0%}, cpus={os.cpu_count()}"
    )
    print(f"{'case':48s} {'seconds':>9s} {'ms/grasp':>9s}")
    for k, v in rows.items():
        print(f"{k:48s} {v:9.3f} {1e3 * v / args.n:9.3f}")
    print("single hull, ms by contact count: " + ", ".join(f"C={c}: {t:.2f}" for c, t in per_c.items()))

    result = {
        "n_grasps": args.n,
        "contacts_min": int(counts.min()),
        "contacts_max": int(counts.max()),
        "contacts_mean": float(counts.mean()),
        "friction": 0.5,
        "cone_edges": 8,
        "force_closure_fraction": float(np.mean(e_s > 0)),
        "cpus": os.cpu_count(),
        "seconds": rows,
        "single_hull_ms_by_contacts": per_c,
        "note": "timings on a shared 2-core CPU are inflated by contention",
    }
    out = Path(__file__).resolve().parent / "results" / "quality.json"
    atomic_write_text(out, json.dumps(result, indent=2))
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
