"""`python -m fingan.pick dataset=ycb dataset.root=../shared/datasets/ycb split=unseen checkpoint=<run>`

Thin Hydra entry around `fingan.evaluation.pick.run_pick`: the paper's real-robot experiment in
simulation. Per object: one RGB-D view of it on a table, segmentation, shape completion, grasps by
each method on the completed shape, the paper's choice (reachable, lowest intersection, highest
quality) and its execution on the true object (see there and conf/pick.yaml)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .checks import exit_on_config_error
from .evaluation.pick import run_pick
from .paths import CONF_DIR


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="pick")
def main(cfg: DictConfig) -> None:
    with exit_on_config_error():
        run_pick(cfg)


if __name__ == "__main__":
    main()
