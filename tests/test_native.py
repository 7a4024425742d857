"""The native SDF distance kernel (objects/trilinear.c via objects/native.py) against eager torch."""

from __future__ import annotations

import pytest
import torch
import trimesh

from fingan.objects import SDFSettings, build_sdf, native
from hand_poses import palm_facing_origin
from fingan.objects.sdf import _trilinear_distance


@pytest.fixture(scope="module")
def grid():
    mesh = trimesh.creation.capsule(height=0.08, radius=0.03)
    return build_sdf(mesh.vertices, mesh.faces, SDFSettings(pitch=0.003, margin=0.02))


@pytest.fixture(scope="module")
def available():
    if not native.native_available():
        pytest.skip("no C compiler here: the native kernel is not built (eager torch serves every query)")
    return True


def _eager(grid, p):
    packed, meta, strides = grid._tensors(p.dtype, p.device)
    return _trilinear_distance(p, grid._values(p.dtype, p.device, packed), meta, strides)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_native_equals_eager_inside_the_box_bitwise_and_outside_to_rounding(grid, available, dtype):
    g = torch.Generator().manual_seed(0)
    lo, hi = (torch.as_tensor(b, dtype=dtype) for b in grid.bounds)
    p = lo + (hi - lo) * (torch.rand(40000, 3, generator=g, dtype=dtype) * 1.3 - 0.15)  # half outside the box
    inside = ((p >= lo) & (p <= hi)).all(1)
    assert 0.2 < inside.float().mean() < 0.8
    d_native = grid.distance(p, backend="native")
    d_eager = _eager(grid, p)
    assert torch.equal(d_native[inside], d_eager[inside])
    tol = 4 * torch.finfo(dtype).eps
    assert torch.allclose(d_native[~inside], d_eager[~inside], rtol=tol, atol=0.0)
    assert torch.equal(grid.distance(p), d_native)  # "auto" picks the native kernel


def test_threads_shapes_and_odd_input(grid, available):
    g = torch.Generator().manual_seed(1)
    n = 4 * native.MIN_POINTS_PER_THREAD + 17  # split over threads when allowed
    p = (torch.rand(n, 3, generator=g) - 0.5) * 0.08  # inside the grid box: bitwise like eager
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = grid.distance(p, backend="native")
        torch.set_num_threads(2)
        two = grid.distance(p, backend="native")
    finally:
        torch.set_num_threads(before)
    assert torch.equal(one, two)
    # leading dims, a non-contiguous view, no points
    view = p[:600].reshape(20, 30, 3).transpose(0, 1)
    assert torch.equal(
        grid.distance(view, backend="native"), _eager(grid, view.reshape(-1, 3)).reshape(30, 20)
    )
    assert grid.distance(torch.zeros(0, 3), backend="native").shape == (0,)
    # non-finite points never read outside the grid: NaN stays NaN, infinity is infinitely far
    bad = torch.tensor([[float("nan"), 0.0, 0.0], [float("inf"), 0.0, 0.0], [0.0, -float("inf"), 0.0]])
    out = grid.distance(bad, backend="native")
    assert torch.isnan(out[0]) and torch.isinf(out[1:]).all() and (out[1:] > 0).all()


def test_a_failed_build_warns_once_and_falls_back_to_eager(grid, monkeypatch, tmp_path):
    monkeypatch.setattr(native, "_STATE", {"lib": None, "tried": False})
    monkeypatch.setenv("FINGAN_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # a "compiler" that always fails
    p = torch.rand(100, 3) * 0.05
    with pytest.warns(UserWarning, match="native SDF kernel unavailable"):
        d = grid.distance(p)
    assert torch.equal(d, _eager(grid, p))
    packed, meta, strides = grid._tensors(p.dtype, p.device)
    assert native.native_distance(p, grid._values(p.dtype, p.device, packed), meta, strides) is None
    assert not list((tmp_path / "native").glob("*.so"))  # nothing half-written is left behind
    monkeypatch.setattr(native, "_STATE", {"lib": None, "tried": False})
    monkeypatch.setenv("FINGAN_NATIVE", "0")
    assert not native.native_available()


def test_fused_sweep_kernels_equal_their_torch_versions(available):
    """The closing sweep's grouped and posed minima (native) against `_Sweep`'s torch code."""
    from fingan.geometry import invert_pose
    from fingan.grasp.close import _Sweep, finger_geometry
    from fingan.grasp.fields import as_field
    from fingan.hand import load_hand
    from fingan.objects import build_object

    hand = load_hand("bh280")
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    obj = build_object(mesh.vertices, mesh.faces, name="ball")
    n = 48
    g = torch.Generator().manual_seed(5)
    pose = palm_facing_origin(n, g, 0.04, 0.03)
    q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(n, 7, generator=g) * 0.5
    geo = finger_geometry(hand)
    T = hand.link_transforms(pose, q)
    sweep = _Sweep(
        geo, as_field(obj), T[:, geo.prox_link], invert_pose(T[:, geo.prox_link]) @ T[:, geo.dist_link]
    )
    b = torch.arange(n).repeat_interleave(3 * 6)
    f = torch.arange(3).repeat_interleave(6).repeat(n)
    dp = torch.linspace(0.0, 1.2, 6).repeat(3 * n)
    A, D = sweep._frames(b, f, dp, 0.344 * dp)
    for frames, groups in ((A, geo.prox_groups), (D, geo.dist_groups)):
        for stop in (0.0, 0.003):
            fast = sweep._grouped_min(b, f, frames, groups, stop)
            ref = sweep._grouped_min_torch(b, f, frames, groups, stop)
            near = ref <= stop
            assert 0.05 < near.float().mean() < 0.95
            assert torch.allclose(fast, ref, atol=2e-7, rtol=0), (fast - ref).abs().max()
    active = sweep.nearest_samples(b, f, dp, 0.344 * dp, with_proximal=True, k=24)
    fast = sweep.clearance_subset(b, f, dp, 0.344 * dp, active)
    local, is_dist = active
    pts = torch.where(
        is_dist[..., None],
        local @ D[:, :3, :3].transpose(-1, -2) + D[:, None, :3, 3],
        local @ A[:, :3, :3].transpose(-1, -2) + A[:, None, :3, 3],
    )
    ref = obj.sdf.distance(pts, backend="eager").min(-1).values
    assert torch.allclose(fast, ref, atol=2e-7, rtol=0)


def test_native_sweep_splits_rows_by_object(available):
    """A batch over two objects (MultiObjectField) closes exactly as each object's grasps alone."""
    from fingan.grasp import MultiObjectField, close_fingers
    from fingan.hand import load_hand
    from fingan.objects import build_object

    hand = load_hand("bh280")
    objs = [
        build_object(m.vertices, m.faces, name=n)
        for n, m in (
            ("ball", trimesh.creation.icosphere(subdivisions=3, radius=0.04)),
            ("brick", trimesh.creation.box(extents=(0.05, 0.07, 0.12))),
        )
    ]
    n = 12
    pose = palm_facing_origin(n, torch.Generator().manual_seed(6), 0.05)
    q = torch.zeros(n, 7)
    which = torch.arange(n) % 2
    both = close_fingers(hand, MultiObjectField([o.sdf for o in objs], which), pose, q)
    for k, o in enumerate(objs):
        alone = close_fingers(hand, o, pose[which == k], q[which == k])
        assert torch.equal(both[which == k], alone)
    assert (both[:, 1:4] > 0.05).any()  # some finger moved and stopped on an object


def test_interpenetration_and_closing_equal_with_and_without_native(available, monkeypatch):
    """The whole native path against eager torch: the same closed joints (to the float rounding
    of posing samples in another order) and the same interpenetration volumes."""
    from fingan.grasp import close_fingers, interpenetration_volume
    from fingan.hand import load_hand
    from fingan.objects import build_object

    hand = load_hand("bh280")
    mesh = trimesh.creation.box(extents=(0.06, 0.05, 0.12))
    obj = build_object(mesh.vertices, mesh.faces, name="brick")
    n = 40
    pose = palm_facing_origin(
        n, torch.Generator().manual_seed(7), 0.03, 0.02
    )  # close enough for some overlap
    q = torch.zeros(n, 7)
    q_native = close_fingers(hand, obj, pose, q)
    v_native = interpenetration_volume(hand, obj, pose, q_native)
    monkeypatch.setattr(native, "_STATE", {"lib": None, "tried": True})  # as if no compiler
    q_torch = close_fingers(hand, obj, pose, q)
    v_torch = interpenetration_volume(hand, obj, pose, q_native)
    assert (v_torch > 0).sum() >= 10
    assert torch.allclose(v_native, v_torch, rtol=1e-5, atol=1e-12)
    assert (q_native - q_torch).abs().max() < 1e-3
