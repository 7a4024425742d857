"""Rotations and rigid transforms: float64 round trips, PyBullet's quaternion order, gradients."""

import math

import numpy as np
import pybullet as pb
import pytest
import torch

from fingan import geometry as g

D = torch.float64


def _rand_r(n, seed=0, scale=2.0):
    return torch.randn(n, 3, dtype=D, generator=torch.Generator().manual_seed(seed)) * scale


def test_axis_angle_matrix_round_trip_and_orthonormal():
    r = _rand_r(500)
    r = r * (r.norm(dim=-1, keepdim=True).clamp(max=3.1) / r.norm(dim=-1, keepdim=True))  # angles < pi
    R = g.axis_angle_to_matrix(r)
    assert torch.allclose(R @ R.transpose(-1, -2), torch.eye(3, dtype=D).expand_as(R), atol=1e-12)
    assert torch.allclose(torch.linalg.det(R), torch.ones(500, dtype=D), atol=1e-12)
    assert torch.allclose(g.matrix_to_axis_angle(R), r, atol=1e-9)


def test_rodrigues_against_the_exponential_map():
    r = _rand_r(20, seed=1)
    assert torch.allclose(g.axis_angle_to_matrix(r), torch.linalg.matrix_exp(g.skew(r)), atol=1e-12)


def test_quaternion_conversions_agree():
    r = _rand_r(200, seed=2)
    q = g.axis_angle_to_quat_wxyz(r)
    R = g.axis_angle_to_matrix(r)
    assert torch.allclose(g.quat_wxyz_to_matrix(q), R, atol=1e-12)
    qm = g.matrix_to_quat_wxyz(R)
    assert torch.allclose(qm, torch.where(q[:, :1] < 0, -q, q), atol=1e-9)
    assert torch.allclose(g.axis_angle_to_matrix(g.quat_wxyz_to_axis_angle(q)), R, atol=1e-10)


def test_pybullet_order_is_xyzw():
    """The one conversion point matches PyBullet's own quaternion <-> matrix."""
    for euler in ((0.3, -0.7, 1.9), (math.pi / 2, 0.0, 0.0), (0.0, 0.0, -2.5)):
        q_xyzw = torch.tensor(pb.getQuaternionFromEuler(euler), dtype=D)
        R_pb = torch.tensor(pb.getMatrixFromQuaternion(q_xyzw.tolist()), dtype=D).reshape(3, 3)
        q_wxyz = g.quat_xyzw_to_wxyz(q_xyzw)
        assert torch.allclose(g.quat_wxyz_to_matrix(q_wxyz), R_pb, atol=1e-9)
        assert torch.allclose(g.quat_wxyz_to_xyzw(q_wxyz), q_xyzw)


def test_rotation_near_pi_and_zero():
    axis = torch.tensor([[0.0, 0.6, 0.8]], dtype=D)
    for angle in (0.0, 1e-9, 1e-5, math.pi - 1e-6):
        R = g.axis_angle_to_matrix(axis * angle)
        back = g.axis_angle_to_matrix(g.matrix_to_axis_angle(R))
        assert torch.allclose(back, R, atol=1e-8)
        assert g.rotation_angle(R)[0] == pytest.approx(angle, abs=1e-6)


def test_gradients_at_zero_and_random():
    for r in (torch.zeros(3, 3, dtype=D), _rand_r(3, seed=4)):
        assert torch.autograd.gradcheck(g.axis_angle_to_matrix, (r.clone().requires_grad_(True),))


def test_pose_helpers_round_trip():
    r, t = _rand_r(10, seed=5, scale=1.0), _rand_r(10, seed=6, scale=0.1)
    T = g.pose_matrix(t, r)
    assert torch.allclose(g.pose_matrix(t, g.axis_angle_to_matrix(r)), T)
    Ti = g.invert_pose(T)
    assert torch.allclose(T @ Ti, torch.eye(4, dtype=D).expand_as(T), atol=1e-12)
    p = _rand_r(10, seed=7)[:, None].expand(10, 5, 3)
    back = g.transform_points(Ti, g.transform_points(T, p))
    assert torch.allclose(back, p, atol=1e-12)
    t2, r2 = g.pose_to_translation_axis_angle(T)
    assert torch.allclose(g.pose_matrix(t2, r2), T, atol=1e-10)


def test_random_rotations_are_uniform():
    R = g.random_rotations(20000, generator=torch.Generator().manual_seed(0), dtype=D)
    assert torch.allclose(torch.linalg.det(R), torch.ones(20000, dtype=D), atol=1e-10)
    # Haar measure: E[R] = 0, and the rotation angle has density (1 - cos a) / pi
    assert R.mean(0).abs().max() < 0.02
    a = g.rotation_angle(R).numpy()
    assert np.mean(a) == pytest.approx(math.pi / 2 + 2 / math.pi, abs=0.02)


def test_matrix_to_axis_angle_has_finite_gradients_at_half_turns_and_identity():
    """A generator that composes rotations (model.generator.rot_update=compose) back-propagates
    through matrix_to_axis_angle; uniform r0s come near half turns often (density ~ sin^2(a/2))."""
    import math

    from fingan.geometry import axis_angle_to_matrix, matrix_to_axis_angle

    for r in ([math.pi, 0.0, 0.0], [0.0, 0.0, math.pi - 1e-7], [0.0, 0.0, 0.0], [0.3, -0.2, 0.1]):
        x = torch.tensor([r], dtype=torch.float64, requires_grad=True)
        R = axis_angle_to_matrix(x)
        matrix_to_axis_angle(R).sum().backward()
        assert bool(torch.isfinite(x.grad).all()), (r, x.grad)
