"""Shape completion per view (issue 14's target: <= 0.5 s per view on this CPU; the paper's 7.4 s).

    python benchmarks/bench_completion.py --checkpoint <complete run>/checkpoints/last.pt \
        [--dataset ycb --root ../shared/datasets/ycb --split unseen] [--threads 1] [--repeats 3]

Per object of the split: one table scene (`fingan.perception.render_scene`, camera=d435, seeded as
`fingan.complete`), segmented (`segment_depth`), then each completer timed `--repeats` times after one
untimed warm-up: the camera-aligned grid, the completer itself (the CNN's forward pass and its
post-processing for `cnn`) and the surface (`occupancy_to_mesh`, marching tetrahedra); `complete_s`
is their sum, what `fingan.complete` reports. The grasp-object build of the completed mesh (SDF,
surface samples: what grasping on it needs) is timed once per object and method beside it
(`build_s`), and segmentation (`segment_s`) once per view. Prints a table and writes
benchmarks/results/completion.json (median over objects of each object's median).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "completion.json"
TARGET_S = 0.5


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--checkpoint", default=None, help="the cnn completer's checkpoint (without: none, mirror)"
    )
    ap.add_argument("--dataset", default="ycb")
    ap.add_argument("--root", default=None)
    ap.add_argument("--split", default="unseen")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    import torch

    torch.set_num_threads(int(args.threads))
    from fingan.objects import load_dataset
    from fingan.paths import shared_dir
    from fingan.perception import (
        COMPLETERS,
        PartialView,
        VoxelGrid,
        completed_object,
        render_scene,
        segment_depth,
    )
    from fingan.perception.grid import occupancy_to_mesh
    from fingan.render import Renderer
    from fingan.runtime import atomic_write_text, compose
    from fingan.schemas import CameraConfig, PerceptionConfig, settings

    root = args.root or str(shared_dir() / "datasets" / args.dataset)
    over = [f"dataset={args.dataset}", f"dataset.root={root}"]
    methods = ["none", "mirror"]
    if args.checkpoint:
        over.append(f"perception.completion.checkpoint={args.checkpoint}")
        methods.append("cnn")
    cfg = compose("complete", over)
    pc, cam = settings(PerceptionConfig, cfg.perception), settings(CameraConfig, cfg.camera)
    objs = load_dataset(cfg.dataset, split=None if args.split in ("", "null") else args.split)
    rows = []
    with Renderer(cam.width, cam.height, cam.fov_deg, cam.near, cam.far) as renderer:
        for i in range(len(objs.entries)):
            obj = objs.load(i)
            view = render_scene(obj.mesh, cam, pc.scene, seed=int(cfg.seed) + i, renderer=renderer)
            t = time.perf_counter()
            seg = segment_depth(view.depth, view.camera.K, pc.segment, seed=int(cfg.seed) + i)
            segment_s = time.perf_counter() - t
            partial = PartialView(seg.cloud, view.depth, seg.mask, view.camera, seg.plane)
            for m in methods:
                times = []
                for rep in range(int(args.repeats) + 1):
                    t0 = time.perf_counter()
                    grid = VoxelGrid.from_cloud(partial.cloud, pc.completion)
                    t1 = time.perf_counter()
                    occ, _ = COMPLETERS[m](partial, grid, pc.completion)
                    t2 = time.perf_counter()
                    mesh = occupancy_to_mesh(occ, grid, partial.camera, smooth=pc.completion.smooth)
                    t3 = time.perf_counter()
                    if rep:  # the first call warms up (model load, first-call kernels)
                        times.append((t1 - t0, t2 - t1, t3 - t2, t3 - t0))
                t = time.perf_counter()
                completed_object(mesh, name=f"{obj.name}_{m}", dataset=obj.dataset)
                build_s = time.perf_counter() - t
                med = np.median(np.asarray(times), axis=0)
                rows.append(
                    {
                        "object": obj.name,
                        "method": m,
                        "grid_s": float(med[0]),
                        "completer_s": float(med[1]),
                        "surface_s": float(med[2]),
                        "complete_s": float(med[3]),
                        "faces": int(len(mesh.faces)),
                        "build_s": build_s,
                        "segment_s": segment_s,
                    }
                )
                r = rows[-1]
                print(
                    f"{obj.name:24s} {m:6s} complete {r['complete_s']:.3f} s (grid {r['grid_s']:.3f}, "
                    f"completer {r['completer_s']:.3f}, surface {r['surface_s']:.3f}; {r['faces']} faces)  "
                    f"build {build_s:.2f} s  segment {segment_s:.2f} s",
                    flush=True,
                )
    summary = []
    for m in methods:
        sel = [r for r in rows if r["method"] == m]
        summary.append(
            {
                "method": m,
                "objects": len(sel),
                **{
                    f"{k}_median": float(np.median([r[k] for r in sel]))
                    for k in ("complete_s", "completer_s", "surface_s", "build_s", "segment_s")
                },
                "complete_s_max": float(max(r["complete_s"] for r in sel)),
                "within_target": int(sum(r["complete_s"] <= TARGET_S for r in sel)),
            }
        )
    result = {
        "benchmark": "completion",
        "host": platform.node(),
        "python": platform.python_version(),
        "threads": int(args.threads),
        "cpu_count": os.cpu_count(),
        "dataset": args.dataset,
        "split": args.split,
        "target": f"complete_s <= {TARGET_S} s per view",
        "summary": summary,
        "objects": rows,
    }
    atomic_write_text(args.out, json.dumps(result, indent=1) + "\n")
    for s in summary:
        print(json.dumps(s))
    return result


if __name__ == "__main__":
    main()
