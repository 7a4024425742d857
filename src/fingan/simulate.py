"""`python -m fingan.simulate input=.../grasps.parquet dataset=ycb dataset.root=... sim=lift_rotate top_k=1`

Thin Hydra entry around `fingan.sim.command.run_simulate` (see there and conf/simulate.yaml)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .paths import CONF_DIR
from .sim.command import run_simulate


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="simulate")
def main(cfg: DictConfig) -> None:
    run_simulate(cfg)


if __name__ == "__main__":
    main()
