"""Simulation settings for tests: the configured physics and step, shorter phases."""

from __future__ import annotations

from fingan.sim import SimSettings


def fast(**kw) -> SimSettings:
    """Shorter phases than conf/sim (same physics and step, fewer steps); keywords override."""
    base = dict(
        collision="hull",
        close_time=1.5,
        squeeze_time=0.15,
        gravity_ramp_time=0.15,
        settle_time=0.1,
        lift_time=0.3,
        rotate_time=0.3,
        hold_time=0.15,
        disturbance={"duration": 0.2},
    )
    base.update(kw)
    return SimSettings(**base)
