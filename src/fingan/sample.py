"""`python -m fingan.sample checkpoint=<train run> object=<name>` (or `image=<npz> mesh=<file>`)

Thin Hydra entry around `fingan.model.sampling.run_sample` (see there and conf/sample.yaml)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .checks import exit_on_config_error
from .paths import CONF_DIR


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="sample")
def main(cfg: DictConfig) -> None:
    from .model.sampling import run_sample

    with exit_on_config_error():
        run_sample(cfg)


if __name__ == "__main__":
    main()
