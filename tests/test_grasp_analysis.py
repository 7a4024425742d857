"""Close-hand primitive, contacts, interpenetration volume and the evaluation record."""

import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import numpy as np
import pytest
import torch
import trimesh

from fingan.geometry import random_rotations
from hand_poses import palm_facing_origin
from fingan.grasp import (
    close_fingers,
    evaluate_grasps,
    find_contacts,
    finger_geometry,
    interpenetration_volume,
)
from fingan.hand import load_hand
from fingan.objects import build_object


@pytest.fixture(scope="module")
def hand():
    return load_hand("bh280")


@pytest.fixture(scope="module")
def box():
    m = trimesh.creation.box((0.06, 0.08, 0.10))
    return build_object(m.vertices, m.faces, name="box", cache=False)


@pytest.fixture(scope="module")
def slim():
    """4 x 4 x 10 cm: a hand facing its end (+z) with straight fingers straddles it."""
    m = trimesh.creation.box((0.04, 0.04, 0.10))
    return build_object(m.vertices, m.faces, name="slim", cache=False)


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    return build_object(m.vertices, m.faces, name="sphere", cache=False)


def _facing(axis_world: torch.Tensor, offset: float, lateral=(0.0, 0.0)) -> torch.Tensor:
    """A palm pose whose approach (+z) points along -axis_world, with the palm surface `offset`
    from the object's centre along axis_world (add the object's half size for a gap)."""
    z = -axis_world / axis_world.norm()
    x = torch.linalg.cross(
        z, torch.tensor([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else torch.tensor([1.0, 0.0, 0.0])
    )
    x = x / x.norm()
    y = torch.linalg.cross(z, x)
    R = torch.stack([x, y, z], -1)
    T = torch.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -z * (offset + 0.0795) + x * lateral[0] + y * lateral[1]
    return T


def _exact_overlap_cm3(hand, obj_mesh, pose, q) -> float:
    """Reference: manifold3d boolean of the union of the posed link solids with the object."""
    T = hand.link_transforms(pose[None], q[None])[0].double().numpy()
    parts = []
    for i, n in enumerate(hand.link_names):
        m = hand.link_meshes[n].copy()
        m.apply_transform(T[i])
        parts.append(m)
    solid = trimesh.boolean.union(parts, engine="manifold")
    inter = trimesh.boolean.intersection([solid, obj_mesh], engine="manifold")
    return float(inter.volume) * 1e6 if len(inter.faces) else 0.0


def test_finger_meeting_nothing_ends_at_its_limits(hand, box):
    far = _facing(torch.tensor([1.0, 0.0, 0.0]), 0.5)[None]
    q0 = torch.tensor([[0.3, 0.1, 0.2, 0.0, 0.0, 0.1, 0.0]])
    qc = close_fingers(hand, box, far, q0)
    assert qc[0, 0] == pytest.approx(0.3)  # the spread never moves
    assert torch.allclose(qc[0, 1:], hand.joint_upper[1:])


def test_closing_never_ends_inside_and_touches(hand, slim, sphere):
    """Fingers that start clear of the object end no deeper than the tolerance, and a finger that
    stopped short of its limits touches the object."""
    g = torch.Generator().manual_seed(0)
    tol = 0.002
    n_checked = 0
    for obj, axis, half in (
        (slim, torch.tensor([0.0, 0.0, 1.0]), 0.05),
        (slim, torch.tensor([0.0, 0.2, 1.0]), 0.05),
        (sphere, torch.tensor([0.3, 0.5, 0.8]), 0.04),
    ):
        B = 24
        lat = (torch.rand(B, 2, generator=g) - 0.5) * 0.02
        pose = torch.stack(
            [_facing(axis, half + 0.03 * float(torch.rand(1, generator=g)), tuple(l.tolist())) for l in lat]
        )
        q0 = torch.zeros(B, 7)
        q0[:, 0] = torch.rand(B, generator=g) * 1.2
        start = obj.sdf.query(hand.surface_points(pose, q0)[0])[0]
        qc = close_fingers(hand, obj, pose, q0)
        d = obj.sdf.query(hand.surface_points(pose, qc)[0])[0]
        contacts = find_contacts(hand, obj, pose, qc)
        for f in hand.fingers:
            mk = f.surface_mask_proximal
            links = [hand.link_names.index(f.proximal_link), hand.link_names.index(f.distal_link)]
            has_contact = (contacts.mask & torch.isin(contacts.link, torch.tensor(links))).any(-1)
            free = start[:, mk].min(-1).values > 0
            dmin = d[:, mk].min(-1).values
            assert (dmin[free] >= -tol).all(), f"{f.name} closed {-dmin[free].min():.4f} m into the object"
            stopped = (qc[:, f.proximal_q] < hand.joint_upper[f.proximal_q] - 1e-4) & (
                qc[:, f.distal_q] < hand.joint_upper[f.distal_q] - 1e-4
            )
            # a finger stopped short of its limits stopped on the object: it has a contact
            assert has_contact[free & stopped].all()
            n_checked += int((free & stopped).sum())
    assert n_checked >= 20  # enough fingers really closed onto the objects


def test_closing_does_not_move_a_finger_that_starts_touching(hand, slim):
    pose = _facing(torch.tensor([0.0, 0.0, 1.0]), 0.054)[None]
    q_touch = close_fingers(hand, slim, pose, torch.zeros(1, 7))
    assert (q_touch[0, 1:4] < 2.4).all()  # the fingers did close onto the box
    again = close_fingers(hand, slim, pose, q_touch)
    assert torch.allclose(again, q_touch, atol=2e-3)


def test_sweep_samples_cover_the_links(hand):
    geo = finger_geometry(hand)
    assert geo.sample_spacing < 0.006


def test_grouped_and_sphere_clearance_agree_with_all_samples(hand, sphere):
    """The sweep's fast clearances against the plain minimum over every dense sample: the
    grouped one is exact wherever it is <= stop (and > stop exactly when the reference is), the
    bounding-sphere one is never above the reference."""
    from fingan.grasp.close import _Sweep
    from fingan.grasp.fields import as_field
    from fingan.geometry import invert_pose

    g = torch.Generator().manual_seed(3)
    n = 64
    pose = palm_facing_origin(n, g, 0.04, 0.03)
    q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(n, 7, generator=g) * 0.5
    geo = finger_geometry(hand)
    T = hand.link_transforms(pose, q)
    T_prox = T[:, geo.prox_link]
    sweep = _Sweep(geo, as_field(sphere), T_prox, invert_pose(T_prox) @ T[:, geo.dist_link])
    b = torch.arange(n).repeat_interleave(3 * 8)
    f = torch.arange(3).repeat_interleave(8).repeat(n)
    dp = torch.linspace(0.0, 1.2, 8).repeat(3 * n)
    dd = 0.344 * dp
    stop = 0.003
    for with_prox in (True, False):
        ref = sweep.clearance(b, f, dp, dd, with_proximal=with_prox, level="all")
        fast = sweep.clearance(b, f, dp, dd, with_proximal=with_prox, level="dense", stop=stop)
        bound = sweep.clearance(b, f, dp, dd, with_proximal=with_prox, level="sphere")
        near = ref <= stop
        assert 0.1 < near.float().mean() < 0.9  # both regimes are exercised
        # (the native kernel poses samples in another order of float operations: ~1e-8 m)
        assert ((fast <= stop) == near)[(ref - stop).abs() > 1e-6].all()
        assert torch.allclose(fast[near], ref[near], atol=2e-7)
        assert (bound <= ref + 1e-6).all()


def test_contacts_on_a_wrapped_box(hand, slim):
    box = slim
    pose = _facing(torch.tensor([0.0, 0.0, 1.0]), 0.0505)[None]
    q0 = torch.zeros(1, 7)
    qc = close_fingers(hand, box, pose, q0)
    c = find_contacts(hand, box, pose, qc)
    assert c.count[0] >= 3
    palm = hand.link_names.index("bh_palm")
    links = c.link[0][c.mask[0]].tolist()
    assert palm in links
    # touching (not penetrating) contacts lie on the surface; normals are unit box face normals
    p, n = c.points[0][c.mask[0]], c.normals[0][c.mask[0]]
    shallow = c.depth[0][c.mask[0]] > -0.002
    assert shallow.sum() >= 3
    assert box.sdf.query(p[shallow])[0].abs().max() < 1e-3
    assert torch.allclose(n.norm(dim=-1), torch.ones(len(n)), atol=1e-4)
    assert (n.abs().max(-1).values > 0.95).all()
    # the palm rests 0.5 mm from the +z face: its contact's normal is +z
    pn = n[torch.tensor(links) == palm][0]
    assert pn[2] > 0.95


def test_contacts_cluster_one_patch_per_link(hand, slim):
    pose = _facing(torch.tensor([0.0, 0.0, 1.0]), 0.0505)[None]
    one = find_contacts(hand, slim, pose, torch.zeros(1, 7), cluster_radius=1.0)
    many = find_contacts(hand, slim, pose, torch.zeros(1, 7), cluster_radius=0.001, max_per_link=4)
    palm = hand.link_names.index("bh_palm")
    assert int((one.link[0][one.mask[0]] == palm).sum()) == 1
    assert int((many.link[0][many.mask[0]] == palm).sum()) == 4


def _interpenetration_all_cells(hand, obj, pose, q) -> torch.Tensor:
    """Reference without any skipping: every cell of every link, every sub-cell of a cell the
    surface may cross, the union rule tested wherever the table marks a cell overlap-prone."""
    from fingan.grasp.interpenetration import _owned_elsewhere, cell_table

    tab = cell_table(hand)
    T = hand.link_transforms(pose, q)
    B, L = T.shape[:2]
    a, half = tab.h / tab.s, 0.5 * 3**0.5 * tab.h
    out = torch.zeros(B, dtype=torch.float64)
    for b in range(B):
        for li in range(L):
            real = tab.link_frac[li] > 0
            c, dl, prone = tab.centre[li][real], tab.sub_dl[li][real], tab.prone[li][real]
            R, t = T[b, li, :3, :3], T[b, li, :3, 3]
            p = c @ R.T + t
            d = obj.sdf.query(p)[0]
            bi, lv = torch.full((len(c),), b), torch.full((len(c),), li)
            own = _owned_elsewhere(tab, T, bi, lv, p[:, None], prone[:, None])[:, 0]
            full = (d < -half) & ~own
            out[b] += float((tab.link_frac[li][real][full]).sum()) * tab.h**3
            cross = d.abs() <= half
            sp = (c[cross][:, None] + tab.sub_offset[None]) @ R.T + t
            ds = obj.sdf.query(sp)[0]
            share = (torch.minimum(-dl[cross], torch.full_like(ds, a / 2)) - ds.clamp(min=-a / 2)).clamp(
                0.0, a
            ) / a
            own = _owned_elsewhere(tab, T, bi[cross], lv[cross], sp, prone[cross][:, None].expand(ds.shape))
            out[b] += float((share * ~own).sum()) * a**3
    return out


def test_interpenetration_skipping_matches_the_all_cells_reference(hand, box):
    """Bounding spheres, cell groups and the Lipschitz sub-cell pruning change nothing."""
    g = torch.Generator().manual_seed(5)
    n = 12
    pose = palm_facing_origin(n, g, 0.03, 0.06)
    pose[-2:, :3, 3] *= 3.0  # far away
    q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(n, 7, generator=g)
    fast = interpenetration_volume(hand, box, pose, q).double()
    ref = _interpenetration_all_cells(hand, box, pose, q)
    assert (ref > 1e-7).sum() >= 4 and (ref == 0).sum() >= 2  # overlapping and separated poses
    assert torch.allclose(fast, ref, rtol=1e-5, atol=1e-11)


def test_interpenetration_matches_exact_boolean(hand, box, sphere):
    g = torch.Generator().manual_seed(1)
    cases = []
    # deep random overlaps
    for _ in range(12):
        R = random_rotations(1, generator=g)[0]
        a = R[:, 2]
        T = torch.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -a * (0.03 + 0.0795 + float(torch.rand(1, generator=g)) * 0.03 - 0.02)
        q = torch.rand(7, generator=g) * torch.tensor([3.1, 1.5, 1.5, 1.5, 0.8, 0.8, 0.8])
        cases.append((box, T, q))
    # shallow palm overlaps and separated hands, on both objects
    for obj, axis, half in (
        (box, torch.tensor([1.0, 0.0, 0.0]), 0.03),
        (sphere, torch.tensor([0.0, 0.6, 0.8]), 0.04),
    ):
        for depth in (-0.04, -0.02, -0.001, 0.0005, 0.002, 0.006):
            cases.append((obj, _facing(axis, half - depth), torch.zeros(7)))
    assert len(cases) >= 20
    n_zero = 0
    for obj, T, q in cases:
        est = float(interpenetration_volume(hand, obj, T[None], q[None])[0]) * 1e6
        ref = _exact_overlap_cm3(hand, obj.mesh, T, q)
        assert abs(est - ref) <= max(0.1 * ref, 0.05), (est, ref)
        n_zero += ref == 0.0
    assert n_zero >= 4  # the separated hands (2 and 4 cm away) give exactly 0


def test_evaluate_record(hand, slim):
    box = slim
    B = 6
    pose = torch.stack([_facing(torch.tensor([0.0, 0.0, 1.0]), 0.051 + 0.002 * i) for i in range(B)])
    rec = evaluate_grasps(hand, box, pose, torch.zeros(B, 7), {"friction": 0.5})
    assert (rec.n_contacts >= 3).all()
    assert rec.q_closed.shape == (B, 7) and rec.epsilon.shape == (B,)
    assert (rec.epsilon >= 0).all() and (rec.legacy_epsilon >= 0).all() and (rec.legacy_epsilon <= 1).all()
    assert torch.equal(rec.n_contacts, rec.contacts.count)
    assert (rec.interpenetration_cm3 >= 0).all()
    rows = rec.rows()
    assert len(rows["epsilon"]) == B and np.asarray(rows["q"]).shape == (B, 7)
    # a far hand touches nothing: no contacts, epsilon 0, no interpenetration
    far = evaluate_grasps(hand, box, _facing(torch.tensor([0.0, 0.0, 1.0]), 0.4)[None], torch.zeros(1, 7))
    assert far.n_contacts[0] == 0 and far.epsilon[0] == 0 and far.interpenetration_cm3[0] == 0
    # the hull volume only on request, with the same epsilons; a bad setting is named
    assert torch.isnan(rec.volume).all()
    vol = evaluate_grasps(hand, box, pose, torch.zeros(B, 7), {"friction": 0.5, "volume_for": "all"})
    assert torch.allclose(vol.epsilon, rec.epsilon, atol=1e-6) and (vol.volume > 0).all()
    with pytest.raises(ValueError, match="grasp.volume_for"):
        evaluate_grasps(hand, box, pose, torch.zeros(B, 7), {"volume_for": "hull"})
