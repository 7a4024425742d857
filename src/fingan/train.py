"""`python -m fingan.train [profile=quick] [loss=no_int] [resume=true]`

Thin Hydra entry around `fingan.model.training.run_train` (see there and conf/train.yaml)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .checks import exit_on_config_error
from .model.training import run_train
from .paths import CONF_DIR


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def main(cfg: DictConfig) -> None:
    with exit_on_config_error():
        run_train(cfg)


if __name__ == "__main__":
    main()
