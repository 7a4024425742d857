"""Executing one grasp: the lift-and-rotate test (the paper's real-robot test) and the six-direction
disturbance test (DexGraspBench / D(R,O)).

Both start the same way:
1. the open hand (spread from the grasp, fingers at 0 for `preshape=open`) is placed at the grasp pose
   and checked for penetration: deeper than `initial_collision_depth` -> "initial_collision";
2. it is moved back to the pre-grasp pose (-approach x `approach_offset`) and driven to the grasp pose;
3. the fingers close the way the BH8-280 does (`close_hand`) with gravity off, the object pinned by a
   constraint of `hold_scale` x its weight (it stands in for the paper's table: a first touch cannot
   knock the object away, a strong push still moves it); half-way through `squeeze_time` of further
   squeezing the pin is released; fewer than `min_contact_links` hand links touching the object ->
   "missed".
lift_rotate then switches gravity on (`settle_time`: not held -> "missed"), lifts `lift_height` straight
up ("slipped_lift"), turns the palm +`rotate_angle`, then to -`rotate_angle` about its approach axis
and holds ("dropped_rotation"). "Held" means the object's pose in the palm frame stays within
`max_translation` (COM displacement) and `max_rotation` of its pose when the fingers had closed.
disturbance keeps gravity off and, from the same closed state each time, pushes the object with
`force_scale` x its weight along +-x, +-y, +-z of the object frame; the grasp succeeds when it
resists all six (the DexGraspNet / DexGraspBench rule), and the per-direction outcomes are recorded.
Anything non-physical (NaN, speeds above `max_speed`, palm torn from its path, wall time) ends the run
as "unstable"; an exception is caught and reported as "error" with its message.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch

from ..geometry import axis_angle_to_matrix
from .assets import HandSpec, SimObject
from .scene import GraspScene, matrix_to_pb, rotation_angle, rotation_between
from .settings import (
    DIRECTION_VECTORS,
    DIRECTIONS,
    DISTURBANCE,
    DROPPED_ROTATION,
    ERROR,
    INITIAL_COLLISION,
    MISSED,
    SLIPPED_LIFT,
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
    `penetration` (m): deepest hand-object penetration of the open hand at the grasp pose."""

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
    resisted: tuple[bool, ...] | None = None
    final_q: tuple[float, ...] = field(default_factory=tuple)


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


class _Runner:
    """Steps a GraspScene through the phases, watching for the end conditions."""

    def __init__(self, scene: GraspScene, settings: SimSettings, started: float):
        self.scene, self.s, self.started = scene, settings, started
        self.steps = 0
        self.ref: np.ndarray | None = None  # object pose in the palm frame once closed
        self.palm_target = matrix_to_pb(scene.palm_pose())  # (position, xyzw) commanded now
        dof = scene.hand_spec.dof
        self.q_target = np.zeros(dof)
        self.force = np.zeros(dof)
        self.max_vel = np.full(dof, 10.0)
        self.last = (math.nan, math.nan)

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
        err = float(np.linalg.norm(sc.palm_pose()[:3, 3] - np.asarray(self.palm_target[0])))
        if not math.isfinite(err) or err > s.max_hand_error:
            raise _Stop(UNSTABLE, f"palm {err:.3f} m off its commanded path")
        if time.perf_counter() - self.started > s.max_wall_s:
            raise _Stop(UNSTABLE, f"wall-time budget of {s.max_wall_s:g} s exceeded")

    def run(
        self,
        duration: float,
        palm_path=None,
        push: np.ndarray | None = None,
        held: tuple[float, float, str] | None = None,
        until=None,
    ) -> None:
        """Step for `duration` s. palm_path(u in [0, 1]) -> palm target (position, xyzw); `push`: a world force applied
        every step; `held`: (max translation, max rotation, reason) checked every `check_every` steps;
        `until()` ends the phase early when it returns True (checked every step)."""
        n = max(1, int(round(duration / self.s.time_step)))
        gui = self.s.gui
        for k in range(n):
            if palm_path is not None:
                self.palm_target = palm_path((k + 1) / n)
                self.scene.move_palm(self.palm_target)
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
                if held is not None:
                    tr, rot = self.last = self.displacement()
                    if tr > held[0] or rot > held[1]:
                        raise _Stop(
                            held[2],
                            f"object moved {tr * 100:.1f} cm / {math.degrees(rot):.0f} deg in the hand",
                        )

    def close_hand(self) -> None:
        """The BH8-280's close command, per finger: the proximal joint closes at `close_velocity` with
        its stall torque while the distal follows at `coupling` x the proximal's travel; once the
        proximal stalls (or reaches its limit) the TorqueSwitch breaks away and the distal closes on
        alone until it stalls. The proximal keeps its stall torque throughout (its target stays at the
        limit), standing in for the real hand's non-backdrivable worm gear. Ends when every finger's
        joints have stalled or after `close_time`."""
        sc, s, hd = self.scene, self.s, self.scene.settings.hand
        lower = np.asarray(sc.hand_spec.joint_lower)
        upper = np.asarray(sc.hand_spec.joint_upper)
        q0, _ = sc.joint_positions()
        fingers = sc.hand_spec.fingers
        broke = [False] * len(fingers)
        done = [False] * len(fingers)
        still_p = np.zeros(len(fingers))
        still_d = np.zeros(len(fingers))
        for pi, di in fingers:
            self.q_target[pi] = upper[pi]
            self.force[pi], self.max_vel[pi] = hd.proximal_force, hd.close_velocity
            self.force[di], self.max_vel[di] = hd.distal_force, hd.distal_velocity
        n_stall = max(1, int(round(hd.stall_time / s.time_step)))
        grace = 2 * n_stall  # motors start from rest: no stall verdict in the first steps
        state = {"k": 0}

        def update() -> bool:
            q, dq = sc.joint_positions()
            k = state["k"]
            state["k"] += 1
            for f, (pi, di) in enumerate(fingers):
                still_p[f] = still_p[f] + 1 if abs(dq[pi]) < hd.stall_velocity else 0
                if not broke[f] and k > grace and (still_p[f] >= n_stall or q[pi] >= upper[pi] - 0.01):
                    broke[f] = True
                if broke[f]:
                    self.q_target[di] = upper[di]
                    still_d[f] = still_d[f] + 1 if abs(dq[di]) < hd.stall_velocity else 0
                    done[f] = done[f] or still_d[f] >= n_stall or q[di] >= upper[di] - 0.01
                else:
                    self.q_target[di] = float(
                        np.clip(q0[di] + hd.coupling * (q[pi] - q0[pi]), lower[di], upper[di])
                    )
            self.apply_commands()
            return all(done)

        self.run(s.close_time, until=update)


def _outcome(
    runner: _Runner | None,
    scene: GraspScene | None,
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
) -> SimResult:
    """Simulate one grasp (pose_t (3,) m, pose_r (3,) axis-angle: the palm in the object frame; q (dof,)
    rad) under `settings.protocol`. Never raises for a bad grasp: failures come back as outcomes, and
    a grasp that cannot be simulated (non-finite pose or q, wrong length, a joint outside the hand's
    limits by more than JOINT_LIMIT_TOLERANCE) comes back with reason "error".
    `seed` and `index` seed the optional pose jitter (`jitter_translation` / `jitter_rotation`)."""
    s = settings or SimSettings()
    started = time.perf_counter()
    scene = runner = None
    penetration = math.nan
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
        lower = np.asarray(hand.joint_lower)
        q = within_joint_limits(hand, q)
        preshape = q.copy()
        if s.preshape == "open":
            for pi, di in hand.fingers:
                preshape[pi], preshape[di] = lower[pi], lower[di]
        approach_obj = T_obj_palm[:3, :3] @ np.asarray(hand.approach)
        # World = object frame turned so gravity (-z world) is where settings say.
        T_world_obj = np.eye(4)
        if s.gravity_direction == "approach" and s.protocol == "lift_rotate":
            T_world_obj[:3, :3] = rotation_between(approach_obj, np.array([0.0, 0.0, -1.0]))
        T_world_obj[:3, 3] = -T_world_obj[:3, :3] @ obj.center_of_mass  # COM at the world origin
        T_grasp = T_world_obj @ T_obj_palm
        scene = GraspScene(hand, obj, s, T_world_obj, T_grasp, preshape)

        # 1. the open hand at the grasp pose
        penetration = scene.penetration()
        if penetration > s.initial_collision_depth:
            raise _Stop(
                INITIAL_COLLISION, f"open hand penetrates {penetration * 1000:.1f} mm at the grasp pose"
            )
        # 2. pre-grasp -> grasp
        approach_w = T_grasp[:3, :3] @ np.asarray(hand.approach)
        T_pre = T_grasp.copy()
        T_pre[:3, 3] -= approach_w * s.approach_offset
        scene.set_palm_pose(T_pre)
        scene.attach_base()
        if s.hold_scale > 0:
            scene.hold_object(s.hold_scale * scene.mass * s.gravity)
        runner = _Runner(scene, s, started)
        dof = hand.dof
        hd = s.hand
        runner.q_target = preshape.copy()
        runner.force = np.full(dof, hd.spread_force)
        for pi, di in hand.fingers:
            runner.force[pi], runner.force[di] = hd.proximal_force, hd.distal_force
        runner.apply_commands()
        pre, grasp = matrix_to_pb(T_pre), matrix_to_pb(T_grasp)
        if s.approach_offset > 0:
            d = np.asarray(grasp[0]) - np.asarray(pre[0])
            runner.run(
                s.approach_time, palm_path=lambda u: (tuple(np.asarray(pre[0]) + _smooth(u) * d), grasp[1])
            )
        runner.palm_target = grasp
        scene.move_palm(grasp)
        # 3. close and squeeze, gravity off
        runner.close_hand()
        runner.run(s.squeeze_time / 2)
        scene.release_object()  # the fingers alone hold it from here on
        runner.run(s.squeeze_time / 2)
        links = scene.contact_links()
        if len(links) < s.min_contact_links:
            raise _Stop(
                MISSED,
                f"{len(links)} hand link(s) touch the object after closing (need {s.min_contact_links})",
            )
        runner.ref = runner.relative()
        runner.last = (0.0, 0.0)
        if s.protocol == "lift_rotate":
            return _lift_rotate(runner, scene, s, started, penetration)
        return _disturbance(runner, scene, s, started, penetration)
    except _Stop as stop:
        return _outcome(runner, scene, s, stop.reason, stop.detail, started, penetration=penetration)
    except Exception as exc:  # noqa: BLE001 - one bad grasp must not sink the batch
        return _outcome(
            runner, scene, s, ERROR, f"{type(exc).__name__}: {exc}", started, penetration=penetration
        )


def _lift_rotate(
    runner: _Runner, scene: GraspScene, s: SimSettings, started: float, penetration: float
) -> SimResult:
    scene.set_gravity(True)
    p = scene.p
    g_pos, g_orn = runner.palm_target
    held = (s.max_translation, s.max_rotation)
    runner.run(s.settle_time, held=(*held, MISSED))
    lift = lambda u: ((g_pos[0], g_pos[1], g_pos[2] + _smooth(u) * s.lift_height), g_orn)  # noqa: E731
    runner.run(s.lift_time, palm_path=lift, held=(*held, SLIPPED_LIFT))
    up_pos, up_orn = lift(1.0)
    # The wrist axis is the palm's approach axis through the palm origin: turn the palm frame about it
    # (PyBullet's own quaternion algebra, xyzw throughout).
    a_local = list(scene.hand_spec.approach)
    turn = lambda ang: p.multiplyTransforms(
        up_pos,
        up_orn,
        (0, 0, 0),  # noqa: E731
        p.getQuaternionFromAxisAngle(a_local, ang),
    )
    A = s.rotate_angle
    if A != 0:
        runner.run(s.rotate_time, palm_path=lambda u: turn(_smooth(u) * A), held=(*held, DROPPED_ROTATION))
        runner.run(
            2 * s.rotate_time,
            palm_path=lambda u: turn(A - 2 * A * _smooth(u)),
            held=(*held, DROPPED_ROTATION),
        )
    runner.run(s.hold_time, held=(*held, DROPPED_ROTATION))
    if not scene.contact_links():
        raise _Stop(DROPPED_ROTATION, "no contact with the hand at the end")
    return _outcome(runner, scene, s, SUCCESS, "", started, penetration=penetration)


def _disturbance(
    runner: _Runner, scene: GraspScene, s: SimSettings, started: float, penetration: float
) -> SimResult:
    d = s.disturbance
    state = scene.save()
    magnitude = d.force_scale * scene.mass * s.gravity
    R_wo = scene.T_world_object[:3, :3]
    resisted, worst_t, worst_r, lost = [], 0.0, 0.0, []
    for name, vec in zip(DIRECTIONS, DIRECTION_VECTORS):
        scene.restore(state)
        runner.apply_commands()  # motor targets are not part of the saved state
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
        penetration=penetration,
        resisted=tuple(resisted),
        translation=worst_t,
        rotation=worst_r,
    )
