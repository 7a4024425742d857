"""Where things live: the repository, its configs, and the shared data beside it.

The project is installed editable (`make run` / `make test`), so configs are read from the
repository's top-level `conf/` folder.  `FINGAN_SHARED` overrides the location of the shared
data (default: `../shared` next to the repository root).
"""

from __future__ import annotations

import os
import re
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


SHARED_PREFIX = "../shared/"


def resolve(path: str | os.PathLike, *, must_exist: bool = True, what: str = "path") -> Path:
    """The one rule for a path named in a config or on the command line (docs/conventions.md, "Paths"):

    - `~` is expanded; an absolute path is taken as it is;
    - `../shared/<rest>` is `<rest>` in the shared data folder (`shared_dir()`, so FINGAN_SHARED moves
      it: the inverse of `display_path`), when that exists;
    - a relative path is looked up in the working directory, then the repository root, then the shared
      data folder; the first place where it exists wins;
    - a path that exists in none of them raises FileNotFoundError naming every place tried
      (`what` says what it is), or, with `must_exist=False` (a folder to be created, or an input whose
      caller explains its absence), is taken relative to the repository root.

    Returns an absolute, resolved Path. Outputs that are not looked up (Hydra's run folders,
    `pipeline.out_dir`, `report.out_dir`) stay relative to the working directory.
    """
    p = Path(os.path.expanduser(str(path)))
    if p.is_absolute():
        if must_exist and not p.exists():
            raise FileNotFoundError(f"{what} {path} does not exist")
        return p.resolve()
    candidates = [Path.cwd() / p, REPO_ROOT / p, shared_dir() / p]
    posix = p.as_posix()
    if posix.startswith(SHARED_PREFIX):
        candidates.insert(0, shared_dir() / posix[len(SHARED_PREFIX) :])
    for c in candidates:
        if c.exists():
            return c.resolve()
    if must_exist:
        raise FileNotFoundError(f"{what} {path} not found (tried {', '.join(str(c) for c in candidates)})")
    return (REPO_ROOT / p).resolve()


def safe_filename(name: str) -> str:
    """An object or run name as one file-name component: characters other than letters, digits and
    `_ . + = -` become `_` (per-object result files of evaluate and pick)."""
    return re.sub(r"[^A-Za-z0-9_.+=-]", "_", str(name))


def display_path(path: str | os.PathLike) -> str:
    """A path as a published report names it, so that another user can rerun it: relative to the
    repository root when it lies inside it, `../shared/...` under the shared data folder (its place
    beside the repository, whatever `FINGAN_SHARED` says here), otherwise as given. Relative paths
    are kept as given."""
    p = Path(os.path.expanduser(str(path)))
    if not p.is_absolute():
        return Path(str(path)).as_posix()
    resolved = p.resolve()
    for base, prefix in ((REPO_ROOT.resolve(), ""), (shared_dir(), "../shared/")):
        try:
            rel = resolved.relative_to(base).as_posix()
        except ValueError:
            continue
        return (prefix + rel) if rel != "." else (prefix.rstrip("/") or ".")
    return str(path)


def _override_values(override: str) -> tuple[str, list[str], bool] | None:
    """`key=value` / `key=[a,b]` -> (key, values, is a list); None when it is no `key=value`."""
    key, eq, value = str(override).partition("=")
    if not eq:
        return None
    if value.startswith("[") and value.endswith("]"):
        inner = value[1:-1]
        return key, ([v.strip() for v in inner.split(",")] if inner.strip() else []), True
    return key, [value], False


def _display_value(value: str) -> str:
    v = value.strip("'\"")
    return display_path(v) if v.startswith(("/", "~")) else value


def display_override(override: str) -> str:
    """A Hydra override `key=value` (or `key=[a,b]`) with every absolute path value through `display_path`."""
    parsed = _override_values(override)
    if parsed is None:
        return str(override)
    key, values, is_list = parsed
    shown = [_display_value(v) for v in values]
    return f"{key}=[{','.join(shown)}]" if is_list else f"{key}={shown[0]}"


def machine_paths(override: str) -> list[str]:
    """The path values of an override that `display_path` cannot name portably (absolute, outside the
    repository and the shared folder), e.g. ["/scratch/exp/ycbint"] for `checkpoint=/scratch/exp/ycbint`."""
    parsed = _override_values(override)
    if parsed is None:
        return []
    return [v for v in (_display_value(x).strip("'\"") for x in parsed[1]) if v.startswith(("/", "~"))]
