"""Run plumbing shared by every entry point: seeding, output folders, run records, atomic writes."""

from __future__ import annotations

import atexit
import hashlib
import functools
import json
import logging
import os
import random
import re
import shutil
import subprocess
import tempfile
import threading
import time
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
from hydra import compose as hydra_compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, ListConfig, OmegaConf

from .paths import CONF_DIR, REPO_ROOT

# When this process (its fingan) started: temporaries older than this are no write of ours.
PROCESS_START = time.time()


def to_plain(cfg: Any) -> Any:
    """A DictConfig / ListConfig as plain (resolved) Python containers; anything else unchanged."""
    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def seed_everything(seed: int) -> torch.Generator:
    """Seed Python, NumPy and torch from the one top-level `seed`; return a torch Generator too."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


@functools.lru_cache(maxsize=1)
def git_revision() -> str:
    """The repository's commit (with '-dirty' when the tree has changes), or 'unknown', as of the
    first call in this process (a job asks at its start, `jobs.start_record`): the code the
    process runs, not a commit made while a long run went on."""
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except Exception:
        return "unknown"


def output_dir(cfg: DictConfig | None = None) -> Path:
    """The current run's output folder: Hydra's run dir when under @hydra.main, else `cfg.output_dir`."""
    try:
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


# `atomic_path`'s temporaries: mkstemp(prefix=".<name>.", suffix=".tmp") adds 8 of [a-z0-9_].
_TEMPORARY = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")
_CLEANED: set[tuple[str, float | None]] = set()


def remove_stale_temporaries(folder: str | os.PathLike, *, min_age_s: float | None = None) -> list[Path]:
    """Delete the temporaries `atomic_path` leaves in `folder` (not recursive) when a process is
    killed mid-write (`.<name>.<8 random>.tmp`), and return them. `min_age_s=None`: those last
    modified before this process started (folders only this run writes to: checkpoints, a run or
    dataset folder); a number: those untouched for that many seconds (caches that concurrent
    processes share; those are swept once per process, being large)."""
    folder = Path(folder)
    if min_age_s is not None:
        key = (str(folder.resolve()), min_age_s)
        if key in _CLEANED:
            return []
        _CLEANED.add(key)
    if not folder.is_dir():
        return []
    cutoff = PROCESS_START if min_age_s is None else time.time() - float(min_age_s)
    removed = []
    for p in folder.iterdir():
        try:
            if _TEMPORARY.match(p.name) and p.is_file() and p.stat().st_mtime < cutoff:
                p.unlink()
                removed.append(p)
        except OSError:  # gone meanwhile, or not ours to delete
            continue
    if removed:
        logging.getLogger(__name__).info(
            "removed %d stale temporary file(s) in %s: %s",
            len(removed),
            folder,
            ", ".join(p.name for p in removed),
        )
    return removed


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes (the one checksum of caches, manifests, jobs and checkpoints)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sha256_sidecar(path: str | os.PathLike) -> Path:
    """`<path>.sha256`, the checksum file beside `path` (`sha256sum -c` format)."""
    path = Path(path)
    return path.with_name(path.name + ".sha256")


def write_sha256_sidecar(path: str | os.PathLike) -> str:
    """Write `<path>.sha256` atomically (after `path` itself); returns the checksum."""
    path = Path(path)
    digest = file_sha256(path)
    atomic_write_text(sha256_sidecar(path), f"{digest}  {path.name}\n")
    return digest


def read_sha256_sidecar(path: str | os.PathLike) -> str | None:
    """The checksum recorded in `<path>.sha256`, or None when there is no (readable) one."""
    try:
        text = sha256_sidecar(path).read_text().split()
    except OSError:
        return None
    return text[0].lower() if text and re.fullmatch(r"[0-9a-fA-F]{64}", text[0]) else None


_CACHE_WARNED: set[str] = set()


def cache_write_failed(
    kind: str, path: str | os.PathLike, exc: BaseException, *, in_memory: bool = True
) -> None:
    """A cache that cannot be written (read-only `FINGAN_CACHE`, full disk) keeps its result in
    memory (`in_memory=False`: in `process_temp_dir`, for results that must be files): one warning
    per cache kind and process, never an error."""
    if kind in _CACHE_WARNED:
        return
    _CACHE_WARNED.add(kind)
    where = "in memory" if in_memory else "in a temporary folder"
    warnings.warn(
        f"cannot write the {kind} cache ({path}: {type(exc).__name__}: {exc}); keeping it {where} for "
        "this process only (set FINGAN_CACHE to a writable folder to keep it across runs)",
        stacklevel=3,
    )


_PROCESS_TEMP: dict[str, Path] = {}


def process_temp_dir(kind: str) -> Path:
    """A private folder for `kind` that lives as long as this process (removed at exit): where a
    cache whose results must be files (e.g. VHACD decompositions read by PyBullet) goes when the
    real cache cannot be written."""
    if kind not in _PROCESS_TEMP:
        path = Path(tempfile.mkdtemp(prefix=f"fingan-{kind}-"))
        atexit.register(shutil.rmtree, path, ignore_errors=True)
        _PROCESS_TEMP[kind] = path
    return _PROCESS_TEMP[kind]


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


def exit_with_parent(parent_pid: int, interval_s: float = 1.0) -> None:
    """Worker-pool initializer (joblib / loky `initializer=exit_with_parent, initargs=(os.getpid(),)`):
    a daemon thread ends this worker as soon as the process that started the pool (`parent_pid`) is
    gone, even when it was SIGKILLed; loky's workers would otherwise finish their task and then idle
    for minutes. `parent_pid` is normally the worker's parent, gone when the worker is re-parented
    (also when that happened before this initializer ran); otherwise it is polled for existence."""

    def alive() -> bool:
        try:
            os.kill(parent_pid, 0)
            return True
        except ProcessLookupError:
            return False
        except PermissionError:
            return True

    direct = os.getppid() == parent_pid or not alive()

    def watch() -> None:
        while (os.getppid() == parent_pid) if direct else alive():
            time.sleep(interval_s)
        os._exit(1)

    threading.Thread(target=watch, name="fingan-exit-with-parent", daemon=True).start()


def compose(config_name: str, overrides: list[str] | None = None) -> DictConfig:
    """Compose a config in process (tests, notebooks) exactly as the command line would."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=overrides or [], return_hydra_config=False)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)
