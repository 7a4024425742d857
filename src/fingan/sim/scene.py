"""One PyBullet scene per grasp (`GraspScene`, the PyBullet `fingan.sim.engine.SimScene`): the hand
on a driven floating base, the object, friction and gravity. Every pybullet call of fingan.sim is here.

Frames: the world is the object frame turned so that gravity points along -z of the world
(`SimSettings.gravity_direction`); the object body's link frame *is* the object frame (its inertial
frame sits at the centre of mass on the principal axes), the hand body's link frame is the palm frame.
PyBullet reports the pose of a body's inertial frame; `palm_pose` / `object_pose` convert that back.

The hand is a floating body (`useFixedBase=False`) held by a JOINT_FIXED constraint to a world frame
that the protocols move (`move_palm`); the constraint is stiff (`hand.base_max_force`), and the fingers
are force-limited position motors. Quaternions are PyBullet's (x, y, z, w) inside this module: made from
rotation matrices by `matrix_to_pb`, read back by PyBullet's own `getMatrixFromQuaternion`.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pybullet

from .assets import HandSpec, SimObject, Table, collision_file
from .settings import SimSettings

Pb = tuple[tuple[float, float, float], tuple[float, float, float, float]]  # (position, quaternion xyzw)

_CLIENTS: dict[bool, int] = {}


def pybullet_module():
    """The pybullet module (every scene and worker connects through it)."""
    return pybullet


def get_client(gui: bool = False) -> int:
    """This process's PyBullet client (DIRECT, or GUI when asked), connected once and reused: the
    scene is reset per grasp, so one client per worker process serves every grasp it simulates."""
    p = pybullet_module()
    cid = _CLIENTS.get(gui)
    if cid is not None and p.isConnected(physicsClientId=cid):
        return cid
    cid = p.connect(p.GUI if gui else p.DIRECT)
    if cid < 0:
        raise RuntimeError(
            "could not connect to PyBullet" + (" in GUI mode (is there a display?)" if gui else "")
        )
    _CLIENTS[gui] = cid
    return cid


def matrix_to_pb(T: np.ndarray) -> Pb:
    """(4, 4) rigid transform -> PyBullet (position, quaternion xyzw).

    Scalar Shepperd's method in plain Python: this runs every step while the palm moves, and the batched
    torch `fingan.geometry.matrix_to_quat_wxyz` costs ~0.7 ms per call there (as much as a step)."""
    m = np.asarray(T, dtype=np.float64)
    (a, b, c), (d, e, f), (g, h, i) = m[:3, :3].tolist()
    tr = a + e + i
    # The largest of 4w^2, 4x^2, 4y^2, 4z^2 decides which formula is well conditioned.
    if tr >= a and tr >= e and tr >= i:
        r = 2.0 * math.sqrt(max(1.0 + tr, 1e-300))
        q = ((h - f) / r, (c - g) / r, (d - b) / r, r / 4)
    elif a >= e and a >= i:
        r = 2.0 * math.sqrt(max(1.0 + a - e - i, 1e-300))
        q = (r / 4, (b + d) / r, (c + g) / r, (h - f) / r)
    elif e >= i:
        r = 2.0 * math.sqrt(max(1.0 - a + e - i, 1e-300))
        q = ((b + d) / r, r / 4, (f + h) / r, (c - g) / r)
    else:
        r = 2.0 * math.sqrt(max(1.0 - a - e + i, 1e-300))
        q = ((c + g) / r, (f + h) / r, r / 4, (d - b) / r)
    n = math.sqrt(sum(x * x for x in q))
    return (float(m[0, 3]), float(m[1, 3]), float(m[2, 3])), tuple(x / n for x in q)


def pb_to_matrix(p, pos: Sequence[float], orn: Sequence[float]) -> np.ndarray:
    """PyBullet (position, quaternion xyzw) -> (4, 4), with PyBullet's own quaternion-to-matrix."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    T[:3, 3] = pos
    return T


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking unit vector a to unit vector b (a half turn about an axis
    normal to a when they are opposite)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-9:
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix."""
    return float(math.acos(float(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


class GraspScene:
    """A freshly reset PyBullet world holding one hand and one object (see the module docstring).

    `T_world_object` (4, 4) places the object frame in the world; all palm poses passed to and returned
    by this class are world poses (4, 4) of the palm frame."""

    def __init__(
        self,
        hand: HandSpec,
        obj: SimObject,
        settings: SimSettings,
        T_world_object: np.ndarray,
        T_world_palm: np.ndarray,
        q: np.ndarray,
        client: int | None = None,
        table: Table | None = None,
    ):
        p = self.p = pybullet_module()
        s = self.settings = settings
        self.hand_spec, self.obj = hand, obj
        self.cid = cid = get_client(s.gui) if client is None else client
        p.resetSimulation(physicsClientId=cid)
        # Deterministic pair order and a fixed step: the same inputs give the same trajectory.
        p.setPhysicsEngineParameter(
            fixedTimeStep=s.time_step,
            numSolverIterations=s.solver_iterations,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            contactBreakingThreshold=s.contact_breaking_threshold,
            physicsClientId=cid,
        )
        p.setGravity(0, 0, 0, physicsClientId=cid)
        self.T_world_object = np.asarray(T_world_object, dtype=np.float64)
        self.mass = obj.mass(s.density, s.mass_min, s.mass_max)
        self._build_object()
        self.table = None if table is None else self._build_table(table)
        self._build_hand(T_world_palm, np.asarray(q, dtype=np.float64))
        self.constraint: int | None = None
        self.attach_base()

    # ---- construction ------------------------------------------------------------------------
    def _collision_shape(self) -> int:
        p, s, obj = self.p, self.settings, self.obj
        # One convex child shape per `o` group of the cached geometry (the hull too: MuJoCo reads the same file)
        path = collision_file(obj, s)
        shape = p.createCollisionShape(p.GEOM_MESH, fileName=str(path), physicsClientId=self.cid)
        if shape < 0:
            raise RuntimeError(f"PyBullet could not make a collision shape for object {obj.name!r}")
        return shape

    def _build_object(self) -> None:
        p, s, obj = self.p, self.settings, self.obj
        # Principal axes of the inertia (a proper rotation) place the inertial frame.
        lam, V = np.linalg.eigh(0.5 * (obj.inertia + obj.inertia.T))
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        T_obj_inertial = np.eye(4)
        T_obj_inertial[:3, :3] = V
        T_obj_inertial[:3, 3] = obj.center_of_mass
        self._obj_inertial = matrix_to_pb(T_obj_inertial)
        pos, orn = matrix_to_pb(self.T_world_object)
        self.body = p.createMultiBody(
            baseMass=self.mass,
            baseCollisionShapeIndex=self._collision_shape(),
            baseInertialFramePosition=self._obj_inertial[0],
            baseInertialFrameOrientation=self._obj_inertial[1],
            basePosition=pos,
            baseOrientation=orn,
            physicsClientId=self.cid,
        )
        # Mesh inertia x (mass / volume), floored so degenerate meshes cannot make a zero inertia.
        scale = self.mass / max(obj.volume, 1e-12)
        diag = np.maximum(lam * scale, 1e-7 * self.mass)
        # Bullet multiplies the two bodies' coefficients; the hand's are 1 (lateral) and 0 (spin/roll
        # combine as object x hand lateral), so the object's values are the effective ones.
        p.changeDynamics(
            self.body,
            -1,
            lateralFriction=s.friction,
            spinningFriction=s.spinning_friction,
            rollingFriction=s.rolling_friction,
            localInertiaDiagonal=diag.tolist(),
            collisionMargin=s.collision_margin,  # reaches every convex child (tests/test_collision.py)
            physicsClientId=self.cid,
        )

    def _build_table(self, table: Table) -> int:
        """A static box (mass 0) touching hand and object; Bullet multiplies the coefficients, the
        hand's is `hand.lateral_friction`, the object's `friction`: the table's own applies to both."""
        p, cid = self.p, self.cid
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(table.half_extents), physicsClientId=cid)
        body = p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=shape, basePosition=list(table.center), physicsClientId=cid
        )
        p.changeDynamics(body, -1, lateralFriction=float(table.friction), physicsClientId=cid)
        return body

    def _build_hand(self, T_world_palm: np.ndarray, q: np.ndarray) -> None:
        p, h, s = self.p, self.hand_spec, self.settings
        pos, orn = matrix_to_pb(T_world_palm)
        self.hand = p.loadURDF(
            h.urdf_path,
            basePosition=pos,
            baseOrientation=orn,
            useFixedBase=False,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=self.cid,
        )
        if self.hand < 0:
            raise RuntimeError(f"PyBullet could not load the hand URDF {h.urdf_path}")
        base_name = p.getBodyInfo(self.hand, physicsClientId=self.cid)[0].decode()
        if base_name != h.base_link:
            raise ValueError(
                f"hand.base_link={h.base_link!r} but the URDF's root link is {base_name!r}; "
                "the simulator drives the root link as the palm"
            )
        info = p.getDynamicsInfo(self.hand, -1, physicsClientId=self.cid)
        self._palm_inertial = (tuple(info[3]), tuple(info[4]))  # inertial frame in the palm frame
        self._inertial_to_palm = p.invertTransform(*self._palm_inertial)  # palm frame in the inertial frame
        names = {
            p.getJointInfo(self.hand, j, physicsClientId=self.cid)[1].decode(): j
            for j in range(p.getNumJoints(self.hand, physicsClientId=self.cid))
        }
        self.joint_rows = []  # (pybullet index, q index, multiplier, offset)
        for name, qi, mult, off in h.joint_map:
            if name not in names:
                raise ValueError(f"hand joint map names {name!r}, not a joint of {h.urdf_path}")
            self.joint_rows.append((names[name], qi, mult, off))
        mapped = {r[0] for r in self.joint_rows}
        self.unmapped = [
            j
            for n, j in names.items()
            if j not in mapped and p.getJointInfo(self.hand, j, physicsClientId=self.cid)[2] != p.JOINT_FIXED
        ]
        # URDF link names by PyBullet link index (-1 = the base, the palm).
        self.link_names = {-1: base_name}
        for j in range(p.getNumJoints(self.hand, physicsClientId=self.cid)):
            self.link_names[j] = p.getJointInfo(self.hand, j, physicsClientId=self.cid)[12].decode()
        q_read = {}
        for j, qi, mult, off in self.joint_rows:
            q_read.setdefault(qi, (j, mult, off))
        # One getJointStates call per read: the URDF joint behind each mapped q entry (`_read_q`), its
        # multiplier and offset; q entries the map does not name read 0.
        self._read_q = np.array(sorted(q_read), dtype=np.int64)
        self._read_joints = [q_read[qi][0] for qi in self._read_q]
        self._read_mult = np.array([q_read[qi][1] for qi in self._read_q], dtype=np.float64)
        self._read_off = np.array([q_read[qi][2] for qi in self._read_q], dtype=np.float64)
        self._limits: dict[int, tuple[float, float]] = {}  # joint limits last sent (set_joint_floor)
        for j in range(p.getNumJoints(self.hand, physicsClientId=self.cid)):
            # Two calls: PyBullet silently drops a link's lateralFriction when the same changeDynamics
            # call also sets linear/angular damping (the fingers kept the default 0.5, an effective
            # hand-object coefficient of friction x 0.5). Zero damping: the motors alone decide how
            # the fingers move; no link-link collisions.
            p.changeDynamics(
                self.hand,
                j,
                lateralFriction=s.hand.lateral_friction,
                spinningFriction=0.0,
                rollingFriction=0.0,
                physicsClientId=self.cid,
            )
            p.changeDynamics(self.hand, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=self.cid)
        p.changeDynamics(
            self.hand,
            -1,
            lateralFriction=s.hand.lateral_friction,
            spinningFriction=0.0,
            rollingFriction=0.0,
            physicsClientId=self.cid,
        )
        self.reset_joints(q)

    # ---- hand state ----------------------------------------------------------------------------
    def reset_joints(self, q: np.ndarray) -> None:
        for j, qi, mult, off in self.joint_rows:
            self.p.resetJointState(self.hand, j, mult * float(q[qi]) + off, 0.0, physicsClientId=self.cid)

    def set_joint_floor(self, q_floor: np.ndarray) -> None:
        """Joint lower limits at q_floor (dof,) rad where finite, the URDF's elsewhere (see SimScene).
        Only joints whose limits change are sent to PyBullet (a changeDynamics call each)."""
        p, h = self.p, self.hand_spec
        for j, qi, mult, off in self.joint_rows:
            lo, hi = h.joint_lower[qi], h.joint_upper[qi]
            f = float(q_floor[qi])
            if math.isfinite(f):
                lo = min(max(f, lo), hi)
            limits = tuple(sorted((mult * lo + off, mult * hi + off)))
            if self._limits.get(j) != limits:
                p.changeDynamics(
                    self.hand,
                    j,
                    jointLowerLimit=limits[0],
                    jointUpperLimit=limits[1],
                    physicsClientId=self.cid,
                )
                self._limits[j] = limits

    def joint_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Current q (dof,) and dq/dt (dof,) read back through the joint map."""
        dof = self.hand_spec.dof
        q, dq = np.zeros(dof), np.zeros(dof)
        states = self.p.getJointStates(self.hand, self._read_joints, physicsClientId=self.cid)
        q[self._read_q] = (np.array([st[0] for st in states]) - self._read_off) / self._read_mult
        dq[self._read_q] = np.array([st[1] for st in states]) / self._read_mult
        return q, dq

    def command(self, q_target: np.ndarray, force: np.ndarray, max_velocity: np.ndarray) -> None:
        """Force-limited position motors: per q entry a target (rad), a torque limit (N m) and a
        speed limit (rad/s), spread over the URDF joints by the joint map."""
        p = self.p
        for j, qi, mult, off in self.joint_rows:
            p.setJointMotorControl2(
                self.hand,
                j,
                p.POSITION_CONTROL,
                targetPosition=mult * float(q_target[qi]) + off,
                force=float(force[qi]),
                maxVelocity=float(max_velocity[qi]) * abs(mult),
                physicsClientId=self.cid,
            )
        for j in self.unmapped:
            p.setJointMotorControl2(
                self.hand,
                j,
                p.POSITION_CONTROL,
                targetPosition=0.0,
                force=self.settings.hand.hold_force,
                physicsClientId=self.cid,
            )

    def palm_pose(self) -> np.ndarray:
        p = self.p
        pos, orn = p.getBasePositionAndOrientation(self.hand, physicsClientId=self.cid)
        return pb_to_matrix(p, *p.multiplyTransforms(pos, orn, *self._inertial_to_palm))

    def set_palm_pose(self, T_world_palm: np.ndarray) -> None:
        """Teleport the hand (no dynamics): before the protocol starts only."""
        p = self.p
        pos, orn = p.multiplyTransforms(*matrix_to_pb(T_world_palm), *self._palm_inertial)
        p.resetBasePositionAndOrientation(self.hand, pos, orn, physicsClientId=self.cid)
        p.resetBaseVelocity(self.hand, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)

    def attach_base(self) -> None:
        """The JOINT_FIXED constraint that carries the palm frame to the poses `move_palm` commands
        (made at construction, at the palm pose the scene was built with)."""
        p = self.p
        T = self.palm_pose()
        pos, orn = matrix_to_pb(T)
        self.constraint = p.createConstraint(
            self.hand,
            -1,
            -1,
            -1,
            p.JOINT_FIXED,
            [0, 0, 0],
            parentFramePosition=self._inertial_to_palm[0],
            childFramePosition=pos,
            parentFrameOrientation=self._inertial_to_palm[1],
            childFrameOrientation=orn,
            physicsClientId=self.cid,
        )
        p.changeConstraint(
            self.constraint, maxForce=self.settings.hand.base_max_force, physicsClientId=self.cid
        )

    def move_palm(self, T_world_palm: np.ndarray) -> None:
        """Command the palm frame to a world pose (4, 4)."""
        target = matrix_to_pb(T_world_palm)
        self.p.changeConstraint(
            self.constraint,
            jointChildPivot=target[0],
            jointChildFrameOrientation=target[1],
            maxForce=self.settings.hand.base_max_force,
            physicsClientId=self.cid,
        )

    # ---- object state -------------------------------------------------------------------------------
    def object_pose(self) -> np.ndarray:
        """World pose (4, 4) of the object frame."""
        p = self.p
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
        return pb_to_matrix(p, *p.multiplyTransforms(pos, orn, *p.invertTransform(*self._obj_inertial)))

    def object_com(self) -> np.ndarray:
        return np.asarray(self.p.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)[0])

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        lin, ang = self.p.getBaseVelocity(self.body, physicsClientId=self.cid)
        return np.asarray(lin), np.asarray(ang)

    def _contacts(self):
        return self.p.getContactPoints(bodyA=self.hand, bodyB=self.body, physicsClientId=self.cid)

    def contact_links(self) -> set[str]:
        """URDF names of the hand links touching the object now."""
        return {self.link_names[c[3]] for c in self._contacts()}

    def contact_forces(self) -> dict[str, float]:
        """Per touching hand link (URDF name), its summed contact normal force (N) of the last step."""
        out: dict[str, float] = {}
        for c in self._contacts():
            name = self.link_names[c[3]]
            out[name] = out.get(name, 0.0) + float(c[9])
        return out

    def penetration(self) -> float:
        """Deepest hand-object penetration (m, >= 0) in the current configuration, without stepping."""
        p = self.p
        pts = p.getClosestPoints(self.hand, self.body, distance=0.0, physicsClientId=self.cid)
        return max([0.0] + [-c[8] for c in pts])

    def set_gravity(self, scale: float) -> None:
        """Gravity = scale x settings.gravity along world -z."""
        g = float(scale) * self.settings.gravity
        self.p.setGravity(0, 0, -g, physicsClientId=self.cid)

    def push(self, force: np.ndarray) -> None:
        """A force (N, world frame) at the object's centre of mass for the next step only."""
        self.p.applyExternalForce(
            self.body,
            -1,
            [float(x) for x in force],
            self.object_com().tolist(),
            self.p.WORLD_FRAME,
            physicsClientId=self.cid,
        )

    def step(self) -> None:
        self.p.stepSimulation(physicsClientId=self.cid)

    def save(self) -> int:
        return self.p.saveState(physicsClientId=self.cid)

    def restore(self, state: int) -> None:
        self.p.restoreState(stateId=state, physicsClientId=self.cid)

    def close(self) -> None:
        """Nothing to free: the client is reused and reset by the next scene."""
