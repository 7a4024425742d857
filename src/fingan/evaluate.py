"""`python -m fingan.evaluate method=multifingan checkpoint=<train run> | method=annealing [dataset=...]`

Thin Hydra entry around `fingan.evaluation.run_evaluate` (the protocol, what is timed and the
outputs are documented there and in conf/evaluate.yaml), run through `fingan.jobs.run_job` so a
multirun sweep skips finished jobs and records failing ones."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .checks import exit_on_config_error
from .evaluation import EVALUATE_OUTPUTS, evaluation_inputs, run_evaluate
from .jobs import run_job
from .paths import CONF_DIR
from .runtime import output_dir


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="evaluate")
def main(cfg: DictConfig) -> None:
    out = output_dir(cfg)
    with exit_on_config_error():
        run_job(
            cfg,
            out,
            lambda: run_evaluate(cfg, out),
            name="evaluate",
            outputs=EVALUATE_OUTPUTS,
            inputs=evaluation_inputs(cfg),
        )


if __name__ == "__main__":
    main()
