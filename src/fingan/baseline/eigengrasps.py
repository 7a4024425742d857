"""Posture search variables for the annealing planner: Barrett eigengrasps or the raw 7 joints.

GraspIt! searches the Barrett hand's posture in a 2-D eigengrasp subspace of its 4 actuated
DOFs ``d = [spread, f1, f2, f3]`` (one DOF per finger drives the proximal joint; the distal
joint is geared to it):

- eigengrasp 1, "spread" (eigenvalue 0.51): ``e1 = [1, 0, 0, 0]``;
- eigengrasp 2, "all-finger flexion" (eigenvalue 0.25): ``e2 = [0, 1, 1, 1] / sqrt(3)``
  (GraspIt normalises every eigenvector to unit length when it reads the file);
- origin ``o = [1.13, 0.79, 0.79, 0.79]`` rad.

DOFs from amplitudes ``a`` (B, 2): ``d = o + a @ E`` with ``E`` (2, 4) the unit eigenvectors;
amplitudes from DOFs: ``a = (d - o) @ P^T`` with ``P = (E E^T)^-1 E`` (GraspIt's projection; for
orthonormal rows it is ``E`` itself).  So ``a -> d -> a`` is exact and ``d -> a -> d`` is the
orthogonal projection of ``d - o`` onto the subspace.

DOFs to the project's 7-joint ``q = [spread, prox1, prox2, prox3, dist1, dist2, dist3]``
(docs/conventions.md): ``prox_i = f_i`` and ``dist_i = DISTAL_RATIO * f_i`` with
``DISTAL_RATIO = 0.84 / 2.44 = 0.3442622950819672``, the reference URDF's mimic multiplier
(GraspIt's own Barrett model gears 1/3 with angle offsets that belong to its kinematic model,
not ours).  ``q -> d`` reads the spread and the three proximal joints and ignores the distal
ones (they are a function of the proximal ones in this subspace).

Amplitude limits (``EigengraspPosture.lower/upper``) are the box of amplitudes for which *no*
joint leaves its limits (GraspIt's strict ``setMinMax`` computed from the origin): spread
``[lo_s - 1.13, hi_s - 1.13]``, flexion ``[-0.79 sqrt(3), (2.44 - 0.79) sqrt(3)]`` for the
convention's limits (the distal joint's limit 0.84 = ratio * 2.44 binds at the same point).
GraspIt itself searches [-4, 4] and clamps the joints, which makes the energy flat over much of
the range; a box that maps inside the limits avoids those dead zones.

``JointPosture`` is the "full" option: the 7 joints themselves are the search variables, within
the joint limits, with GraspIt's ``PostureStateDOF`` max jump of half the range.
"""

from __future__ import annotations

import math
import torch

Tensor = torch.Tensor

SPREAD_EIGENVALUE = 0.51
FLEXION_EIGENVALUE = 0.25
ORIGIN_DOF = (1.13, 0.79, 0.79, 0.79)  # GraspIt Barrett eigengrasp origin [spread, f1, f2, f3], rad
DISTAL_RATIO = 0.84 / 2.44  # reference URDF mimic multiplier, distal follows proximal

# The conventions' limits; used when no hand is given (tests, notebooks).
DEFAULT_JOINT_LOWER = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
DEFAULT_JOINT_UPPER = (math.pi, 2.44, 2.44, 2.44, 0.84, 0.84, 0.84)


def eigengrasp_matrix(dtype=torch.float32, device=None) -> Tensor:
    """(2, 4) unit eigenvectors in GraspIt's DOF space [spread, f1, f2, f3]: spread, flexion."""
    E = torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 1.0, 1.0]], dtype=torch.float64)
    E = E / E.norm(dim=1, keepdim=True)
    return E.to(dtype=dtype, device=device)


def dof_to_q(dof: Tensor, ratio: float = DISTAL_RATIO) -> Tensor:
    """GraspIt DOFs (..., 4) [spread, f1, f2, f3] rad -> q (..., 7), distal = ratio * proximal."""
    return torch.cat([dof, ratio * dof[..., 1:4]], dim=-1)


def q_to_dof(q: Tensor) -> Tensor:
    """q (..., 7) -> GraspIt DOFs (..., 4) [spread, prox1, prox2, prox3]; distal joints ignored."""
    return q[..., 0:4]


class EigengraspPosture:
    """Barrett eigengrasp amplitudes (B, 2) [spread, flexion] as the posture search variables.

    ``lower``/``upper`` (2,) amplitude limits that keep every joint inside
    ``joint_lower``/``joint_upper`` (7,); ``jump`` (2,) GraspIt's max jump, ``jump_fraction``
    of the amplitude range (GraspIt: 1/4).
    """

    names = ("eg_spread", "eg_flexion")

    def __init__(
        self,
        joint_lower=DEFAULT_JOINT_LOWER,
        joint_upper=DEFAULT_JOINT_UPPER,
        *,
        origin=ORIGIN_DOF,
        ratio: float = DISTAL_RATIO,
        jump_fraction: float = 0.25,
        dtype=torch.float32,
        device=None,
    ):
        lo = torch.as_tensor(joint_lower, dtype=torch.float64).flatten()
        hi = torch.as_tensor(joint_upper, dtype=torch.float64).flatten()
        if lo.numel() != 7 or hi.numel() != 7:
            raise ValueError(
                f"joint limits must have 7 entries (q layout of docs/conventions.md), "
                f"got {lo.numel()} and {hi.numel()}"
            )
        self.ratio = float(ratio)
        self.dim = 2
        E = eigengrasp_matrix(torch.float64)
        o = torch.as_tensor(origin, dtype=torch.float64)
        if o.numel() != 4:
            raise ValueError(
                f"eigengrasp origin must be 4 GraspIt DOFs [spread, f1, f2, f3], got {o.numel()}"
            )
        # Origin must be legal (GraspIt's checkOrigin clamps it to the DOF range too).
        dof_lo, dof_hi = self._dof_limits(lo, hi)
        o = torch.minimum(torch.maximum(o, dof_lo), dof_hi)
        P = torch.linalg.solve(E @ E.T, E)  # (2, 4) GraspIt's projection (E E^T)^-1 E
        # Strict amplitude box: for every DOF d touched by eigengrasp e, o_d + a*E_ed within limits.
        a_lo, a_hi = [], []
        for e in range(2):
            m = E[e] != 0
            bounds = torch.stack([(dof_lo[m] - o[m]) / E[e, m], (dof_hi[m] - o[m]) / E[e, m]])
            a_lo.append(bounds.min(0).values.max())
            a_hi.append(bounds.max(0).values.min())
        kw = dict(dtype=dtype, device=device)
        self.E = E.to(**kw)
        self.P = P.to(**kw)
        self.origin = o.to(**kw)
        self.lower = torch.stack(a_lo).to(**kw)
        self.upper = torch.stack(a_hi).to(**kw)
        self.jump = (jump_fraction * (self.upper - self.lower)).to(**kw)
        self.joint_lower = lo.to(**kw)
        self.joint_upper = hi.to(**kw)

    def _dof_limits(self, lo: Tensor, hi: Tensor) -> tuple[Tensor, Tensor]:
        # A finger DOF is legal when both its proximal joint and the geared distal joint are.
        r = self.ratio
        f_hi = torch.minimum(hi[1:4], hi[4:7] / r) if r > 0 else hi[1:4]
        f_lo = torch.maximum(lo[1:4], lo[4:7] / r) if r > 0 else lo[1:4]
        return torch.cat([lo[:1], f_lo]), torch.cat([hi[:1], f_hi])

    def to_dof(self, a: Tensor) -> Tensor:
        """Amplitudes (..., 2) -> GraspIt DOFs (..., 4) = origin + a @ E."""
        return self.origin.to(a) + a @ self.E.to(a)

    def from_dof(self, dof: Tensor) -> Tensor:
        """GraspIt DOFs (..., 4) -> amplitudes (..., 2) = (dof - origin) @ P^T."""
        return (dof - self.origin.to(dof)) @ self.P.to(dof).T

    def to_q(self, a: Tensor) -> Tensor:
        """Amplitudes (..., 2) -> q (..., 7) rad, clamped to the joint limits (a no-op inside the box)."""
        q = dof_to_q(self.to_dof(a), self.ratio)
        return torch.minimum(torch.maximum(q, self.joint_lower.to(q)), self.joint_upper.to(q))

    def from_q(self, q: Tensor) -> Tensor:
        """q (..., 7) -> amplitudes (..., 2) (projection of spread and proximal joints), clamped to the box."""
        return self.clamp(self.from_dof(q_to_dof(q)))

    def clamp(self, a: Tensor) -> Tensor:
        return torch.minimum(torch.maximum(a, self.lower.to(a)), self.upper.to(a))


class JointPosture:
    """The 7 joints themselves (B, 7) as posture search variables ("full" search)."""

    names = ("spread", "prox1", "prox2", "prox3", "dist1", "dist2", "dist3")

    def __init__(
        self,
        joint_lower=DEFAULT_JOINT_LOWER,
        joint_upper=DEFAULT_JOINT_UPPER,
        *,
        jump_fraction: float = 0.5,
        dtype=torch.float32,
        device=None,
    ):
        kw = dict(dtype=dtype, device=device)
        self.lower = torch.as_tensor(joint_lower, **kw).flatten().clone()
        self.upper = torch.as_tensor(joint_upper, **kw).flatten().clone()
        if self.lower.numel() != 7 or self.upper.numel() != 7:
            raise ValueError("joint limits must have 7 entries (q layout of docs/conventions.md)")
        self.dim = 7
        self.jump = jump_fraction * (self.upper - self.lower)
        self.joint_lower, self.joint_upper = self.lower, self.upper

    def to_q(self, x: Tensor) -> Tensor:
        return self.clamp(x)

    def from_q(self, q: Tensor) -> Tensor:
        return self.clamp(q)

    def clamp(self, x: Tensor) -> Tensor:
        return torch.minimum(torch.maximum(x, self.lower.to(x)), self.upper.to(x))


def make_posture(
    search: str,
    joint_lower=DEFAULT_JOINT_LOWER,
    joint_upper=DEFAULT_JOINT_UPPER,
    *,
    eigengrasp_jump_fraction: float = 0.25,
    joint_jump_fraction: float = 0.5,
    dtype=torch.float32,
    device=None,
) -> EigengraspPosture | JointPosture:
    """`search` = "eigengrasp" (2 amplitudes) or "full" (7 joints) -> the posture variable map."""
    if search == "eigengrasp":
        return EigengraspPosture(
            joint_lower, joint_upper, jump_fraction=eigengrasp_jump_fraction, dtype=dtype, device=device
        )
    if search == "full":
        return JointPosture(
            joint_lower, joint_upper, jump_fraction=joint_jump_fraction, dtype=dtype, device=device
        )
    raise ValueError(f"unknown posture search {search!r}: use 'eigengrasp' or 'full' (baseline.search)")
