"""GraspIt-style annealing planner: formulas, eigengrasps, keeper, energies, runs (stand-in hand/object)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from fingan.geometry import axis_angle_to_matrix, pose_matrix, random_rotations, rotation_angle
from fingan.schemas import group_config
from fingan.baseline import annealing as A
from fingan.baseline import energies as En
from fingan.baseline.eigengrasps import (
    DISTAL_RATIO,
    ORIGIN_DOF,
    EigengraspPosture,
    JointPosture,
    make_posture,
)
from fingan.baseline.planning import initial_states, plan_grasps


# --------------------------------------------------------------------------- stand-ins


class SphereSDF:
    def __init__(self, center, radius):
        self.c = torch.as_tensor(center, dtype=torch.float32)
        self.r = float(radius)

    def query(self, points):
        v = points - self.c.to(points)
        n = v.norm(dim=-1)
        return n - self.r, v / n[..., None].clamp_min(1e-12)


class SphereObject:
    """Analytic sphere exposing the GraspObject contract used by the planner."""

    def __init__(self, center=(0.0, 0.0, 0.0), radius=0.04):
        self.center_of_mass = np.asarray(center, dtype=np.float64)
        self.max_radius = float(radius)
        self.sdf = SphereSDF(center, radius)


class FakeHand:
    """A few virtual contacts: 4 on the palm plane (normal +z) and 2 per finger on 3 planar fingers.

    Finger i sits at 5 cm from the palm axis at azimuth phi_i (fingers 1, 2 spread apart by q[0],
    finger 3 at -y) and curls inwards with its proximal joint q[1+i] and distal joint q[4+i].
    """

    joint_lower = torch.tensor([0.0, 0, 0, 0, 0, 0, 0])
    joint_upper = torch.tensor([math.pi, 2.44, 2.44, 2.44, 0.84, 0.84, 0.84])

    def clamp_joints(self, q):
        return torch.minimum(torch.maximum(q, self.joint_lower.to(q)), self.joint_upper.to(q))

    def approach_direction(self, pose):
        return pose[:, :3, 2]

    def palm_center(self, pose):
        return pose[:, :3, 3] + 0.0795 * pose[:, :3, 2]

    def local_contacts(self, q):
        B = q.shape[0]
        z = torch.tensor([0.0, 0.0, 1.0], dtype=q.dtype).expand(B, 3)
        palm = torch.tensor(
            [[0.02, 0.02, 0.0795], [-0.02, 0.02, 0.0795], [0.02, -0.02, 0.0795], [-0.02, -0.02, 0.0795]],
            dtype=q.dtype,
        ).expand(B, 4, 3)
        pts, nrm = [palm], [z[:, None].expand(B, 4, 3)]
        phis = [math.pi / 2 - q[:, 0] / 2, math.pi / 2 + q[:, 0] / 2, torch.full_like(q[:, 0], -math.pi / 2)]
        for i, phi in enumerate(phis):
            u = torch.stack([torch.cos(phi), torch.sin(phi), torch.zeros_like(phi)], -1)
            base = 0.05 * u + 0.0754 * z
            th, th2 = q[:, 1 + i, None], q[:, 1 + i, None] + q[:, 4 + i, None]
            d1 = torch.cos(th) * z - torch.sin(th) * u
            n1 = -torch.cos(th) * u - torch.sin(th) * z
            d2 = torch.cos(th2) * z - torch.sin(th2) * u
            n2 = -torch.cos(th2) * u - torch.sin(th2) * z
            pts += [(base + 0.035 * d1)[:, None], (base + 0.07 * d1 + 0.025 * d2)[:, None]]
            nrm += [n1[:, None], n2[:, None]]
        return torch.cat(pts, 1), torch.cat(nrm, 1)

    def virtual_contacts(self, pose, q):
        p, n = self.local_contacts(q)
        R, t = pose[:, :3, :3], pose[:, :3, 3]
        return p @ R.transpose(1, 2) + t[:, None], n @ R.transpose(1, 2)


def tiny_cfg(**over):
    cfg = group_config("baseline", "annealing")
    base = {"steps": 30000 + 16 * 61, "n_chains": 16, "keep_best": 40}
    base.update(over)
    for k, v in base.items():
        OmegaConf.update(cfg, k, v)
    return cfg


# --------------------------------------------------------------------------- formulas


@pytest.mark.parametrize("k", [0, 1, 100, 30000, 45000, 75000])
def test_temperature_matches_ingber_schedule(k):
    assert A.temperature(k) == pytest.approx(1e6 * math.exp(-7 * k ** (1 / 8)), rel=1e-12)
    assert A.temperature(k, 2.0, 3.0, 4) == pytest.approx(2.0 * math.exp(-3.0 * k**0.25), rel=1e-12)
    kt = torch.tensor([float(k)])
    assert float(A.temperature(kt)) == pytest.approx(A.temperature(k), rel=1e-12)


def test_temperature_at_k0_and_monotone():
    assert A.temperature(30000) == pytest.approx(9.3615e-6, rel=1e-4)
    ks = torch.arange(30000, 75001, 500, dtype=torch.float64)
    T = A.temperature(ks)
    assert torch.all(T[1:] < T[:-1])


def test_acceptance_probability_formula():
    e_old = torch.tensor([10.0, 10.0, 10.0, 10.0, -0.5])
    e_new = torch.tensor([5.0, 10.0, 12.0, 30.0, 0.5])
    T = 9.36e-6
    p = A.acceptance_probability(e_old, e_new, T)
    assert p[0] == 1.0 and p[1] == 1.0  # better / equal
    assert float(p[2]) == pytest.approx(math.exp(1e-6 * (10 - 12) / T), rel=1e-12)
    assert float(p[3]) == pytest.approx(math.exp(1e-6 * (10 - 30) / T), rel=1e-12)
    assert float(p[4]) == pytest.approx(math.exp(1e-6 * (-1.0) / T), rel=1e-12)
    assert float(
        A.acceptance_probability(torch.tensor([0.0]), torch.tensor([1.0]), 2.0, err_adj=1.0)
    ) == pytest.approx(math.exp(-0.5))


def test_ingber_step_formula_and_bounds():
    u = torch.tensor([0.0, 0.1, 0.25, 0.5, 0.6, 0.9, 1.0], dtype=torch.float64)
    for T in (1e6, 1.0, 9.36e-6, 4.3e-13):
        y = A.ingber_step(u, T)
        ref = [math.copysign(1, x - 0.5) * T * ((1 + 1 / T) ** abs(2 * x - 1) - 1) for x in u.tolist()]
        assert torch.allclose(y, torch.tensor(ref, dtype=torch.float64), rtol=1e-9, atol=1e-15)
        assert y[0] == -1.0 and y[-1] == pytest.approx(1.0) and y[3] == 0.0
    g = torch.Generator().manual_seed(0)
    uu = torch.rand(200000, generator=g, dtype=torch.float64)
    means = []
    for T in (1e6, 1e-2, 9.36e-6, 4.3e-7, 4.3e-13):
        y = A.ingber_step(uu, T)
        assert float(y.abs().max()) <= 1.0
        assert float(y.mean()) == pytest.approx(0.0, abs=5e-3)  # symmetric
        m = float(y.abs().mean())
        assert m == pytest.approx(A.mean_abs_ingber_step(T), rel=2e-2)
        means.append(m)
    assert all(a > b for a, b in zip(means, means[1:]))  # steps shrink as T falls


def test_schedule_budget_counts_from_k0():
    n_it, ks = A.schedule_steps(75000, 30000, 64)
    assert n_it == 45000 // 64 - 1 and 64 * (n_it + 1) <= 45000
    assert ks[0] == 30000 and float(ks[-1]) < 75000 and float(ks[-1]) > 74900
    n_it2, ks2 = A.schedule_steps(75000, 30000, 64, count_from_k0=False, compress_schedule=False)
    assert n_it2 == 75000 // 64 - 1 and torch.equal(ks2, 30000 + torch.arange(n_it2, dtype=torch.float64))
    with pytest.raises(ValueError, match="too small"):
        A.schedule_steps(30010, 30000, 64)


# --------------------------------------------------------------------------- eigengrasps


def test_eigengrasp_origin_and_distal_coupling():
    eg = EigengraspPosture()
    q = eg.to_q(torch.zeros(1, 2, dtype=torch.float32))[0]
    assert torch.allclose(q[:4], torch.tensor(ORIGIN_DOF))
    assert torch.allclose(q[4:], DISTAL_RATIO * q[1:4])
    assert DISTAL_RATIO == pytest.approx(0.344, abs=5e-4)
    # unit eigenvectors: spread moves only q0; flexion moves the 3 fingers by 1/sqrt(3) each
    dq = eg.to_q(torch.tensor([[0.3, 0.0]])) - eg.to_q(torch.zeros(1, 2))
    assert torch.allclose(dq, torch.tensor([[0.3, 0, 0, 0, 0, 0, 0]]), atol=1e-6)
    dq = eg.to_q(torch.tensor([[0.0, 0.3]])) - eg.to_q(torch.zeros(1, 2))
    f = 0.3 / math.sqrt(3)
    assert torch.allclose(
        dq, torch.tensor([[0, f, f, f, DISTAL_RATIO * f, DISTAL_RATIO * f, DISTAL_RATIO * f]]), atol=1e-6
    )


def test_eigengrasp_round_trip_and_limits():
    eg = EigengraspPosture(dtype=torch.float64)
    g = torch.Generator().manual_seed(1)
    a = eg.lower + torch.rand(500, 2, generator=g, dtype=torch.float64) * (eg.upper - eg.lower)
    q = eg.to_q(a)
    assert torch.allclose(eg.from_q(q), a, atol=1e-10)
    assert torch.all(q >= eg.joint_lower - 1e-12) and torch.all(q <= eg.joint_upper + 1e-12)
    # the box is tight: at each amplitude bound some joint sits on its limit
    for a_edge in (
        torch.stack([eg.lower[0], torch.tensor(0.0, dtype=torch.float64)]),
        torch.stack([eg.upper[0], torch.tensor(0.0, dtype=torch.float64)]),
        torch.stack([torch.tensor(0.0, dtype=torch.float64), eg.lower[1]]),
        torch.stack([torch.tensor(0.0, dtype=torch.float64), eg.upper[1]]),
    ):
        qe = eg.to_q(a_edge[None])[0]
        assert bool(((qe - eg.joint_lower).abs() < 1e-9).any() or ((qe - eg.joint_upper).abs() < 1e-9).any())
    assert float(eg.upper[1]) == pytest.approx((2.44 - 0.79) * math.sqrt(3))
    assert float(eg.lower[1]) == pytest.approx(-0.79 * math.sqrt(3))
    # q -> a is a projection: outside the subspace, q -> a -> q -> a is stable
    q_any = eg.joint_lower + torch.rand(50, 7, generator=g, dtype=torch.float64) * (
        eg.joint_upper - eg.joint_lower
    )
    a1 = eg.from_q(q_any)
    assert torch.allclose(eg.from_q(eg.to_q(a1)), a1, atol=1e-10)
    # out-of-box amplitudes are clamped into the box (and so into the joint limits)
    assert torch.allclose(
        eg.clamp(torch.tensor([[9.0, -9.0]], dtype=torch.float64)),
        torch.stack([eg.upper[0], eg.lower[1]])[None],
    )


def test_joint_posture_and_factory():
    jp = make_posture("full")
    assert isinstance(jp, JointPosture) and jp.dim == 7
    assert torch.allclose(jp.jump, 0.5 * (jp.upper - jp.lower))
    assert torch.equal(jp.to_q(torch.full((2, 7), 5.0)), jp.upper.expand(2, 7))
    assert isinstance(make_posture("eigengrasp"), EigengraspPosture)
    with pytest.raises(ValueError, match="eigengrasp"):
        make_posture("pca")


# --------------------------------------------------------------------------- neighbour


def test_neighbour_rotation_composes_and_stays_in_bounds():
    eg = EigengraspPosture()
    space = A.SearchSpace(eg, translation_jump=0.1, rotation_jump=0.5, half_width=0.05)
    g = torch.Generator().manual_seed(3)
    B = 256
    s = A.SearchState(torch.zeros(B, 3), random_rotations(B, generator=g), torch.zeros(B, 2))
    for T in (1.0, 1e-5):
        n = space.neighbour(s, T, g)
        RtR = n.rotation.transpose(1, 2) @ n.rotation
        assert torch.allclose(RtR, torch.eye(3).expand(B, 3, 3), atol=1e-5)
        assert torch.allclose(torch.linalg.det(n.rotation), torch.ones(B), atol=1e-5)
        assert float(n.translation.abs().max()) <= 0.05 + 1e-7
        assert torch.all(n.posture >= eg.lower - 1e-7) and torch.all(n.posture <= eg.upper + 1e-7)
        # the rotation increment is at most sqrt(3) * jump (each component |y| <= 1)
        ang = rotation_angle(n.rotation @ s.rotation.transpose(1, 2))
        assert float(ang.max()) <= math.sqrt(3) * 0.5 + 1e-4
    # exp(delta) R: the increment is applied on the left (object frame)
    space0 = A.SearchSpace(eg, translation_jump=0.0, rotation_jump=0.3)
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    n = space0.neighbour(s, 1e-3, g1)
    A.ingber_step(torch.rand(B, 3, generator=g2, dtype=torch.float64), 1e-3)  # translation draw
    delta = A.ingber_step(torch.rand(B, 3, generator=g2, dtype=torch.float64), 1e-3).float() * 0.3
    assert torch.allclose(n.rotation, axis_angle_to_matrix(delta) @ s.rotation, atol=1e-5)


def test_neighbour_step_size_shrinks_with_temperature():
    space = A.SearchSpace(JointPosture(), translation_jump=0.1, rotation_jump=0.5, half_width=10.0)
    g = torch.Generator().manual_seed(4)
    B = 4000
    s = A.SearchState(torch.zeros(B, 3), torch.eye(3).expand(B, 3, 3).clone(), torch.full((B, 7), 0.4))
    prev = math.inf
    for k in (0, 30000, 75000):
        T = A.temperature(k)
        d = (space.neighbour(s, T, g).translation - s.translation).abs().mean().item() / 0.1
        assert d == pytest.approx(A.mean_abs_ingber_step(T), rel=0.1)
        assert d < prev
        prev = d


# --------------------------------------------------------------------------- keeper


def _states(n, g, spread_t=0.05):
    t = (torch.rand(n, 3, generator=g, dtype=torch.float64) * spread_t).float()
    R = random_rotations(n, generator=g)
    q = torch.zeros(n, 7)
    e = torch.rand(n, generator=g, dtype=torch.float64)
    return t, R, q, e


def _reference_add(kept, cand, capacity, thr):
    """Sequential reference of the insertion rule: kept = list of (t, R, q, e)."""
    t, R, q, e = cand
    if len(kept) >= capacity and e >= kept[-1][3]:
        return kept
    near = [
        A.similar_states(t[None], R[None], q[None], k[0][None], k[1][None], k[2][None], **thr)[0, 0].item()
        for k in kept
    ]
    if any(nr and k[3] <= e for nr, k in zip(near, kept)):
        return kept
    kept = [k for nr, k in zip(near, kept) if not nr] + [(t, R, q, e)]
    kept.sort(key=lambda k: float(k[3]))
    return kept[:capacity]


def test_keeper_matches_sequential_reference_one_at_a_time():
    thr = dict(translation=0.02, rotation=1.0, joints=0.2)
    keeper = A.BestUniqueKeeper(15, **thr)
    g = torch.Generator().manual_seed(6)
    t, R, q, e = _states(300, g)
    ref = []
    for i in range(300):
        keeper.add(
            t[i : i + 1],
            R[i : i + 1],
            q[i : i + 1],
            q[i : i + 1, :2],
            e[i : i + 1],
            torch.tensor([i]),
            torch.tensor([0]),
        )
        ref = _reference_add(ref, (t[i], R[i], q[i], e[i]), 15, thr)
    assert len(keeper) == len(ref) > 3
    assert torch.allclose(keeper.data["energy"], torch.stack([r[3] for r in ref]))
    assert torch.allclose(keeper.data["translation"], torch.stack([r[0] for r in ref]))


def test_keeper_batch_drops_duplicates_and_stays_unique():
    thr = dict(translation=0.02, rotation=1.0, joints=0.2)
    keeper = A.BestUniqueKeeper(50, **thr)
    g = torch.Generator().manual_seed(7)
    for _ in range(20):
        t, R, q, e = _states(32, g)
        keeper.add(t, R, q, q[:, :2], e, torch.zeros(32, dtype=torch.long), torch.arange(32))
    d = keeper.data
    S = A.similar_states(
        d["translation"], d["rotation"], d["q"], d["translation"], d["rotation"], d["q"], **thr
    )
    assert int(S.sum()) == len(keeper)  # only the diagonal
    assert torch.all(d["energy"][1:] >= d["energy"][:-1])
    # exact duplicates: only the best copy survives
    k2 = A.BestUniqueKeeper(10)
    t = torch.zeros(4, 3)
    R = torch.eye(3).expand(4, 3, 3)
    q = torch.zeros(4, 7)
    e = torch.tensor([3.0, 1.0, 2.0, 1.0], dtype=torch.float64)
    assert k2.add(t, R, q, q[:, :2], e, torch.zeros(4, dtype=torch.long), torch.arange(4)) == 1
    assert float(k2.data["energy"][0]) == 1.0 and int(k2.data["chain"][0]) == 1
    # a better near-duplicate replaces; a worse one is rejected; a distinct one is added
    one = lambda x, en: (
        torch.tensor([[x, 0.0, 0.0]]),
        torch.eye(3)[None],
        torch.zeros(1, 7),  # noqa: E731
        torch.zeros(1, 2),
        torch.tensor([en], dtype=torch.float64),
        torch.zeros(1, dtype=torch.long),
        torch.zeros(1, dtype=torch.long),
    )
    assert k2.add(*one(0.005, 0.5)) == 1 and len(k2) == 1 and float(k2.data["energy"][0]) == 0.5
    assert k2.add(*one(0.004, 0.9)) == 0 and len(k2) == 1
    assert k2.add(*one(0.5, 0.9)) == 1 and len(k2) == 2
    # rotations or joints far apart are not duplicates
    k3 = A.BestUniqueKeeper(10, translation=0.01, rotation=0.2, joints=0.2)
    Rz = axis_angle_to_matrix(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5]]))
    qq = torch.tensor([[0.0] * 7, [0.0] * 7])
    assert (
        k3.add(
            torch.zeros(2, 3),
            Rz,
            qq,
            qq[:, :2],
            torch.tensor([1.0, 2.0], dtype=torch.float64),
            torch.zeros(2, dtype=torch.long),
            torch.arange(2),
        )
        == 2
    )
    qq2 = torch.tensor([[0.0] * 7, [0.0, 0.3, 0, 0, 0, 0, 0]])
    k4 = A.BestUniqueKeeper(10, translation=0.01, rotation=0.2, joints=0.2)
    assert (
        k4.add(
            torch.zeros(2, 3),
            torch.eye(3).expand(2, 3, 3),
            qq2,
            qq2[:, :2],
            torch.tensor([1.0, 2.0], dtype=torch.float64),
            torch.zeros(2, dtype=torch.long),
            torch.arange(2),
        )
        == 2
    )


def test_keeper_capacity():
    k = A.BestUniqueKeeper(5, translation=1e-6)
    g = torch.Generator().manual_seed(8)
    t, R, q, e = _states(40, g)
    k.add(t, R, q, q[:, :2], e, torch.zeros(40, dtype=torch.long), torch.arange(40))
    assert len(k) == 5 and torch.allclose(k.data["energy"], torch.sort(e).values[:5])


# --------------------------------------------------------------------------- energies


def _contacts_on_sphere(obj, dirs, offset=0.0, normal_sign=-1.0):
    """Fake 'hand' whose virtual contacts sit on the sphere at directions dirs (V,3)."""
    dirs = torch.as_tensor(dirs, dtype=torch.float32)
    dirs = dirs / dirs.norm(dim=-1, keepdim=True)
    c = torch.as_tensor(obj.center_of_mass, dtype=torch.float32)

    class H:
        def virtual_contacts(self, pose, q):
            B = pose.shape[0]
            p = c + dirs * (obj.max_radius + offset)
            return p.expand(B, -1, -1), (normal_sign * dirs).expand(B, -1, -1)

    return H()


def test_hand_contacts_energy_analytic():
    obj = SphereObject((0.01, 0.0, 0.0), 0.04)
    pose = torch.eye(4)[None]
    q = torch.zeros(1, 7)
    dirs = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, -1, 0]]
    out = En.hand_contacts_energy(_contacts_on_sphere(obj, dirs), obj, pose, q)
    assert float(out["total"]) == pytest.approx(0.0, abs=1e-3) and bool(out["legal"])
    out = En.hand_contacts_energy(_contacts_on_sphere(obj, dirs, offset=0.010), obj, pose, q)
    assert float(out["total"]) == pytest.approx(10.0, abs=1e-3)
    assert float(out["distance_mm"]) == pytest.approx(10.0, abs=1e-3)
    out = En.hand_contacts_energy(_contacts_on_sphere(obj, dirs, offset=0.010, normal_sign=1.0), obj, pose, q)
    assert float(out["total"]) == pytest.approx(10.0 + 100.0, abs=1e-3)  # normals away: 50 * (1 - (-1))
    # a contact 5 mm inside (beyond the 2 mm tolerance) is a collision
    out = En.hand_contacts_energy(_contacts_on_sphere(obj, dirs, offset=-0.005), obj, pose, q)
    assert not bool(out["legal"]) and float(out["penetration_mm"]) == pytest.approx(3.0, abs=1e-3)
    assert float(out["total"]) == pytest.approx(5.0 + 1000.0 + 30.0, abs=1e-2)


def test_potential_scaling_matches_graspit():
    d = torch.tensor([0.0, 25.0, 50.0, 50.1, 10.0, 10.0])
    c = torch.tensor([1.0, 1.0, 1.0, 1.0, 0.69, 0.71])
    sf = En.potential_scaling(d, c)
    assert torch.allclose(sf, torch.tensor([2.0, 1.0, 0.0, 0.0, 0.0, math.cos(math.pi * 0.2) + 1]), atol=1e-6)


def test_hull_epsilon_analytic():
    octa = np.concatenate([np.eye(3), -np.eye(3)])
    assert En.hull_epsilon(octa) == pytest.approx(1 / math.sqrt(3))
    assert En.hull_epsilon(octa + np.array([2.0, 0, 0])) == -1.0  # origin outside
    assert En.hull_epsilon(np.array([[1.0, 0, 0], [0, 1, 0], [-1, -1, 0], [0.5, 0.5, 0]])) == -1.0  # flat
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    assert En.hull_epsilon(cube * 0.5) == pytest.approx(0.5)
    w = torch.tensor(np.stack([octa, octa * 2.0, octa + 3.0]))
    valid = torch.ones(3, 6, dtype=torch.bool)
    valid[1, 3:] = False  # only the positive half: origin on the boundary -> not FC
    eps = En.hull_epsilon_batch(w, valid)
    assert eps[0] == pytest.approx(1 / math.sqrt(3)) and eps[1] == -1.0 and eps[2] == -1.0


def test_friction_cone_wrenches():
    p = torch.tensor([[[0.04, 0.0, 0.0]]], dtype=torch.float64)
    n = torch.tensor([[[-1.0, 0.0, 0.0]]], dtype=torch.float64)
    f = En.friction_cone_wrenches(p, n, friction=0.5, cone_edges=8)
    assert f.shape == (1, 8, 3)
    assert torch.allclose(f[0, :, 0], torch.full((8,), -1.0, dtype=torch.float64))
    assert torch.allclose(f[0, :, 1:].norm(dim=-1), torch.full((8,), 0.5, dtype=torch.float64))
    w = En.friction_cone_wrenches(
        p,
        n,
        friction=0.5,
        cone_edges=8,
        center=(0, 0, 0),
        torque_radius=0.04,
        wrench_space="full",
        scale=torch.tensor([[2.0]], dtype=torch.float64),
    )
    tau = torch.cross(p[0, 0].expand(8, 3), w[0, :, :3], dim=-1) / 0.04
    assert torch.allclose(w[0, :, 3:], tau) and torch.allclose(
        w[0, :, 0], torch.full((8,), -2.0, dtype=torch.float64)
    )


def test_potential_quality_energy_cases():
    obj = SphereObject((0.0, 0.0, 0.0), 0.04)
    pose = torch.eye(4)[None]
    q = torch.zeros(1, 7)
    tri = [[math.cos(a), math.sin(a), 0.0] for a in (0, 2 * math.pi / 3, 4 * math.pi / 3)]
    out = En.potential_quality_energy(_contacts_on_sphere(obj, tri), obj, pose, q)
    assert float(out["epsilon"]) > 0 and float(out["total"]) == pytest.approx(-float(out["epsilon"]))
    assert int(out["n_active"]) == 3
    # farther contacts have smaller scaled wrenches -> smaller epsilon
    out_far = En.potential_quality_energy(_contacts_on_sphere(obj, tri, offset=0.02), obj, pose, q)
    assert 0 < float(out_far["epsilon"]) < float(out["epsilon"])
    # the full 6-D space: three equatorial frictional contacts are force-closure too
    out6 = En.potential_quality_energy(_contacts_on_sphere(obj, tri), obj, pose, q, wrench_space="full")
    assert float(out6["epsilon"]) > 0
    # all contacts on one side: not force closure -> energy 1 (GraspIt's -gq with gq = -1)
    side = [[1, 0.1, 0], [1, -0.1, 0], [1, 0, 0.1], [1, 0, -0.1]]
    assert float(En.potential_quality_energy(_contacts_on_sphere(obj, side), obj, pose, q)["total"]) == 1.0
    # too far (> 50 mm) or misaligned normals: no active contact
    out = En.potential_quality_energy(_contacts_on_sphere(obj, tri, offset=0.06), obj, pose, q)
    assert int(out["n_active"]) == 0 and float(out["total"]) == 1.0
    out = En.potential_quality_energy(_contacts_on_sphere(obj, tri, normal_sign=1.0), obj, pose, q)
    assert int(out["n_active"]) == 0 and float(out["total"]) == 1.0


def test_potential_quality_grasp_backend_scores_with_the_grasp_quality(monkeypatch):
    calls = {}

    def fake_batch(points, normals, *, mask, friction, torque_radius, center, cone_edges, n_jobs, volume):
        calls["shape"] = tuple(points.shape), int(mask.sum()), friction, torque_radius
        return torch.full((points.shape[0],), 0.123), None

    monkeypatch.setattr(En, "epsilon_quality_batch", fake_batch)
    obj = SphereObject((0.0, 0.0, 0.0), 0.05)
    tri = [[math.cos(a), math.sin(a), 0.0] for a in (0, 2 * math.pi / 3, 4 * math.pi / 3)]
    out = En.potential_quality_energy(
        _contacts_on_sphere(obj, tri),
        obj,
        torch.eye(4)[None],
        torch.zeros(1, 7),
        backend="grasp",
        friction=0.7,
    )
    assert calls["shape"] == ((1, 3, 3), 3, 0.7, 0.05)
    assert float(out["total"]) == pytest.approx(-0.123)


# --------------------------------------------------------------------------- runs


def _quadratic_problem(B):
    target = torch.tensor([0.03, -0.02, 0.01])
    calls = []

    def energy(pose, q):
        calls.append(pose.shape[0])
        e = 1000.0 * (pose[:, :3, 3] - target).norm(dim=-1) + 10.0 * (q[:, 0] - 1.0).abs()
        return {"total": e, "dist": e}

    space = A.SearchSpace(EigengraspPosture(), translation_jump=0.1, rotation_jump=0.3, half_width=0.2)
    g = torch.Generator().manual_seed(0)
    init = A.SearchState(
        (torch.rand(B, 3, generator=g) - 0.5) * 0.2, random_rotations(B, generator=g), torch.zeros(B, 2)
    )
    return energy, space, init, calls


def test_anneal_improves_batches_and_is_deterministic():
    energy, space, init, calls = _quadratic_problem(16)
    res = A.anneal(energy, init, space, steps_total=30000 + 16 * 151, seed=3)
    assert res.n_iterations == 150 and res.n_evaluations == 16 * 151 == sum(calls)
    assert len(calls) == 151 and set(calls) == {16}  # one batched call per iteration
    e0 = float(res.history_mean[0])
    assert float(res.kept["energy"][0]) < 0.2 * e0
    assert torch.all(res.history_best[1:] <= res.history_best[:-1])
    assert float(res.history_best[-1]) == pytest.approx(float(res.kept["energy"][0]))
    energy2, space2, init2, _ = _quadratic_problem(16)
    res2 = A.anneal(energy2, init2, space2, steps_total=30000 + 16 * 151, seed=3)
    assert torch.equal(res.kept["energy"], res2.kept["energy"])
    assert torch.equal(res.kept["translation"], res2.kept["translation"])
    res3 = A.anneal(energy2, init2, space2, steps_total=30000 + 16 * 151, seed=4)
    assert not torch.equal(res.kept["translation"][:5], res3.kept["translation"][:5])


def test_anneal_never_accepts_illegal_from_legal():
    energy, space, init, _ = _quadratic_problem(8)

    def with_wall(pose, q):
        out = energy(pose, q)
        out["legal"] = pose[:, 0, 3] < 0.05  # x >= 5 cm is "inside an obstacle"
        out["total"] = out["total"] + 1000.0 * (~out["legal"])
        return out

    init.translation[:, 0] = -0.05
    res = A.anneal(with_wall, init, space, steps_total=30000 + 8 * 101, seed=0)
    assert torch.all(res.final.translation[:, 0] < 0.05)
    assert torch.all(res.kept["translation"][:, 0] < 0.05)


def test_initial_states_face_the_object():
    hand, obj = FakeHand(), SphereObject((0.1, -0.05, 0.2), 0.04)
    eg = EigengraspPosture()
    s = initial_states(hand, obj, eg, 32, generator=torch.Generator().manual_seed(0), standoff=0.05)
    pose = s.pose()
    a = hand.approach_direction(pose)
    to_c = torch.tensor(obj.center_of_mass, dtype=torch.float32) - hand.palm_center(pose)
    assert torch.allclose(to_c.norm(dim=-1), torch.full((32,), 0.09), atol=1e-5)
    assert torch.allclose((a * to_c).sum(-1) / to_c.norm(dim=-1), torch.ones(32), atol=1e-5)
    assert torch.allclose(s.posture, torch.zeros(32, 2), atol=1e-6)  # eigengrasp origin
    q0 = torch.tensor([0.5, 1.0, 1.0, 1.0] + [DISTAL_RATIO] * 3)
    s2 = initial_states(
        hand, obj, eg, 4, generator=torch.Generator().manual_seed(0), initial_q=q0, initial_pose=torch.eye(4)
    )
    assert torch.allclose(eg.to_q(s2.posture), q0.expand(4, 7), atol=1e-5)
    assert torch.allclose(s2.translation, torch.zeros(4, 3))


def test_plan_grasps_hand_contacts_on_sphere():
    hand, obj = FakeHand(), SphereObject((0.0, 0.0, 0.0), 0.04)
    cfg = tiny_cfg(energy="hand_contacts")
    res = plan_grasps(hand, obj, cfg, seed=0)
    assert 0 < len(res) <= 40 and res.poses.shape == (len(res), 4, 4) and res.q.shape == (len(res), 7)
    assert torch.all(res.energies[1:] >= res.energies[:-1])
    init_mean = float(res.info["history_mean"][0])
    assert float(res.energies[0]) < 0.5 * init_mean
    assert torch.allclose(res.terms["total"].double(), res.energies, rtol=1e-4, atol=1e-3)
    R = res.poses[:, :3, :3]
    assert torch.allclose(R.transpose(1, 2) @ R, torch.eye(3).expand_as(R), atol=1e-4)
    assert torch.all(res.q >= FakeHand.joint_lower - 1e-6) and torch.all(res.q <= FakeHand.joint_upper + 1e-6)
    assert bool(res.terms["legal"].all())
    assert res.n_evaluations == 16 * 61 and res.history.shape == (61,)
    again = plan_grasps(hand, obj, cfg, seed=0)
    assert torch.equal(again.poses, res.poses) and torch.equal(again.energies, res.energies)
    other = plan_grasps(hand, obj, cfg, seed=1)
    assert not torch.equal(other.poses[: min(len(other), len(res))], res.poses[: min(len(other), len(res))])


def test_plan_grasps_potential_quality_full_search_and_seeded_preshape():
    hand, obj = FakeHand(), SphereObject((0.0, 0.0, 0.0), 0.04)
    cfg = tiny_cfg(energy="potential_quality", search="full", **{"init.standoff": 0.0})
    q0 = torch.tensor([0.0, 0.6, 0.6, 0.6, 0.2, 0.2, 0.2])
    res = plan_grasps(hand, obj, cfg, seed=2, initial_q=q0)
    assert res.search == "full" and res.posture.shape[1] == 7
    assert set(res.terms) >= {"total", "epsilon", "n_active", "legal", "penetration_mm"}
    assert float(res.energies[0]) <= float(res.info["history_mean"][0])


def test_config_composes_with_hydra():
    from fingan.runtime import compose

    cfg = compose("baseline/annealing")
    node = cfg.baseline if "baseline" in cfg else cfg
    assert node.t0 == 1.0e6 and node.k0 == 30000 and node.steps == 75000 and node.dim == 8
    assert node.yc == 7.0 and node.hc == 7.0 and node.keep_best == 360
    assert node.energy in ("potential_quality", "hand_contacts") and node.search in ("eigengrasp", "full")


def test_anneal_records_graspit_temperatures_and_neighbour_t0():
    energy, space, init, _ = _quadratic_problem(8)
    res = A.anneal(energy, init, space, steps_total=30000 + 8 * 21, seed=0)
    ks = res.steps
    assert ks[0] == 30000 and torch.allclose(
        ks[1:] - ks[:-1], torch.full((19,), 8 * 21 / 20, dtype=torch.float64)
    )
    assert torch.allclose(res.temperatures[:, 0], A.temperature(ks), rtol=1e-12)  # GraspIt: same T0
    assert torch.allclose(res.temperatures[:, 1], A.temperature(ks), rtol=1e-12)
    res1 = A.anneal(
        energy, init, space, steps_total=30000 + 8 * 21, seed=0, neighbour_t0=1.0, compress_schedule=False
    )
    assert torch.equal(res1.steps, 30000 + torch.arange(20, dtype=torch.float64))
    assert torch.allclose(res1.temperatures[:, 0], torch.exp(-7 * res1.steps**0.125), rtol=1e-12)
    assert torch.allclose(res1.temperatures[:, 1], 1e6 * torch.exp(-7 * res1.steps**0.125), rtol=1e-12)
    with pytest.raises(ValueError, match="n_chains"):
        A.anneal(energy, init, space, n_chains=5)


def test_initial_pose_distribution_callable():
    hand, obj = FakeHand(), SphereObject((0.0, 0.0, 0.0), 0.04)

    def sample(n, gen):
        t = torch.zeros(n, 3)
        t[:, 2] = -0.2 - 0.01 * torch.rand(n, generator=gen)
        return pose_matrix(t, torch.eye(3).expand(n, 3, 3))

    s = initial_states(
        hand, obj, EigengraspPosture(), 6, generator=torch.Generator().manual_seed(0), initial_pose=sample
    )
    assert torch.all(s.translation[:, 2] <= -0.2) and torch.allclose(s.rotation, torch.eye(3).expand(6, 3, 3))
    with pytest.raises(ValueError, match="initial_q"):
        initial_states(
            hand, obj, EigengraspPosture(), 6, generator=torch.Generator(), initial_q=torch.zeros(5, 7)
        )


def test_potential_quality_with_the_grasp_modules_epsilon():
    from fingan.grasp import quality

    obj = SphereObject((0.0, 0.0, 0.0), 0.04)
    tri = [[math.cos(a), math.sin(a), 0.0] for a in (0, 2 * math.pi / 3, 4 * math.pi / 3)]
    hand = _contacts_on_sphere(obj, tri)
    out = En.potential_quality_energy(hand, obj, torch.eye(4)[None], torch.zeros(1, 7), backend="grasp")
    pts, _ = hand.virtual_contacts(torch.eye(4)[None], None)
    ref = quality.epsilon_quality(
        pts[0].double().numpy(),
        pts[0].double().numpy() / 0.04,
        friction=1.0,
        torque_radius=0.04,
        center=(0.0, 0.0, 0.0),
    )
    assert ref > 0 and float(out["epsilon"]) == pytest.approx(ref, rel=1e-4)
    side = [[1, 0.1, 0], [1, -0.1, 0], [1, 0, 0.1], [1, 0, -0.1]]
    out = En.potential_quality_energy(
        _contacts_on_sphere(obj, side), obj, torch.eye(4)[None], torch.zeros(1, 7), backend="grasp"
    )
    assert float(out["total"]) == 1.0


def test_collision_uses_surface_points_and_subsets():
    obj = SphereObject((0.0, 0.0, 0.0), 0.04)

    class SurfHand(FakeHand):
        def surface_points(self, pose, q):
            B = pose.shape[0]
            pts = torch.zeros(B, 100, 3)
            pts[:, :, 0] = 0.2  # far outside...
            pts[:, 37, 0] = 0.03  # ...except one sample 10 mm inside
            return pts, torch.zeros_like(pts)

    pose, q = torch.eye(4)[None], torch.zeros(1, 7)
    full = En.collision_terms(SurfHand(), obj, pose, q)
    assert not bool(full["legal"]) and float(full["penetration_mm"]) == pytest.approx(8.0, abs=1e-3)
    assert float(full["penalty"]) == pytest.approx(1000.0 + 80.0, abs=1e-2)
    sub = En._spread_subset(100, 10)
    assert len(sub) == 10 and int(sub[0]) == 0 and int(sub[-1]) == 99 and 37 not in sub.tolist()
    coarse = En.collision_terms(SurfHand(), obj, pose, q, max_points=10)
    assert bool(coarse["legal"])  # the documented price of subsampling
    assert bool(En.collision_terms(SurfHand(), obj, pose, q, points="none")["legal"])
    # a hand without surface samples falls back to its virtual contacts
    assert bool(
        En.collision_terms(
            FakeHand(), obj, pose_matrix(torch.tensor([[0.0, 0.0, 0.5]]), torch.eye(3)[None]), q
        )["legal"]
    )
