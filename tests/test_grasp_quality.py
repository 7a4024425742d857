"""Wrench-space quality (Ferrari–Canny L1 epsilon, hull volume) and the legacy Multi-FinGAN metric.

The fast epsilon (qhull facets) is checked against an independent brute-force reference that
never calls qhull: every 6-subset of wrenches that spans a hyperplane with all wrenches on one
side is a facet hyperplane, and epsilon is the smallest origin distance over them.
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
import pytest
import torch
from scipy.optimize import minimize

from fingan.grasp.legacy import legacy_epsilon, legacy_epsilon_batch, min_norm_point
from fingan.grasp.quality import (
    EPSILON_TOL,
    contact_wrenches,
    epsilon_quality,
    epsilon_quality_batch,
    friction_cone_tangents,
    hull_quality,
    nearest_facet_epsilon,
    volume_quality,
    wrench_space_quality,
)

R = 0.05  # sphere radius (m)


# ----------------------------------------------------------------------------- references
def brute_force_epsilon(W: np.ndarray, tol: float = 1e-9) -> float:
    """Epsilon from all 6-subsets of the wrenches (K, 6); no qhull.  0 if not force-closure.

    Six affinely independent wrenches span the hyperplane a . w = 1 (a = W6^-1 1), or, when
    W6 is singular, a plane z . w = 0 through the origin (z its null vector): if that one
    supports the set the origin is on the boundary (0).  A plane with every wrench at a . w <= 1 is a
    facet with the origin inside at distance 1/|a|; one with every wrench at a . w >= 1
    separates the origin from the hull (not force-closure).
    """
    K = len(W)
    s_all = np.linalg.svd(W - W.mean(0), compute_uv=False)
    if K < 7 or s_all[-1] <= 1e-10 * s_all[0]:
        return 0.0
    best = np.inf
    combos = np.array(list(combinations(range(K), 6)))
    for chunk in np.array_split(combos, max(1, len(combos) // 20000)):
        M = W[chunk]  # (S, 6, 6)
        det = np.linalg.det(M)
        ok = np.abs(det) > 1e-10 * np.prod(np.linalg.norm(M, axis=2), axis=1)
        if (~ok).any():  # planes through the origin: supporting -> origin on the boundary
            z = np.linalg.svd(M[~ok])[2][:, -1, :]  # (S'', 6) null vectors
            zv = W @ z.T
            if ((zv <= tol).all(0) | (zv >= -tol).all(0)).any():
                return 0.0
        a = np.linalg.solve(M[ok], np.ones((int(ok.sum()), 6, 1)))[..., 0]  # (S', 6)
        vals = W @ a.T - 1.0  # (K, S')
        if (vals >= -tol).all(0).any():
            return 0.0  # a facet plane with the origin on its far side
        inner = (vals <= tol).all(0)
        if inner.any():
            best = min(best, float((1.0 / np.linalg.norm(a[inner], axis=1)).min()))
    return best if best > EPSILON_TOL else 0.0


def random_contacts(rng, C, *, cap_deg=None):
    """C contacts on a random ellipsoid (m) with outward normals; optionally within a polar cap."""
    axes = rng.uniform(0.03, 0.08, 3)
    if cap_deg is None:
        d = rng.normal(size=(C, 3))
    else:
        th = np.deg2rad(rng.uniform(0, cap_deg, C))
        ph = rng.uniform(0, 2 * np.pi, C)
        d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if cap_deg is None:
        p = d * axes
        n = p / axes**2
    else:  # on a sphere so the normal cap is exactly cap_deg wide
        p, n = d * axes[0], d
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    centre = rng.normal(scale=0.005, size=3)
    return p + centre, n, centre + rng.normal(scale=0.003, size=3), float(axes.max() * 1.1)


def equator(mu, k=3, phase=0.0, z=0.0):
    phi = phase + 2 * np.pi * np.arange(k) / k
    n = np.stack([np.cos(phi), np.sin(phi), np.zeros(k)], 1)
    return R * n + [0, 0, z], n


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


# ----------------------------------------------------------------------------- wrenches
def test_wrench_construction_matches_definition():
    p = np.array([[0.01, 0.02, 0.03]])
    n = np.array([[0.0, 0.0, 2.0]])  # un-normalised on purpose
    W = contact_wrenches(p, n, friction=0.5, torque_radius=0.1, center=(0.0, 0.01, 0.0), cone_edges=4)
    assert W.shape == (1, 4, 6)
    f, tau = W[0, :, :3], W[0, :, 3:]
    n_in = np.array([0, 0, -1.0])
    np.testing.assert_allclose(f @ n_in, 1.0)  # unit normal force along the INWARD normal
    np.testing.assert_allclose(np.linalg.norm(f - n_in, axis=1), 0.5)  # |tangential| = mu
    np.testing.assert_allclose(f.mean(0), n_in, atol=1e-15)  # edges evenly spread
    np.testing.assert_allclose(tau, np.cross(p[0] - [0, 0.01, 0], f) / 0.1)
    t1, t2 = friction_cone_tangents(n_in[None])
    np.testing.assert_allclose(np.cross(t1, t2)[0], n_in, atol=1e-15)


# ----------------------------------------------------------------------------- analytic cases
@pytest.mark.parametrize("mu", [0.3, 1.0, 3.0])
def test_antipodal_pair_is_zero_even_with_friction(mu):
    n = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    assert epsilon_quality(R * n, n, friction=mu, torque_radius=R) == 0.0
    # the hull itself is flat: no wrench has torque about the line joining the contacts
    W = contact_wrenches(R * n, n, friction=mu, torque_radius=R).reshape(-1, 6)
    np.testing.assert_allclose(W[:, 3], 0.0, atol=1e-15)
    assert hull_quality(W) == (0.0, 0.0)
    # even padded with a duplicated contact (3 rows, still 2 distinct contacts)
    n3 = np.array([[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]])
    assert wrench_space_quality(R * n3, n3, friction=mu, torque_radius=R) == (0.0, 0.0)


def test_three_equatorial_contacts_force_closure_and_monotone_in_friction():
    # Why force-closure: normal forces are radial (no torque) and three inward normals 120 deg
    # apart positively span the equatorial plane; friction along e_phi gives +-tau_z, friction
    # along +-z gives horizontal torques R (sin phi, -cos phi) whose 3x3 system with the force
    # balance sum f_z = 0 is invertible; so the cone sum is all of R^6.
    mus = [0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0]
    eps = []
    for mu in mus:
        p, n = equator(mu)
        eps.append(epsilon_quality(p, n, friction=mu, torque_radius=R))
    assert eps[0] > 0
    assert all(b > a + 1e-6 for a, b in zip(eps, eps[1:])), eps
    # and the fast value is the true facet distance (brute force with the same 8-edge cones)
    p, n = equator(0.5)
    W = contact_wrenches(p, n, friction=0.5, torque_radius=R).reshape(-1, 6)
    assert abs(brute_force_epsilon(W) - eps[mus.index(0.5)]) < 1e-6


def test_frictionless_contacts_on_a_sphere_are_zero():
    rng = np.random.default_rng(1)
    for C in (3, 6, 12):
        n = rng.normal(size=(C, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        assert wrench_space_quality(R * n, n, friction=0.0, torque_radius=R) == (0.0, 0.0)
        # with friction the same contacts can be force-closure, so the zero is not vacuous
    assert epsilon_quality(R * n, n, friction=0.5, torque_radius=R) > 0


def test_cones_in_one_open_half_space_give_zero():
    rng = np.random.default_rng(2)
    for _ in range(20):
        # normals within 30 deg of +z and mu <= 1 (45 deg cones): every force has f_z < 0
        p, n, c, rho = random_contacts(rng, int(rng.integers(3, 10)), cap_deg=30)
        mu = rng.uniform(0.2, 1.0)
        W = contact_wrenches(p, n, friction=mu, torque_radius=rho, center=c).reshape(-1, 6)
        assert (W[:, 2] < 0).all()
        assert epsilon_quality(p, n, friction=mu, torque_radius=rho, center=c) == 0.0
        e, v = wrench_space_quality(p, n, friction=mu, torque_radius=rho, center=c)
        assert e == 0.0 and v > 0  # GraspIt reports the hull volume even without force-closure


def test_fewer_than_three_contacts_fast_zero():
    for C in (0, 1, 2):
        p = np.zeros((C, 3))
        n = np.tile([0.0, 0, 1], (C, 1))
        assert epsilon_quality(p, n, torque_radius=R) == 0.0
        assert volume_quality(p, n, torque_radius=R) == 0.0


# ----------------------------------------------------------------------------- invariances
def test_invariant_to_rotation_about_centre_with_rotated_cone_frames():
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(10):
        p, n, c, rho = random_contacts(rng, 6)
        t1, _ = friction_cone_tangents(-n)
        e0, v0 = wrench_space_quality(p, n, friction=0.7, torque_radius=rho, center=c, tangents=t1)
        Rm = rot(rng.normal(size=3), rng.uniform(0, np.pi))
        e1, v1 = wrench_space_quality(
            (p - c) @ Rm.T + c, n @ Rm.T, friction=0.7, torque_radius=rho, center=c, tangents=t1 @ Rm.T
        )
        assert abs(e0 - e1) < 1e-9 and abs(v0 - v1) < 1e-9 * max(v0, 1e-12)
        checked += e0 > 0
    assert checked >= 5


def test_invariant_to_rotation_about_reference_axis_and_translation_default_frames():
    rng = np.random.default_rng(4)
    for _ in range(10):
        p, n, c, rho = random_contacts(rng, 5)
        e0 = epsilon_quality(p, n, friction=0.6, torque_radius=rho, center=c)
        # the default cone frame uses y as reference, so rotations about y move it rigidly
        Rm = rot([0, 1, 0], rng.uniform(0, 2 * np.pi))
        e1 = epsilon_quality((p - c) @ Rm.T + c, n @ Rm.T, friction=0.6, torque_radius=rho, center=c)
        shift = rng.normal(size=3)
        e2 = epsilon_quality(p + shift, n, friction=0.6, torque_radius=rho, center=c + shift)
        assert abs(e0 - e1) < 1e-9 and abs(e0 - e2) < 1e-9


def test_volume_scales_with_torque_radius_and_matches_simplex_volume():
    rng = np.random.default_rng(5)
    p, n, c, rho = random_contacts(rng, 5)
    v1 = volume_quality(p, n, friction=0.5, torque_radius=rho, center=c)
    v2 = volume_quality(p, n, friction=0.5, torque_radius=2 * rho, center=c)
    assert v1 > 0 and abs(v2 / v1 - 2.0**-3) < 1e-7  # torque coordinates shrink by 2
    S = rng.normal(size=(7, 6))
    e, v = hull_quality(S)
    assert abs(v - abs(np.linalg.det(S[1:] - S[0])) / math.factorial(6)) < 1e-7 * v  # qhull joggle (QJ) ~1e-9


def test_epsilon_ball_is_inside_the_hull():
    # eps = min over unit u of the support function max_k u . w_k: no direction goes below it
    rng = np.random.default_rng(6)
    p, n, c, rho = random_contacts(rng, 8)
    W = contact_wrenches(p, n, friction=0.8, torque_radius=rho, center=c).reshape(-1, 6)
    e = epsilon_quality(p, n, friction=0.8, torque_radius=rho, center=c)
    assert e > 0
    u = rng.normal(size=(20000, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    h = (u @ W.T).max(1)
    assert h.min() >= e - 1e-12
    assert h.min() < 3 * e  # and the bound is not vacuous


# ----------------------------------------------------------------------------- reference agreement
def test_agrees_with_brute_force_reference_on_random_sets():
    rng = np.random.default_rng(7)
    # (contacts, cone edges) small enough for the C(K, 6) enumeration
    shapes = [(3, 4), (4, 4), (5, 4), (4, 3), (5, 3), (3, 6)]
    n_fc = n_zero = 0
    for i in range(216):
        C, E = shapes[i % len(shapes)]
        cap = 35 if i % 9 == 0 else None  # some certainly-not-force-closure sets
        p, n, c, rho = random_contacts(rng, C, cap_deg=cap)
        mu = rng.uniform(0.5, 1.0)
        W = contact_wrenches(p, n, friction=mu, torque_radius=rho, center=c, cone_edges=E).reshape(-1, 6)
        ref = brute_force_epsilon(W)
        fast = epsilon_quality(p, n, friction=mu, torque_radius=rho, center=c, cone_edges=E)
        assert abs(fast - ref) < 1e-6, (i, C, E, fast, ref)
        n_fc += ref > 0
        n_zero += ref == 0
    assert n_fc >= 100 and n_zero >= 24, (n_fc, n_zero)


# ----------------------------------------------------------------------------- batch driver
def _random_batch(rng, B, cmax=9):
    sets = [
        random_contacts(rng, int(rng.integers(0, cmax + 1)), cap_deg=30 if b % 5 == 0 else None)
        for b in range(B)
    ]
    return sets


def test_batch_matches_single_calls_list_padded_torch_and_volume_flag():
    rng = np.random.default_rng(8)
    sets = _random_batch(rng, 40)
    pts = [s[0] for s in sets]
    nrm = [s[1] for s in sets]
    ctr = np.stack([s[2] for s in sets])
    rho = np.array([s[3] for s in sets])
    mu = rng.uniform(0.3, 1.0, len(sets))
    ref = np.array(
        [
            wrench_space_quality(p, n, friction=m, torque_radius=r, center=c)
            for p, n, m, r, c in zip(pts, nrm, mu, rho, ctr)
        ]
    )
    assert (ref[:, 0] > 0).sum() >= 10 and (ref[:, 0] == 0).sum() >= 10
    e, v = epsilon_quality_batch(pts, nrm, friction=mu, torque_radius=rho, center=ctr, n_jobs=1)
    np.testing.assert_allclose(e, ref[:, 0], atol=1e-9)
    np.testing.assert_allclose(v, ref[:, 1], rtol=1e-7, atol=1e-15)
    # padded torch input with a mask and junk in the padding
    C = max(len(p) for p in pts)
    P = torch.randn(len(sets), C, 3, dtype=torch.float64)
    N = torch.zeros(len(sets), C, 3, dtype=torch.float64)
    M = torch.zeros(len(sets), C, dtype=torch.bool)
    for b, (p, n) in enumerate(zip(pts, nrm)):
        P[b, : len(p)], N[b, : len(n)], M[b, : len(p)] = torch.as_tensor(p), torch.as_tensor(n), True
    e2, v2 = epsilon_quality_batch(
        P, N, M, friction=torch.as_tensor(mu), torque_radius=rho, center=ctr, n_jobs=1
    )
    np.testing.assert_allclose(e2, ref[:, 0], atol=1e-9)
    np.testing.assert_allclose(v2, ref[:, 1], rtol=1e-7, atol=1e-15)
    # force-closure volumes: same epsilons; every force-closure grasp keeps its hull volume, and
    # only grasps skipped as not force-closure get NaN volumes
    e3, v3 = epsilon_quality_batch(
        pts, nrm, friction=mu, torque_radius=rho, center=ctr, volume="force_closure"
    )
    np.testing.assert_allclose(e3, ref[:, 0], atol=1e-9)
    fc = ref[:, 0] > 0
    np.testing.assert_allclose(v3[fc], ref[fc, 1], rtol=1e-7, atol=1e-15)
    assert np.isnan(v3[~fc]).any() and not np.isnan(v3[fc]).any()
    # epsilon only (nearest-facet search): same epsilons, no volumes
    e4, v4 = epsilon_quality_batch(
        pts, nrm, friction=mu, torque_radius=rho, center=ctr, volume="none", n_jobs=1
    )
    np.testing.assert_allclose(e4, ref[:, 0], atol=1e-9)
    assert np.isnan(v4).all()
    with pytest.raises(ValueError, match="volume must be one of"):
        epsilon_quality_batch(pts, nrm, torque_radius=0.1, volume="some")


def test_nearest_facet_search_equals_the_whole_hull():
    # planner-sized sets (up to 12 contacts x 8 edges), a third of them one-sided, every round size
    rng = np.random.default_rng(10)
    n_fc = n_zero = 0
    for i in range(150):
        C = int(rng.integers(3, 13))
        p, n, c, rho = random_contacts(rng, C, cap_deg=40 if i % 3 == 0 else None)
        W = contact_wrenches(p, n, friction=rng.uniform(0.2, 1.0), torque_radius=rho, center=c).reshape(-1, 6)
        whole = hull_quality(W)[0]
        for per_round in (1, 4, 32):
            assert abs(nearest_facet_epsilon(W, 8, per_round=per_round) - whole) < 1e-9, (i, C, per_round)
        n_fc += whole > 0
        n_zero += whole == 0
    assert n_fc >= 40 and n_zero >= 40, (n_fc, n_zero)
    # scipy's public incremental ConvexHull (used where its private _Qhull is missing) agrees
    import scipy.spatial._qhull as qh

    sets = [
        contact_wrenches(*random_contacts(rng, 8)[:2], friction=0.5, torque_radius=0.1).reshape(-1, 6)
        for _ in range(10)
    ]
    fast = [nearest_facet_epsilon(W, 8) for W in sets]
    with pytest.MonkeyPatch.context() as mp:
        mp.delattr(qh, "_Qhull")
        public = [nearest_facet_epsilon(W, 8) for W in sets]
    np.testing.assert_allclose(public, fast, atol=1e-12)
    assert np.allclose(fast, [hull_quality(W)[0] for W in sets], atol=1e-9) and max(fast) > 0
    # a starting subset (edges 0 and 4 of every cone) that is flat falls back to the whole hull
    for _ in range(5):
        W = rng.normal(size=(32, 6))
        W[np.arange(32) % 8 % 4 == 0, 5] = 0.0
        assert abs(nearest_facet_epsilon(W, 8) - hull_quality(W)[0]) < 1e-12


def test_batch_dedupes_repeated_contacts_and_parallel_equals_serial():
    rng = np.random.default_rng(9)
    sets = _random_batch(rng, 24, cmax=6)
    pts = [np.concatenate([s[0], s[0][:2]]) for s in sets]  # duplicate two contacts
    nrm = [np.concatenate([s[1], s[1][:2]]) for s in sets]
    kw = dict(friction=0.6, torque_radius=0.09)
    e_ref = np.array([epsilon_quality(s[0], s[1], **kw) for s in sets])
    e1, v1 = epsilon_quality_batch(pts, nrm, n_jobs=1, **kw)
    np.testing.assert_allclose(e1, e_ref, atol=1e-9)
    e2, v2 = epsilon_quality_batch(pts, nrm, n_jobs=2, **kw)
    np.testing.assert_allclose(e2, e1, atol=1e-9)
    np.testing.assert_allclose(v2, v1, rtol=1e-7)


def test_started_epsilon_balances_its_hulls_between_this_process_and_the_worker():
    import os
    import time

    from fingan.grasp.quality import epsilon_quality_start

    if (os.cpu_count() or 1) < 2:
        pytest.skip("one CPU: hulls are always computed serially")
    rng = np.random.default_rng(4)
    sets = _random_batch(rng, 40, cmax=7)
    pts, nrm = [s[0] for s in sets], [s[1] for s in sets]
    kw = dict(friction=0.6, torque_radius=0.09, volume="none")
    e_ref, _ = epsilon_quality_batch(pts, nrm, n_jobs=1, **kw)
    epsilon_quality_batch(pts, nrm, n_jobs=2, **kw)  # the worker is up
    # asked at once: this process takes the chunks the worker has not started
    now = epsilon_quality_start(pts, nrm, n_jobs=2, **kw)
    futures = [f for _, f in now._hulls._futures]
    e_now, _ = now.result()
    assert any(f.cancelled() for f in futures), "this process computed no chunk"
    np.testing.assert_allclose(e_now, e_ref, atol=1e-12)
    # asked after the worker is through: every chunk is the worker's
    later = epsilon_quality_start(pts, nrm, n_jobs=2, **kw)
    futures = [f for _, f in later._hulls._futures]
    deadline = time.monotonic() + 120
    while not all(f.done() for f in futures) and time.monotonic() < deadline:
        time.sleep(0.05)
    e_later, _ = later.result()
    assert not any(f.cancelled() for f in futures)
    np.testing.assert_allclose(e_later, e_ref, atol=1e-12)


def test_automatic_parallelism_starts_the_worker_before_relying_on_it(monkeypatch):
    import os

    from fingan.grasp import quality

    if (os.cpu_count() or 1) < 2:
        pytest.skip("one CPU: hulls are always computed serially")
    monkeypatch.setattr(quality, "_POOL", {"warmup": None})
    assert quality._resolve_jobs(None, 0.01, 50) == 1  # too little work for a worker
    assert quality._POOL["warmup"] is None
    assert quality._resolve_jobs(None, 0.5, 50) == 1  # worth it, but no worker yet: start one
    assert quality._POOL["warmup"] is not None
    assert quality._POOL["warmup"].result(timeout=120) == []
    assert quality._resolve_jobs(None, 0.5, 50) == 2  # the worker is up
    assert quality._resolve_jobs(None, 0.5, 1) == 1  # one hull cannot be shared
    assert quality._resolve_jobs(1, 9.0, 50) == 1 and quality._resolve_jobs(2, 0.0, 50) == 2


def test_bad_input_is_reported_clearly():
    with pytest.raises(ValueError, match="torque_radius"):
        epsilon_quality(np.zeros((3, 3)), np.eye(3), torque_radius=0.0)
    with pytest.raises(ValueError, match="zero-length"):
        epsilon_quality(np.eye(3), np.zeros((3, 3)), torque_radius=0.1)
    with pytest.raises(ValueError, match=r"\(C, 3\)"):
        epsilon_quality(np.zeros((2, 3, 3)), np.zeros((2, 3, 3)), torque_radius=0.1)
    with pytest.raises(ValueError, match="mask"):
        epsilon_quality_batch(
            np.zeros((2, 3, 3)), np.ones((2, 3, 3)), np.ones((2, 4), bool), torque_radius=0.1
        )


# ----------------------------------------------------------------------------- legacy metric
def test_legacy_analytic_cases():
    octa = np.concatenate([np.eye(3), -np.eye(3)])
    assert legacy_epsilon(octa) < 1e-12
    tetra = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]])
    assert legacy_epsilon(tetra) < 1e-12
    assert abs(legacy_epsilon(np.tile([0.0, 0.6, 0.8], (5, 1))) - 1.0) < 1e-12
    for alpha in (0.3, 1.0, 2.0, 3.0):
        n = [[1.0, 0, 0], [math.cos(alpha), math.sin(alpha), 0]]
        assert abs(legacy_epsilon(n) - math.cos(alpha / 2)) < 1e-12
    for beta in (0.2, 0.7, 1.3):  # 3 normals on a cone of half-angle beta: hull's nearest point is its axis
        phi = 2 * np.pi * np.arange(3) / 3
        n = np.stack([np.sin(beta) * np.cos(phi), np.sin(beta) * np.sin(phi), np.cos(beta) * np.ones(3)], 1)
        assert abs(legacy_epsilon(n) - math.cos(beta)) < 1e-12
    # sign- and scale-free, points ignored
    n = np.random.default_rng(0).normal(size=(5, 3))
    assert abs(legacy_epsilon(-3 * n, points=np.ones((5, 3))) - legacy_epsilon(n)) < 1e-12


def test_legacy_is_not_ferrari_canny():
    # one-sided normals: the legacy metric scores them near the top, true epsilon says 0
    rng = np.random.default_rng(10)
    p, n, c, rho = random_contacts(rng, 6, cap_deg=20)
    assert legacy_epsilon(n) > 0.9
    assert epsilon_quality(p, n, friction=1.0, torque_radius=rho, center=c) == 0.0
    # a force-closure grasp can score 0 on the legacy metric
    p, n = equator(0.5)
    assert legacy_epsilon(n) < 1e-12 and epsilon_quality(p, n, friction=0.5, torque_radius=R) > 0.1


def _slsqp_min_norm(N):
    K = len(N)
    res = minimize(
        lambda l: np.sum((l @ N) ** 2),
        np.full(K, 1 / K),
        jac=lambda l: 2 * N @ (l @ N),
        bounds=[(0, 1)] * K,
        constraints=[{"type": "eq", "fun": lambda l: l.sum() - 1}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    )
    return math.sqrt(max(res.fun, 0.0))


def test_legacy_matches_qp_reference_and_torch_batch():
    rng = np.random.default_rng(11)
    Ns, masks, ref = [], [], []
    Cmax = 10
    for i in range(200):
        C = int(rng.integers(1, Cmax + 1))
        if i % 2:  # one-sided sets so the value is often well away from 0
            _, n, _, _ = random_contacts(rng, C, cap_deg=rng.uniform(10, 100))
        else:
            n = rng.normal(size=(C, 3))
            n /= np.linalg.norm(n, axis=1, keepdims=True)
        x, lam = min_norm_point(n)
        assert lam.min() >= 0 and abs(lam.sum() - 1) < 1e-12
        v = legacy_epsilon(n)
        assert abs(v - _slsqp_min_norm(n)) < 1e-5
        # optimality certificate of the exact solver: x . n_k >= ||x||^2 for all k
        assert (n @ x).min() >= x @ x - 1e-9
        pad = np.zeros((Cmax, 3))
        pad[:C] = n
        Ns.append(pad)
        masks.append(np.arange(Cmax) < C)
        ref.append(v)
    ref = np.array(ref)
    assert (ref > 0.1).sum() >= 60 and (ref < 1e-9).sum() >= 30
    out = legacy_epsilon_batch(torch.as_tensor(np.array(Ns)), torch.as_tensor(np.array(masks)))
    np.testing.assert_allclose(out.numpy(), ref, atol=1e-9)


def test_hull_workers_leave_joblib_pools_alone():
    """The hull pool is this module's own: a joblib Parallel afterwards (simulation, generation) gets
    a pool of its own instead of failing on loky's shared executor."""
    from joblib import Parallel, delayed

    from fingan.grasp import quality

    assert quality._hull_executor(1).submit(abs, -2).result(timeout=120) == 2
    assert Parallel(n_jobs=2)(delayed(abs)(-i) for i in range(3)) == [0, 1, 2]
