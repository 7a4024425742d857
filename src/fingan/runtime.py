"""Run plumbing shared by every entry point: seeding, output folders, run records, atomic writes."""

from __future__ import annotations

import json
import os
import random
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from .paths import CONF_DIR, REPO_ROOT


def to_plain(cfg: Any) -> Any:
    """A DictConfig / ListConfig as plain (resolved) Python containers; anything else unchanged."""
    from omegaconf import DictConfig, ListConfig

    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def seed_everything(seed: int) -> torch.Generator:
    """Seed Python, NumPy and torch from the one top-level `seed`; return a torch Generator too."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def git_revision() -> str:
    """The repository's commit (with '-dirty' when the tree has changes), or 'unknown'."""
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO_ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except Exception:
        return "unknown"


def output_dir(cfg: DictConfig | None = None) -> Path:
    """The current run's output folder: Hydra's run dir when under @hydra.main, else `cfg.output_dir`."""
    try:
        from hydra.core.hydra_config import HydraConfig

        if HydraConfig.initialized():
            return Path(HydraConfig.get().runtime.output_dir)
    except Exception:
        pass
    if cfg is not None and cfg.get("output_dir"):
        path = Path(str(cfg.output_dir))
        path.mkdir(parents=True, exist_ok=True)
        return path
    path = Path(tempfile.mkdtemp(prefix="fingan-"))
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds.
    The file gets the permissions a plain open() would give (mkstemp's are 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        if tmp.exists():
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def write_run_record(cfg: DictConfig, out_dir: Path, metrics: dict[str, Any] | None = None) -> Path:
    """Write `run.json`: composed config, git revision and metrics of this run."""
    record = {
        "git_revision": git_revision(),
        "config": OmegaConf.to_container(cfg, resolve=True),
        "metrics": metrics or {},
    }
    path = Path(out_dir) / "run.json"
    atomic_write_text(path, json.dumps(record, indent=2, default=str, sort_keys=True))
    return path


def compose(config_name: str, overrides: list[str] | None = None) -> DictConfig:
    """Compose a config in process (tests, notebooks) exactly as the command line would."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=overrides or [], return_hydra_config=False)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)
