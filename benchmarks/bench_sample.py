"""Multi-FinGAN test-time sampling: 110 grasps for one view, split per stage (target <= 0.5 s).

    python -m benchmarks.bench_sample [--repeats 3] [--threads N]   # table + benchmarks/results/sample.json

Stages (`fingan.model.sampling.sample_grasps`): encode (preprocess + E(I)), classify, generate,
refine (the refinement layer: fingers closed to 5 mm), score (`evaluate_grasps`: the real closing
primitive, contacts, Ferrari-Canny epsilon (the hull volume is off by default), legacy metric,
interpenetration). An untrained small-encoder model on a 256 px rendered view of a box primitive;
`--checkpoint` takes a trained model instead, sampled as `fingan.evaluate` samples it (its hand,
refinement settings and `train.t_init`: with first_contact the generate stage includes the
first-contact search); its grasps touch with more contacts, which costs more to score. `--palm
retreat` or `contact` adds the test-time palm placement (`refine.palm`, stage palm_s; results
written before `contact` existed call it retreat_s). The timed runs follow
one untimed warm-up call (and the start of the hull worker it triggers). Timings on the shared
2-core machine are inflated by contention.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path

import numpy as np
import torch

os.environ.setdefault("FINGAN_SDF_COMPILE", "1")

RESULTS = Path(__file__).resolve().parent / "results" / "sample.json"
TARGET_S = 0.5


def main(
    repeats: int = 3,
    threads: int | None = None,
    n: int = 110,
    checkpoint: str | None = None,
    palm: str | None = None,
) -> dict:
    from fingan.model import build_model
    from fingan.model.sampling import sample_grasps
    from fingan.hand import cached_hand
    from fingan.objects import PrimitiveSpec, build_object, primitive_mesh
    from fingan.render import Renderer
    from fingan.runtime import atomic_write_text, compose

    if threads:
        torch.set_num_threads(threads)
    cfg = compose("train", ["tracking=none"])
    hand = cached_hand(cfg.hand)
    mesh = primitive_mesh(PrimitiveSpec("box", "box", (0.06, 0.05, 0.09)))
    obj = build_object(mesh.vertices, mesh.faces, name="box", dataset="bench")
    with Renderer(width=256, height=256) as r:
        rs = r.render_views(obj.mesh, 1, seed=0)
    views = {
        "rgb": rs.rgb[0],
        "depth": rs.depth[0],
        "mask": rs.mask[0],
        "T_world_camera": rs.T_world_camera[0],
    }
    torch.manual_seed(0)
    t_init = "approach"  # the untrained model's palm-facing start
    if checkpoint:  # sampled as fingan.evaluate does: the checkpoint's hand, refinement and t_init
        from fingan.evaluation.protocol import checkpoint_sampler

        model, _, hand, refine, t_init = checkpoint_sampler(checkpoint, {"palm": palm})
    else:
        model = build_model(cfg.model, cfg.encoder)
        q_c = torch.zeros(7, 7)
        q_c[:, 0] = torch.linspace(
            0.0, 1.2, 7
        )  # a spread per class; fingers open (the refinement closes them)
        model.set_class_joints(q_c)
        refine = {**dict(cfg.refine), **({"palm": palm} if palm else {})}
    kw = dict(grasp_cfg=cfg.grasp, refine_cfg=refine, t_init_mode=t_init)
    sample_grasps(model, hand, obj, views, n, 0, **kw)  # warm-up (caches)
    from fingan.grasp.quality import wait_for_hull_worker

    wait_for_hull_worker()  # a hull worker started by the warm-up: let it finish booting
    runs = []
    for i in range(repeats):
        rec, _, tm = sample_grasps(model, hand, obj, views, n, 1 + i, **kw)
        tm = dict(tm)
        tm["contacts_mean"] = float(rec.n_contacts.float().mean())
        tm["force_closure"] = float((rec.epsilon > 0).float().mean())
        runs.append(tm)
    keys = [k for k in runs[0] if k.endswith("_s")]
    med = {k: float(np.median([r[k] for r in runs])) for k in keys}
    print(f"{n} grasps, one 256 px view, median of {repeats} (threads={torch.get_num_threads()})")
    print(f"{'stage':<28}{'seconds':>10}")
    for k in keys:
        print(f"{k:<28}{med[k]:>10.4f}")
    ok = med["total_s"] <= TARGET_S
    print(
        f"total {med['total_s']:.3f} s vs target {TARGET_S} s: {'OK' if ok else 'OVER'}"
        " (shared CPU: inflated by contention)"
    )
    result = {
        "benchmark": "sample",
        "n_grasps": n,
        "view_px": 256,
        "repeats": repeats,
        "threads": torch.get_num_threads(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "target_s": TARGET_S,
        "within_target": ok,
        "median_s": med,
        "runs": runs,
        "refine": refine,
        # the checkpoint's file name and run folder, not its machine's absolute path
        "checkpoint": None if checkpoint is None else "/".join(Path(checkpoint).resolve().parts[-3:]),
        "t_init": t_init,
        "note": (
            "trained model"
            if checkpoint
            else "untrained model (palm-facing approach t_init at the object's max radius)"
        )
        + "; timings on a shared 2-core CPU are inflated by contention",
    }
    atomic_write_text(RESULTS, json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--n", type=int, default=110)
    ap.add_argument("--checkpoint", default=None, help="a training run folder or .pt (default: untrained)")
    ap.add_argument(
        "--palm",
        default=None,
        help="refine.palm override: keep | retreat | contact (default: the checkpoint's)",
    )
    a = ap.parse_args()
    main(a.repeats, a.threads, a.n, a.checkpoint, a.palm)
