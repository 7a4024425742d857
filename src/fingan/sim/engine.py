"""The engine-neutral scene the protocols drive (`SimScene`), and `make_scene`, which builds one.

`fingan.sim.protocols` talks to a physics engine only through the `SimScene` protocol below; every
engine call lives in that engine's scene class (PyBullet: `fingan.sim.scene.GraspScene`; MuJoCo:
`fingan.sim.mujoco_scene.MujocoScene`). Conventions every implementation keeps:

- SI units: metres, seconds, kilograms, newtons, radians.
- One world frame with gravity along world -z (`set_gravity(scale)` sets -scale x settings.gravity).
- Poses are (4, 4) float64 numpy rigid transforms in the world frame: the palm frame (the hand's
  `base_link`) and the object frame (the mesh frame of `SimObject`, not its inertial frame).
- Joint vectors are the hand's q (dof,) in `HandSpec.joint_names` order (the joint map spreads them
  over the URDF joints); hand links are reported by their URDF link name (`bh_palm`, `bh_finger_12`, ...).
- The palm is carried by a driven, stiff base (a constraint or weld of `settings.hand.base_max_force`)
  created at construction at the palm pose given; `move_palm` moves its target.
- An optional static `Table` (a box whose top face lies at world z = `top_z`) touches the hand and
  the object; `contact_links` / `contact_forces` / `penetration` count hand-object contacts only.
- `save()` returns an opaque token of the dynamic state (poses, velocities, joint states);
  `restore(token)` puts it back. Motor commands and the palm target are *not* part of it: the
  caller re-issues `command(...)` / `move_palm(...)` after a restore.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from .assets import HandSpec, SimObject, Table
from .mujoco_scene import MujocoScene
from .scene import GraspScene
from .settings import ENGINES, SimSettings


@runtime_checkable
class SimScene(Protocol):
    """One hand and one object in a fresh world, gravity off, the object at rest at `T_world_object`,
    the palm at the pose it was built with (held there by the driven base), joints at the q given."""

    settings: SimSettings
    hand_spec: HandSpec
    obj: SimObject
    mass: float  # kg, the object's mass in this scene
    T_world_object: np.ndarray  # (4, 4) the object's pose when the scene was built

    # ---- hand -----------------------------------------------------------------------------------
    def joint_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(q (dof,) rad, dq/dt (dof,) rad/s) read back through the joint map."""
        ...

    def reset_joints(self, q: np.ndarray) -> None:
        """Teleport the joints to q (dof,) rad at zero speed (before stepping, or between phases)."""
        ...

    def set_joint_floor(self, q_floor: np.ndarray) -> None:
        """From now on each joint with a finite q_floor (dof,) rad cannot open below it: a one-sided
        stop of unlimited strength (the BH8-280's worm gear is not back-drivable); NaN = the hand's own
        lower limit. Not part of save()/restore(): the caller sets it again after a restore."""
        ...

    def command(self, q_target: np.ndarray, force: np.ndarray, max_velocity: np.ndarray) -> None:
        """Force-limited position servos, per q entry: target (rad), torque limit (N m), speed limit
        (rad/s). Persist until the next call. URDF joints outside the map hold 0."""
        ...

    def palm_pose(self) -> np.ndarray:
        """(4, 4) world pose of the palm frame."""
        ...

    def move_palm(self, T_world_palm: np.ndarray) -> None:
        """Set the driven base's target to the world palm pose (4, 4); it is reached by the next steps."""
        ...

    # ---- object ---------------------------------------------------------------------------------
    def object_pose(self) -> np.ndarray:
        """(4, 4) world pose of the object frame."""
        ...

    def object_com(self) -> np.ndarray:
        """(3,) world position of the object's centre of mass, m."""
        ...

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """(linear (3,) m/s of the COM, angular (3,) rad/s), world frame."""
        ...

    def push(self, force: np.ndarray) -> None:
        """A force (3,) N, world frame, at the object's COM during the next `step()` only."""
        ...

    # ---- contact --------------------------------------------------------------------------------
    def contact_links(self) -> set[str]:
        """URDF names of the hand links touching the object now (after the last step)."""
        ...

    def contact_forces(self) -> dict[str, float]:
        """Per touching hand link (URDF name), the sum of its contact normal forces on the object, N."""
        ...

    def penetration(self) -> float:
        """Deepest hand-object penetration (m, >= 0) of the collision geometry in the current
        configuration, computed without stepping."""
        ...

    # ---- world ----------------------------------------------------------------------------------
    def set_gravity(self, scale: float) -> None:
        """Gravity = scale x settings.gravity along world -z (0 = off, 1 = full; a ramp in between)."""
        ...

    def step(self) -> None:
        """Advance one `settings.time_step`."""
        ...

    def save(self) -> Any: ...

    def restore(self, state: Any) -> None: ...

    def close(self) -> None:
        """Free the engine's resources for this scene (the scene is not used afterwards)."""
        ...


def make_scene(
    hand: HandSpec,
    obj: SimObject,
    settings: SimSettings,
    T_world_object: np.ndarray,
    T_world_palm: np.ndarray,
    q: np.ndarray,
    table: Table | None = None,
) -> SimScene:
    """A scene of `settings.engine` (see SimScene for what it holds when returned).

    T_world_object, T_world_palm: (4, 4) world poses; q: (dof,) initial joint angles, rad; table: a
    static table under the object (the pick test), None = none."""
    engine = settings.engine
    if engine == "pybullet":
        return GraspScene(hand, obj, settings, T_world_object, T_world_palm, q, table=table)
    if engine == "mujoco":
        return MujocoScene(hand, obj, settings, T_world_object, T_world_palm, q, table=table)
    raise ValueError(f"sim.engine={engine!r}: no scene for this engine (choose one of {ENGINES})")
