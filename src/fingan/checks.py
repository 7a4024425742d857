"""Config value checks: a value the code would turn into a bare ZeroDivisionError, or into a
silent wrong result (an untrained checkpoint, no grasps), is refused up front with one sentence
naming the key, its value and the allowed range.

`RULES` holds one rule per key, grouped by what reads the keys ("train", "baseline", "sample");
each command's run function calls `check_config(cfg, group, ...)` before doing any work. The
entry modules turn a `ConfigValueError` into that sentence on stderr and exit status 2
(`exit_on_config_error`) instead of a traceback. Keys and types are the schemas' business
(`fingan.schemas`, checked at composition); these rules check the ranges.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Any, Callable, Iterator

from omegaconf import OmegaConf


class ConfigValueError(ValueError):
    """A config value outside its allowed range; the message is the whole explanation."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def positive_int(v: Any) -> str | None:
    """None when `v` is an integer >= 1, else what is allowed."""
    return None if _is_int(v) and v >= 1 else "a positive integer"


def positive_int_or_null(v: Any) -> str | None:
    return None if v is None or (_is_int(v) and v >= 1) else "a positive integer or null"


# group -> (dotted key, rule); a rule returns None when the value is allowed, else the allowed range.
RULES: dict[str, tuple[tuple[str, Callable[[Any], str | None]], ...]] = {
    "train": (
        ("train.epochs", positive_int),
        ("train.batch_size", positive_int),
        ("train.n_critic", positive_int),
        ("train.checkpoint_every", positive_int),
        ("train.max_steps_per_epoch", positive_int_or_null),  # 0 would silently mean "no cap"
        ("train.epochs_per_run", positive_int_or_null),  # 0 would silently mean "no budget"
    ),
    "baseline": (("baseline.n_chains", positive_int),),
    "sample": (("n", positive_int),),
}

_ABSENT = object()


def check_config(cfg: Any, *groups: str) -> None:
    """Raise `ConfigValueError` for the first key of `groups` (see RULES) whose value is not allowed,
    e.g. "train.batch_size must be a positive integer, got 0". Keys absent from `cfg` are skipped."""
    for group in groups:
        for key, rule in RULES[group]:
            value = (
                OmegaConf.select(cfg, key, default=_ABSENT) if OmegaConf.is_config(cfg) else _lookup(cfg, key)
            )
            if value is _ABSENT:
                continue
            allowed = rule(value)
            if allowed is not None:
                raise ConfigValueError(f"{key} must be {allowed}, got {value!r}")


def _lookup(cfg: Any, key: str) -> Any:
    node = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return _ABSENT
        node = node[part]
    return node


@contextmanager
def exit_on_config_error() -> Iterator[None]:
    """For the entry modules: a `ConfigValueError` becomes "error: <sentence>" on stderr and exit
    status 2 (no traceback); every other exception is left to Hydra as before."""
    try:
        yield
    except ConfigValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
