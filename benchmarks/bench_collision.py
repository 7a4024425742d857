"""Benchmark: object collision geometry against the true mesh (issue 13; target: 90th-percentile
bulge <= 1 mm on every shared object).

For each shared YCB and EGAD object (the loader's watertight mesh, metres), the decompositions of
`--methods` (default: today's VHACD settings and the CoACD default of conf/sim/lift_rotate.yaml)
are built (cached by mesh hash + settings in FINGAN_CACHE/collision or --cache; a cache hit
reports build_s null) and measured with `fingan.sim.assets.collision_bulge`: bulge median / p90 /
max (m) of the parts' outside surface beyond the mesh, covered fraction of the mesh interior, and
the share of the mesh surface farther than 2 mm from any part. The parts measured are the ones
simulated: each thinned at `sim.hull_tolerance` (`thin_hull`; n_part_vertices counts what is left).
Prints one row per object and method, a summary per dataset and method, and writes benchmarks/results/collision.json (rewritten
after every object, so an interrupted run keeps what it measured; rows of earlier runs for other
(object, method) pairs are kept, so runs add up; --cached-only measures only what is cached).

    python benchmarks/bench_collision.py [--names 025_mug A0] [--jobs 2] [--samples 20000]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from fingan.objects import load_object
from fingan.paths import shared_dir
from fingan.runtime import atomic_write_text
from fingan.sim import SimObject, SimSettings
from fingan.sim.assets import collision_bulge, collision_file, decomposition_path, read_parts

METHODS = ("vhacd", "coacd")


def entries(names: list[str] | None) -> list[tuple[str, str, Path]]:
    """(dataset, name, mesh path) of the shared objects, EGAD's (smaller meshes) first."""
    root = shared_dir() / "datasets"
    out = [("egad", p.stem, p) for p in sorted(root.glob("egad/egad_eval_set/*.obj"))]
    out += [("ycb", p.parent.parent.name, p) for p in sorted(root.glob("ycb/*/google_16k/textured.obj"))]
    return [e for e in out if not names or e[1] in names]


def measure(
    dataset: str,
    name: str,
    path: Path,
    methods: list[str],
    samples: int,
    cache: str | None,
    cached_only: bool = False,
) -> list[dict]:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    obj = load_object(path, name=name, dataset=dataset, units="mm" if dataset == "egad" else "auto")
    so = SimObject.from_grasp_object(obj)
    rows = []
    for method in methods:
        # no fallback: a method that fails on an object is that method's error row, not another's parts
        s = SimSettings(collision=method, cache_dir=cache, collision_fallback=[])
        existed = decomposition_path(so, s).is_file()
        if cached_only and not existed:
            continue
        t0 = time.perf_counter()
        try:
            parts = read_parts(collision_file(so, s))
        except Exception as exc:  # noqa: BLE001 - a timed-out / crashed decomposition keeps its row
            rows.append(
                {
                    "dataset": dataset,
                    "object": name,
                    "faces": len(so.faces),
                    "method": method,
                    "build_s": round(time.perf_counter() - t0, 2),
                    "error": f"{type(exc).__name__}: {exc}",
                }
            )
            continue
        build = None if existed else round(time.perf_counter() - t0, 2)
        b = collision_bulge(so, parts, n_samples=samples)
        rows.append(
            {
                "dataset": dataset,
                "object": name,
                "faces": len(so.faces),
                "method": method,
                "build_s": build,
                **b,
            }
        )
    return rows


def summary(rows: list[dict]) -> list[dict]:
    out = []
    for ds in sorted({r["dataset"] for r in rows}):
        for m in sorted({r["method"] for r in rows}):
            every = [r for r in rows if r["dataset"] == ds and r["method"] == m]
            sel = [r for r in every if "error" not in r]
            if not sel:
                continue
            p90 = np.array([r["bulge_p90_m"] for r in sel])
            out.append(
                {
                    "dataset": ds,
                    "method": m,
                    "objects": len(sel),
                    "failed": len(every) - len(sel),
                    "bulge_median_m_median": float(np.median([r["bulge_median_m"] for r in sel])),
                    "bulge_p90_m_median": float(np.median(p90)),
                    "bulge_p90_m_worst": float(p90.max()),
                    "objects_p90_le_1mm": int((p90 <= 0.001).sum()),
                    # over the whole outer surface (0 inside the mesh): bulge_p90 counts only the points
                    # outside, so geometry pulled inside the mesh can raise it while this falls
                    "surface_p90_m_worst": float(max(r["surface_p90_m"] for r in sel)),
                    "outside_fraction_median": float(np.median([r["outside_fraction"] for r in sel])),
                    "covered_fraction_min": float(min(r["covered_fraction"] for r in sel)),
                    "missed_fraction_max": float(max(r["missed_fraction"] for r in sel)),
                    "n_parts_median": float(np.median([r["n_parts"] for r in sel])),
                    "build_s_median": float(
                        np.median([r["build_s"] for r in sel if r["build_s"] is not None])
                    )
                    if any(r["build_s"] is not None for r in sel)
                    else None,
                }
            )
    return out


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--names", nargs="*", default=None)
    ap.add_argument("--methods", nargs="*", default=list(METHODS))
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--cache", default=None, help="decomposition folder (default FINGAN_CACHE/collision)")
    ap.add_argument("--cached-only", action="store_true", help="measure only decompositions already cached")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "collision.json"))
    args = ap.parse_args()
    todo = entries(args.names)
    if not todo:
        print(f"no shared objects under {shared_dir() / 'datasets'}: nothing to measure")
        return {}
    base = SimSettings()
    settings = {
        m: {k: v for k, v in dataclasses.asdict(SimSettings(collision=m)).items() if k.startswith(m + "_")}
        | {"hull_tolerance": base.hull_tolerance}  # every part thinned at this tolerance (thin_hull)
        for m in args.methods
    }
    # Rows of an earlier run for other (object, method) pairs are kept: runs add up (and resume).
    out_path = Path(args.out)
    old = json.loads(out_path.read_text())["objects"] if out_path.is_file() else []
    rows: list[dict] = []
    result: dict = {}
    t0 = time.perf_counter()
    par = Parallel(n_jobs=args.jobs, return_as="generator_unordered")
    for res in par(
        delayed(measure)(*e, args.methods, args.samples, args.cache, args.cached_only) for e in todo
    ):
        rows.extend(res)
        for r in res:
            if "error" in r:
                print(
                    f"{r['dataset']:5s} {r['object']:24s} {r['method']:6s} FAILED: {r['error']}", flush=True
                )
                continue
            print(
                f"{r['dataset']:5s} {r['object']:24s} {r['method']:6s} parts {r['n_parts']:4d} "
                f"build {r['build_s'] if r['build_s'] is not None else 'cached':>7} s  bulge median "
                f"{r['bulge_median_m'] * 1e3:5.2f} p90 {r['bulge_p90_m'] * 1e3:5.2f} max "
                f"{r['bulge_max_m'] * 1e3:5.2f} mm  covered {r['covered_fraction']:.4f} "
                f"missed {r['missed_fraction']:.4f}",
                flush=True,
            )
        done = {(r["dataset"], r["object"], r["method"]) for r in rows}
        merged = rows + [r for r in old if (r["dataset"], r["object"], r["method"]) not in done]
        merged.sort(key=lambda r: (r["dataset"], r["object"], r["method"]))
        result = {
            "benchmark": "collision",
            "host": platform.node(),
            "python": platform.python_version(),
            "samples": args.samples,
            "target": "bulge_p90_m <= 0.001 on every object",
            "default_method": base.collision,
            "settings": settings,
            "collision_margin_m": base.collision_margin,
            "wall_s": round(time.perf_counter() - t0, 1),
            "summary": summary(merged),
            "objects": merged,
        }
        atomic_write_text(args.out, json.dumps(result, indent=1) + "\n")
    for s in result.get("summary", []):
        print(json.dumps(s))
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
