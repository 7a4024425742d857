"""Objects: SDF grids against analytic distances, repair, units, skipping, splits, loaders."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from fingan.objects import (
    ObjectLoadError,
    SDFGrid,
    SDFSettings,
    build_object,
    build_sdf,
    get_sdf,
    load_dataset,
    load_object,
    make_watertight,
    primitive_mesh,
    primitive_specs,
    select_names,
)
from fingan.objects.sdf import closest_point_on_triangles, mesh_hash

R = 0.05  # sphere radius (m)
COARSE = SDFSettings(pitch=0.004, margin=0.03)


@pytest.fixture(scope="module")
def sphere():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=R)
    grid = build_sdf(mesh.vertices, mesh.faces, SDFSettings(pitch=0.002, margin=0.03))
    return mesh, grid


@pytest.fixture(scope="module")
def box():
    ext = np.array([0.06, 0.04, 0.1])
    mesh = trimesh.creation.box(extents=ext)
    grid = build_sdf(mesh.vertices, mesh.faces, SDFSettings(pitch=0.002, margin=0.03))
    return ext, mesh, grid


def box_sdf(p: np.ndarray, ext: np.ndarray) -> np.ndarray:
    """Exact signed distance of an origin-centred box (negative inside)."""
    q = np.abs(p) - ext / 2
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def shell_points(n, r_lo, r_hi, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * rng.uniform(r_lo, r_hi, size=(n, 1))


# ---------------------------------------------------------------------------------- SDF values


def test_closest_point_matches_trimesh_reference():
    rng = np.random.default_rng(1)
    tri = rng.normal(size=(500, 3, 3))
    p = rng.normal(size=(500, 3)) * 2
    ref = trimesh.triangles.closest_point(tri, p)
    t = torch.from_numpy(tri)
    got = closest_point_on_triangles(torch.from_numpy(p), t[:, 0], t[:, 1], t[:, 2]).numpy()
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_sdf_query_names_non_finite_points(sphere):
    _, grid = sphere
    p = torch.zeros(5, 3, dtype=torch.float64)
    p[3, 1] = float("nan")
    with pytest.raises(ValueError, match="1 of 5 points are NaN or infinite .*index 3"):
        grid.query(p)
    p[3, 1] = float("inf")
    with pytest.raises(ValueError, match="NaN or infinite"):
        grid.query(p.requires_grad_(True))


def test_sphere_sdf_matches_exact_distance(sphere):
    _, grid = sphere
    p = shell_points(4000, R - 0.02, R + 0.02)
    d, _ = grid.query(torch.tensor(p, dtype=torch.float64))
    exact = np.linalg.norm(p, axis=1) - R
    err = np.abs(d.numpy() - exact)
    # the icosphere's facets sit up to ~0.02 mm inside the true sphere; interpolation adds little
    assert np.median(err) < 2e-4 and err.max() < 1e-3


def test_sphere_grid_nodes_match_slow_reference(sphere):
    """Node values (band: exact; far: propagated) vs trimesh's exact signed distance."""
    mesh, grid = sphere
    nodes = grid.nodes().reshape(-1, 3)
    rng = np.random.default_rng(2)
    pick = rng.choice(len(nodes), 1500, replace=False)
    ref = -trimesh.proximity.signed_distance(mesh, nodes[pick])  # trimesh: positive inside
    got = grid.values.reshape(-1)[pick]
    err = np.abs(got - ref)
    band = np.abs(ref) <= grid.settings.band * grid.pitch * 0.99
    assert band.sum() > 20 and err[band].max() < 1e-5  # the band is exact (float32 arithmetic)
    # far nodes: distance to the nearest band node's closest point, an upper bound close to exact
    assert np.all(np.abs(got[~band]) >= np.abs(ref[~band]) - 1e-5)
    assert np.median(err[~band]) < 2e-4 and err.max() < 1.5e-3, (np.median(err[~band]), err.max())
    assert np.all(np.sign(got[np.abs(ref) > 1e-3]) == np.sign(ref[np.abs(ref) > 1e-3]))


def test_box_sdf_matches_exact_distance(box):
    ext, _, grid = box
    rng = np.random.default_rng(3)
    p = rng.uniform(-ext / 2 - 0.02, ext / 2 + 0.02, size=(5000, 3))
    exact = box_sdf(p, ext)
    d, _ = grid.query(torch.tensor(p, dtype=torch.float32))
    err = np.abs(d.numpy() - exact)
    assert np.median(err) < 2e-4
    assert err.max() < grid.pitch  # worst near edges/medial planes: within one voxel


def test_sign_convention_inside_negative(box):
    ext, _, grid = box
    d, _ = grid.query(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.07], [0.02, 0.0, 0.0]]))
    assert d[0] < 0 and d[1] > 0 and d[2] < 0
    assert abs(float(d[0]) + ext.min() / 2) < 1e-3  # centre: half the smallest side deep


def test_gradient_is_outward_normal(sphere, box):
    _, grid = sphere
    p = shell_points(2000, R - 0.01, R + 0.015, seed=4)
    _, g = grid.query(torch.tensor(p, dtype=torch.float32))
    g = g.numpy()
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    cos = (g * n).sum(1) / np.linalg.norm(g, axis=1)
    assert np.median(cos) > 0.9995 and cos.min() > 0.99
    dev = np.abs(np.linalg.norm(g, axis=1) - 1)  # |grad sdf| = 1 (up to discretisation)
    assert np.median(dev) < 0.005 and np.percentile(dev, 99) < 0.05 and dev.max() < 0.15
    ext, _, bgrid = box
    # box faces away from edges: the normal is the face's axis
    pts = torch.tensor([[0.0, 0.0, 0.055], [0.035, 0.0, 0.0], [0.0, -0.015, 0.0]])
    _, bg = bgrid.query(pts)
    want = torch.tensor([[0.0, 0, 1], [1, 0, 0], [0, -1, 0]])
    assert torch.allclose(bg, want, atol=0.02)


def test_autograd_matches_finite_differences(sphere, box):
    _, grid = sphere
    _, _, bgrid = box
    pts = shell_points(300, R - 0.015, R + 0.02, seed=5)
    far = np.random.default_rng(6).uniform(-0.3, 0.3, size=(100, 3))  # many outside the grid
    for g_, p_np in ((grid, pts), (bgrid, far)):
        p0 = torch.tensor(p_np, dtype=torch.float64)
        p = p0.clone().requires_grad_(True)
        d, g = g_.query(p)
        (3.0 * d).sum().backward()
        eps = 1e-7
        fd = torch.stack(
            [
                (g_.query(p0 + eps * e)[0] - g_.query(p0 - eps * e)[0]) / (2 * eps)
                for e in torch.eye(3, dtype=torch.float64)
            ],
            -1,
        )
        err = (p.grad / 3.0 - fd).norm(dim=-1)
        assert torch.quantile(err, 0.98) < 1e-5  # (the rare FD step across a cell face differs)
        # the returned gradient field approximates the same derivative (interpolated central
        # differences vs the trilinear derivative: O(pitch) differences)
        assert (g - fd).norm(dim=-1).median() < 0.1
    # autograd="field": backward uses the returned (smooth) gradient itself
    p = torch.tensor(pts, dtype=torch.float64, requires_grad=True)
    d, g = grid.query(p, autograd="field")
    d.sum().backward()
    torch.testing.assert_close(p.grad, g, rtol=0, atol=1e-12)
    assert not g.requires_grad


def test_batch_shapes_and_dtypes(box):
    _, _, grid = box
    p = torch.zeros(2, 5, 7, 3)
    d, g = grid.query(p)
    assert d.shape == (2, 5, 7) and g.shape == (2, 5, 7, 3) and d.dtype == torch.float32
    d64, _ = grid.query(p.double())
    assert d64.dtype == torch.float64
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        grid.query(torch.zeros(4, 2))


def test_distance_only_kernel_equals_query_bitwise(box, sphere):
    """SDFGrid.distance (the eager distance-channel kernel) returns query()[0] exactly, inside
    and outside the grid box, and falls back to query (with its gradient) for points needing
    grad.  (The native kernel's agreement is tested in test_native.py.)"""
    g = torch.Generator().manual_seed(4)
    for fixture in (box, sphere):
        grid = fixture[-1]
        p = (torch.rand(5000, 3, generator=g) - 0.5) * 0.4  # well beyond the grid on every side
        assert torch.equal(grid.distance(p, backend="eager"), grid.query(p)[0])
        assert torch.equal(grid.distance(p.double(), backend="eager"), grid.query(p.double())[0])
        x = p[:64].clone().requires_grad_(True)
        grid.distance(x).sum().backward()
        y = p[:64].clone().requires_grad_(True)
        grid.query(y)[0].sum().backward()
        assert torch.equal(x.grad, y.grad)


def test_out_of_grid_queries_positive_increasing(box):
    ext, _, grid = box
    direction = np.array([0.3, -0.5, 0.8])
    direction /= np.linalg.norm(direction)
    t = np.linspace(0.05, 1.0, 60)  # from near the box to ~1 m away, well outside the grid
    p = torch.tensor(t[:, None] * direction, dtype=torch.float64, requires_grad=True)
    d, g = grid.query(p)
    assert torch.all(d > 0)
    assert torch.all(torch.diff(d) > 0)
    far = torch.tensor(t[-1] * direction)
    assert abs(float(d[-1].detach()) - box_sdf(far.numpy()[None], ext)[0]) < 0.02  # still about right
    assert torch.all((g * torch.tensor(direction)).sum(-1) > 0.5)  # points outward
    d.sum().backward()
    assert torch.isfinite(p.grad).all()
    lo, hi = grid.bounds
    assert not np.all((far.numpy() >= lo) & (far.numpy() <= hi))


def test_inside_bounds_hold_every_negative_query(box):
    """Outside `inside_bounds` the interpolated distance is never negative (the depth cull's
    premise), the box is tight (a cell beyond the object), and a grid whose boundary nodes are
    negative gets an open side."""
    ext, _, grid = box
    lo, hi = grid.inside_bounds()
    assert np.all(lo <= -ext / 2 + 1e-9) and np.all(lo > -ext / 2 - 2.5 * grid.pitch)
    assert np.all(hi >= ext / 2 - 1e-9) and np.all(hi < ext / 2 + 2.5 * grid.pitch)
    g = torch.Generator().manual_seed(0)
    p = (torch.rand(200_000, 3, generator=g, dtype=torch.float64) - 0.5) * 0.3  # also beyond the grid
    d = grid.distance(p)
    outside = ~((p >= torch.as_tensor(lo)) & (p <= torch.as_tensor(hi))).all(-1)
    assert outside.sum() > 100_000 and (d < 0).sum() > 1000
    assert float(d[outside].min()) >= 0.0
    cut = SDFGrid(grid.values[:20], grid.gradient[:20], grid.origin, grid.pitch)  # the object cut open at x
    clo, chi = cut.inside_bounds()
    assert np.isinf(chi[0]) and np.isfinite(clo).all() and np.isfinite(chi[1:]).all()
    x_end = cut.bounds[1][0]  # inside the box: beyond it the distance grows from a negative value
    far = torch.tensor([[x_end + 0.004, 0.0, 0.0]], dtype=torch.float64)
    assert float(cut.distance(far)) < 0.0  # why the side is open: the boundary value is negative
    empty = SDFGrid(np.abs(grid.values) + 0.01, grid.gradient, grid.origin, grid.pitch)
    elo, ehi = empty.inside_bounds()
    assert np.all(elo > ehi)  # nothing is inside: every point is culled


def test_cache_hit_and_corrupt_file_rebuilt(tmp_path):
    mesh = trimesh.creation.box(extents=[0.05, 0.07, 0.09])
    g1 = get_sdf(mesh.vertices, mesh.faces, COARSE, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert g1.build_info["cache"] == "built" and len(files) == 1
    g2 = get_sdf(mesh.vertices, mesh.faces, COARSE, cache_dir=tmp_path)
    assert g2.build_info["cache"] == "hit"
    assert np.array_equal(g1.values, g2.values) and np.array_equal(g1.gradient, g2.gradient)
    assert np.array_equal(g1.origin, g2.origin) and g1.pitch == g2.pitch
    # other settings -> another key
    g3 = get_sdf(mesh.vertices, mesh.faces, SDFSettings(pitch=0.005, margin=0.03), cache_dir=tmp_path)
    assert g3.key != g1.key and len(list(tmp_path.glob("*.npz"))) == 2
    # corrupt: truncate the file
    data = files[0].read_bytes()
    files[0].write_bytes(data[: len(data) // 3])
    with pytest.warns(UserWarning, match="corrupt"):
        g4 = get_sdf(mesh.vertices, mesh.faces, COARSE, cache_dir=tmp_path)
    assert g4.build_info["cache"] == "built" and np.array_equal(g4.values, g1.values)
    assert SDFGrid.load(files[0], expect_key=g1.key).build_info["cache"] == "hit"  # rewritten
    files[0].write_bytes(b"not a zip file")
    with pytest.warns(UserWarning, match="corrupt"):
        get_sdf(mesh.vertices, mesh.faces, COARSE, cache_dir=tmp_path)
    assert not list(tmp_path.glob("*.tmp"))


# ---------------------------------------------------------------------------------- objects


def _obj(mesh_or_vf, **kw):
    v, f = (mesh_or_vf.vertices, mesh_or_vf.faces) if hasattr(mesh_or_vf, "faces") else mesh_or_vf
    kw = {"name": "t", "sdf": COARSE, "surface_samples": 256, "cache": False, **kw}
    return build_object(v, f, **kw)


def test_object_fields_box():
    ext = np.array([0.05, 0.07, 0.09])
    mesh = trimesh.creation.box(extents=ext)
    mesh.apply_translation([0.01, -0.02, 0.03])
    obj = _obj(mesh)
    assert np.allclose(obj.extents, ext)
    assert abs(obj.volume - ext.prod()) < 1e-9
    torch.testing.assert_close(obj.center_of_mass, torch.tensor([0.01, -0.02, 0.03]))
    assert abs(obj.max_radius - np.linalg.norm(ext) / 2) < 1e-6
    assert obj.surface_points.shape == (256, 3) and obj.surface_normals.shape == (256, 3)
    # samples lie on the surface, normals are outward unit vectors
    d, g = obj.sdf.query(obj.surface_points)
    assert d.abs().max() < 1e-3
    assert torch.allclose(obj.surface_normals.norm(dim=-1), torch.ones(256), atol=1e-5)
    outward = ((obj.surface_points - obj.center_of_mass) * obj.surface_normals).sum(-1)
    assert torch.all(outward > 0)


def test_mm_detection_and_declared_units(tmp_path):
    mm_box = trimesh.creation.box(extents=[100.0, 60.0, 40.0])
    with pytest.warns(UserWarning, match="assuming millimetres"):
        obj = _obj(mm_box, units="auto")
    assert np.allclose(obj.extents, [0.1, 0.06, 0.04]) and obj.info["units"] == "mm"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # declared: no guessing, no warning
        obj = _obj(mm_box, units="mm")
        assert np.allclose(obj.extents, [0.1, 0.06, 0.04])
        m_box = trimesh.creation.box(extents=[0.1, 0.06, 0.04])
        assert np.allclose(_obj(m_box, units="m").extents, [0.1, 0.06, 0.04])
        assert np.allclose(_obj(m_box, units="auto").extents, [0.1, 0.06, 0.04])
        assert np.allclose(_obj(m_box, units="m", scale=2.0).extents, [0.2, 0.12, 0.08])
    # declared metres on a 3-unit mesh: outside the plausible range, refused (not planned on as a 3 m
    # object); a wider dataset.max_extent honours it
    big = trimesh.creation.box(extents=[3.0, 2.5, 2.5])
    with pytest.raises(ObjectLoadError, match=r"max extent 3 m .*outside the plausible range \[0.005, 1\] m"):
        _obj(big, units="m", sdf=SDFSettings(pitch=0.1, margin=0.1))
    obj = _obj(big, units="m", sdf=SDFSettings(pitch=0.1, margin=0.1), extent_range=(0.005, 5.0))
    assert np.allclose(obj.extents, [3.0, 2.5, 2.5])
    # through a file, as EGAD loads
    path = tmp_path / "mm.obj"
    mm_box.export(path)
    obj = load_object(path, units="mm", sdf=COARSE, surface_samples=64, cache=False)
    assert np.allclose(obj.extents, [0.1, 0.06, 0.04])


def test_implausible_extent_is_refused_with_the_unit_hint(tmp_path):
    """A mm mesh declared as metres (100 m), a metre mesh declared as mm (0.1 mm), a 2 mm crumb: each
    refused naming the object, its extent and the fix; a dataset skips it with that reason."""
    mm_box = trimesh.creation.box(extents=[100.0, 60.0, 40.0])
    with pytest.raises(ObjectLoadError) as err:
        _obj(mm_box, name="mm_box", units="m")
    msg = str(err.value)
    assert msg.startswith("mm_box: max extent 100 m (units=m, read as m, scale=1)")
    assert "[0.005, 1] m (dataset.min_extent, dataset.max_extent)" in msg and "set dataset.units=mm" in msg
    with pytest.raises(ObjectLoadError, match="0.0001 m .*set dataset.units=m$"):
        _obj(trimesh.creation.box(extents=[0.1, 0.06, 0.04]), units="mm")
    with pytest.raises(
        ObjectLoadError, match=r"0.002 m .*check its units; dataset.scale=100 would make it 0.2 m"
    ):
        _obj(trimesh.creation.box(extents=[0.002, 0.001, 0.001]), units="m")
    # Through a dataset config: EGAD-like files in millimetres declared as metres.
    folder = tmp_path / "egad" / "egad_eval_set"
    folder.mkdir(parents=True)
    mm_box.export(folder / "box.obj")
    cfg = {
        "name": "egad",
        "loader": "egad",
        "root": str(tmp_path / "egad"),
        "units": "m",
        "cache": False,
        "surface_samples": 64,
        "sdf": {"pitch": 0.004, "margin": 0.03},
    }
    objset = load_dataset(cfg)
    with pytest.warns(UserWarning, match="set dataset.units=mm"):
        assert objset.objects == []
    assert (
        "outside the plausible range" in objset.skipped[0][2]
        and str(folder / "box.obj") in objset.skipped[0][1]
    )
    # The range is config (dataset.min_extent / dataset.max_extent).
    objset = load_dataset({**cfg, "max_extent": 200.0})
    assert np.allclose(objset.load(0).extents, [100.0, 60.0, 40.0])
    with pytest.raises(ValueError, match="dataset.min_extent and dataset.max_extent"):
        load_dataset({**cfg, "min_extent": 1.0, "max_extent": 0.5})
    from fingan.runtime import compose

    for ds in ("ycb", "egad", "random_urdfs", "primitives"):
        d = compose("objects", [f"dataset={ds}"]).dataset
        assert (d.min_extent, d.max_extent) == (0.005, 1.0)


def _max_extents_in_metres(cfg) -> dict[str, float]:
    """name -> max extent (m) of every object of a dataset config as `load_dataset` would read it
    (its units, scale and extent range; raises ObjectLoadError for a refused one). Files only, no repair."""
    from fingan.objects.core import read_urdf_mesh
    from fingan.objects.datasets import discover, load_options
    from fingan.objects.mesh import read_mesh_arrays, resolve_units

    rng = load_options(cfg).extent_range
    out = {}
    for e in discover(cfg)[0]:
        path, scale = Path(e.path), e.scale
        if path.suffix == ".urdf":
            path, s = read_urdf_mesh(path)
            scale *= s
        v, _ = read_mesh_arrays(path)
        if not np.isfinite(v).all():
            continue  # 168: skipped for its NaN vertices
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            factor, _ = resolve_units(v, e.units, scale, e.name, rng)
        out[e.name] = float((v.max(0) - v.min(0)).max() * factor)
    return out


def test_default_data_is_inside_the_plausible_extent_range():
    from fingan.runtime import compose

    ext = _max_extents_in_metres(compose("objects", ["dataset=random_urdfs"]).dataset)
    assert len(ext) == 999 and 0.005 < min(ext.values()) and max(ext.values()) < 0.3


def _uv_split_obj(path: Path, mesh: trimesh.Trimesh) -> None:
    """Write an OBJ whose every face has its own texture coordinates (as scanned textures do)."""
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in mesh.vertices]
    for k in range(len(mesh.faces) * 3):
        lines.append(f"vt {(k % 7) / 7:.4f} {(k % 5) / 5:.4f}")
    for i, f in enumerate(mesh.faces):
        a, b, c = f + 1
        t = 3 * i + 1
        lines.append(f"f {a}/{t} {b}/{t + 1} {c}/{t + 2}")
    path.write_text("\n".join(lines) + "\n")


def test_uv_split_vertices_merge_to_watertight(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    path = tmp_path / "split.obj"
    _uv_split_obj(path, mesh)
    raw = trimesh.load(path, process=False, force="mesh")
    assert len(raw.vertices) > len(mesh.vertices)  # the loader did split the seams
    assert not trimesh.Trimesh(raw.vertices, raw.faces, process=False).is_watertight
    obj = load_object(path, units="m", sdf=COARSE, surface_samples=64, cache=False)
    assert obj.mesh.is_watertight and obj.info["repair_method"] == "merge"
    assert len(obj.mesh.vertices) == len(mesh.vertices)
    assert abs(obj.volume - mesh.volume) < 1e-9


def test_fin_faces_cleaned_and_nonmanifold_remeshed():
    mesh = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    f = mesh.faces
    fin = np.vstack([f, f[:1, ::-1], f[:1]])  # a reversed twin and a duplicate of face 0
    m, rep = make_watertight(mesh.vertices, fin)
    assert rep.method == "clean" and m.is_watertight and not rep.watertight_before
    assert abs(m.volume - 0.05**3) < 1e-12
    # two cubes sharing only an edge: a non-manifold edge no local repair can fix
    a = trimesh.creation.box(extents=[0.05] * 3)
    b = a.copy()
    b.apply_translation([0.05, 0.05, 0.0])
    both = trimesh.util.concatenate([a, b])
    m, rep = make_watertight(both.vertices, both.faces, remesh_pitch=0.002)
    assert rep.method == "voxel_remesh" and m.is_watertight and m.is_winding_consistent
    assert abs(m.volume / (2 * 0.05**3) - 1) < 0.05
    with pytest.raises(ObjectLoadError, match="not watertight"):
        make_watertight(both.vertices, both.faces, allow_remesh=False)


def _egad_like(root: Path) -> Path:
    folder = root / "egad_eval_set"
    folder.mkdir(parents=True)
    trimesh.creation.box(extents=[80.0, 60.0, 40.0]).export(folder / "good.obj")
    (folder / "empty.obj").write_text("")
    (folder / "nan.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n"
    )
    (folder / "flat.obj").write_text("v 0 0 0\nv 50 0 0\nv 50 50 0\nv 0 50 0\nf 1 2 3\nf 1 3 4\n")
    (folder / "garbage.obj").write_bytes(b"\x00\x01 not an obj \xff" * 10)
    return root


def test_bad_objects_skipped_with_reasons(tmp_path):
    root = _egad_like(tmp_path / "egad")
    cfg = {
        "name": "egad",
        "loader": "egad",
        "root": str(root),
        "units": "mm",
        "cache": False,
        "surface_samples": 64,
        "sdf": {"pitch": 0.004, "margin": 0.03},
    }
    objset = load_dataset(cfg)
    assert objset.names == ["empty", "flat", "garbage", "good", "nan"]
    with pytest.warns(UserWarning, match="skipping object"):
        objs = objset.objects
    assert [o.name for o in objs] == ["good"]
    assert np.allclose(objs[0].extents, [0.08, 0.06, 0.04])
    reasons = {n: why for n, _, why in objset.skipped}
    assert set(reasons) == {"empty", "flat", "garbage", "nan"}
    assert "empty" in reasons["empty"] and "NaN" in reasons["nan"]
    assert any(w in reasons["flat"] for w in ("zero volume", "watertight", "voxel"))
    assert all(str(root) in p for _, p, _ in objset.skipped)  # the reason names the file
    with pytest.raises(ObjectLoadError):
        objset.load(objset.names.index("nan"))


def test_random_urdfs_default_scale_and_nan_object_skipped():
    cfg = {
        "name": "random_urdfs",
        "loader": "random_urdfs",
        "units": "m",
        "cache": False,
        "surface_samples": 64,
        "sdf": {"pitch": 0.005, "margin": 0.03},
    }
    objset = load_dataset(cfg, names=["000", "168"])
    with pytest.warns(UserWarning, match="168"):
        objs = objset.objects
    assert [o.name for o in objs] == ["000"]
    ext = objs[0].extents
    assert 0.02 < ext.max() < 0.2  # 0.015 x the file's ~8 units
    assert objset.skipped[0][0] == "168" and "NaN" in objset.skipped[0][2]


def test_missing_root_names_the_config_key(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"dataset\.root="):
        load_dataset({"name": "ycb", "loader": "ycb", "root": None})
    with pytest.raises(FileNotFoundError, match=r"dataset\.root=.*does not exist"):
        load_dataset({"name": "ycb", "loader": "ycb", "root": str(tmp_path / "nope")})


def test_primitives_deterministic_and_graspable():
    a = primitive_specs(seed=3)
    b = primitive_specs(seed=3)
    assert a == b and primitive_specs(seed=4) != a
    assert {s.kind for s in a} == {"box", "cylinder", "sphere", "capsule"} and len(a) == 16
    for s in a:
        m = primitive_mesh(s)
        assert m.is_watertight and m.volume > 0
        assert 0.04 - 1e-9 <= m.extents.max() <= 0.12 + 1e-9 and m.extents.min() >= 0.04 - 1e-3
        assert mesh_hash(m.vertices, m.faces) == mesh_hash(
            *(lambda q: (q.vertices, q.faces))(primitive_mesh(s))
        )
    cfg = {
        "name": "primitives",
        "loader": "primitives",
        "generator_seed": 3,
        "cache": False,
        "surface_samples": 64,
        "sdf": {"pitch": 0.005, "margin": 0.03},
        "counts": {"box": 1, "sphere": 1},
        "splits": {"train": ["*_00"], "unseen": []},
    }
    objset = load_dataset(cfg, split="train")
    assert objset.names == ["box_00", "sphere_00"]
    objs = objset.objects
    assert all(o.info["repair_method"] == "merge" for o in objs)
    d, _ = objs[1].sdf.query(objs[1].center_of_mass[None])
    assert abs(float(d) + objs[1].extents.max() / 2) < 2e-3  # sphere: -radius at the centre


def test_split_patterns():
    names = [f"{i:03d}" for i in range(30)] + ["a_x", "b_y"]
    splits = {"unseen": ["02?", "a_*"], "train": ["*", "!@unseen"], "both": ["@unseen", "b_y"]}
    unseen = select_names(names, splits, "unseen")
    train = select_names(names, splits, "train")
    assert unseen == [f"{i:03d}" for i in range(20, 30)] + ["a_x"]
    assert set(train) == set(names) - set(unseen)
    assert select_names(names, splits, "both") == unseen + ["b_y"]
    assert select_names(names, splits, None) == names
    with pytest.raises(KeyError, match="no split"):
        select_names(names, splits, "val")


def test_configs_compose_and_splits_are_disjoint():
    from fingan.runtime import compose

    cfg = compose("objects")
    assert cfg.dataset.loader == "random_urdfs" and cfg.dataset.root is None and cfg.seed == 0
    for ds in ("ycb", "egad", "random_urdfs", "primitives"):
        c = compose("objects", [f"dataset={ds}"])
        assert c.dataset.loader == ds and c.dataset.sdf.margin >= 0.03
    ycb = compose("objects", ["dataset=ycb"]).dataset
    assert len(ycb.splits.unseen) == 6 and "!@unseen" in list(ycb.splits.train)
    assert compose("objects", ["dataset=egad"]).dataset.units == "mm"


def test_run_objects_writes_manifest(tmp_path):
    import pandas as pd

    from fingan.objects import run_objects
    from fingan.runtime import compose

    cfg = compose(
        "objects",
        [
            "names=[000,168]",
            f"output_dir={tmp_path}",
            "progress=false",
            "dataset.cache=false",
            "dataset.surface_samples=64",
            "dataset.sdf.pitch=0.005",
        ],
    )
    with pytest.warns(UserWarning, match="168"):
        res = run_objects(cfg)
    df = pd.read_csv(tmp_path / "manifest.csv", dtype={"name": str})
    assert list(df.name) == ["000", "168"] and list(df.status) == ["ok", "skipped"]
    assert "NaN" in df.reason[1] and df.watertight_after[0]
    assert 0.02 < df.loc[0, ["extent_x", "extent_y", "extent_z"]].max() < 0.2
    assert (tmp_path / "run.json").is_file() and res["n_ok"] == 1 and res["n_skipped"] == 1


# ---------------------------------------------------------------------------------- shared data


def test_ycb_loader_finds_36_metre_scale(shared):
    cfg = {
        "name": "ycb",
        "loader": "ycb",
        "root": str(shared / "datasets" / "ycb"),
        "cache": False,
        "surface_samples": 64,
        "sdf": {"pitch": 0.006, "margin": 0.03},
        "splits": {"unseen": ["025_mug"], "train": ["*", "!@unseen"]},
    }
    objset = load_dataset(cfg)
    assert len(objset.entries) == 36 and not objset.skipped
    assert len(load_dataset(cfg, split="train").entries) == 35
    for name in ("003_cracker_box", "025_mug"):  # one clean, one needing the fin repair
        obj = objset.get(name)
        assert obj.mesh.is_watertight and 0.05 < obj.extents.max() < 0.4
    assert np.allclose(objset.get("003_cracker_box").extents, [0.072, 0.164, 0.213], atol=0.003)


def test_egad_loader_finds_14_in_metres(shared):
    cfg = {
        "name": "egad",
        "loader": "egad",
        "root": str(shared / "datasets" / "egad"),
        "units": "mm",
        "cache": False,
        "surface_samples": 64,
        "sdf": {"pitch": 0.006, "margin": 0.03},
    }
    objset = load_dataset(cfg)
    assert objset.names == [
        "A0",
        "A2",
        "B1",
        "B4",
        "C2",
        "C6",
        "D1",
        "D3",
        "E3",
        "E4",
        "F0",
        "F5",
        "G5",
        "G6",
    ]
    obj = objset.load(13)
    assert obj.mesh.is_watertight and 0.08 < obj.extents.max() < 0.12


def test_shared_data_is_inside_the_plausible_extent_range(shared):
    """No YCB or EGAD object is refused by the default 5 mm - 1 m range (their own units configs)."""
    from fingan.runtime import compose

    for ds, n in (("ycb", 36), ("egad", 14)):
        cfg = compose("objects", [f"dataset={ds}", f"dataset.root={shared / 'datasets' / ds}"]).dataset
        ext = _max_extents_in_metres(cfg)
        assert len(ext) == n and 0.05 < min(ext.values()) and max(ext.values()) < 0.4, ds


def test_marching_tetrahedra_matches_the_reference_level_set():
    """The vectorised marching tetrahedra (perception's surface extraction) against manifold3d's
    level set (`grid_level_set`, the slow reference) and the analytic sphere: closed, consistently
    wound outward, within a fraction of a node spacing of the sphere, the same volume; two separate
    blobs give two bodies; an empty field is refused."""
    from fingan.objects.mesh import grid_level_set, marching_tetrahedra
    from fingan.objects import ObjectLoadError

    n, pitch, r = 40, 0.002, 0.028
    x = np.arange(n) * pitch
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    c = np.full(3, 0.5 * (n - 1) * pitch) + [0.0003, -0.0002, 0.0001]  # off the node lattice
    f = r - np.sqrt((X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2)
    fast = marching_tetrahedra(f, np.zeros(3), pitch, 0.0)
    ref = grid_level_set(f, np.zeros(3), pitch, 0.0)
    assert fast.is_watertight and fast.is_winding_consistent and fast.volume > 0
    exact = 4.0 / 3.0 * np.pi * r**3
    assert abs(fast.volume - exact) / exact < 0.01
    assert abs(fast.volume - ref.volume) / ref.volume < 0.01
    dev = np.abs(np.linalg.norm(fast.vertices - c, axis=1) - r)
    assert dev.max() < 0.1 * pitch  # linear interpolation of a smooth field: far below a node
    # outward normals: every face normal points away from the centre
    assert (np.einsum("ij,ij->i", fast.face_normals, fast.triangles_center - c) > 0).mean() > 0.999
    two = np.maximum(
        0.01 - np.sqrt((X - 0.02) ** 2 + (Y - 0.04) ** 2 + (Z - 0.04) ** 2),
        0.01 - np.sqrt((X - 0.06) ** 2 + (Y - 0.04) ** 2 + (Z - 0.04) ** 2),
    )
    m2 = marching_tetrahedra(two, np.zeros(3), pitch, 0.0)
    assert m2.is_watertight and len(m2.split(only_watertight=True)) == 2
    with pytest.raises(ObjectLoadError, match="empty"):
        marching_tetrahedra(-np.ones((4, 4, 4)), np.zeros(3), pitch, 0.0)


def test_a_union_dataset_joins_its_parts_with_their_own_settings():
    """loader=union: each split is the parts' split in order, each object keeps its part's name and
    load options (density here), explicit names may come from any part, duplicates are refused."""
    from fingan.objects import load_dataset

    prim = {
        "name": "primitives",
        "loader": "primitives",
        "counts": {"box": 2, "sphere": 2},
        "units": "m",
        "splits": {"train": ["*_00"], "unseen": ["*_01"]},
        "density": 200.0,
    }
    urdf = {
        "name": "random_urdfs",
        "loader": "random_urdfs",
        "max_objects": 3,
        "density": 900.0,
        "splits": {"train": ["[0-8]??"], "unseen": ["9??"]},
    }
    union = {"name": "mix", "loader": "union", "parts": {"primitives": prim, "random_urdfs": urdf}}
    train = load_dataset(union, split="train")
    assert train.names == ["box_00", "sphere_00", "000", "001", "002"]
    assert [e.dataset for e in train.entries] == ["primitives"] * 2 + ["random_urdfs"] * 3
    box, u = train.get("box_00"), train.get("000")
    assert box.mass == pytest.approx(200.0 * box.volume, rel=1e-6)
    assert u.mass == pytest.approx(900.0 * u.volume, rel=1e-6)
    assert load_dataset(union, split="unseen").names == ["box_01", "sphere_01", "900", "901", "902"]
    assert load_dataset(union, names=["sphere_01", "905"]).names == ["sphere_01", "905"]
    assert len(load_dataset({**union, "max_objects": 4}, split="train").entries) == 4
    with pytest.raises(KeyError, match="no objects named"):
        load_dataset(union, names=["nothing_like_it"])
    with pytest.raises(ValueError, match="more than one part"):
        load_dataset({"name": "twice", "loader": "union", "parts": {"a": prim, "b": prim}}, split="train")
