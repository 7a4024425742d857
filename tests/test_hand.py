"""Tests of the BH8-280 hand model: frames vs the reference URDF, gradients, limits, samples."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fingan.geometry import pose_matrix, random_rotations, rotation_angle
from fingan.hand import load_hand
from fingan.hand.bh280 import DEFAULT_URDF, bh280_urdf_text
from fingan.hand.urdf import clean_urdf_text, rpy_matrix
from fingan.paths import shared_dir

REF_URDF = shared_dir() / "assets/barrett_bh280/frogger/bh280.urdf"
needs_shared = pytest.mark.skipif(not REF_URDF.exists(), reason="../shared reference URDF absent")
# Link of hand=bh280 -> corresponding link of the reference URDF (the project kept the names).
REF_LINK = {
    n: n
    for n in [
        "bh_palm",
        "bh_finger_11",
        "bh_finger_12",
        "bh_finger_13",
        "bh_finger_21",
        "bh_finger_22",
        "bh_finger_23",
        "bh_finger_32",
        "bh_finger_33",
    ]
}


@pytest.fixture(scope="module")
def hand():
    return load_hand("bh280")


@pytest.fixture(scope="module")
def hand64():
    return load_hand("bh280", dtype=torch.float64)


def random_q(hand, n, gen):
    u = torch.rand(n, hand.dof, generator=gen, dtype=hand.dtype)
    return hand.joint_lower + u * (hand.joint_upper - hand.joint_lower)


def random_pose(n, gen, dtype=torch.float32):
    t = torch.randn(n, 3, generator=gen, dtype=dtype) * 0.1
    return pose_matrix(t, random_rotations(n, generator=gen, dtype=dtype))


def test_committed_urdf_is_current():
    assert DEFAULT_URDF.read_text() == bh280_urdf_text(), "run `python -m fingan.hand.bh280` to regenerate"


def test_model_shapes(hand):
    assert hand.dof == 7 and hand.joint_lower.shape == (7,) and len(hand.link_names) == 9
    N, M = len(hand.surface_area), len(hand.interior_volume)
    assert 1500 <= N <= 2600 and hand.surface_link.shape == (N,) and hand.interior_link.shape == (M,)
    q = torch.zeros(4, 7)
    pose = torch.eye(4).expand(4, 4, 4)
    p, n = hand.surface_points(pose, q)
    assert p.shape == (4, N, 3) and n.shape == (4, N, 3)
    assert hand.interior_points(pose, q).shape == (4, M, 3)
    assert hand.link_transforms(pose, q).shape == (4, 9, 4, 4)
    assert hand.fingertips(pose, q).shape == (4, 3, 3)
    vp, vn = hand.virtual_contacts(pose, q)
    assert vp.shape == (4, 19, 3) and vn.shape == (4, 19, 3) and hand.virtual_contact_link.shape == (19,)
    for m in hand.link_meshes.values():
        assert m.is_watertight and m.volume > 0


def test_rpy_matches_pytorch_kinematics():
    import pytorch_kinematics.transforms as tf

    gen = torch.Generator().manual_seed(3)
    for rpy in torch.rand(20, 3, generator=gen, dtype=torch.float64) * 6 - 3:
        # the same conversion pytorch-kinematics' URDF loader applies to joint origins
        # (quaternion_from_euler halves its argument in place, hence the clone)
        R = tf.Transform3d(
            rot=tf.quaternion_from_euler(rpy.clone(), "sxyz"), dtype=torch.float64
        ).get_matrix()[0, :3, :3]
        assert np.allclose(rpy_matrix(rpy.numpy()), R.numpy(), atol=1e-9)


def test_clean_urdf_text_drops_prefixed_tags():
    s = '<mesh filename="a.obj"><drake:declare_convex/></mesh><x:y a="1">t</x:y>'
    assert clean_urdf_text(s) == '<mesh filename="a.obj"></mesh>t'


@needs_shared
def test_frames_match_reference_urdf(hand):
    ref = load_hand("bh280_reference")
    gen = torch.Generator().manual_seed(0)
    n = 128
    q, pose = random_q(hand, n, gen), random_pose(n, gen)
    fk, fr = hand.forward_kinematics(pose, q), ref.forward_kinematics(pose, q)
    for ours, theirs in REF_LINK.items():
        dpos = (fk[ours][:, :3, 3] - fr[theirs][:, :3, 3]).norm(dim=-1)
        dang = rotation_angle(fk[ours][:, :3, :3].transpose(1, 2) @ fr[theirs][:, :3, :3])
        assert dpos.max() < 2e-3, (ours, dpos.max())
        assert dang.max() < math.radians(1.0), (ours, dang.max())
    # the palm-frame facts themselves
    q0 = torch.zeros(1, 7)
    f0 = ref.forward_kinematics(torch.eye(4)[None], q0)
    assert torch.allclose(f0["bh_finger_32"][0, :3, 3], torch.tensor([0.0, -0.05, 0.0754]), atol=1e-5)
    assert torch.allclose(f0["bh_finger_12"][0, 2, 3], torch.tensor(0.0754), atol=1e-5)


@needs_shared
def test_reference_geometry_is_solid():
    ref = load_hand("bh280_reference")
    assert all(m.is_watertight for m in ref.link_meshes.values())
    assert len(ref.virtual_contact_link) == 19
    pts = ref._int_local.numpy()
    for i, name in enumerate(ref.link_names):
        mask = (ref.interior_link == i).numpy()
        assert ref.link_meshes[name].contains(pts[mask]).all(), name
        assert np.isclose(ref.interior_volume[mask].sum().item(), ref.link_meshes[name].volume, rtol=1e-5)


def test_gradcheck_float64(hand64):
    gen = torch.Generator().manual_seed(1)
    t = (torch.randn(2, 3, generator=gen, dtype=torch.float64) * 0.05).requires_grad_(True)
    r = (torch.randn(2, 3, generator=gen, dtype=torch.float64)).requires_grad_(True)
    q = random_q(hand64, 2, gen).requires_grad_(True)
    sub = torch.arange(0, len(hand64.surface_area), 97)

    def f(t, r, q):
        T = hand64.link_transforms((t, r), q)
        p, n = hand64.surface_points((t, r), q)
        return T[..., :3, :], p[:, sub], n[:, sub], hand64.fingertips((t, r), q)

    assert torch.autograd.gradcheck(f, (t, r, q), eps=1e-6, atol=1e-6)


def test_joint_clamping(hand):
    lo, hi = hand.joint_lower, hand.joint_upper
    q = torch.stack([lo - 0.5, hi + 0.5, (lo + hi) / 2])
    qc = hand.clamp_joints(q)
    assert torch.equal(qc[0], lo) and torch.equal(qc[1], hi) and torch.equal(qc[2], q[2])
    assert torch.allclose(hi, torch.tensor([math.pi, 2.44, 2.44, 2.44, 0.84, 0.84, 0.84]), atol=1e-4)
    qq = q.clone().requires_grad_(True)
    hand.clamp_joints(qq).sum().backward()
    assert torch.equal(qq.grad, torch.tensor([0.0, 0.0, 1.0])[:, None].expand(3, 7))


def test_surface_normals_point_outward(hand):
    for i, name in enumerate(hand.link_names):
        m = (hand.surface_link == i).numpy()
        p, n = hand._surf_local[m].numpy(), hand._surf_normal_local[m].numpy()
        mesh = hand.link_meshes[name]
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
        assert abs(mesh.nearest.on_surface(p)[1]).max() < 1e-6
        outside = ~mesh.contains(p + 1.5e-3 * n)
        inside = mesh.contains(p - 1.5e-3 * n)
        assert outside.mean() > 0.97 and inside.mean() > 0.97, (name, outside.mean(), inside.mean())
        assert np.isclose(hand.surface_area[m].sum().item(), mesh.area, rtol=1e-5)


def test_interior_samples_fill_links(hand):
    pts = hand._int_local.numpy()
    for i, name in enumerate(hand.link_names):
        m = (hand.interior_link == i).numpy()
        mesh = hand.link_meshes[name]
        assert mesh.contains(pts[m]).all()
        assert np.isclose(hand.interior_volume[m].sum().item(), mesh.volume, rtol=1e-5)
        # the grid covers the solid evenly: its centroid is the solid's centre of mass
        assert np.linalg.norm(pts[m].mean(0) - mesh.center_mass) < 2e-3, name
    # volumes are what the primitives say: palm cylinder alone is pi r^2 h
    assert hand.link_meshes["bh_palm"].volume > math.pi * 0.045**2 * 0.0795 * 0.99


def test_interior_points_inside_posed_links(hand):
    gen = torch.Generator().manual_seed(5)
    q, pose = random_q(hand, 3, gen), random_pose(3, gen)
    pts = hand.interior_points(pose, q)
    T = hand.link_transforms(pose, q)
    for b in range(3):
        for i, name in enumerate(hand.link_names):
            m = hand.interior_link == i
            Ti = torch.linalg.inv(T[b, i].double())
            local = pts[b, m].double() @ Ti[:3, :3].T + Ti[:3, 3]
            assert hand.link_meshes[name].contains(local.numpy()).all()


def test_approach_and_palm_center(hand):
    I = torch.eye(4)[None]
    assert torch.allclose(hand.approach_direction(I), torch.tensor([[0.0, 0.0, 1.0]]))
    assert torch.allclose(hand.palm_center(I), torch.tensor([[0.0, 0.0, 0.0795]]))
    gen = torch.Generator().manual_seed(2)
    pose = random_pose(5, gen)
    assert torch.allclose(hand.approach_direction(pose), pose[:, :3, 2], atol=1e-6)
    t, r = torch.randn(5, 3, generator=gen), torch.randn(5, 3, generator=gen)
    assert torch.allclose(hand.palm_center((t, r)), hand.palm_center(pose_matrix(t, r)))


def test_float32_float64_agree(hand, hand64):
    gen = torch.Generator().manual_seed(4)
    q64, pose64 = random_q(hand64, 8, gen), random_pose(8, gen, torch.float64)
    p32, n32 = hand.surface_points(pose64.float(), q64.float())
    p64, n64 = hand64.surface_points(pose64, q64)
    assert (p32.double() - p64).abs().max() < 1e-5 and (n32.double() - n64).abs().max() < 1e-5


def test_spread_is_symmetric_and_fingers_independent(hand):
    q = torch.zeros(4, 7)
    q[:, 0] = torch.tensor([0.0, 0.5, 1.5, 3.0])
    q[:, 1:3] = 0.7
    q[:, 4:6] = 0.3
    I4 = torch.eye(4).expand(4, 4, 4)
    tips = hand.fingertips(I4, q)
    fk = hand.forward_kinematics(I4, q)
    mirror = torch.tensor([-1.0, 1.0, 1.0])
    for a, b in (("bh_finger_12", "bh_finger_22"), ("bh_finger_13", "bh_finger_23")):
        # the joints of fingers 1/2 mirror about x = 0 (the links' own shapes are not mirrored)
        assert torch.allclose(fk[a][:, :3, 3], fk[b][:, :3, 3] * mirror, atol=1e-5)
    assert torch.allclose(tips[0, 0, 0], torch.tensor(0.025), atol=2e-3)  # spread 0: finger 1 at x ~ +Aw
    assert tips[1, 0, 0] > 0.05  # spread opens finger 1 towards +x
    # moving prox3 moves exactly finger 3's proximal and distal samples
    pose = torch.eye(4)[None]
    q0 = torch.zeros(1, 7)
    q1 = q0.clone()
    q1[0, 3] = 1.0
    moved = (hand.surface_points(pose, q1)[0] - hand.surface_points(pose, q0)[0]).norm(dim=-1)[0] > 1e-7
    assert torch.equal(moved, hand.fingers[2].surface_mask_proximal)
    # closing curls the finger over the palm: fingertip rises above the palm and moves inward
    q2 = q0.clone()
    q2[0, 3] = 1.2
    assert hand.fingertips(pose, q2)[0, 2, 1] > hand.fingertips(pose, q0)[0, 2, 1]


def test_virtual_contacts_on_grasping_faces(hand):
    q = torch.zeros(1, 7)
    I = torch.eye(4)[None]
    p, n = hand.virtual_contacts(I, q)
    vl = hand.virtual_contact_link
    palm = vl == hand.link_names.index("bh_palm")
    assert int(palm.sum()) == 4 and torch.allclose(n[0, palm], torch.tensor([0.0, 0.0, 1.0]))
    assert torch.allclose(p[0, palm, 2], torch.tensor(0.0795))
    for i, name in enumerate(hand.link_names):
        m = vl == i
        if not m.any():
            continue
        Tinv = torch.linalg.inv(hand.link_transforms(I, q)[0, i])
        lp = (p[0, m] @ Tinv[:3, :3].T + Tinv[:3, 3]).numpy()
        ln = (n[0, m] @ Tinv[:3, :3].T).numpy()
        mesh = hand.link_meshes[name]
        assert abs(mesh.nearest.on_surface(lp)[1]).max() < 1e-5
        assert not mesh.contains(lp + 1e-3 * ln).any()
        if name != "bh_palm":
            assert (ln[:, 1] > 0.6).all()  # inner (+y) side of the finger links
    # finger 3 straight out along -y at q = 0: its contact normals face up (+z) and inward (+y)
    f3 = hand.fingers[2].contact_mask
    assert int(f3.sum()) == 5 and (n[0, f3, 2] > 0.6).all()


def test_pose_forms_agree(hand):
    gen = torch.Generator().manual_seed(7)
    t, r = torch.randn(3, 3, generator=gen) * 0.1, torch.randn(3, 3, generator=gen)
    q = random_q(hand, 3, gen)
    a = hand.link_transforms((t, r), q)
    b = hand.link_transforms(pose_matrix(t, r), q)
    c = hand.link_transforms(torch.cat([t, r], 1), q)
    assert torch.allclose(a, b) and torch.allclose(a, c)
    fk = hand.forward_kinematics((t, r), q)
    assert torch.allclose(fk["bh_finger_13"], a[:, hand.link_names.index("bh_finger_13")])


def test_pybullet_loads_urdf(hand):
    import pybullet as pb

    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(hand.urdf_path), physicsClientId=cid)
        names = {
            pb.getJointInfo(body, j, physicsClientId=cid)[12].decode()
            for j in range(pb.getNumJoints(body, physicsClientId=cid))
        }
        assert names == set(hand.link_names) - {"bh_palm"}
        assert pb.getDynamicsInfo(body, -1, physicsClientId=cid)[0] > 0.1  # palm mass from the inertial
    finally:
        pb.disconnect(cid)


def test_bad_config_errors_name_the_problem():
    from fingan.schemas import group_config

    cfg = group_config("hand", "bh280")
    cfg.joint_map[0][0] = "no_such_joint"
    with pytest.raises(ValueError, match="no_such_joint"):
        load_hand(cfg)
    cfg = group_config("hand", "bh280")
    cfg.urdf = "missing/hand.urdf"
    with pytest.raises(FileNotFoundError, match="missing/hand.urdf"):
        load_hand(cfg)


def test_hand_picture_is_written(hand, tmp_path):
    from fingan.hand import save_hand_picture

    out = save_hand_picture(
        hand, tmp_path / "hand.png", configs=[("closed", [0.5, 1.6, 1.6, 1.6, 0.8, 0.8, 0.8])], dpi=40
    )
    from PIL import Image

    img = np.asarray(Image.open(out).convert("L"))
    assert img.shape[0] > 50 and img.std() > 5  # an actual drawing, not a blank canvas


def test_surface_positions_equal_surface_points():
    hand = load_hand("bh280")
    g = torch.Generator().manual_seed(3)
    q = hand.joint_lower + torch.rand(4, 7, generator=g) * (hand.joint_upper - hand.joint_lower)
    pose = (torch.randn(4, 3, generator=g) * 0.1, torch.randn(4, 3, generator=g))
    assert torch.equal(hand.surface_positions(pose, q), hand.surface_points(pose, q)[0])
