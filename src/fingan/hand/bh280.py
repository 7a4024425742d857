"""The project's own Barrett BH8-280 description: kinematics from the BH8-280 facts, primitive geometry.

Everything here is written from the kinematic facts in DESIGN.md (Barrett's BH8-280 kinematics,
metres/radians) and the palm-frame convention of docs/conventions.md:

- palm frame `bh_palm`: +z = palm normal (approach), palm surface at z = 0.0795, proximal joints at
  z = 0.0754; fingers 1 and 2 spread about vertical axes at x = +Aw / -Aw, finger 3 fixed at -y;
- knuckle (spread) link frames at height 0.0415 on the spread axes, x axis pointing away from the
  finger (the finger lies along the knuckle's -x), proximal joint at A1 = 0.050 from the spread axis;
- proximal and distal link frames: z = joint axis (closing is a negative rotation about +z, i.e. the
  URDF axis is -z), the finger extends along -x, +y is the inner (grasping) side;
- distal joint at A2 = 0.070 from the proximal joint, 3 mm to the inner side
  ((-0.069936, 0.003, 0), |.| = 0.0700);
- distal link bent inward by phi3 = 42 degrees, fingertip about A3 = 0.050 (+ tip radius) along it.

These frames coincide with the reference URDF (`../shared/assets/barrett_bh280/frogger/bh280.urdf`),
which `tests/test_hand.py` checks over random configurations.

Geometry is boxes and cylinders only (so PyBullet, pytorch-kinematics and our trimesh builder all
read the same file, and each link's union is watertight), sized to the reference meshes' bounding
boxes in their link frames.  Distal joints are independent (no <mimic>): Multi-FinGAN's 7 joints are
independent, and the spread coupling of j11/j21 lives in the hand config's joint map.

`python -m fingan.hand.bh280 [out.urdf]` regenerates `src/fingan/assets/bh280.urdf`.
"""

from __future__ import annotations

import hashlib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..paths import ASSETS_DIR, cache_dir
from ..runtime import atomic_write_text, cache_write_failed, process_temp_dir
from .urdf import part_mesh, union_meshes

# ---- kinematic constants (metres, radians) -------------------------------------------------------
AW = 0.025  # palm axis to the finger-1/2 spread axes (+-x)
A1 = 0.050  # spread axis to proximal joint
A2_OFFSET = (-0.069936, 0.003, 0.0)  # proximal -> distal joint, |.| = A2 = 0.070
PHI3 = math.radians(42.0)  # distal link's inward bend
A3 = 0.049  # distal joint to the centre of the fingertip's rounded end
KNUCKLE_Z = 0.0415  # height of the knuckle (spread) link frames
PROXIMAL_Z = 0.0754  # height of the proximal joints
PALM_Z = 0.0795  # palm surface
SPREAD_MAX = 3.1416
PROX_MAX = 2.44
DIST_MAX = 0.84
HALF_PI = math.pi / 2

# ---- link geometry (sized to the reference meshes' bounding boxes in the link frames) ------------
PALM_RADIUS = 0.045
KNUCKLE_HALF_W = 0.0123  # knuckle / finger-3 mount half width across the finger
BOSS_RADIUS = 0.015  # the proximal-joint boss
PROX_RADIUS = 0.0133  # proximal link: stadium prism, rounded ends of this radius
PROX_Y = 0.0012  # ... centred slightly to the inner side
PROX_LEN = 0.0657  # ... between the end centres
PROX_Z = (-0.0097, 0.0113)
DIST_RADIUS = 0.0097  # distal link: stadium prism bent by PHI3
DIST_Z = (-0.0105, 0.0119)
DENSITY = 1200.0  # kg/m^3 for the inertials (plastic-like; mass of the real hand ~1.2 kg)


@dataclass
class Part:
    """One convex primitive of a link, in the link frame: 'box' (size) or 'cylinder' (radius, length)."""

    kind: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None


@dataclass
class JointSpec:
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float


@dataclass
class LinkSpec:
    name: str
    parts: list[Part] = field(default_factory=list)


def _palm_parts() -> list[Part]:
    mount_y = (-(A1 + BOSS_RADIUS), -(A1 - BOSS_RADIUS))  # finger-3 mount spans the boss
    return [
        # palm body: one cylinder from the wrist flange (z = 0) to the palm surface
        Part("cylinder", (0.0, 0.0, PALM_Z / 2), radius=PALM_RADIUS, length=PALM_Z),
        # finger-3 fixed knuckle: block from the knuckle height up to the joint, plus the joint boss
        Part(
            "box",
            (0.0, sum(mount_y) / 2, (KNUCKLE_Z + PROXIMAL_Z) / 2),
            size=(2 * KNUCKLE_HALF_W, mount_y[1] - mount_y[0], PROXIMAL_Z - KNUCKLE_Z),
        ),
        Part(
            "cylinder",
            (0.0, -A1, PROXIMAL_Z),
            rpy=(0.0, HALF_PI, 0.0),
            radius=BOSS_RADIUS,
            length=2 * KNUCKLE_HALF_W,
        ),
    ]


def _knuckle_parts() -> list[Part]:
    h = PROXIMAL_Z - KNUCKLE_Z  # knuckle frame to proximal joint, vertically
    return [
        Part("box", (-A1, 0.0, h / 2), size=(2 * BOSS_RADIUS, 2 * KNUCKLE_HALF_W, h)),
        Part(
            "cylinder", (-A1, 0.0, h), rpy=(HALF_PI, 0.0, 0.0), radius=BOSS_RADIUS, length=2 * KNUCKLE_HALF_W
        ),
    ]


def _stadium_parts(p0: np.ndarray, p1: np.ndarray, radius: float, z: tuple[float, float]) -> list[Part]:
    """A prism over the 2-D stadium between centres p0, p1 (xy) with rounded ends: box + 2 cylinders."""
    zc, zl = (z[0] + z[1]) / 2, z[1] - z[0]
    d = p1 - p0
    length = float(np.linalg.norm(d))
    yaw = math.atan2(d[1], d[0])
    mid = (p0 + p1) / 2
    return [
        Part("box", (float(mid[0]), float(mid[1]), zc), rpy=(0.0, 0.0, yaw), size=(length, 2 * radius, zl)),
        Part("cylinder", (float(p0[0]), float(p0[1]), zc), radius=radius, length=zl),
        Part("cylinder", (float(p1[0]), float(p1[1]), zc), radius=radius, length=zl),
    ]


def _proximal_parts() -> list[Part]:
    return _stadium_parts(np.array([0.0, PROX_Y]), np.array([-PROX_LEN, PROX_Y]), PROX_RADIUS, PROX_Z)


def distal_tip_direction() -> np.ndarray:
    """Unit vector (3,) from the distal joint towards the fingertip, in the distal link frame."""
    return np.array([-math.cos(PHI3), math.sin(PHI3), 0.0])


def _distal_parts() -> list[Part]:
    tip = A3 * distal_tip_direction()[:2]
    return _stadium_parts(np.zeros(2), tip, DIST_RADIUS, DIST_Z)


def bh280_spec() -> tuple[list[LinkSpec], list[JointSpec]]:
    """Links (with primitive parts) and joints of the BH8-280, frames as in the module docstring."""
    links = [LinkSpec("bh_palm", _palm_parts())]
    joints: list[JointSpec] = []
    h = PROXIMAL_Z - KNUCKLE_Z
    for f, sx, spread_axis in ((1, AW, (0.0, 0.0, -1.0)), (2, -AW, (0.0, 0.0, 1.0))):
        # Both knuckles point to +y at spread 0; opposite axes make one spread value open them
        # symmetrically (finger 1 towards +x, finger 2 towards -x).
        links += [
            LinkSpec(f"bh_finger_{f}1", _knuckle_parts()),
            LinkSpec(f"bh_finger_{f}2", _proximal_parts()),
            LinkSpec(f"bh_finger_{f}3", _distal_parts()),
        ]
        joints += [
            JointSpec(
                f"bh_j{f}1_joint",
                "bh_palm",
                f"bh_finger_{f}1",
                (sx, 0.0, KNUCKLE_Z),
                (0.0, 0.0, -HALF_PI),
                spread_axis,
                0.0,
                SPREAD_MAX,
            ),
            JointSpec(
                f"bh_j{f}2_joint",
                f"bh_finger_{f}1",
                f"bh_finger_{f}2",
                (-A1, 0.0, h),
                (HALF_PI, 0.0, 0.0),
                (0.0, 0.0, -1.0),
                0.0,
                PROX_MAX,
            ),
            JointSpec(
                f"bh_j{f}3_joint",
                f"bh_finger_{f}2",
                f"bh_finger_{f}3",
                A2_OFFSET,
                (0.0, 0.0, 0.0),
                (0.0, 0.0, -1.0),
                0.0,
                DIST_MAX,
            ),
        ]
    links += [LinkSpec("bh_finger_32", _proximal_parts()), LinkSpec("bh_finger_33", _distal_parts())]
    joints += [
        # finger 3 points to -y: its link x axis is palm +y, link z (joint axis) palm +x
        JointSpec(
            "bh_j32_joint",
            "bh_palm",
            "bh_finger_32",
            (0.0, -A1, PROXIMAL_Z),
            (HALF_PI, 0.0, HALF_PI),
            (0.0, 0.0, -1.0),
            0.0,
            PROX_MAX,
        ),
        JointSpec(
            "bh_j33_joint",
            "bh_finger_32",
            "bh_finger_33",
            A2_OFFSET,
            (0.0, 0.0, 0.0),
            (0.0, 0.0, -1.0),
            0.0,
            DIST_MAX,
        ),
    ]
    return links, joints


def _fmt(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in v)


def _geometry_xml(p: Part) -> str:
    if p.kind == "box":
        return f'<box size="{_fmt(p.size)}"/>'
    if p.kind == "cylinder":
        return f'<cylinder radius="{p.radius:.10g}" length="{p.length:.10g}"/>'
    raise ValueError(f"unknown part kind {p.kind!r}")


def bh280_urdf_text() -> str:
    """The URDF text of the project's BH8-280 (primitives only, inertials from the link solids)."""
    links, joints = bh280_spec()
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by `python -m fingan.hand.bh280` from the BH8-280 kinematic facts; do not edit. -->",
        '<robot name="fingan_bh280">',
    ]
    for link in links:
        solid = union_meshes(
            [
                part_mesh(p.kind, p.xyz, p.rpy, size=p.size, radius=p.radius, length=p.length)
                for p in link.parts
            ]
        )
        mass = DENSITY * solid.volume
        com = solid.center_mass
        inertia = solid.moment_inertia * DENSITY  # about the centre of mass, link axes
        out.append(f'  <link name="{link.name}">')
        out.append("    <inertial>")
        out.append(f'      <origin xyz="{_fmt(com)}" rpy="0 0 0"/>')
        out.append(f'      <mass value="{mass:.6g}"/>')
        out.append(
            '      <inertia ixx="{:.6g}" ixy="{:.6g}" ixz="{:.6g}" iyy="{:.6g}" iyz="{:.6g}" izz="{:.6g}"/>'.format(
                inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1], inertia[1, 2], inertia[2, 2]
            )
        )
        out.append("    </inertial>")
        for tag in ("visual", "collision"):
            for p in link.parts:
                out.append(f"    <{tag}>")
                out.append(f'      <origin xyz="{_fmt(p.xyz)}" rpy="{_fmt(p.rpy)}"/>')
                out.append(f"      <geometry>{_geometry_xml(p)}</geometry>")
                out.append(f"    </{tag}>")
        out.append("  </link>")
    for j in joints:
        out += [
            f'  <joint name="{j.name}" type="revolute">',
            f'    <parent link="{j.parent}"/>',
            f'    <child link="{j.child}"/>',
            f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>',
            f'    <axis xyz="{_fmt(j.axis)}"/>',
            f'    <limit lower="{j.lower:.10g}" upper="{j.upper:.10g}" effort="30" velocity="2"/>',
            "  </joint>",
        ]
    out.append("</robot>")
    return "\n".join(out) + "\n"


DEFAULT_URDF = ASSETS_DIR / "bh280.urdf"


def write_bh280_urdf(path: str | Path = DEFAULT_URDF) -> Path:
    """Write the generated URDF to `path` (default: the package's `assets/bh280.urdf`); return the path."""
    path = Path(path)
    atomic_write_text(path, bh280_urdf_text())
    return path


def bh280_urdf_path() -> Path:
    """The project's BH8-280 URDF: the packaged file when it is current, else a cache copy written now."""
    text = bh280_urdf_text()
    if DEFAULT_URDF.exists() and DEFAULT_URDF.read_text() == text:
        return DEFAULT_URDF
    # Packaged copy missing or stale (edited constants): never silently use an outdated model.
    p = cache_dir() / "hand" / f"bh280_{hashlib.sha1(text.encode()).hexdigest()[:12]}.urdf"
    if not p.exists() or p.read_text() != text:
        try:
            write_bh280_urdf(p)
        except OSError as exc:  # read-only FINGAN_CACHE: a copy in a folder of this process
            cache_write_failed("hand URDF", p, exc, in_memory=False)
            p = process_temp_dir("hand") / p.name
            if not p.exists():
                write_bh280_urdf(p)
    return p


if __name__ == "__main__":  # pragma: no cover - regeneration helper
    print(write_bh280_urdf(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_URDF))
