"""`python -m fingan.report report.sweep_dir=<sweep> | report.inputs=[run,...]` (conf/report.yaml)."""

import hydra
from omegaconf import DictConfig

from fingan.paths import CONF_DIR
from fingan.report.build import run_report


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="report")
def main(cfg: DictConfig) -> None:
    run_report(cfg)


if __name__ == "__main__":
    main()
