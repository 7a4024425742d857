"""The finger refinement layer: straight-through gradients and where the fingers end."""

from __future__ import annotations

import math
import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import pytest
import torch

from fingan.geometry import pose_matrix
from fingan.grasp import MultiObjectField
from fingan.model.losses import LossWeights, generator_losses
from fingan.model.refinement import finger_clearance, refine_fingers, refine_settings

CFG = {"offset": 0.005, "t_d": 0.010, "steps": 16, "bisect": 6}


@pytest.fixture(scope="module")
def setup():
    from fingan.hand import load_hand
    from fingan.objects import PrimitiveSpec, build_object, primitive_mesh

    hand = load_hand("bh280")
    objs = []
    for spec in (
        PrimitiveSpec("box", "box", (0.05, 0.06, 0.09)),
        PrimitiveSpec("cyl", "cylinder", (0.05, 0.10)),
    ):
        m = primitive_mesh(spec)
        objs.append(build_object(m.vertices, m.faces, name=spec.name, dataset="test"))
    return hand, objs


def _side_grasps(B: int, standoff: float = 0.042):
    """B palm-facing grasps from -x around the z axis, palm surface `standoff` m from the axis."""
    ang = torch.linspace(0, 2 * math.pi, B + 1)[:B]
    dirs = torch.stack([torch.cos(ang), torch.sin(ang), torch.zeros(B)], -1)  # outward
    z = -dirs
    x = torch.tensor([0.0, 0.0, 1.0]).expand(B, 3)
    y = torch.cross(z, x, dim=-1)
    R = torch.stack([x, y, z], -1)
    from fingan.geometry import matrix_to_axis_angle

    r = matrix_to_axis_angle(R)
    t = dirs * (standoff + 0.0795)
    q = torch.zeros(B, 7)
    q[:, 0] = torch.linspace(0, 1.2, B)
    q[:, 1:4] = 0.2
    return t, r, q


def test_settings_validate():
    with pytest.raises(ValueError, match="offset < t_d"):
        refine_settings({"offset": 0.01, "t_d": 0.005})


def test_gradients_reach_q_t_r_through_refinement(setup):
    hand, objs = setup
    B = 6
    t, r, q = _side_grasps(B)
    t.requires_grad_(True)
    r.requires_grad_(True)
    q.requires_grad_(True)
    field = MultiObjectField([o.sdf for o in objs], torch.tensor([0, 1] * (B // 2)))
    pose = pose_matrix(t, r)
    ref = refine_fingers(hand, field, pose, q, CFG)
    v = torch.zeros(hand.surface_area.shape[0], dtype=torch.bool)
    v[::5] = True
    out = generator_losses(
        LossWeights(), hand=hand, field=field, pose=pose, q=ref.q, center=torch.zeros(B, 3), v_cont=v
    )
    out["total"].backward()
    for name, x in (("q_r", q), ("t", t), ("r", r)):
        assert x.grad is not None and torch.isfinite(x.grad).all(), name
        assert float(x.grad.abs().sum()) > 0, name
    # start=open (default): the swept fingers do not depend on q_r, so only the spread gets
    # gradient (an identity there would push q_r's fingers without bound)
    assert float(q.grad[:, 0].abs().sum()) > 0
    assert float(q.grad[:, 1:].abs().sum()) == 0


def test_coarse_start_gives_the_fingers_gradient_within_limits(setup):
    hand, objs = setup
    B = 6
    t, r, q = _side_grasps(B)
    q[0, 1] = float(hand.joint_upper[1]) + 0.3  # beyond its limit: the sweep starts from the limit
    q.requires_grad_(True)
    field = MultiObjectField([o.sdf for o in objs], torch.tensor([0, 1] * (B // 2)))
    pose = pose_matrix(t, r)
    ref = refine_fingers(hand, field, pose, q, {**CFG, "start": "coarse"})
    v = torch.zeros(hand.surface_area.shape[0], dtype=torch.bool)
    v[::5] = True
    generator_losses(
        LossWeights(), hand=hand, field=field, pose=pose, q=ref.q, center=torch.zeros(B, 3), v_cont=v
    )["total"].backward()
    # the finger joints (not only the spread) get gradient: the released code's bug
    assert float(q.grad[1:, 1:].abs().sum()) > 0
    assert float(q.grad[0, 1]) == 0.0


def test_straight_through_value_and_identity_jacobian(setup):
    hand, objs = setup
    t, r, q = _side_grasps(4)
    q = q.requires_grad_(True)
    ref = refine_fingers(hand, objs[0].sdf, pose_matrix(t, r), q, CFG)
    assert torch.allclose(ref.q, ref.q_closed) and not ref.q_closed.requires_grad
    w = torch.randn(4, 7)
    (g,) = torch.autograd.grad((ref.q * w).sum(), q)
    assert torch.allclose(g[:, 0], w[:, 0]) and bool((g[:, 1:] == 0).all())  # start=open: spread only
    coarse = refine_fingers(hand, objs[0].sdf, pose_matrix(t, r), q, {**CFG, "start": "coarse"})
    (g,) = torch.autograd.grad((coarse.q * w).sum(), q)
    assert torch.allclose(g, w)  # q_r within the limits: identity
    # the spread is never moved, the fingers never opened
    assert torch.equal(ref.q_closed[:, 0], q.detach()[:, 0])
    assert bool((ref.q_closed[:, 1:] >= q.detach()[:, 1:] - 1e-6).all())


def test_refined_fingers_end_between_offset_and_t_d(setup):
    hand, objs = setup
    B = 8
    t, r, q = _side_grasps(B)
    for obj in objs:
        pose = pose_matrix(t, r)
        ref = refine_fingers(hand, obj.sdf, pose, q, CFG)
        clear = finger_clearance(hand, obj.sdf, pose, ref.q_closed)  # (B, 3)
        upper = hand.joint_upper
        at_limit = torch.stack(
            [
                (ref.q_closed[:, f.proximal_q] >= upper[f.proximal_q] - 1e-5)
                & (ref.q_closed[:, f.distal_q] >= upper[f.distal_q] - 1e-5)
                for f in hand.fingers
            ],
            -1,
        )
        # fingers that start within the offset are left where they are (never opened)
        start_clear = finger_clearance(hand, obj.sdf, pose, q) > CFG["offset"]
        touching = ~at_limit & start_clear
        assert int(touching.sum()) >= B  # most fingers reach the object from this close
        c = clear[touching]
        # no closer than the offset (up to the sweep's sample spacing), within t_d
        assert float(c.min()) > CFG["offset"] - 0.0015
        assert float(c.max()) <= CFG["t_d"]
        # and every finger is clear of the object (never inside)
        assert float(clear.min()) > 0
        # the distal joint was swept too (independent joints: q_dist moves from 0)
        dist_q = [f.distal_q for f in hand.fingers]
        assert float(ref.q_closed[:, dist_q].max()) > 0.05
