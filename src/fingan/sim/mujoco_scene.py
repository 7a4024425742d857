"""The same grasp scene in MuJoCo (`sim.engine=mujoco`): a cross-check of the PyBullet physics.

The project writes its own MJCF (`hand_mjcf` / `scene_mjcf`) from the hand's URDF and the object's
convex decomposition; no third-party MJCF is used.

Hand: one body per URDF link (named as the link), nested as the URDF's joint tree; each revolute /
continuous joint becomes a limited hinge (prismatic: slide) with the URDF's axis and limits, fixed
joints weld the child in place. Link geometry is the URDF's `collision` elements (box, cylinder,
sphere as MuJoCo primitives, meshes as their convex hull), link inertia the URDF's `inertial`
(PyBullet's URDF_USE_INERTIA_FROM_FILE). The root link (the palm) has a free joint and is held by a
weld equality to a mocap body that `move_palm` moves: the weld is soft (MuJoCo's spring-damper
constraint, time constant `2 x time_step`), so the object can push back on the palm as it pushes on
PyBullet's force-limited constraint; MuJoCo equalities have no force cap, so `hand.base_max_force` has
no counterpart here (the protocol's `max_hand_error` check is the same).

Finger drives (`command(q_target, force, max_velocity)`): per URDF joint a MuJoCo `motor` whose torque
this class sets every step: a speed servo `u = clip(kv (v_des - qdot), -force, force)` with
`v_des = clip((target - q) / tau, -max_velocity, max_velocity)`, tau = 10 x time_step. That is
PyBullet's position motor (a velocity constraint whose target speed is kp (target - q) / dt with its
default kp = 0.1, clamped to maxVelocity, its force capped at `force`): the speed limit is honoured
exactly while the motor is below its force limit (a free finger closes at max_velocity), and a blocked
finger presses with `force`. The servo is explicit (MuJoCo 4's implicit actuator derivatives ignore
the force clamp, which makes a clamped `velocity` actuator run away), so its gain is tied to the
joint's rotor inertia: kv = JOINT_ARMATURE / (2 time_step) keeps kv h / I <= 1/2. The armature
(5e-3 kg m^2) stands for the BH8-280's worm-geared motors, whose reflected inertia dwarfs the links'.

Object: a free body whose frame is the object frame, with its mass at the centre of mass and its
inertia (SimObject's per-unit-density tensor x mass / volume, principal moments floored like the
PyBullet scene's), one mesh geom per convex part of the decomposition (`sim.collision`: vhacd parts,
or the convex hull). Hand and object collide; hand links do not collide with each other (as in the
PyBullet scene, which loads the URDF without self-collision).

Friction: MuJoCo combines two geoms' friction by taking the maximum per dimension (sliding,
torsional, rolling) unless one geom has a higher `priority`, whose values then win; Bullet multiplies
the lateral coefficients (and makes the spinning/rolling ones obj_spin x hand_lateral + obj_lateral x
hand_spin). The object's geoms carry priority 1 and the *effective* PyBullet coefficients: sliding
`friction x hand.lateral_friction`, torsional `spinning_friction x hand.lateral_friction`, rolling
`rolling_friction x hand.lateral_friction` (the hand's own spinning and rolling coefficients are 0 in
the PyBullet scene). Both are lengths (m) for the torsional and rolling terms in both engines.
`cone="elliptic"`: the true Coulomb cone the grasp metric assumes (PyBullet clamps two tangent
directions separately; MuJoCo's pyramidal cone is a linearisation whose edges add slip in its soft
contact model); with it `impratio=10` makes friction stiffer than the normal force (MuJoCo's
documented setting against creeping slip in grasps). `multiccd` gives a convex-convex pair several
contact points (one point per pair otherwise lets a finger pad pivot on a flat face).
Contacts: a geom's margin inflates it; MuJoCo adds the two geoms' margins and a contact pushes from
that distance on. By default (`sim.mujoco_margin` null) the margins are PyBullet's, so both engines
collide the same surfaces: Bullet inflates every convex hull by its margin (the object's parts by
`sim.collision_margin`, the hand's URDF meshes and cylinders, which its URDF loader turns into hulls,
by PYBULLET_URDF_MARGIN = 1 mm) and keeps boxes and spheres exact (their margin lies inside the
shape; EXACT_PRIMITIVES keep 0 here). `sim.mujoco_margin` = a number puts that margin on the hand's
convex geoms and the object's parts instead (0 = the geometry as it is). `penetration` is measured
against the same surfaces (margin sum minus distance), so it reads as PyBullet's.
Touching: PyBullet reports contact-manifold points (with zero force) up to about 1 mm *before* the
surfaces meet (its contact-breaking threshold for links of the finger's size), and the protocol's
contact-latched closing stops a finger on those reports, so a finger latches just short of the object
instead of after it has pushed in. Here every geom's `gap` is TOUCH_DISTANCE / 2: MuJoCo 4 keeps the
pairs within margin + gap as excluded contacts (no force), and `contact_links` counts them, so a link
touches within TOUCH_DISTANCE of the collision surface in both engines; forces still start at the
surface (margin) itself.

Frames: MuJoCo's body frames are the URDF link frames and the object frame (inertial frames sit
apart), so poses are read straight from `xpos` / `xmat`; quaternions are MuJoCo's (w, x, y, z) and
stay inside this module (the `SimScene` interface speaks (4, 4) matrices). Compiled models are cached
per (hand, object, mass, collision settings, solver settings) within a process (`compiled_model`); each scene gets its own MjData and a copy of
the model (gravity and motor limits are per scene).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from ..hand.urdf import _load_mesh_file, clean_urdf_text, resolve_mesh_path, rpy_matrix
from .assets import HandSpec, SimObject, Table, collision_file, collision_parts
from .settings import SimSettings

POSITION_GAIN = 0.1  # PyBullet's default position gain: desired speed = gain x error / dt
JOINT_ARMATURE = 5e-3  # kg m^2: reflected rotor inertia on every hand joint (sets the servo gain)
IMPRATIO = 10.0
# Contact damping ratio: overdamped, so impacts are (nearly) inelastic. At tc = 2 steps MuJoCo's damping
# b = 2 / (dmax tc) is already the most its discrete step takes (more rebounds), so the ratio lowers the
# spring (k ~ 1 / (tc dampratio)^2): at 1 would rebound at e ~ 0.27 and push a 1 mm overlap out at 0.26 m/s;
# at 2, e < 0.1 and 0.065 m/s (PyBullet: restitution 0, 0.08 m/s).
CONTACT_DAMPRATIO = 2.0
PYBULLET_URDF_MARGIN = 0.001  # m: the collision margin PyBullet's URDF loader gives every link shape
# URDF primitives that Bullet keeps exact (their margin lies inside the shape); its URDF loader turns
# cylinders into convex hulls, which like every convex mesh are inflated by the margin.
EXACT_PRIMITIVES = ("box", "sphere")
TOUCH_DISTANCE = 0.001  # m: a link within this of the object's collision surface counts as touching
OBJECT_BODY = "fingan_object"
TARGET_BODY = "fingan_palm_target"
BASE_WELD = "fingan_palm_weld"
TABLE_GEOM = "fingan_table"
MJCF_VERSION = 6  # bump when the generated MJCF changes (invalidates the in-process model cache)


def mujoco_module():
    """The mujoco module (a project dependency; kept as a function for the scene's callers)."""
    return mujoco


def _fmt(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in np.ravel(v))


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco_module().mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q


def _origin(el: ET.Element | None) -> tuple[np.ndarray, np.ndarray]:
    """URDF <origin> -> (xyz (3,), R (3, 3))."""
    if el is None:
        return np.zeros(3), np.eye(3)
    xyz = np.array([float(v) for v in el.get("xyz", "0 0 0").split()])
    return xyz, rpy_matrix(el.get("rpy", "0 0 0").split())


def _place(el: ET.Element, xyz: np.ndarray, R: np.ndarray) -> None:
    if np.any(xyz != 0):
        el.set("pos", _fmt(xyz))
    if not np.allclose(R, np.eye(3)):
        el.set("quat", _fmt(_quat_wxyz(R)))


# ---- the hand --------------------------------------------------------------------------------------
def hand_mjcf(urdf_path: str | Path) -> tuple[ET.Element, list[ET.Element], list[str], str]:
    """The hand of a URDF as MJCF: (root body element, mesh asset elements, hinge/slide joint names in
    tree order, root link name). Geoms get class `hand`; the root body has no joint (the caller adds
    the free joint)."""
    urdf_path = Path(urdf_path)
    root = ET.fromstring(clean_urdf_text(urdf_path.read_text()))
    links = {lk.get("name"): lk for lk in root.findall("link")}
    joints = root.findall("joint")
    children: dict[str, list[ET.Element]] = {}
    child_links = set()
    for j in joints:
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        if parent not in links or child not in links:
            raise ValueError(f"{urdf_path}: joint {j.get('name')!r} links {parent!r} -> {child!r}, not links")
        children.setdefault(parent, []).append(j)
        child_links.add(child)
    roots = [n for n in links if n not in child_links]
    if len(roots) != 1:
        raise ValueError(f"{urdf_path}: the URDF must have one root link, found {roots}")
    assets: list[ET.Element] = []
    joint_names: list[str] = []

    def link_body(name: str, body: ET.Element) -> None:
        link = links[name]
        inertial = link.find("inertial")
        if inertial is not None:
            xyz, R = _origin(inertial.find("origin"))
            m = float(inertial.find("mass").get("value"))
            i = inertial.find("inertia")
            g = {k: float(i.get(k, 0.0)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
            inertia = np.array(
                [
                    [g["ixx"], g["ixy"], g["ixz"]],
                    [g["ixy"], g["iyy"], g["iyz"]],
                    [g["ixz"], g["iyz"], g["izz"]],
                ]
            )
            Il = R @ inertia @ R.T  # URDF gives it in the inertial origin's axes; MJCF in the body's
            ET.SubElement(
                body,
                "inertial",
                pos=_fmt(xyz),
                mass=f"{m:.10g}",
                fullinertia=_fmt([Il[0, 0], Il[1, 1], Il[2, 2], Il[0, 1], Il[0, 2], Il[1, 2]]),
            )
        for k, col in enumerate(link.findall("collision")):
            g = col.find("geometry")
            if g is None or len(g) == 0:
                continue
            g = g[0]
            xyz, R = _origin(col.find("origin"))
            geom = ET.Element("geom", name=f"{name}_c{k}", **{"class": "hand"})
            if g.tag == "box":
                geom.set("type", "box")
                geom.set("size", _fmt(np.array([float(s) for s in g.get("size").split()]) / 2))
            elif g.tag == "cylinder":
                geom.set("type", "cylinder")
                geom.set("size", _fmt([float(g.get("radius")), float(g.get("length")) / 2]))
            elif g.tag == "sphere":
                geom.set("type", "sphere")
                geom.set("size", _fmt([float(g.get("radius"))]))
            elif g.tag == "mesh":
                scale = [float(s) for s in g.get("scale").split()] if g.get("scale") else None
                hull = _load_mesh_file(
                    resolve_mesh_path(g.get("filename"), urdf_path.parent), scale
                ).convex_hull
                mesh_name = f"{name}_m{k}"
                assets.append(ET.Element("mesh", name=mesh_name, vertex=_fmt(hull.vertices)))
                geom.set("type", "mesh")
                geom.set("mesh", mesh_name)
            else:
                continue
            _place(geom, xyz, R)
            body.append(geom)
        for j in children.get(name, []):
            child = j.find("child").get("link")
            xyz, R = _origin(j.find("origin"))
            cb = ET.SubElement(body, "body", name=child)
            _place(cb, xyz, R)
            kind = j.get("type")
            if kind in ("revolute", "continuous", "prismatic"):
                ax = j.find("axis")
                axis = [float(v) for v in ax.get("xyz").split()] if ax is not None else [1.0, 0.0, 0.0]
                je = ET.SubElement(
                    cb,
                    "joint",
                    name=j.get("name"),
                    type="slide" if kind == "prismatic" else "hinge",
                    axis=_fmt(axis),
                    armature=f"{JOINT_ARMATURE:g}",
                )
                lim = j.find("limit")
                if kind != "continuous" and lim is not None and lim.get("lower") is not None:
                    je.set("limited", "true")
                    je.set("range", _fmt([float(lim.get("lower")), float(lim.get("upper"))]))
                joint_names.append(j.get("name"))
            elif kind != "fixed":
                raise ValueError(f"{urdf_path}: joint {j.get('name')!r} of type {kind!r} is not supported")
            link_body(child, cb)

    base = ET.Element("body", name=roots[0])
    link_body(roots[0], base)
    return base, assets, joint_names, roots[0]


# ---- the object ------------------------------------------------------------------------------------
def object_parts(obj: SimObject, settings: SimSettings) -> list[np.ndarray]:
    """Vertices (V_i, 3) m, object frame, of each convex part of the object's collision geometry: the
    parts the PyBullet scene collides with (`fingan.sim.assets.collision_parts`, `sim.collision`)."""
    return [np.asarray(v, dtype=np.float64) for v, _ in collision_parts(obj, settings)]


def object_inertia(obj: SimObject, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """(principal moments (3,) kg m^2, principal axes (3, 3) as columns, a proper rotation) of the object
    of `mass` kg: SimObject's inertia per unit density x mass / volume, floored at 1e-7 x mass (the
    PyBullet scene's rule, so degenerate meshes keep a positive inertia)."""
    lam, V = np.linalg.eigh(0.5 * (obj.inertia + obj.inertia.T))
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    diag = np.maximum(lam * mass / max(obj.volume, 1e-12), 1e-7 * mass)
    return diag, V


def geom_margins(settings: SimSettings) -> tuple[float, float]:
    """(hand convex geoms, object parts) contact margins, m (module docstring): PyBullet's own when
    `sim.mujoco_margin` is null (its URDF default on the hand's hulls, `sim.collision_margin` on the
    object), else that value on both. Hand boxes and spheres always keep 0 (EXACT_PRIMITIVES)."""
    if settings.mujoco_margin is None:
        return PYBULLET_URDF_MARGIN, float(settings.collision_margin)
    return float(settings.mujoco_margin), float(settings.mujoco_margin)


def effective_friction(settings: SimSettings) -> tuple[float, float, float]:
    """(sliding, torsional m, rolling m) coefficients PyBullet ends up with between hand and object."""
    h = settings.hand.lateral_friction
    return settings.friction * h, settings.spinning_friction * h, settings.rolling_friction * h


# ---- the scene -------------------------------------------------------------------------------------
def scene_mjcf(
    hand: HandSpec, obj: SimObject, settings: SimSettings, mass: float, table: Table | None = None
) -> str:
    """The full MJCF text of one hand-object scene (see the module docstring); `table`: a static box
    that hand and object both touch (contype = conaffinity = 1), with its own friction."""
    s = settings
    base, mesh_assets, joint_names, root_name = hand_mjcf(hand.urdf_path)
    if root_name != hand.base_link:
        raise ValueError(
            f"hand.base_link={hand.base_link!r} but the URDF's root link is {root_name!r}; "
            "the simulator drives the root link as the palm"
        )
    for g in base.iter("geom"):
        if g.get("type") in EXACT_PRIMITIVES:  # Bullet keeps these exact (module docstring)
            g.set("margin", "0")
    mj = ET.Element("mujoco", model=f"fingan_{Path(hand.urdf_path).stem}_{obj.name}")
    ET.SubElement(mj, "compiler", angle="radian", inertiafromgeom="auto", balanceinertia="true")
    opt = ET.SubElement(
        mj,
        "option",
        timestep=f"{s.time_step:.10g}",
        iterations=str(int(s.solver_iterations)),
        integrator="implicitfast",
        cone="elliptic",
        impratio=f"{IMPRATIO:g}",
        solver="Newton",
        gravity="0 0 0",
    )
    ET.SubElement(opt, "flag", multiccd="enable")
    ET.SubElement(mj, "size", memory="64M")
    tc = max(2.0 * s.time_step, 0.002)  # the stiffest MuJoCo advises (time constant >= 2 steps)
    mu = effective_friction(s)
    condim = 6 if mu[2] > 0 else (4 if mu[1] > 0 else 3)
    default = ET.SubElement(mj, "default")
    ET.SubElement(
        default,
        "geom",
        solref=f"{tc:.10g} {CONTACT_DAMPRATIO:g}",
        gap=f"{TOUCH_DISTANCE / 2:.10g}",  # per geom: MuJoCo adds both
    )
    hand_margin, object_margin = geom_margins(s)
    ET.SubElement(default, "joint", solreflimit=f"{tc:.10g} 1", damping="0")
    hand_cls = ET.SubElement(default, "default", **{"class": "hand"})
    # Hand geoms collide with the object only (contype 1 x conaffinity 1 of the object).
    ET.SubElement(
        hand_cls,
        "geom",
        contype="1",
        conaffinity="0",
        friction=_fmt(mu),
        condim=str(condim),
        density="1000",
        margin=f"{hand_margin:.10g}",
    )
    obj_cls = ET.SubElement(default, "default", **{"class": "object"})
    ET.SubElement(
        obj_cls,
        "geom",
        contype="0",
        conaffinity="1",
        friction=_fmt(mu),
        condim=str(condim),
        margin=f"{object_margin:.10g}",
        priority="1",
        mass="0",
    )

    asset = ET.SubElement(mj, "asset")
    for a in mesh_assets:
        asset.append(a)
    parts = object_parts(obj, s)
    for i, v in enumerate(parts):
        ET.SubElement(asset, "mesh", name=f"object_part{i}", vertex=_fmt(v), inertia="convex")

    world = ET.SubElement(mj, "worldbody")
    if table is not None:
        ET.SubElement(
            world,
            "geom",
            name=TABLE_GEOM,
            type="box",
            size=_fmt(table.half_extents),
            pos=_fmt(table.center),
            contype="1",
            conaffinity="1",
            condim="3",
            friction=f"{float(table.friction):.10g} 0.005 0.0001",
            priority="2",  # the table's friction decides its contacts (MuJoCo: highest priority wins)
            margin="0",
        )
    ET.SubElement(world, "body", name=TARGET_BODY, mocap="true")
    ET.SubElement(base, "freejoint", name="fingan_palm_free")
    base.insert(0, base[-1])  # the free joint first (MJCF order is free; readers expect it first)
    base.remove(base[-1])
    world.append(base)
    body = ET.SubElement(world, "body", name=OBJECT_BODY)
    ET.SubElement(body, "freejoint", name="fingan_object_free")
    diag, V = object_inertia(obj, mass)
    ET.SubElement(
        body,
        "inertial",
        pos=_fmt(obj.center_of_mass),
        quat=_fmt(_quat_wxyz(V)),
        mass=f"{mass:.10g}",
        diaginertia=_fmt(diag),
    )
    for i in range(len(parts)):
        ET.SubElement(
            body, "geom", type="mesh", mesh=f"object_part{i}", name=f"object_part{i}", **{"class": "object"}
        )

    eq = ET.SubElement(mj, "equality")
    ET.SubElement(
        eq,
        "weld",
        name=BASE_WELD,
        body1=TARGET_BODY,
        body2=root_name,
        relpose="0 0 0 1 0 0 0",
        active="false",
        solref=f"{tc:.10g} 1",
    )
    act = ET.SubElement(mj, "actuator")
    for name in joint_names:
        ET.SubElement(act, "motor", name=f"{name}_motor", joint=name, gear="1")
    return ET.tostring(mj, encoding="unicode")


def _model_key(
    hand: HandSpec, obj: SimObject, settings: SimSettings, mass: float, table: Table | None = None
) -> str:
    s = settings
    urdf_text = Path(hand.urdf_path).read_bytes()
    key = {
        "v": MJCF_VERSION,
        "urdf": hashlib.sha256(urdf_text).hexdigest(),
        "base": hand.base_link,
        "mesh": obj.mesh_hash,
        "com": np.asarray(obj.center_of_mass).tolist(),
        "volume": obj.volume,
        "mass": mass,
        "collision": collision_file(obj, s).name,  # names the geometry exactly (method, settings, mesh)
        "solver": [s.time_step, s.solver_iterations, *geom_margins(s)],
        "friction": [*effective_friction(s)],
        "table": None if table is None else dataclasses.asdict(table),
    }
    return json.dumps(key, sort_keys=True)


def compiled_model(
    hand: HandSpec, obj: SimObject, settings: SimSettings, mass: float, table: Table | None = None
):
    """The compiled MjModel of the scene, cached in this process per (hand, object, mass, settings, table)."""
    key = _model_key(hand, obj, settings, mass, table)
    hit = _CACHE.get(key)
    if hit is None:
        xml = scene_mjcf(hand, obj, settings, mass, table)
        hit = _CACHE[key] = mujoco_module().MjModel.from_xml_string(xml)
        while len(_CACHE) > 16:  # a worker simulates one object at a time: keep the last few
            _CACHE.pop(next(iter(_CACHE)))
    return hit


_CACHE: dict[str, object] = {}


class MujocoScene:
    """A fresh MuJoCo world holding one hand and one object: the MuJoCo `fingan.sim.engine.SimScene`
    (same frames, units and link names as the PyBullet `GraspScene`; see the module docstring).

    `T_world_object` (4, 4) places the object frame in the world; palm poses passed to and returned by
    this class are world poses (4, 4) of the palm frame. Link names are the URDF's."""

    engine = "mujoco"

    def __init__(
        self,
        hand: HandSpec,
        obj: SimObject,
        settings: SimSettings,
        T_world_object: np.ndarray,
        T_world_palm: np.ndarray,
        q: np.ndarray,
        table: Table | None = None,
    ):
        mj = self.mj = mujoco_module()
        s = self.settings = settings
        self.hand_spec, self.obj = hand, obj
        self.T_world_object = np.asarray(T_world_object, dtype=np.float64)
        self.mass = obj.mass(s.density, s.mass_min, s.mass_max)
        self.table = table
        self.model = m = copy.copy(compiled_model(hand, obj, s, self.mass, table))
        self.data = mj.MjData(m)
        body = lambda n: mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self.body = body(OBJECT_BODY)
        self.palm = body(hand.base_link)
        self.mocap = int(m.body_mocapid[body(TARGET_BODY)])
        self.weld = mj.mj_name2id(m, mj.mjtObj.mjOBJ_EQUALITY, BASE_WELD)
        self.hand_bodies = np.array([b for b in range(m.nbody) if b not in (0, self.body, body(TARGET_BODY))])
        self.link_names = {int(b): mj.mj_id2name(m, mj.mjtObj.mjOBJ_BODY, int(b)) for b in self.hand_bodies}
        self._is_hand_geom = np.isin(m.geom_bodyid, self.hand_bodies)
        self._is_obj_geom = m.geom_bodyid == self.body
        # Object free joint: qpos (pos, quat wxyz), qvel (lin world, ang local); the palm's likewise.
        self._obj_q = int(m.jnt_qposadr[m.body_jntadr[self.body]])
        self._obj_v = int(m.jnt_dofadr[m.body_jntadr[self.body]])
        self._palm_q = int(m.jnt_qposadr[m.body_jntadr[self.palm]])
        self._palm_v = int(m.jnt_dofadr[m.body_jntadr[self.palm]])
        # Actuators: one per hinge, in MJCF order; rows map q entries onto them.
        names = [mj.mj_id2name(m, mj.mjtObj.mjOBJ_JOINT, int(m.actuator_trnid[a, 0])) for a in range(m.nu)]
        index = {n: a for a, n in enumerate(names)}
        self._act_jnt = np.array([m.actuator_trnid[a, 0] for a in range(m.nu)])
        self._act_qadr = m.jnt_qposadr[self._act_jnt]
        self._act_vadr = m.jnt_dofadr[self._act_jnt]
        act, qi, mult, off = [], [], [], []
        for name, i, k, o in hand.joint_map:
            if name not in index:
                raise ValueError(f"hand joint map names {name!r}, not a joint of {hand.urdf_path}")
            act.append(index[name])
            qi.append(i)
            mult.append(k)
            off.append(o)
        self._map_act, self._map_q = np.array(act), np.array(qi)
        self._map_mult, self._map_off = np.array(mult, dtype=np.float64), np.array(off, dtype=np.float64)
        self._unmapped = np.array(sorted(set(range(m.nu)) - set(act)), dtype=np.int64)
        # q reads from the first URDF joint of each q entry (as the PyBullet scene).
        first: dict[int, int] = {}
        for r, i in enumerate(qi):
            first.setdefault(i, r)
        self._read_q = np.array(sorted(first))
        self._read_row = np.array([first[i] for i in self._read_q])
        self._target = np.zeros(m.nu)
        self._vmax = np.full(m.nu, 10.0)
        self._force = np.zeros(m.nu)
        self._tau = s.time_step / POSITION_GAIN
        self._kv = JOINT_ARMATURE / (2 * s.time_step)
        m.opt.gravity[:] = 0.0
        self._set_free(self._obj_q, self.T_world_object)
        self.set_palm_pose(T_world_palm)
        self.reset_joints(np.asarray(q, dtype=np.float64))
        self.data.eq_active[self.weld] = 1  # the driven base holds the palm from the start

    # ---- helpers -------------------------------------------------------------------------------
    def _set_free(self, adr: int, T: np.ndarray) -> None:
        self.data.qpos[adr : adr + 3] = T[:3, 3]
        self.data.qpos[adr + 3 : adr + 7] = _quat_wxyz(T[:3, :3])

    def _body_pose(self, b: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[b].reshape(3, 3)
        T[:3, 3] = self.data.xpos[b]
        return T

    def _urdf_values(self, q: np.ndarray) -> np.ndarray:
        return self._map_mult * q[self._map_q] + self._map_off

    # ---- hand state ----------------------------------------------------------------------------
    def reset_joints(self, q: np.ndarray) -> None:
        d = self.data
        d.qpos[self._act_qadr[self._map_act]] = self._urdf_values(q)
        d.qvel[self._act_vadr[self._map_act]] = 0.0
        self.mj.mj_forward(self.model, d)

    def joint_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Current q (dof,) and dq/dt (dof,) read back through the joint map."""
        dof = self.hand_spec.dof
        q, dq = np.zeros(dof), np.zeros(dof)
        a = self._map_act[self._read_row]
        k, o = self._map_mult[self._read_row], self._map_off[self._read_row]
        q[self._read_q] = (self.data.qpos[self._act_qadr[a]] - o) / k
        dq[self._read_q] = self.data.qvel[self._act_vadr[a]] / k
        return q, dq

    def set_joint_floor(self, q_floor: np.ndarray) -> None:
        """Joint lower limits at q_floor (dof,) rad where finite, the hand's own elsewhere (see SimScene):
        MuJoCo's limit constraint (as stiff as the contacts) on this scene's copy of the model."""
        lo, hi = np.asarray(self.hand_spec.joint_lower), np.asarray(self.hand_spec.joint_upper)
        f = np.asarray(q_floor, dtype=np.float64)
        lo = np.where(np.isfinite(f), np.clip(f, lo, hi), lo)
        qi = self._map_q
        a = self._map_mult * lo[qi] + self._map_off
        b = self._map_mult * hi[qi] + self._map_off
        self.model.jnt_range[self._act_jnt[self._map_act]] = np.stack([np.minimum(a, b), np.maximum(a, b)], 1)

    def command(self, q_target: np.ndarray, force: np.ndarray, max_velocity: np.ndarray) -> None:
        """Force-limited, speed-limited position motors: per q entry a target (rad), a torque limit (N m)
        and a speed limit (rad/s), spread over the URDF joints by the joint map (module docstring)."""
        q_target, force, max_velocity = (
            np.asarray(x, dtype=np.float64) for x in (q_target, force, max_velocity)
        )
        a = self._map_act
        self._target[a] = self._urdf_values(q_target)
        self._force[a] = np.abs(force[self._map_q])
        self._vmax[a] = max_velocity[self._map_q] * np.abs(self._map_mult)
        if len(self._unmapped):
            u = self._unmapped
            self._target[u] = 0.0
            self._vmax[u] = 10.0
            self._force[u] = self.settings.hand.hold_force

    def palm_pose(self) -> np.ndarray:
        return self._body_pose(self.palm)

    def set_palm_pose(self, T_world_palm: np.ndarray) -> None:
        """Teleport the hand and its base target (no dynamics): at construction."""
        T = np.asarray(T_world_palm, dtype=np.float64)
        self._set_free(self._palm_q, T)
        self.data.qvel[self._palm_v : self._palm_v + 6] = 0.0
        self.data.mocap_pos[self.mocap] = T[:3, 3]
        self.data.mocap_quat[self.mocap] = _quat_wxyz(T[:3, :3])
        self.mj.mj_forward(self.model, self.data)

    def move_palm(self, T_world_palm: np.ndarray) -> None:
        """Set the driven base's target to the world palm pose (4, 4); the weld pulls the palm there."""
        T = np.asarray(T_world_palm, dtype=np.float64)
        self.data.mocap_pos[self.mocap] = T[:3, 3]
        self.data.mocap_quat[self.mocap] = _quat_wxyz(T[:3, :3])

    # ---- object state ----------------------------------------------------------------------------
    def object_pose(self) -> np.ndarray:
        """World pose (4, 4) of the object frame."""
        return self._body_pose(self.body)

    def object_com(self) -> np.ndarray:
        return self.data.xipos[self.body].copy()

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """(linear velocity of the centre of mass (3,) m/s, angular velocity (3,) rad/s), world frame."""
        v = np.zeros(6)
        self.mj.mj_objectVelocity(self.model, self.data, self.mj.mjtObj.mjOBJ_BODY, self.body, v, 0)
        return v[3:].copy(), v[:3].copy()

    def _hand_object_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(hand body ids (C,), depths (C,) m: margin sum - distance, > 0) of the hand-object contacts now."""
        n = self.data.ncon
        if n == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        c = self.data.contact
        g = np.asarray(c.geom[:n])
        hand_first = self._is_hand_geom[g[:, 0]] & self._is_obj_geom[g[:, 1]]
        hand_second = self._is_hand_geom[g[:, 1]] & self._is_obj_geom[g[:, 0]]
        keep = hand_first | hand_second
        hg = np.where(hand_first, g[:, 0], g[:, 1])[keep]
        depth = np.asarray(c.includemargin[:n]) - np.asarray(c.dist[:n])
        return self.model.geom_bodyid[hg], depth[keep]

    def contact_links(self) -> set[str]:
        """URDF names of the hand links touching the object now (the palm is `hand.base_link`)."""
        bodies, _ = self._hand_object_contacts()
        return {self.link_names[int(b)] for b in np.unique(bodies)}

    def contact_forces(self) -> dict[str, float]:
        """Per touching hand link (URDF name), its summed contact normal force (N) of the last step."""
        mj, m, d = self.mj, self.model, self.data
        n = d.ncon
        out: dict[str, float] = {}
        if n == 0:
            return out
        g = np.asarray(d.contact.geom[:n])
        efc = np.asarray(d.contact.efc_address[:n])
        f6 = np.zeros(6)
        for i in np.flatnonzero(self._is_hand_geom[g].any(axis=1) & self._is_obj_geom[g].any(axis=1)):
            hg = g[i, 0] if self._is_hand_geom[g[i, 0]] else g[i, 1]
            name = self.link_names[int(m.geom_bodyid[hg])]
            force = 0.0
            if efc[i] >= 0:
                mj.mj_contactForce(m, d, int(i), f6)
                force = float(f6[0])  # the normal component, contact frame
            out[name] = out.get(name, 0.0) + force
        return out

    def penetration(self) -> float:
        """Deepest hand-object penetration (m, >= 0) in the current configuration, without stepping."""
        self.mj.mj_forward(self.model, self.data)
        _, depth = self._hand_object_contacts()
        return float(max(0.0, depth.max())) if len(depth) else 0.0

    def set_gravity(self, scale: float) -> None:
        """Gravity = scale x settings.gravity along world -z (0 = off, 1 = full)."""
        self.model.opt.gravity[:] = (0.0, 0.0, -self.settings.gravity * float(scale))

    def push(self, force: np.ndarray) -> None:
        """A force (N, world frame) at the object's centre of mass for the next step only."""
        self._push = np.asarray(force, dtype=np.float64)

    _push: np.ndarray | None = None

    def step(self) -> None:
        d = self.data
        q = d.qpos[self._act_qadr]
        v_des = np.clip((self._target - q) / self._tau, -self._vmax, self._vmax)
        u = self._kv * (v_des - d.qvel[self._act_vadr])
        d.ctrl[:] = np.clip(u, -self._force, self._force)
        d.xfrc_applied[self.body, :3] = self._push if self._push is not None else 0.0
        self._push = None
        self.mj.mj_step(self.model, d)

    def save(self):
        """The full integration state (positions, velocities, controls, mocap target, warm start), with
        the motor commands and gravity (restoring them too is harmless: callers re-issue commands)."""
        spec = self.mj.mjtState.mjSTATE_INTEGRATION
        st = np.zeros(self.mj.mj_stateSize(self.model, spec))
        self.mj.mj_getState(self.model, self.data, st, spec)
        return (
            st,
            self._target.copy(),
            self._vmax.copy(),
            self._force.copy(),
            self.model.opt.gravity.copy(),
        )

    def restore(self, state) -> None:
        st, target, vmax, frange, grav = state
        self.mj.mj_setState(self.model, self.data, st, self.mj.mjtState.mjSTATE_INTEGRATION)
        self._target[:], self._vmax[:] = target, vmax
        self._force[:] = frange
        self.model.opt.gravity[:] = grav
        self._push = None
        self.mj.mj_forward(self.model, self.data)

    def close(self) -> None:
        """Drop this scene's MjData and model copy (the compiled model stays cached)."""
        self.data = self.model = None
