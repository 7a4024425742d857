"""Executing one scored grasp: the lift-and-rotate test (the paper's real-robot test) and the
six-direction disturbance test (DexGraspBench), through the engine-neutral `SimScene`
(`fingan.sim.engine`; no engine call here).

Both start the same way (`_execute`):
1. the hand is placed at the scored palm pose with the scored joint angles q, the palm held by a stiff
   driven base, the object free and gravity off; the engine's penetration of the collision geometry
   deeper than `invalid_depth` -> "invalid_grasp";
2. the fingers are opened by `finger_backoff` rad per joint and close again, contact-latched
   (`_Runner.close_hand`): each proximal closes until its finger (proximal or distal link) touches the
   object, then holds its angle (the worm gear is not back-drivable: `hand.hold_force`), its distal goes
   on until it touches; fewer than `min_contact_links` hand links touching afterwards -> "close_failed";
3. a squeeze: the touching fingers' targets move `squeeze_angle` beyond contact at the BH8-280's rated
   torques (`hand.proximal_force` / `hand.distal_force`, ~15 N at the fingertip) for `squeeze_time`.
   Throughout 2-3 the object moving beyond `expel_translation` / `expel_rotation` in the palm frame ->
   "expelled_at_squeeze". The object's pose in the palm frame at the end of the squeeze is the reference.
lift_rotate then ramps gravity up over `gravity_ramp_time`, settles (`settle_time`), lifts
`lift_height` straight up (lost in any of these -> "slip_under_load"), turns the palm +`rotate_angle`,
then to -`rotate_angle` about a horizontal axis through the object's COM (the palm-frame `rotate_axis`
with its component along gravity removed), so the load direction turns relative to the hand, and holds
(-> "dropped_rotation"). "Held" means the object's pose in the palm frame stays within
`max_translation` (COM displacement) and `max_rotation` of the reference.
disturbance keeps gravity off and, from the same squeezed state each time (save/restore), pushes the
object with `force_scale` x m g along +-x, +-y, +-z of the object frame for `duration` s; a direction
is resisted when the object stays within 5 cm / 15 deg; success = all six ("disturbance" otherwise;
the per-direction outcomes are recorded).
Anything non-physical (NaN, speeds above `max_speed`, palm off its path by `max_hand_error`, wall time)
ends the run as "unstable"; an exception is caught and reported as "error" with its message.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import torch

from ..geometry import axis_angle_to_matrix
from .assets import HandSpec, SimObject, Table, collision_method
from .engine import SimScene, make_scene
from .scene import rotation_angle, rotation_between
from .settings import (
    CLOSE_FAILED,
    DIRECTION_VECTORS,
    DIRECTIONS,
    DISTURBANCE,
    DROPPED_ROTATION,
    ERROR,
    EXPELLED_AT_SQUEEZE,
    INVALID_GRASP,
    SLIP_UNDER_LOAD,
    SUCCESS,
    UNSTABLE,
    SimSettings,
)


@dataclass
class SimResult:
    """Outcome of one simulated grasp.

    `translation` (m) / `rotation` (rad): the object's displacement in the palm frame at the end
    (lift_rotate) or the largest over the six pushes (disturbance), NaN when never measured.
    `resisted`: per direction (`settings.DIRECTIONS` order) for the disturbance protocol, else None.
    `penetration` (m): deepest hand-object penetration at the scored pose and q (collision geometry).
    `squeeze_force` (N): summed contact normal force of the hand on the object after the squeeze."""

    success: bool
    reason: str
    protocol: str
    detail: str = ""
    time_s: float = 0.0  # wall time
    sim_time_s: float = 0.0  # simulated time
    steps: int = 0
    translation: float = math.nan
    rotation: float = math.nan
    penetration: float = math.nan
    n_contact_links: int = 0
    mass: float = math.nan
    squeeze_force: float = math.nan
    resisted: tuple[bool, ...] | None = None
    final_q: tuple[float, ...] = field(default_factory=tuple)
    collision: str = (
        ""  # the object's collision geometry (`collision_method`: coacd, hull, coacd_coarse, vhacd)
    )


class _Stop(Exception):
    """Ends a protocol early with an outcome."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(reason, detail)
        self.reason, self.detail = reason, detail


def grasp_matrix(pose_t: Sequence[float], pose_r: Sequence[float]) -> np.ndarray:
    """T_object_palm (4, 4) from translation (3,) m and axis-angle (3,) rad."""
    T = np.eye(4)
    T[:3, :3] = axis_angle_to_matrix(torch.tensor(np.asarray(pose_r, dtype=np.float64))).numpy()
    T[:3, 3] = np.asarray(pose_t, dtype=np.float64)
    return T


def _smooth(u: float) -> float:
    """Smoothstep on [0, 1]: zero velocity at both ends of a motion."""
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` rad about the unit vector `axis` (3,) (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def horizontal_axis(T_world_palm: np.ndarray, axis_palm: Sequence[float]) -> np.ndarray:
    """The palm-frame `axis_palm` (3,) in the world with its component along gravity (world z) removed,
    unit (3,). When it points along gravity, the palm's other horizontal axes are tried in turn."""
    R = T_world_palm[:3, :3]
    a = np.asarray(axis_palm, dtype=np.float64)
    for w in (R @ (a / np.linalg.norm(a)), R[:, 0], R[:, 1]):
        h = np.array([w[0], w[1], 0.0])
        if np.linalg.norm(h) > 1e-3:
            return h / np.linalg.norm(h)
    return np.array([1.0, 0.0, 0.0])


class _Runner:
    """Steps a SimScene through the phases, watching for the end conditions."""

    def __init__(self, scene: SimScene, settings: SimSettings, started: float):
        self.scene, self.s, self.started = scene, settings, started
        self.steps = 0
        self.ref: np.ndarray | None = None  # object pose in the palm frame the displacement is from
        self.palm_target = scene.palm_pose()  # (4, 4) commanded now
        dof = scene.hand_spec.dof
        self.q_target = np.zeros(dof)
        self.force = np.zeros(dof)
        self.max_vel = np.full(dof, 10.0)
        self.last = (math.nan, math.nan)
        self.floor: np.ndarray | None = None  # (dof,) worm-gear stops, NaN = free (see `ratchet`)

    def ratchet(self) -> None:
        """Raise the joint floors to the current angles: a squeezing finger closes further, it never
        opens again (the worm gear), so loads are carried by the stop, not by the rated torque."""
        q, _ = self.scene.joint_positions()
        new = np.where(np.isfinite(self.floor), np.fmax(self.floor, q), np.nan)
        if np.nanmax(new - self.floor, initial=0.0) > 1e-4:
            self.floor = new
            self.scene.set_joint_floor(self.floor)

    def apply_commands(self) -> None:
        self.scene.command(self.q_target, self.force, self.max_vel)

    def relative(self) -> np.ndarray:
        return np.linalg.inv(self.scene.palm_pose()) @ self.scene.object_pose()

    def displacement(self) -> tuple[float, float]:
        """(translation m, rotation rad) of the object in the palm frame since `ref`."""
        rel = self.relative()
        com = self.scene.obj.center_of_mass
        d = (rel[:3, :3] @ com + rel[:3, 3]) - (self.ref[:3, :3] @ com + self.ref[:3, 3])
        return float(np.linalg.norm(d)), rotation_angle(self.ref[:3, :3].T @ rel[:3, :3])

    def check_sane(self) -> None:
        sc, s = self.scene, self.s
        lin, ang = sc.object_velocity()
        pos = sc.object_com()
        if not (np.isfinite(lin).all() and np.isfinite(ang).all() and np.isfinite(pos).all()):
            raise _Stop(UNSTABLE, "non-finite object state")
        speed = float(np.linalg.norm(lin))
        if speed > s.max_speed:
            raise _Stop(UNSTABLE, f"object flung away at {speed:.1f} m/s")
        err = float(np.linalg.norm(sc.palm_pose()[:3, 3] - self.palm_target[:3, 3]))
        if not math.isfinite(err) or err > s.max_hand_error:
            raise _Stop(UNSTABLE, f"palm {err * 1000:.0f} mm off its commanded path")
        if time.perf_counter() - self.started > s.max_wall_s:
            raise _Stop(UNSTABLE, f"wall-time budget of {s.max_wall_s:g} s exceeded")

    def run(
        self,
        duration: float,
        palm_path: Callable[[float], np.ndarray] | None = None,
        push: np.ndarray | None = None,
        held: tuple[float, float, str] | None = None,
        until: Callable[[], bool] | None = None,
        gravity: Callable[[float], float] | None = None,
    ) -> None:
        """Step for `duration` s. palm_path(u in [0, 1]) -> palm target (4, 4); `push`: a world force (3,)
        N applied every step; `held`: (max translation m, max rotation rad, reason) checked every
        `check_every` steps; `until()` ends the phase early when it returns True (checked every step);
        gravity(u) -> gravity scale set every step (a ramp)."""
        n = max(1, int(round(duration / self.s.time_step)))
        gui = self.s.gui
        for k in range(n):
            u = (k + 1) / n
            if palm_path is not None:
                self.palm_target = palm_path(u)
                self.scene.move_palm(self.palm_target)
            if gravity is not None:
                self.scene.set_gravity(gravity(u))
            if push is not None:
                self.scene.push(push)
            if until is not None and until():
                return
            self.scene.step()
            self.steps += 1
            if gui:  # pragma: no cover - interactive only
                time.sleep(self.s.time_step)
            if k % self.s.check_every == self.s.check_every - 1 or k == n - 1:
                self.check_sane()
                if self.floor is not None:
                    self.ratchet()
                if held is not None:
                    tr, rot = self.last = self.displacement()
                    if tr > held[0] or rot > held[1]:
                        raise _Stop(
                            held[2],
                            f"object moved {tr * 100:.1f} cm / {math.degrees(rot):.0f} deg in the hand",
                        )

    def close_hand(self, held: tuple[float, float, str]) -> list[bool]:
        """Contact-latched closing from the current (backed-off) q. Per finger the proximal closes at
        `close_velocity` with its rated torque, the distal following at `coupling` x that speed, until a
        link of the finger touches the object (or the proximal reaches its limit): then the proximal
        holds its angle with the worm gear's `hold_force`, and the distal closes on at `distal_velocity`
        until the distal link touches (or reaches its limit) and holds too. Ends when every finger is
        latched, or after `close_time`. Returns, per finger, whether it latched on contact."""
        sc, s, hd = self.scene, self.s, self.s.hand
        spec = sc.hand_spec
        upper = np.asarray(spec.joint_upper)
        fingers = spec.fingers
        links = spec.finger_links
        if len(links) != len(fingers):
            raise ValueError(
                "the hand spec names no proximal/distal links per finger (HandSpec.finger_links)"
            )
        phase = [0] * len(fingers)  # 0: proximal closing, 1: distal closing, 2: latched
        touched = [False] * len(fingers)
        for pi, di in fingers:
            self.q_target[pi], self.force[pi], self.max_vel[pi] = (
                upper[pi],
                hd.proximal_force,
                hd.close_velocity,
            )
            self.q_target[di], self.force[di] = upper[di], hd.distal_force
            self.max_vel[di] = hd.coupling * hd.close_velocity
        self.apply_commands()

        def update() -> bool:
            q, _ = sc.joint_positions()
            contact = sc.contact_links()
            changed = False
            for f, ((pi, di), (lp, ld)) in enumerate(zip(fingers, links)):
                if phase[f] == 0 and (lp in contact or ld in contact or q[pi] >= upper[pi] - 0.01):
                    touched[f] = lp in contact or ld in contact
                    self.q_target[pi], self.force[pi] = q[pi], hd.hold_force
                    self.max_vel[di] = hd.distal_velocity
                    phase[f], changed = 1, True
                if phase[f] == 1 and (ld in contact or q[di] >= upper[di] - 0.01):
                    touched[f] = touched[f] or ld in contact
                    self.q_target[di], self.force[di] = q[di], hd.hold_force
                    phase[f], changed = 2, True
            if changed:
                self.apply_commands()
            return all(ph == 2 for ph in phase)

        self.run(s.close_time, until=update, held=held)
        return touched

    def squeeze(self, touched: list[bool], held: tuple[float, float, str]) -> None:
        """Targets `squeeze_angle` beyond the latched angles of the fingers that touched, at the rated
        torques (a finger that closed on nothing stays where it latched); from here on each of those
        joints has a worm-gear stop at the largest angle it reached (`ratchet`)."""
        s, hd = self.s, self.s.hand
        upper = np.asarray(self.scene.hand_spec.joint_upper)
        self.floor = np.full(self.scene.hand_spec.dof, np.nan)
        for f, (pi, di) in enumerate(self.scene.hand_spec.fingers):
            if not touched[f]:
                continue
            for j, torque in ((pi, hd.proximal_force), (di, hd.distal_force)):
                self.floor[j] = self.q_target[j]  # the latched angle
                self.q_target[j] = min(self.q_target[j] + s.squeeze_angle, upper[j])
                self.force[j], self.max_vel[j] = torque, hd.close_velocity
        self.scene.set_joint_floor(self.floor)
        self.apply_commands()
        self.run(s.squeeze_time, held=held)


def _outcome(
    runner: _Runner | None,
    scene: SimScene | None,
    settings: SimSettings,
    reason: str,
    detail: str,
    started: float,
    **kw,
) -> SimResult:
    tr, rot = runner.last if runner is not None else (math.nan, math.nan)
    steps = runner.steps if runner is not None else 0
    n_links, q = 0, ()
    if scene is not None:
        try:
            n_links = len(scene.contact_links())
            q = tuple(float(x) for x in scene.joint_positions()[0])
        except Exception:  # noqa: BLE001 - a broken scene still gives an outcome
            pass
    kw.setdefault("translation", tr)
    kw.setdefault("rotation", rot)
    return SimResult(
        success=reason == SUCCESS,
        reason=reason,
        protocol=settings.protocol,
        detail=detail,
        time_s=time.perf_counter() - started,
        sim_time_s=steps * settings.time_step,
        steps=steps,
        n_contact_links=n_links,
        mass=scene.mass if scene is not None else math.nan,
        final_q=q,
        **kw,
    )


JOINT_LIMIT_TOLERANCE = 1e-6  # rad: float32 round-off of a joint stored at its limit


def within_joint_limits(hand: HandSpec, q: np.ndarray, tol: float = JOINT_LIMIT_TOLERANCE) -> np.ndarray:
    """`q` (dof,) clipped onto the hand's limits when it is within `tol` rad of them; a joint further
    outside raises ValueError naming it (a grasp the hand cannot take is an error, not a clipped one)."""
    lower, upper = np.asarray(hand.joint_lower), np.asarray(hand.joint_upper)
    bad = np.flatnonzero((q < lower - tol) | (q > upper + tol))
    if len(bad):
        raise ValueError(
            "joints outside the hand's limits: "
            + ", ".join(
                f"{hand.joint_names[i]} = {q[i]:.6g} not in [{lower[i]:g}, {upper[i]:g}] rad" for i in bad
            )
        )
    return np.clip(q, lower, upper)


def simulate_grasp(
    hand: HandSpec,
    obj: SimObject,
    pose_t: Sequence[float],
    pose_r: Sequence[float],
    q: Sequence[float],
    settings: SimSettings | None = None,
    *,
    seed: int = 0,
    index: int = 0,
    T_world_object: np.ndarray | None = None,
    table: Table | None = None,
) -> SimResult:
    """Simulate one grasp (pose_t (3,) m, pose_r (3,) axis-angle: the palm in the object frame; q (dof,)
    rad, the scored joint angles) under `settings.protocol` on `settings.engine`. Never raises for a
    bad grasp: failures come back as outcomes, and a grasp that cannot be simulated (non-finite pose or
    q, wrong length, a joint outside the hand's limits by more than JOINT_LIMIT_TOLERANCE) comes back
    with reason "error". `seed` and `index` seed the optional pose jitter (`jitter_*`).

    T_world_object (4, 4): the object's pose in a world with gravity along -z (the pick test: the
    object resting on `table`); None = the object frame turned as `settings.gravity_direction` says,
    the COM at the origin (no table: a table there would cut through the object)."""
    s = settings or SimSettings()
    started = time.perf_counter()
    scene = runner = None
    extra: dict = {}
    try:
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape != (hand.dof,) or not np.isfinite(q).all():
            raise ValueError(f"q must be {hand.dof} finite joint values, got {q.tolist()}")
        T_obj_palm = grasp_matrix(pose_t, pose_r)
        if not np.isfinite(T_obj_palm).all():
            raise ValueError("the grasp pose is not finite")
        if s.jitter_translation > 0 or s.jitter_rotation > 0:
            # Seeded per (seed, grasp index): the same grasp gets the same perturbation in any worker.
            rng = np.random.default_rng([int(seed), int(index)])
            jit = np.eye(4)
            r = rng.normal(scale=s.jitter_rotation, size=3)
            jit[:3, :3] = axis_angle_to_matrix(torch.as_tensor(r)).numpy()
            jit[:3, 3] = rng.normal(scale=s.jitter_translation, size=3)
            T_obj_palm = T_obj_palm @ jit
        q = within_joint_limits(hand, q)
        approach_obj = T_obj_palm[:3, :3] @ np.asarray(hand.approach)
        if T_world_object is not None:
            T_world_obj = np.asarray(T_world_object, dtype=np.float64)
        else:  # world = object frame turned so gravity (-z world) is where settings say
            T_world_obj = np.eye(4)
            if s.gravity_direction == "approach":
                T_world_obj[:3, :3] = rotation_between(approach_obj, np.array([0.0, 0.0, -1.0]))
            T_world_obj[:3, 3] = -T_world_obj[:3, :3] @ obj.center_of_mass  # COM at the world origin
        T_grasp = T_world_obj @ T_obj_palm
        scene = make_scene(hand, obj, s, T_world_obj, T_grasp, q, table=table)
        extra["collision"] = collision_method(obj, s)  # the scene's file (cached), by its method

        # 1. the scored grasp as it is: palm pose and q
        extra["penetration"] = penetration = scene.penetration()
        if penetration > s.invalid_depth:
            raise _Stop(
                INVALID_GRASP,
                f"the hand penetrates {penetration * 1000:.1f} mm at the scored pose "
                f"(limit {s.invalid_depth * 1000:.1f} mm)",
            )
        # 2. fingers backed off, then contact-latched closing, gravity off, the object free
        lower = np.asarray(hand.joint_lower)
        q_start = q.copy()
        for pi, di in hand.fingers:
            q_start[[pi, di]] = np.maximum(q[[pi, di]] - s.finger_backoff, lower[[pi, di]])
        scene.reset_joints(q_start)
        # the wall budget is the simulation's: building the scene (a first decomposition) can take minutes
        runner = _Runner(scene, s, time.perf_counter())
        runner.q_target = q_start.copy()
        runner.force = np.full(hand.dof, s.hand.hold_force)  # the spread holds the scored angle
        runner.ref = runner.relative()
        expel = (s.expel_translation, s.expel_rotation, EXPELLED_AT_SQUEEZE)
        touched = runner.close_hand(expel)
        links = scene.contact_links()
        if len(links) < s.min_contact_links:
            raise _Stop(
                CLOSE_FAILED,
                f"{len(links)} hand link(s) touch the object after closing (need {s.min_contact_links}); "
                f"{sum(touched)} of {len(touched)} fingers reached it",
            )
        # 3. squeeze at the rated torques
        runner.squeeze(touched, expel)
        extra["squeeze_force"] = float(sum(scene.contact_forces().values()))
        runner.ref = runner.relative()
        runner.last = (0.0, 0.0)
        if s.protocol == "lift_rotate":
            return _lift_rotate(runner, scene, s, started, extra)
        return _disturbance(runner, scene, s, started, extra)
    except _Stop as stop:
        return _outcome(runner, scene, s, stop.reason, stop.detail, started, **extra)
    except Exception as exc:  # noqa: BLE001 - one bad grasp must not sink the batch
        return _outcome(runner, scene, s, ERROR, f"{type(exc).__name__}: {exc}", started, **extra)
    finally:
        if scene is not None:
            scene.close()


def _lift_rotate(runner: _Runner, scene: SimScene, s: SimSettings, started: float, extra: dict) -> SimResult:
    held = (s.max_translation, s.max_rotation)
    slip = (*held, SLIP_UNDER_LOAD)
    if s.gravity_ramp_time > 0:
        runner.run(s.gravity_ramp_time, gravity=lambda u: u, held=slip)
    scene.set_gravity(1.0)
    runner.run(s.settle_time, held=slip)
    T0 = runner.palm_target.copy()

    def lift(u: float) -> np.ndarray:
        T = T0.copy()
        T[2, 3] += _smooth(u) * s.lift_height
        return T

    runner.run(s.lift_time, palm_path=lift, held=slip)
    T_up = lift(1.0)
    # A horizontal axis through the object's COM: the load (gravity) turns relative to the hand while
    # the object itself hardly travels.
    axis = horizontal_axis(T_up, s.rotate_axis)
    pivot = scene.object_com()

    def turn(angle: float) -> np.ndarray:
        R = axis_rotation(axis, angle)
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, pivot - R @ pivot
        return M @ T_up

    A = s.rotate_angle
    drop = (*held, DROPPED_ROTATION)
    if A != 0:
        runner.run(s.rotate_time, palm_path=lambda u: turn(_smooth(u) * A), held=drop)
        runner.run(2 * s.rotate_time, palm_path=lambda u: turn(A - 2 * A * _smooth(u)), held=drop)
    runner.run(s.hold_time, held=drop)
    if not scene.contact_links():
        raise _Stop(DROPPED_ROTATION, "no contact with the hand at the end")
    return _outcome(runner, scene, s, SUCCESS, "", started, **extra)


def _disturbance(runner: _Runner, scene: SimScene, s: SimSettings, started: float, extra: dict) -> SimResult:
    d = s.disturbance
    state, floor = scene.save(), runner.floor.copy()
    magnitude = d.force_scale * scene.mass * s.gravity
    R_wo = scene.object_pose()[:3, :3]  # the object frame as squeezed
    resisted, worst_t, worst_r, lost = [], 0.0, 0.0, []
    for name, vec in zip(DIRECTIONS, DIRECTION_VECTORS):
        scene.restore(state)
        # Motor targets, joint stops and the palm target are not part of the saved state.
        runner.floor = floor.copy()
        scene.set_joint_floor(floor)
        runner.apply_commands()
        scene.move_palm(runner.palm_target)
        force = R_wo @ (magnitude * np.asarray(vec, dtype=np.float64))
        try:
            runner.run(d.duration, push=force, held=(d.max_translation, d.max_rotation, DISTURBANCE))
            ok = True
        except _Stop as stop:
            if stop.reason != DISTURBANCE:
                raise
            ok = False
            lost.append(name)
        resisted.append(ok)
        worst_t, worst_r = max(worst_t, runner.last[0]), max(worst_r, runner.last[1])
    reason = SUCCESS if all(resisted) else DISTURBANCE
    detail = f"lost along {','.join(lost)}" if lost else ""
    return _outcome(
        runner,
        scene,
        s,
        reason,
        detail,
        started,
        resisted=tuple(resisted),
        translation=worst_t,
        rotation=worst_r,
        **extra,
    )
