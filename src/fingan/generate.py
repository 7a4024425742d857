"""`python -m fingan.generate [dataset=...] [profile=quick]`: build the cached training dataset.

Thin Hydra entry around `fingan.data.generation.run_generate` (see there, conf/generate.yaml and
docs/conventions.md "Generated dataset")."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .checks import exit_on_config_error
from .data.generation import run_generate
from .paths import CONF_DIR


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="generate")
def main(cfg: DictConfig) -> None:
    with exit_on_config_error():
        run_generate(cfg)


if __name__ == "__main__":
    main()
