"""`python -m fingan.objects dataset=ycb dataset.root=../shared/datasets/ycb`: the object table."""

import hydra
from omegaconf import DictConfig

from fingan.objects.cli import run_objects
from fingan.paths import CONF_DIR


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="objects")
def main(cfg: DictConfig) -> None:
    run_objects(cfg)


if __name__ == "__main__":
    main()
