"""Benchmark: SDF grid build, accuracy and queries (issue 2, section 3 targets).

- build: one 16k-face YCB object (default 003_cracker_box), default grid (2 mm, 4 cm margin),
  cache off; target <= 5 s;
- accuracy vs the exact signed distance (trimesh's exact closest-point distance, signed by the
  exact winding number: trimesh's own `signed_distance` signs by ray parity) for points within
  2 cm of the surface; target median <= 1 mm; sign agreement of every grid node within 3 mm of
  the surface with the exact winding number (`sign_check`; target 0 flips);
- query: 1e6 points with gradients (eager torch and the torch.compile'd kernel; the compile
  time is reported separately), forward only and forward + backward; target <= 100 ms.
Prints a table and writes benchmarks/results/objects.json.

    python benchmarks/bench_objects.py [--object 003_cracker_box] [--points 1000000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from fingan.objects import SDFSettings, build_sdf, make_watertight
from fingan.objects.mesh import read_mesh_arrays
from fingan.objects.sdf import sign_check
from fingan.paths import shared_dir
from fingan.runtime import atomic_write_text
from fingan.winding import winding_number_exact


def best_of(fn, repeats: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def load_mesh(name: str):
    path = shared_dir() / "datasets" / "ycb" / name / "google_16k" / "textured.obj"
    if path.is_file():
        v, f = read_mesh_arrays(path)
        mesh, rep = make_watertight(v, f, label=str(path))
        return mesh, f"ycb/{name}", rep.method
    # No shared data: a 20k-face sphere-ish stand-in so the script still runs.
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.05)
    return mesh, "icosphere(r=5cm, subdiv 5) [shared data absent]", "merge"


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="003_cracker_box")
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--accuracy-points", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "objects.json"))
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)

    mesh, label, repair = load_mesh(args.object)
    settings = SDFSettings()
    cpu0 = time.process_time()
    t_build, grid = best_of(lambda: build_sdf(mesh.vertices, mesh.faces, settings), 2)
    cpu_build = (time.process_time() - cpu0) / 2

    # Accuracy: points within 2 cm of the surface.
    sp, _ = trimesh.sample.sample_surface(mesh, args.accuracy_points, seed=args.seed)
    p = sp + rng.normal(size=sp.shape) * 0.01
    t0 = time.perf_counter()
    _, unsigned, _ = trimesh.proximity.closest_point(mesh, p)
    ref = np.where(winding_number_exact(mesh.vertices, mesh.faces, p) > 0.5, -unsigned, unsigned)
    t_ref = time.perf_counter() - t0
    signs = sign_check(grid, mesh.vertices, mesh.faces, within=0.003)
    sel = np.abs(ref) <= 0.02
    d, _ = grid.query(torch.tensor(p, dtype=torch.float32), backend="eager")
    err = np.abs(d.numpy() - ref)[sel]
    sign_ok = float((np.sign(d.numpy()) == np.sign(ref))[sel & (np.abs(ref) > 1e-3)].mean())

    # Queries: 1e6 points in the padded box (10% outside the grid).
    lo, hi = grid.bounds
    span = hi - lo
    q = torch.tensor(
        rng.uniform(lo - 0.05 * span, hi + 0.05 * span, size=(args.points, 3)), dtype=torch.float32
    )
    rows = []
    results: dict = {}
    t0 = time.perf_counter()
    grid.query(q, backend="compiled")  # first call compiles (or loads inductor's cache)
    compile_s = time.perf_counter() - t0
    d_e, g_e = grid.query(q, backend="eager")
    d_c, g_c = grid.query(q, backend="compiled")
    max_diff = float(max((d_e - d_c).abs().max(), (g_e - g_c).abs().max()))
    for backend in ("eager", "compiled"):
        t_fwd, _ = best_of(lambda: grid.query(q, backend=backend), args.repeats)

        def fwd_bwd():
            pq = q.clone().requires_grad_(True)
            dd, _ = grid.query(pq, backend=backend)
            dd.sum().backward()
            return pq.grad

        t_bwd, _ = best_of(fwd_bwd, args.repeats)
        results[backend] = {"query_s": t_fwd, "query_backward_s": t_bwd}
        rows.append((f"query 1e6 pts + gradient [{backend}]", f"{t_fwd * 1e3:.1f} ms", "<= 100 ms"))
        rows.append((f"  + autograd backward [{backend}]", f"{t_bwd * 1e3:.1f} ms", ""))

    rows = [
        ("object", label, f"{len(mesh.faces)} faces, repair {repair}"),
        ("grid", f"{grid.shape}", f"{grid.pitch * 1e3:.1f} mm, margin {settings.margin * 100:.0f} cm"),
        ("build (wall, best of 2)", f"{t_build:.2f} s", "<= 5 s"),
        ("build (cpu/process)", f"{cpu_build:.2f} s", ""),
        ("accuracy median |err| (<=2 cm)", f"{np.median(err) * 1e3:.4f} mm", "<= 1 mm"),
        ("accuracy p95 / max", f"{np.percentile(err, 95) * 1e3:.3f} / {err.max() * 1e3:.3f} mm", ""),
        ("sign agreement (|d| > 1 mm)", f"{sign_ok * 100:.3f} %", ""),
        ("sign flips, nodes within 3 mm", f"{signs['sign_flips']} of {signs['near_nodes']}", "0"),
        ("compile (first call)", f"{compile_s:.1f} s", "one-off per process"),
        ("compiled vs eager max diff", f"{max_diff:.2e}", ""),
        *rows,
    ]
    w = max(len(r[0]) for r in rows)
    print(f"{'metric':<{w}}  {'value':<28} target")
    for name, val, tgt in rows:
        print(f"{name:<{w}}  {val:<28} {tgt}")

    record = {
        "object": label,
        "faces": int(len(mesh.faces)),
        "grid_shape": list(grid.shape),
        "pitch_m": grid.pitch,
        "margin_m": settings.margin,
        "build_s": t_build,
        "build_cpu_s": cpu_build,
        "build_info": grid.build_info,
        "accuracy_points": int(sel.sum()),
        "median_abs_err_m": float(np.median(err)),
        "p95_abs_err_m": float(np.percentile(err, 95)),
        "max_abs_err_m": float(err.max()),
        "sign_agreement": sign_ok,
        "sign_check_3mm": signs,
        "reference_s": t_ref,
        "query_points": args.points,
        "compile_s": compile_s,
        "compiled_vs_eager_max_diff": max_diff,
        "query": results,
        "machine": {
            "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "load_avg": list(os.getloadavg()),
            "platform": platform.platform(),
            "torch": torch.__version__,
        },
        "targets": {"build_s": 5.0, "median_abs_err_m": 1e-3, "query_s": 0.1, "sign_flips": 0},
    }
    out = Path(args.out)
    atomic_write_text(out, json.dumps(record, indent=2, default=str))
    print(f"\nwrote {out}")
    return record


if __name__ == "__main__":
    main()
