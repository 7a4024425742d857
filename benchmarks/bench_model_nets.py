"""Speed of the Multi-FinGAN networks on this CPU (no refinement / closing / scoring).

    python -m benchmarks.bench_model_nets [--threads N]   # table + benchmarks/results/model_nets.json

Cases: the small RGB-D encoder's training step (batch 100 forward + backward), the ResNet-50
encoder (one 256x256 view forward; batch 100 forward + backward), the heads (classifier,
generator, critic) for a training batch of 100 and a test-time draw of 110 grasps for one view.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np
import torch

from fingan.model import build_model, critic_loss, gradient_penalty, sample_r0_test
from fingan.schemas import group_config
from fingan.runtime import atomic_write_text

RESULTS = Path(__file__).resolve().parent / "results" / "model_nets.json"


def _time(fn, repeats: int = 5) -> float:
    fn()  # warm-up (allocator, oneDNN kernels)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main(threads: int | None = None) -> list[dict]:
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg_model = group_config("model", "multifingan")
    rows: list[dict] = []
    for enc_name in ("small", "resnet50"):
        cfg_enc = group_config("encoder", enc_name)
        model = build_model(cfg_model, cfg_enc)
        model.set_class_joints(torch.rand(7, 7))
        res, enc = cfg_enc.resolution, model.encoder
        batch = 100 if enc_name == "small" else 16  # ResNet-50 training on this CPU: report per 16
        x = torch.randn(batch, 4 if enc_name == "small" else 3, res, res)
        rgb = np.random.default_rng(0).integers(0, 255, (batch, 256, 256, 3), dtype=np.uint8)
        depth, mask = np.full((batch, 256, 256), 0.6, np.float32), np.ones((batch, 256, 256), bool)

        def train_step():
            enc.zero_grad(set_to_none=True)
            enc.train()
            enc(x).pow(2).mean().backward()

        rows.append(dict(case=f"{enc_name}: encoder fwd+bwd", batch=batch, seconds=_time(train_step, 3)))
        rows.append(
            dict(
                case=f"{enc_name}: preprocess 256px",
                batch=batch,
                seconds=_time(lambda: enc.preprocess(rgb, depth, mask), 3),
            )
        )
        model.eval()
        one = x[:1]
        with torch.no_grad():
            rows.append(
                dict(case=f"{enc_name}: encode one view", batch=1, seconds=_time(lambda: model.encode(one)))
            )
            feat = model.encode(one)
            t_init = torch.zeros(1, 3)

            def heads_110():
                logits = model.classifier(feat).expand(110, -1)
                classes = model.classifier.choose(logits)
                return model.generate(
                    feat.expand(110, -1), classes, t_init.expand(110, -1), sample_r0_test(110)
                )

            rows.append(dict(case=f"{enc_name}: classify+generate 110", batch=110, seconds=_time(heads_110)))
        model.train()
        fb = torch.randn(100, enc.out_dim)
        q_c, tt, rr = torch.rand(100, 7), torch.zeros(100, 3), torch.randn(100, 3)
        real = torch.randn(100, model.critic.in_dim)

        def heads_train():
            model.zero_grad(set_to_none=True)
            out = model.generator(fb, q_c, tt, rr)
            fake = model.critic.grasp_features(out.q, out.t, out.r, tt)
            loss = critic_loss(model.critic(real), model.critic(fake.detach()))
            loss = loss + 10 * gradient_penalty(model.critic, real, fake)
            loss.backward()
            (-model.critic(fake).mean()).backward()

        rows.append(dict(case=f"{enc_name}: G+D step (no encoder)", batch=100, seconds=_time(heads_train)))
    for row in rows:
        row["seconds"] = round(row["seconds"], 4)
    print(f"{'case':40s} {'batch':>5s} {'seconds':>8s}")
    for row in rows:
        print(f"{row['case']:40s} {row['batch']:5d} {row['seconds']:8.4f}")
    atomic_write_text(
        RESULTS,
        json.dumps(
            dict(
                benchmark="model_nets",
                machine=platform.processor() or platform.machine(),
                threads=torch.get_num_threads(),
                rows=rows,
            ),
            indent=2,
        ),
    )
    return rows


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    main(parser.parse_args().threads)
