"""Quality bar of the annealing planner (issue 4, section 1): with the default budget, does the
top-10 (by Ferrari–Canny epsilon after closing the hand) contain a force-closure grasp?
Target: >= 80% of the 36 shared YCB objects and 7/7 shared EGAD objects.  Also the mean top-10
epsilon and interpenetration per dataset and the seconds per object (plan + close + score).

Resumable: each object's result is appended to benchmarks/results/planner_quality.jsonl, keyed
by a hash of the planner + grasp settings (`variant`), and skipped when already there; the
summary over the current variant's rows goes to benchmarks/results/planner_quality.json.

    python benchmarks/bench_planner_quality.py                       # everything, default budget
    python benchmarks/bench_planner_quality.py --objects 005_tomato_soup_can A0 --budget 40000
    python benchmarks/bench_planner_quality.py --set energy=hand_contacts --datasets egad
    python benchmarks/bench_planner_quality.py --summary             # only rewrite the summary

Long: ~2-3 min per object at the full budget on a loaded 2-core machine; run it with nohup.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from fingan.runtime import atomic_write_text

RESULTS = Path(__file__).resolve().parent / "results"
JSONL = RESULTS / "planner_quality.jsonl"
SUMMARY = RESULTS / "planner_quality.json"
TARGETS = {"ycb": 0.8, "egad": 1.0}


def load_cfgs(overrides: list[str], budget: int | None):
    from omegaconf import OmegaConf

    from fingan.schemas import group_config

    base = group_config("baseline", "annealing")
    for ov in overrides:
        k, v = ov.split("=", 1)
        OmegaConf.update(
            base, k, OmegaConf.create({"v": v})["v"] if v not in ("null", "None") else None, force_add=True
        )
    if budget is not None:
        base.steps = int(budget)
    grasp = group_config("grasp", "default")
    return base, grasp


def variant_of(base, grasp) -> str:
    from omegaconf import OmegaConf

    blob = json.dumps(
        {
            "baseline": OmegaConf.to_container(base, resolve=True),
            "grasp": OmegaConf.to_container(grasp, resolve=True),
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def dataset_cfg(name: str):
    from fingan.paths import shared_dir
    from fingan.schemas import group_config

    cfg = group_config("dataset", name)
    cfg.root = str(shared_dir() / "datasets" / name)
    return cfg


def read_rows() -> list[dict]:
    if not JSONL.exists():
        return []
    rows = []
    for line in JSONL.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:  # a line cut by an interrupted run
            continue
    return rows


def run_object(hand, obj, base, grasp, seed: int, top_k: int) -> dict:
    from fingan.data.candidates import plan_and_score

    sc = plan_and_score(hand, obj, base, grasp, seed=seed)
    eps = sc.record.epsilon.double().numpy()
    inter = sc.record.interpenetration_cm3.double().numpy()
    k = min(top_k, len(eps))
    return {
        "n_candidates": int(len(eps)),
        "n_force_closure": int((eps > 0).sum()),
        "topk_force_closure": bool((eps[:k] > 0).any()) if k else False,
        "topk_n_force_closure": int((eps[:k] > 0).sum()),
        "topk_mean_epsilon": float(eps[:k].mean()) if k else float("nan"),
        "topk_mean_interpenetration_cm3": float(inter[:k].mean()) if k else float("nan"),
        "best_epsilon": float(eps[0]) if k else float("nan"),
        "seconds": sc.seconds,
        "plan_s": sc.plan_s,
        "score_s": sc.score_s,
        "n_evaluations": int(sc.plan.n_evaluations),
        "acceptance": float(sc.plan.acceptance_rate),
    }


def summarize(rows: list[dict], variant: str, meta: dict) -> dict:
    out = {"benchmark": "planner_quality", "variant": variant, **meta, "datasets": {}}
    for ds in ("ycb", "egad"):
        r = [x for x in rows if x["variant"] == variant and x["dataset"] == ds and "error" not in x]
        if not r:
            continue
        fc = [x["topk_force_closure"] for x in r]
        out["datasets"][ds] = {
            "objects_measured": len(r),
            "topk_force_closure_objects": int(sum(fc)),
            "topk_force_closure_fraction": float(np.mean(fc)),
            "target_fraction": TARGETS[ds],
            "mean_topk_epsilon": float(np.nanmean([x["topk_mean_epsilon"] for x in r])),
            "mean_topk_interpenetration_cm3": float(
                np.nanmean([x["topk_mean_interpenetration_cm3"] for x in r])
            ),
            "seconds_per_object": float(np.mean([x["seconds"] for x in r])),
            "failed_objects": sorted(x["object"] for x in r if not x["topk_force_closure"]),
        }
    out["rows"] = [x for x in rows if x["variant"] == variant]
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", nargs="+", default=["egad", "ycb"])
    ap.add_argument("--objects", nargs="+", default=None, help="object names (default: every object)")
    ap.add_argument("--budget", type=int, default=None, help="baseline.steps (default: the config's 75000)")
    ap.add_argument(
        "--set", nargs="*", default=[], help="baseline overrides key=value (e.g. energy=hand_contacts)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--top-k", type=int, default=10)
    ap.add_argument("--summary", action="store_true", help="only rewrite the summary JSON")
    ap.add_argument(
        "--variant", default=None, help="summarize/resume this variant id instead of the configs' hash"
    )
    args = ap.parse_args(argv)

    os.environ.setdefault("FINGAN_SDF_COMPILE", "0")
    import torch

    torch.set_num_threads(1)
    from fingan.hand import load_hand
    from fingan.objects import load_dataset
    from fingan.paths import shared_dir

    base, grasp = load_cfgs(args.set, args.budget)
    variant = args.variant or variant_of(base, grasp)
    meta = {
        "steps": int(base.steps),
        "k0": int(base.k0),
        "n_chains": int(base.n_chains),
        "energy": str(base.energy),
        "overrides": args.set,
        "seed": args.seed,
        "top_k": args.top_k,
        "machine": platform.node(),
        "python": sys.version.split()[0],
        "torch_threads": 1,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    if not args.summary:
        if not (shared_dir() / "datasets").is_dir():
            print(f"shared data not found at {shared_dir()} (set FINGAN_SHARED)")
            return {}
        hand = load_hand("bh280")
        done = {(x["dataset"], x["object"]) for x in read_rows() if x["variant"] == variant}
        for ds in args.datasets:
            names = None
            if args.objects:
                names = [o for o in args.objects if o in _names(ds)]
                if not names:
                    continue
            objs = load_dataset(dataset_cfg(ds), names=names)
            for i, e in enumerate(objs.entries):
                if (ds, e.name) in done:
                    continue
                row = {
                    "variant": variant,
                    "dataset": ds,
                    "object": e.name,
                    "steps": int(base.steps),
                    "started": time.time(),
                }
                try:
                    obj = objs.load(i)
                    row.update(run_object(hand, obj, base, grasp, args.seed, args.top_k))
                except Exception as exc:  # noqa: BLE001 - record and go on
                    row["error"] = f"{type(exc).__name__}: {exc}"
                with JSONL.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                print(
                    f"{ds:5s} {e.name:24s} "
                    + (
                        f"error {row['error']}"
                        if "error" in row
                        else f"top{args.top_k} FC={row['topk_force_closure']!s:5s} n_fc={row['n_force_closure']:3d} "
                        f"eps={row['topk_mean_epsilon']:.4f} pen={row['topk_mean_interpenetration_cm3']:.3f} "
                        f"{row['seconds']:.0f}s"
                    ),
                    flush=True,
                )
                objs._loaded.pop(i, None)  # free the SDF grid
    out = summarize(read_rows(), variant, meta)
    atomic_write_text(SUMMARY, json.dumps(out, indent=2))
    print(f"\nvariant {variant} (steps={meta['steps']}, energy={meta['energy']}, {meta['overrides']})")
    print(
        f"{'dataset':8s} {'objects':>7s} {'top10 FC':>9s} {'target':>7s} {'mean eps':>9s} {'pen cm3':>8s} {'s/obj':>7s}"
    )
    for ds, d in out["datasets"].items():
        print(
            f"{ds:8s} {d['objects_measured']:7d} {d['topk_force_closure_fraction']:9.2f} {d['target_fraction']:7.2f} "
            f"{d['mean_topk_epsilon']:9.4f} {d['mean_topk_interpenetration_cm3']:8.3f} {d['seconds_per_object']:7.1f}"
        )
    return out


def _names(ds: str) -> set[str]:
    from fingan.objects import discover

    entries, bad = discover(dataset_cfg(ds))
    return {e.name for e in entries} | {b[0] for b in bad}


if __name__ == "__main__":
    main()
