"""Where things live: the repository, its configs, and the shared data beside it.

The project is installed editable (`make run` / `make test`), so configs are read from the
repository's top-level `conf/` folder.  `FINGAN_SHARED` overrides the location of the shared
data (default: `../shared` next to the repository root).
"""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
CONF_DIR = REPO_ROOT / "conf"
ASSETS_DIR = Path(__file__).resolve().parent / "assets"


def shared_dir() -> Path:
    """The shared data folder (may not exist: callers and tests must handle that)."""
    env = os.environ.get("FINGAN_SHARED")
    return Path(env).expanduser().resolve() if env else (REPO_ROOT.parent / "shared").resolve()


def cache_dir() -> Path:
    """Default on-disk cache (SDF grids, datasets); override with `FINGAN_CACHE`."""
    env = os.environ.get("FINGAN_CACHE")
    return Path(env).expanduser().resolve() if env else REPO_ROOT / "data" / "cache"
