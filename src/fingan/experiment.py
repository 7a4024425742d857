"""`python -m fingan.experiment [loss=no_int] [seed=1]`: train, then evaluate, in one job.

The sweep app of the loss ablation (sweeps/loss_ablation.yaml): Hydra launches one job per loss
variant (and seed), each trains Multi-FinGAN into ``<job>/train`` (`fingan.model.training.train`)
and evaluates its checkpoint with the paper's protocol into ``<job>/evaluate``
(`fingan.evaluation.run_evaluate`, grasps.parquet with `variant` from the loss config), which
`python -m fingan.report report.sweep_dir=<sweep dir>` turns into Table II.

Both stages are `fingan.jobs.run_job`s: re-running skips finished ones; an interrupted training
resumes from its last checkpoint; in a multirun a failing job is recorded (job.json) and the
others go on. `run_experiment(cfg, out_dir=None)` is the plain function.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, open_dict

from .checks import exit_on_config_error
from .evaluation import EVALUATE_OUTPUTS, evaluation_inputs, run_evaluate
from .jobs import read_job, run_job
from .model.training import TRAIN_OUTPUTS, train
from .paths import CONF_DIR
from .runtime import output_dir


def run_experiment(cfg: DictConfig, out_dir: str | Path | None = None) -> dict[str, Any]:
    """Train into `<out>/train` then evaluate into `<out>/evaluate`; returns both stages' metrics."""
    out = Path(out_dir) if out_dir is not None else output_dir(cfg)
    train_dir = out / "train"
    tcfg = cfg.copy()
    prev = read_job(train_dir)
    if (train_dir / "checkpoints" / "last.pt").is_file() and not (prev and prev.get("status") == "done"):
        with open_dict(tcfg):
            tcfg.resume = True  # an interrupted training goes on from its last checkpoint
    # hashed with the job's own config (not tcfg): resuming does not make it a different job
    run_job(cfg, train_dir, lambda: train(tcfg, train_dir), name="train", outputs=TRAIN_OUTPUTS)
    job = read_job(train_dir) or {}
    if job.get("status") != "done":
        raise RuntimeError(f"training failed ({job.get('error', 'no job.json')}); see {train_dir}/job.json")
    result: dict[str, Any] = {"train": job.get("result"), "train_dir": str(train_dir)}
    if cfg.experiment.get("evaluate", True):
        ecfg = cfg.copy()
        with open_dict(ecfg):
            ecfg.checkpoint = str(train_dir)
        eval_dir = out / "evaluate"
        run_job(
            ecfg,
            eval_dir,
            lambda: run_evaluate(ecfg, eval_dir),
            name="evaluate",
            outputs=EVALUATE_OUTPUTS,
            inputs=evaluation_inputs(ecfg),
        )
        ejob = read_job(eval_dir) or {}
        if ejob.get("status") != "done":
            raise RuntimeError(f"evaluation failed ({ejob.get('error')}); see {eval_dir}/job.json")
        result.update(evaluate=ejob.get("result"), evaluate_dir=str(eval_dir))
    return result


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="experiment")
def main(cfg: DictConfig) -> None:
    out = output_dir(cfg)
    outputs = [f"train/{p}" for p in TRAIN_OUTPUTS] + [f"evaluate/{p}" for p in EVALUATE_OUTPUTS]
    with exit_on_config_error():
        run_job(cfg, out, lambda: run_experiment(cfg, out), name="experiment", outputs=outputs)


if __name__ == "__main__":
    main()
