"""One call from grasps to the record every later stage uses.

`evaluate_grasps(hand, obj, pose, q, cfg)` closes the hand (optional), finds the contacts and
scores them: Ferrari–Canny epsilon and hull volume (friction `cfg.friction`, torques about the
object's centre of mass divided by its max radius unless `cfg.torque_radius`), the released
Multi-FinGAN code's legacy metric, the interpenetration volume (cm^3), the contact count, and what
a physics test sees: the penetration depth (mm, `penetration.py`: the volume misses a palm through a
thin wall) and the squeeze the grasp needs, m g / epsilon (N).

Why m g / epsilon: epsilon is the radius of the largest wrench ball inside the grasp's wrench hull
when the contact normal forces sum to 1 N (the L1 normalisation of Ferrari and Canny 1992), so a
total normal force F resists every wrench of norm F * epsilon; resisting the object's weight m g in
the worst direction needs F = m g / epsilon. A grasp that is not force-closure (epsilon 0) needs an
infinite force.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import torch

from ..schemas import GraspConfig, settings
from ..geometry import matrix_to_axis_angle
from .close import close_fingers
from .contacts import Contacts, find_contacts
from .interpenetration import interpenetration_volume
from .legacy import legacy_epsilon_batch
from .penetration import penetration_depth
from .quality import VOLUME_MODES, epsilon_quality_start

Tensor = torch.Tensor
GRAVITY = 9.81  # m/s^2


def required_force(mass: float, epsilon: Tensor) -> Tensor:
    """(B,) N: the total normal force, m g / epsilon, that holds a `mass` (kg) object against its weight
    in the worst direction (module docstring); inf where epsilon <= 0, NaN when the mass is unknown."""
    eps = epsilon.double()
    m = float(mass) if mass is not None else float("nan")
    force = torch.where(eps > 0, m * GRAVITY / eps.clamp_min(1e-300), torch.full_like(eps, float("inf")))
    if not np.isfinite(m):
        force = torch.full_like(eps, float("nan"))
    return force.float()


def _settings(cfg: Mapping | None) -> dict[str, Any]:
    """The `grasp` config as a dict: keys it lacks take `fingan.schemas.GraspConfig`'s defaults."""
    return dataclasses.asdict(settings(GraspConfig, cfg))


@dataclass
class GraspRecord:
    """Scores of B grasps on one object (all tensors on the CPU).

    pose (B, 4, 4) T_object_palm; q (B, 7) as given; q_closed (B, 7) after closing; contacts;
    epsilon (B,) Ferrari–Canny L1 (0 = not force-closure); volume (B,) wrench-hull volume, NaN
    by default (`volume_for: none`: epsilon alone skips most of each hull); `force_closure` gives
    it for every force-closure grasp, `all` for every grasp as GraspIt;
    legacy_epsilon (B,) the released code's metric (NOT Ferrari–Canny); interpenetration_cm3 (B,);
    n_contacts (B,) long; penetration_depth_mm (B,) the deepest hand-object overlap (mm);
    required_force_n (B,) m g / epsilon (N, inf when epsilon is 0; NaN for an object without a mass);
    friction; timings (s) per stage (epsilon_s: this process's time on epsilon; hull workers'
    shares overlap the legacy, interpenetration and depth stages).
    """

    pose: Tensor
    q: Tensor
    q_closed: Tensor
    contacts: Contacts
    epsilon: Tensor
    volume: Tensor
    legacy_epsilon: Tensor
    interpenetration_cm3: Tensor
    n_contacts: Tensor
    penetration_depth_mm: Tensor
    required_force_n: Tensor
    friction: float
    timings: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def rows(self) -> dict[str, Any]:
        """Columns for a results table (one entry per grasp)."""
        r = matrix_to_axis_angle(self.pose[:, :3, :3].double()).float()
        return {
            "epsilon": self.epsilon.numpy().astype(np.float64),
            "volume": self.volume.numpy().astype(np.float64),
            "legacy_epsilon": self.legacy_epsilon.numpy().astype(np.float64),
            "interpenetration_cm3": self.interpenetration_cm3.numpy().astype(np.float64),
            "n_contacts": self.n_contacts.numpy().astype(np.int64),
            "penetration_depth_mm": self.penetration_depth_mm.numpy().astype(np.float64),
            "required_force_n": self.required_force_n.numpy().astype(np.float64),
            "pose_t": list(self.pose[:, :3, 3].numpy().astype(np.float64)),
            "pose_r": list(r.numpy().astype(np.float64)),
            "q": list(self.q_closed.numpy().astype(np.float64)),
            "q_open": list(self.q.numpy().astype(np.float64)),
            "friction": np.full(len(self), self.friction),
        }

    def select(self, idx: Tensor) -> "GraspRecord":
        """The grasps `idx` (an index or mask tensor), in that order."""
        return GraspRecord(
            pose=self.pose[idx],
            q=self.q[idx],
            q_closed=self.q_closed[idx],
            contacts=self.contacts[idx],
            epsilon=self.epsilon[idx],
            volume=self.volume[idx],
            legacy_epsilon=self.legacy_epsilon[idx],
            interpenetration_cm3=self.interpenetration_cm3[idx],
            n_contacts=self.n_contacts[idx],
            penetration_depth_mm=self.penetration_depth_mm[idx],
            required_force_n=self.required_force_n[idx],
            friction=self.friction,
            timings=dict(self.timings),
        )

    @staticmethod
    def concat(parts: "list[GraspRecord]") -> "GraspRecord":
        """The grasps of several records of one object, one after the other; timings summed."""
        cat = lambda name: torch.cat([getattr(p, name) for p in parts])  # noqa: E731
        timings = {k: sum(p.timings.get(k, 0.0) for p in parts) for k in parts[0].timings}
        return GraspRecord(
            pose=cat("pose"),
            q=cat("q"),
            q_closed=cat("q_closed"),
            contacts=Contacts.concat([p.contacts for p in parts]),
            epsilon=cat("epsilon"),
            volume=cat("volume"),
            legacy_epsilon=cat("legacy_epsilon"),
            interpenetration_cm3=cat("interpenetration_cm3"),
            n_contacts=cat("n_contacts"),
            penetration_depth_mm=cat("penetration_depth_mm"),
            required_force_n=cat("required_force_n"),
            friction=parts[0].friction,
            timings=timings,
        )


@torch.no_grad()
def evaluate_grasps(
    hand,
    obj,
    pose: Tensor,
    q: Tensor,
    cfg: Mapping | None = None,
    *,
    close: bool = True,
    field=None,
    close_field=None,
) -> GraspRecord:
    """Close (optionally), find contacts and score B grasps on one object.

    hand: HandModel; obj: GraspObject (mesh, sdf, center_of_mass, max_radius); pose (B, 4, 4)
    or (t, r); q (B, 7). `cfg`: the `grasp` config (conf/grasp/default.yaml); `field` overrides
    the distance field (default: the object's SDF grid); `close_field` the one the fingers close
    against (default: `field`; e.g. a `TableField`, which adds the table as an obstacle).
    """
    s = _settings(cfg)
    if s["volume_for"] not in VOLUME_MODES:
        raise ValueError(f"grasp.volume_for must be one of {VOLUME_MODES}; got {s['volume_for']!r}")
    field = field if field is not None else obj.sdf
    pose = hand.pose_matrix(pose).to(hand.dtype)
    q = q.to(hand.dtype)
    t = {}
    start = time.perf_counter()
    closing = field if close_field is None else close_field
    qc = close_fingers(hand, closing, pose, q, **s["close"]) if close else hand.clamp_joints(q)
    t["close_s"] = time.perf_counter() - start
    start = time.perf_counter()
    contacts = find_contacts(
        hand,
        field,
        pose,
        qc,
        tolerance=float(s["contact_tolerance"]),
        band_in=s["contact_band_in"],
        cluster_radius=float(s["cluster_radius"]),
        max_per_link=int(s["max_contacts_per_link"]),
    )
    t["contacts_s"] = time.perf_counter() - start
    start = time.perf_counter()
    radius = float(s["torque_radius"]) if s["torque_radius"] is not None else float(obj.max_radius)
    centre = obj.center_of_mass.detach().cpu().numpy().astype(np.float64)
    # started first: hull worker processes (if any) compute their share while this process scores
    # the legacy metric, the interpenetration and the depth
    pending = epsilon_quality_start(
        contacts.points.double().numpy(),
        contacts.normals.double().numpy(),
        contacts.mask.numpy(),
        friction=float(s["friction"]),
        torque_radius=radius,
        center=centre,
        cone_edges=int(s["cone_edges"]),
        n_jobs=s["quality_n_jobs"],
        volume=str(s["volume_for"]),
    )
    t["epsilon_s"] = time.perf_counter() - start
    start = time.perf_counter()
    legacy = legacy_epsilon_batch(contacts.normals.double(), contacts.mask).float()
    t["legacy_s"] = time.perf_counter() - start
    start = time.perf_counter()
    inter = interpenetration_volume(hand, field, pose, qc) * 1e6
    t["interpenetration_s"] = time.perf_counter() - start
    start = time.perf_counter()
    depth = penetration_depth(hand, field, pose, qc, object_points=getattr(obj, "depth_points", None))
    t["penetration_depth_s"] = time.perf_counter() - start
    start = time.perf_counter()
    eps, vol = pending.result()
    t["epsilon_s"] += time.perf_counter() - start
    eps_t = torch.as_tensor(np.asarray(eps), dtype=torch.float32)
    return GraspRecord(
        pose=pose.cpu(),
        q=q.cpu(),
        q_closed=qc.cpu(),
        contacts=contacts,
        epsilon=eps_t,
        volume=torch.as_tensor(np.asarray(vol), dtype=torch.float32),
        legacy_epsilon=legacy.cpu(),
        interpenetration_cm3=inter.float().cpu(),
        n_contacts=contacts.count.cpu(),
        penetration_depth_mm=(depth * 1000.0).float().cpu(),
        required_force_n=required_force(getattr(obj, "mass", float("nan")), eps_t),
        friction=float(s["friction"]),
        timings=t,
    )
