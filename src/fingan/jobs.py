"""Resumable, fault-isolated jobs for sweeps.

Every entry point runs its work through `run_job`. It
- hashes the composed config (without the `hydra` node) and skips the job when its output
  folder already holds a `job.json` with status "done" for the same hash (re-running a sweep
  with a fixed `hydra.sweep.dir` only runs what is missing or changed);
- in a multirun, records a failing job's traceback in `job.json` (status "failed") and returns
  instead of raising, so one bad job never sinks the others; in a single run it re-raises.

`read_job` / `write_job` / `is_done` are the one skip-if-done mechanism: `fingan.pipeline` keeps its
record of each stage (`pipeline_stage.json`, keyed by the stage's arguments) with them too.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
import traceback
from pathlib import Path
from typing import Any, Callable

from omegaconf import DictConfig, OmegaConf

from .runtime import atomic_write_text, git_revision

log = logging.getLogger(__name__)


def config_hash(cfg: DictConfig) -> str:
    """Stable hash of the resolved config (Hydra's own node and output paths excluded)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k not in ("hydra", "output_dir")}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _is_multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    except Exception:
        return False


JOB_FILE = "job.json"


def read_job(out_dir: Path, filename: str = JOB_FILE) -> dict[str, Any] | None:
    """The job record in `out_dir` (None when absent or unreadable)."""
    path = Path(out_dir) / filename
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, OSError):
        return None


def write_job(out_dir: Path, record: dict[str, Any], filename: str = JOB_FILE) -> None:
    """Write a job record atomically."""
    atomic_write_text(Path(out_dir) / filename, json.dumps(record, indent=2, default=str))


def is_done(record: dict[str, Any] | None, key: str, value: Any) -> bool:
    """Whether `record` says its job finished with `record[key] == value` (the same config / arguments)."""
    return bool(record) and record.get("status") == "done" and record.get(key) == value


def run_job(cfg: DictConfig, out_dir: Path, fn: Callable[[], Any], *, name: str) -> Any:
    """Run `fn()` as the job `name` writing to `out_dir`, with skip-if-done and failure isolation."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    h = config_hash(cfg)
    prev = read_job(out_dir)
    if is_done(prev, "config_hash", h) and cfg.get("skip_done", True):
        log.info("%s: already done with the same config in %s, skipping", name, out_dir)
        return prev.get("result")
    start = time.time()
    record = {"job": name, "config_hash": h, "git_revision": git_revision(), "started": start}
    try:
        result = fn()
    except Exception as exc:  # noqa: BLE001 - the point is to record any failure
        record.update(status="failed", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(),
                      seconds=time.time() - start)
        write_job(out_dir, record)
        if _is_multirun():
            log.error("%s failed (recorded in %s/job.json): %s", name, out_dir, exc)
            return None
        raise
    record.update(status="done", seconds=time.time() - start, result=_jsonable(result))
    write_job(out_dir, record)
    return result


def _jsonable(x: Any) -> Any:
    try:
        json.dumps(x)
        return x
    except TypeError:
        return str(x)
