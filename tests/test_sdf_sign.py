"""SDF signs: the winding number against analytic cases and a naive torch reference; grids signed
by it agree with the exact winding number near the surface and are bitwise reproducible."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
import trimesh

from fingan.objects import SDFSettings, build_sdf, load_dataset
from fingan.objects.sdf import sign_check
from fingan.runtime import compose
from fingan.winding import inside_mesh, winding_number, winding_number_exact, winding_number_reference


def _torus():
    return trimesh.creation.torus(major_radius=0.05, minor_radius=0.02, major_sections=48, minor_sections=24)


def test_reference_winding_number_analytic_box():
    box = trimesh.creation.box(extents=[0.1, 0.06, 0.04])
    pts = np.array([[0, 0, 0], [0.049, 0.029, 0.019], [0.051, 0, 0], [0.3, 0.2, -0.1]])
    w = winding_number_reference(
        torch.from_numpy(box.vertices), torch.from_numpy(box.faces), torch.from_numpy(pts)
    ).numpy()
    assert np.allclose(w, [1, 1, 0, 0], atol=1e-9)
    # reversed orientation: -1 inside (the rule "inside when w > 0.5" then says outside)
    w_rev = winding_number_reference(
        torch.from_numpy(box.vertices), torch.from_numpy(box.faces[:, ::-1].copy()), torch.from_numpy(pts[:1])
    ).numpy()
    assert np.allclose(w_rev, -1, atol=1e-9)


def test_libigl_winding_numbers_match_torch_reference_on_nonconvex_mesh():
    mesh = _torus()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.08, 0.08, size=(3000, 3)) * [1, 1, 0.4]
    ref = winding_number_reference(
        torch.from_numpy(mesh.vertices), torch.from_numpy(mesh.faces), torch.from_numpy(pts)
    ).numpy()
    assert np.allclose(winding_number_exact(mesh.vertices, mesh.faces, pts), ref, atol=1e-9)
    fast = winding_number(mesh.vertices, mesh.faces, pts)
    assert np.abs(fast - ref).max() < 0.05
    assert np.array_equal(inside_mesh(mesh.vertices, mesh.faces, pts), ref > 0.5)
    # the torus hole (the origin) is outside, the tube's core inside
    core = winding_number_exact(mesh.vertices, mesh.faces, np.array([[0, 0, 0], [0.05, 0, 0]]))
    assert np.allclose(core, [0, 1], atol=1e-9)


def test_winding_number_robust_to_a_small_hole():
    """A sphere with 1 % of its faces removed: the interior still reads > 0.5, the outside < 0.5
    (ray parity flips along every ray through a hole)."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    keep = np.ones(len(mesh.faces), bool)
    keep[np.argsort(mesh.triangles_center[:, 2])[-50:]] = False  # a hole at the top
    V, F = mesh.vertices, mesh.faces[keep]
    inner = np.array([[0, 0, 0], [0, 0, 0.03], [0.03, 0, 0], [0, 0, -0.045]])
    outer = np.array([[0, 0, 0.08], [0.07, 0, 0], [0, 0, -0.06]])
    assert (winding_number_exact(V, F, inner) > 0.5).all()
    assert (winding_number_exact(V, F, outer) < 0.5).all()
    assert inside_mesh(V, F, inner).all() and not inside_mesh(V, F, outer).any()


def test_torus_grid_signs_exact_near_surface_and_bitwise_reproducible():
    mesh = _torus()
    s = SDFSettings(pitch=0.002, margin=0.02)
    g1 = build_sdf(mesh.vertices, mesh.faces, s)
    check = sign_check(g1, mesh.vertices, mesh.faces, within=0.003)
    assert check["near_nodes"] > 5000 and check["sign_flips"] == 0 and check["sign_uncertain"] == 0
    # every node, not only the band: the sign is the exact winding number's (nodes within
    # float noise of the surface, e.g. on a vertex, excluded: their sign is a convention)
    w = winding_number_exact(mesh.vertices, mesh.faces, g1.nodes().reshape(-1, 3))
    off = np.abs(g1.values.reshape(-1)) >= 1e-6
    assert off.sum() > 0.99 * off.size
    assert np.array_equal((g1.values.reshape(-1) < 0)[off], (w > 0.5)[off])
    g2 = build_sdf(mesh.vertices, mesh.faces, s)
    assert g1.packed.numpy().tobytes() == g2.packed.numpy().tobytes()


def _check_dataset(objs) -> dict[str, dict]:
    out = {}
    for obj in objs:
        assert obj.mesh.is_watertight, obj.name
        out[obj.name] = sign_check(obj.sdf, obj.mesh.vertices, obj.mesh.faces, within=0.003)
    return out


# The objects the default pipeline (profile=quick) uses: 12 train + 4 unseen random_urdfs.
DEFAULT_OBJECTS = [f"{i:03d}" for i in range(12)] + [f"{i:03d}" for i in range(900, 904)]


def test_default_objects_signs_match_exact_winding_number(tmp_path):
    cfg = compose("objects", [f"dataset.cache_dir={tmp_path}"]).dataset
    objs = load_dataset(cfg, names=DEFAULT_OBJECTS)
    checks = _check_dataset(objs)
    assert sorted(checks) == DEFAULT_OBJECTS
    bad = {k: v for k, v in checks.items() if v["sign_flips"] or v["sign_uncertain"]}
    assert not bad, bad
    assert all(v["near_nodes"] > 1000 for v in checks.values())


def test_default_object_builds_are_bitwise_equal():
    cfg = compose("objects").dataset
    obj = load_dataset({**dict(cfg), "cache": False}, names=["000"]).get("000")
    s = SDFSettings.from_cfg(cfg.sdf)
    V, F = obj.mesh.vertices, obj.mesh.faces
    builds = [build_sdf(V, F, s).packed.numpy().tobytes() for _ in range(3)]
    assert builds[0] == builds[1] == builds[2]


@pytest.mark.shared
@pytest.mark.slow
@pytest.mark.parametrize("dataset", ["ycb", "egad"])
def test_shared_objects_signs_match_exact_winding_number(shared, dataset, tmp_path):
    cfg = compose(
        "objects",
        [
            f"dataset={dataset}",
            f"dataset.root={shared / 'datasets' / dataset}",
            "dataset.max_objects=null",
            f"dataset.cache_dir={tmp_path}",
        ],
    ).dataset
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        objs = load_dataset(cfg)
        checks = _check_dataset(objs)
    assert len(checks) == {"ycb": 36, "egad": 14}[dataset] and not objs.skipped
    bad = {k: v for k, v in checks.items() if v["sign_flips"]}
    assert not bad, bad
