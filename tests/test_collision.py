"""Object collision geometry (fingan.sim.assets): CoACD decomposition, its cache, the bulge metric
against the true mesh, and the collision margin PyBullet applies."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

pytest.importorskip("coacd")
pytest.importorskip("pybullet")

from fingan.sim import HandSpec, SimObject, SimSettings  # noqa: E402
from fingan.sim.assets import (  # noqa: E402
    collision_bulge,
    collision_file,
    collision_key,
    collision_parts,
    read_parts,
)
from fingan.sim.scene import GraspScene  # noqa: E402
from fingan.winding import inside_mesh  # noqa: E402


def _l_shape() -> trimesh.Trimesh:
    """An L: a 10 x 4 x 4 cm bar with a 4 x 4 x 10 cm post on one end (a 90 deg inner corner)."""
    bar = trimesh.creation.box((0.1, 0.04, 0.04))
    post = trimesh.creation.box((0.04, 0.04, 0.1))
    post.apply_translation((-0.03, 0, 0.07))
    return bar.union(post)


PRIMITIVES = {
    "box": lambda: trimesh.creation.box((0.08, 0.06, 0.06)),
    "cylinder": lambda: trimesh.creation.cylinder(0.03, 0.1, sections=32),
    "l_shape": _l_shape,
}


@pytest.mark.parametrize("name", sorted(PRIMITIVES))
def test_coacd_parts_are_convex_tight_and_cover_the_mesh(name, tmp_path):
    mesh = PRIMITIVES[name]()
    assert mesh.is_volume
    obj = SimObject.from_mesh(mesh, name=name)
    s = SimSettings(collision="coacd", cache_dir=str(tmp_path))
    parts = collision_parts(obj, s)
    assert len(parts) >= (2 if name == "l_shape" else 1)
    for v, f in parts:
        assert v.dtype == np.float64 and v.shape[1] == 3 and f.dtype == np.int64 and f.shape[1] == 3
        part = trimesh.Trimesh(v, f, process=False)
        # convex: every vertex is a hull vertex and the part's volume is its hull's
        assert part.volume == pytest.approx(part.convex_hull.volume, rel=1e-6)
        assert len(trimesh.convex.hull_points(v)) == len(np.unique(v, axis=0))
    b = collision_bulge(obj, parts, n_samples=8000)
    assert b["bulge_p90_m"] <= 0.001
    assert b["covered_fraction"] >= 0.99
    assert b["missed_fraction"] <= 0.01
    # The union covers the mesh's interior: uniform interior samples lie inside some part.
    rng = np.random.default_rng(1)
    pts = rng.uniform(mesh.bounds[0], mesh.bounds[1], size=(4000, 3))
    pts = pts[inside_mesh(mesh.vertices, mesh.faces, pts)]
    in_any = np.zeros(len(pts), dtype=bool)
    for v, f in parts:
        in_any |= inside_mesh(v, f, pts)
    assert in_any.mean() >= 0.99
    if name == "l_shape":  # the single hull fills the inner corner: that is what the parts avoid
        hull = collision_parts(obj, SimSettings(collision="hull", cache_dir=str(tmp_path)))
        assert len(hull) == 1 and collision_bulge(obj, hull, n_samples=8000)["bulge_p90_m"] > 0.01


def test_cache_round_trips_and_keys_follow_the_settings(tmp_path):
    obj = SimObject.from_mesh(_l_shape(), name="l")
    s = SimSettings(collision="coacd", hull_tolerance=0.0, cache_dir=str(tmp_path))
    f = collision_file(obj, s)
    assert f.parent == tmp_path and f.name == f"{collision_key(obj, s)}.obj"
    mtime = f.stat().st_mtime_ns
    first = collision_parts(obj, s)
    second = collision_parts(obj, s)  # read from the file, not recomputed
    assert f.stat().st_mtime_ns == mtime and collision_file(obj, s) == f
    assert len(first) == len(second)
    for (v1, f1), (v2, f2) in zip(first, second):
        assert np.array_equal(v1, v2) and np.array_equal(f1, f2)
    assert list(tmp_path.glob("*.tmp")) == []
    # the file is what PyBullet reads: one `o` group per part
    assert f.read_text().count("o part_") == len(first) and len(read_parts(f)) == len(first)
    # settings that shape the geometry change the key; others (friction, margin) do not
    assert collision_key(obj, SimSettings(collision="coacd", coacd_threshold=0.05)) != collision_key(obj, s)
    assert collision_key(obj, SimSettings(collision="vhacd")) != collision_key(obj, s)
    assert collision_key(
        obj, SimSettings(friction=0.9, collision_margin=0.002, hull_tolerance=0.001)
    ) == collision_key(obj, SimSettings())
    other = SimObject.from_mesh(trimesh.creation.box((0.05, 0.05, 0.05)))
    assert collision_key(other, s) != collision_key(obj, s)


def test_bulge_of_a_known_offset_copy():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    obj = SimObject.from_mesh(sphere)
    big = sphere.copy()
    big.apply_scale(1.04)  # every point 2 mm out (radius 5 cm -> 5.2 cm)
    b = collision_bulge(obj, [(big.vertices, big.faces)], n_samples=5000)
    assert b["bulge_median_m"] == pytest.approx(0.002, abs=5e-5)
    assert b["bulge_p90_m"] == pytest.approx(0.002, abs=5e-5)
    assert b["bulge_max_m"] == pytest.approx(0.002, abs=1e-4)
    assert b["outside_fraction"] == 1.0 and b["covered_fraction"] == 1.0 and b["missed_fraction"] == 0.0
    exact = collision_bulge(obj, [(sphere.vertices, sphere.faces)], n_samples=5000)
    assert exact["bulge_p90_m"] == 0.0 and exact["outside_fraction"] == 0.0


def test_bulge_counts_what_the_parts_miss():
    """Half of a 10 cm cube as the only part: half the volume covered; the mesh surface farther than
    2 mm from it is the far face plus 4.8 cm of each side: (1 + 4 x 0.48) / 6 of the area."""
    cube = trimesh.creation.box((0.1, 0.1, 0.1))
    half = trimesh.creation.box((0.05, 0.1, 0.1))
    half.apply_translation((-0.025, 0, 0))
    b = collision_bulge(SimObject.from_mesh(cube), [(half.vertices, half.faces)], n_samples=20000)
    assert b["covered_fraction"] == pytest.approx(0.5, abs=0.02)
    assert b["missed_fraction"] == pytest.approx((1 + 4 * 0.48) / 6, abs=0.015)
    assert b["miss_max_m"] == pytest.approx(0.05, abs=1e-3)
    assert b["bulge_max_m"] == 0.0
    # two overlapping parts: the faces inside the other part are not the union's surface
    a = trimesh.creation.box((0.06, 0.1, 0.1))
    a.apply_translation((-0.02, 0, 0))
    c = trimesh.creation.box((0.06, 0.1, 0.1))
    c.apply_translation((0.02, 0, 0))
    both = collision_bulge(SimObject.from_mesh(cube), [(a.vertices, a.faces), (c.vertices, c.faces)])
    assert both["n_parts"] == 2 and both["outside_fraction"] == 0.0 and both["missed_fraction"] == 0.0


def _rest_height(path, margin):
    """Height above the top face (z = 0.05) at which a 1 cm ball rests on the decomposition."""
    import pybullet as p

    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        body = p.createMultiBody(
            0,
            p.createCollisionShape(p.GEOM_MESH, fileName=str(path), physicsClientId=cid),
            physicsClientId=cid,
        )
        if margin is not None:
            p.changeDynamics(body, -1, collisionMargin=margin, physicsClientId=cid)
        ball = p.createMultiBody(
            0.01,
            p.createCollisionShape(p.GEOM_SPHERE, radius=0.01, physicsClientId=cid),
            basePosition=[0.02, 0, 0.08],
            physicsClientId=cid,
        )
        for _ in range(400):
            p.stepSimulation(physicsClientId=cid)
        return p.getBasePositionAndOrientation(ball, physicsClientId=cid)[0][2] - 0.01 - 0.05
    finally:
        p.disconnect(cid)


def test_collision_margin_reaches_the_convex_parts(tmp_path):
    """Two overlapping boxes (a two-part compound): PyBullet's default 1 mm margin keeps a resting ball
    1 mm off the face; changeDynamics(collisionMargin=m) makes that m on every child shape, and the
    scene sets sim.collision_margin on the object."""
    cube = trimesh.creation.box((0.1, 0.1, 0.1))
    a = trimesh.creation.box((0.06, 0.1, 0.1))
    a.apply_translation((-0.02, 0, 0))
    c = trimesh.creation.box((0.06, 0.1, 0.1))
    c.apply_translation((0.02, 0, 0))
    from fingan.sim.assets import write_parts

    path = tmp_path / "two.obj"
    write_parts(path, [(a.vertices, a.faces), (c.vertices, c.faces)])
    assert _rest_height(path, None) == pytest.approx(0.001, abs=1e-4)
    for m in (0.0, 0.0005, 0.002):
        assert _rest_height(path, m) == pytest.approx(m, abs=1e-4)

    import pybullet as p

    s = SimSettings(collision="coacd", collision_margin=0.0005, cache_dir=str(tmp_path))
    far = np.eye(4)
    far[:3, 3] = (0.0, 0.0, -0.5)  # the hand well away from the object
    sc = GraspScene(HandSpec.from_cfg("bh280"), SimObject.from_mesh(cube), s, np.eye(4), far, np.zeros(7))
    assert p.getDynamicsInfo(sc.body, -1, physicsClientId=sc.cid)[11] == pytest.approx(0.0005)


def test_a_crashing_decomposition_fails_only_its_object(monkeypatch):
    """CoACD is native code that can segfault on a mesh: it runs in a child process, so a crash is a
    RuntimeError naming the object (simulate_table turns it into error rows), not a dead worker."""
    import os
    import signal

    from fingan.sim import assets

    def crash(obj, s):
        os.kill(os.getpid(), signal.SIGSEGV)

    monkeypatch.setattr(assets, "_coacd_parts", crash)
    box = SimObject.from_mesh(trimesh.creation.box((0.05, 0.05, 0.05)), name="crashing_box")
    with pytest.raises(RuntimeError, match="crashed on object 'crashing_box'"):
        assets.decompose(box, SimSettings(collision="coacd"))


def test_a_decomposition_that_takes_too_long_is_stopped(monkeypatch):
    import time

    from fingan.sim import assets

    monkeypatch.setattr(assets, "_coacd_parts", lambda obj, s: time.sleep(30))
    box = SimObject.from_mesh(trimesh.creation.box((0.05, 0.05, 0.05)), name="slow_box")
    start = time.perf_counter()
    with pytest.raises(RuntimeError, match="slow_box.*took over 1 s"):
        assets.decompose(box, SimSettings(collision="coacd", decomposition_timeout=1.0))
    assert time.perf_counter() - start < 10


def test_a_failed_decomposition_is_not_tried_again_in_the_process(monkeypatch, tmp_path):
    """Every grasp of an object asks for its geometry: after one timeout the next ask fails at once,
    with the same message, instead of waiting out the timeout again."""
    import time

    from fingan.sim import assets

    monkeypatch.setattr(assets, "_coacd_parts", lambda obj, s: time.sleep(30))
    monkeypatch.setattr(assets, "_FAILED_DECOMPOSITIONS", {})
    box = trimesh.boolean.union(
        [trimesh.creation.box((0.08, 0.03, 0.03)), trimesh.creation.box((0.03, 0.08, 0.03))],
        engine="manifold",
    )  # not convex: the hull-first test sends it to CoACD
    obj = SimObject.from_mesh(box, name="stuck_ell")
    s = SimSettings(
        collision="coacd", decomposition_timeout=1.0, cache_dir=str(tmp_path), collision_fallback=[]
    )
    with pytest.raises(RuntimeError, match="took over 1 s") as first:
        assets.collision_file(obj, s)
    start = time.perf_counter()
    with pytest.raises(RuntimeError) as again:
        assets.collision_file(obj, s)
    assert time.perf_counter() - start < 0.5 and str(again.value) == str(first.value)
    # a new process (its memory cleared) reads the recorded failure: at once again
    monkeypatch.setattr(assets, "_FAILED_DECOMPOSITIONS", {})
    start = time.perf_counter()
    with pytest.raises(RuntimeError, match="took over 1 s"):
        assets.collision_file(obj, s)
    assert time.perf_counter() - start < 0.5
    # a longer timeout is a new try (the stub now returns at once: CoACD's "parts")
    calls = []
    monkeypatch.setattr(assets, "_FAILED_DECOMPOSITIONS", {})
    monkeypatch.setattr(assets, "_coacd_parts", lambda o, st: calls.append(1) or assets._hull_parts(o, st))
    monkeypatch.setattr(assets, "_isolated", lambda fn, o, st: fn(o, st))
    longer = SimSettings(
        collision="coacd", decomposition_timeout=2.0, cache_dir=str(tmp_path), collision_fallback=[]
    )
    assert assets.collision_file(obj, longer).is_file() and calls == [1]


def test_a_failed_decomposition_falls_back_to_vhacd(monkeypatch, tmp_path, caplog):
    """sim.collision_fallback: where CoACD crashes (at both its settings), the object still gets
    collision geometry, VHACD's (its own cache key), with a warning naming the object; [] keeps the
    error."""
    import logging

    from fingan.sim import assets

    def crash(obj, s):
        raise RuntimeError(f"the coacd decomposition crashed on object {obj.name!r} (exit -11)")

    monkeypatch.setattr(assets, "_FAILED_DECOMPOSITIONS", {})
    monkeypatch.setattr(
        assets, "_isolated", lambda fn, o, st: crash(o, st) if fn is assets._coacd_parts else fn(o, st)
    )
    ell = trimesh.boolean.union(
        [trimesh.creation.box((0.08, 0.03, 0.03)), trimesh.creation.box((0.03, 0.08, 0.03))],
        engine="manifold",
    )
    obj = SimObject.from_mesh(ell, name="crashing_ell")
    s = SimSettings(collision="coacd", cache_dir=str(tmp_path))
    assert s.collision_fallback == ["coacd_coarse", "vhacd"]  # the default: the coarse CoACD crashes too
    monkeypatch.setattr(assets, "_FALLBACK_WARNED", set())
    with caplog.at_level(logging.WARNING, logger="fingan.sim.assets"):
        path = assets.collision_file(obj, s)
        assert assets.collision_file(obj, s) == path  # every grasp asks again: one warning
    # one warning per fallback step (CoACD -> coarse CoACD -> VHACD), not one per ask
    assert path.name.startswith("vhacd-") and caplog.text.count("crashing_ell' uses") == 2
    assert "fallback coacd_coarse" in caplog.text and "fallback vhacd" in caplog.text
    assert assets.collision_method(obj, s) == "vhacd"
    parts = assets.read_parts(path)
    assert len(parts) >= 2  # VHACD's parts keep the notch, unlike one hull
    # a simulated grasp says which geometry it ran on (the sim_collision column)
    from fingan.sim import HandSpec, simulate_grasp

    res = simulate_grasp(HandSpec.from_cfg("bh280"), obj, [0.3, 0.0, 0.0], [0, 0, 0], [0.0] * 7, s)
    assert res.reason == "close_failed" and res.collision == "vhacd"
    with pytest.raises(RuntimeError, match="crashed on object 'crashing_ell'"):
        assets.collision_file(
            obj, SimSettings(collision="coacd", cache_dir=str(tmp_path), collision_fallback=[])
        )
    with pytest.raises(ValueError, match="collision_fallback"):
        SimSettings(collision_fallback=["coacd"])


def test_a_decomposition_too_slow_at_full_settings_falls_back_to_coarse_coacd(monkeypatch, tmp_path):
    """The first fallback: CoACD at the coacd_coarse_* settings (where the full search runs out of
    time), cached under its own key and reported as coacd_coarse; its parts hug the mesh."""
    from fingan.sim import assets

    full = SimSettings(cache_dir=str(tmp_path), coacd_hull_first=False)
    real = assets._isolated

    def slow_full(fn, o, st):
        if fn is assets._coacd_parts and st.coacd_threshold == full.coacd_threshold:
            raise RuntimeError(
                f"the coacd decomposition of object {o.name!r} took over 300 s (sim.decomposition_timeout)"
            )
        return real(fn, o, st)

    monkeypatch.setattr(assets, "_FAILED_DECOMPOSITIONS", {})
    monkeypatch.setattr(assets, "_isolated", slow_full)
    ell = trimesh.boolean.union(
        [trimesh.creation.box((0.08, 0.03, 0.03)), trimesh.creation.box((0.03, 0.08, 0.03))],
        engine="manifold",
    )
    obj = SimObject.from_mesh(ell, name="slow_ell")
    path = assets.collision_file(obj, full)
    assert path.name.startswith("coacd-") and not path.name.startswith(assets.collision_key(obj, full))
    assert assets.collision_method(obj, full) == "coacd_coarse"
    b = assets.collision_bulge(obj, assets.read_parts(path), n_samples=4000)
    assert b["bulge_p90_m"] <= 0.001 and b["covered_fraction"] > 0.98


def test_coacd_takes_the_hull_where_the_hull_is_tight(tmp_path):
    """sim.coacd_hull_first: a sphere's convex hull hugs it (bulge ~0): the hull's one part, no CoACD
    run, and the verdict cached beside the CoACD key; an L-shaped block's hull fills its notch (bulge
    of centimetres): CoACD decomposes it; with the option off, CoACD runs on the sphere too."""
    import fingan.sim.assets as assets

    sphere = SimObject.from_mesh(trimesh.creation.icosphere(subdivisions=3, radius=0.04), name="ball")
    s = SimSettings(cache_dir=str(tmp_path), decomposition_timeout=120.0)
    f = assets.collision_file(sphere, s)
    assert f.name.startswith("hull-") and len(assets.read_parts(f)) == 1
    assert not list(tmp_path.glob("coacd-*.obj"))  # CoACD never ran
    verdict = tmp_path / f"{assets.collision_key(sphere, s)}.hull.json"
    assert verdict.is_file() and '"hull": true' in verdict.read_text()
    L = trimesh.boolean.union(
        [trimesh.creation.box((0.08, 0.03, 0.03)), trimesh.creation.box((0.03, 0.08, 0.03))],
        engine="manifold",
    )
    block = SimObject.from_mesh(L, name="ell")
    assert assets.hull_if_tight(block, s, tmp_path) is None
    assert '"hull": false' in (tmp_path / f"{assets.collision_key(block, s)}.hull.json").read_text()
    off = SimSettings(cache_dir=str(tmp_path / "off"), coacd_hull_first=False, decomposition_timeout=120.0)
    assert assets.collision_file(sphere, off).name.startswith("coacd-")


def test_a_capped_hull_keeps_its_vertex_budget_and_stays_inside(tmp_path):
    """sim.hull_max_vertices: the hull of a farthest-point subset of the hull's vertices: at most the
    cap, a subset of the full hull's vertices (so inside it: it never bulges further), and still the
    sphere's shape (every vertex on the sphere)."""
    from fingan.sim.assets import collision_parts

    ball = SimObject.from_mesh(trimesh.creation.icosphere(subdivisions=4, radius=0.05), name="ball")
    full = collision_parts(ball, SimSettings(collision="hull", hull_tolerance=0.0, cache_dir=str(tmp_path)))
    capped = collision_parts(
        ball, SimSettings(collision="hull", hull_max_vertices=64, hull_tolerance=0.0, cache_dir=str(tmp_path))
    )
    assert len(full[0][0]) > 64 and len(capped[0][0]) <= 64
    full_set = {tuple(np.round(v, 9)) for v in full[0][0]}
    assert all(tuple(np.round(v, 9)) in full_set for v in capped[0][0])
    assert np.allclose(np.linalg.norm(capped[0][0], axis=1), 0.05, atol=1e-6)
    assert trimesh.Trimesh(*capped[0]).volume < trimesh.Trimesh(*full[0]).volume


def test_a_thinned_hull_is_inside_the_full_one_within_its_tolerance():
    """thin_hull on a finely tessellated ball (10242 vertices on a 3 cm sphere): its vertices are a
    subset of the ball's, so it is inside the sphere; every face plane is at least R - tol from the
    centre (analytic: the thinned hull contains the ball of radius R - tol); a few hundred vertices
    remain. A box keeps its 8 corners exactly; tolerance 0 keeps the full hull."""
    from fingan.sim.assets import thin_hull

    R, tol = 0.03, 0.0003
    ball = trimesh.creation.icosphere(subdivisions=5, radius=R)
    V, F = thin_hull(ball.vertices, tol)
    full = {tuple(np.round(v, 12)) for v in ball.vertices}
    assert all(tuple(np.round(v, 12)) in full for v in V)
    assert 50 < len(V) < 1000 < len(ball.vertices)
    tri = trimesh.Trimesh(V, F, process=False)
    assert tri.is_watertight and tri.volume > 0  # closed, outward faces
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    offsets = np.einsum("ij,ij->i", n / np.linalg.norm(n, axis=1, keepdims=True), V[F[:, 0]])
    assert offsets.min() >= R - tol - 1e-9 and offsets.min() < R - 0.3 * tol  # within tol, and thinned
    coarser, _ = thin_hull(ball.vertices, 3 * tol)
    assert len(coarser) < len(V)
    box = trimesh.creation.box((0.08, 0.06, 0.04)).subdivide().subdivide()  # corners + coplanar points
    Vb, _ = thin_hull(box.vertices, tol)
    assert len(Vb) == 8 and np.allclose(np.sort(np.abs(Vb), axis=0), [[0.04, 0.03, 0.02]] * 8)
    Vf, _ = thin_hull(ball.vertices, 0.0)
    assert len(Vf) == len(ball.vertices)


def test_thinning_is_cached_beside_the_decomposition_and_never_reruns_it(tmp_path, monkeypatch):
    """sim.hull_tolerance: collision_file gives `<key>.thin<um>um.obj` beside the decomposition; a
    second tolerance thins the same cached decomposition again (no new CoACD run) into its own file;
    every thinned part has no more vertices than its source part."""
    import fingan.sim.assets as assets

    obj = SimObject.from_mesh(_l_shape(), name="l")
    s = SimSettings(cache_dir=str(tmp_path), hull_tolerance=0.0003)
    thin = collision_file(obj, s)
    src = tmp_path / f"{collision_key(obj, s)}.obj"
    assert src.is_file() and thin == tmp_path / f"{src.stem}.thin300um.obj"
    calls = []
    monkeypatch.setattr(assets, "decompose", lambda *a, **k: calls.append(a) or [])
    coarse = collision_file(obj, SimSettings(cache_dir=str(tmp_path), hull_tolerance=0.001))
    assert coarse.name == f"{src.stem}.thin1000um.obj" and calls == []
    full, thinned = read_parts(src), read_parts(thin)
    assert len(full) == len(thinned) and all(len(a[0]) >= len(b[0]) for a, b in zip(full, thinned))
    assert collision_file(obj, s) == thin and calls == []


def test_simulated_mass_is_clamped_measured_or_not():
    """A measured mass is simulated as it is inside [mass_min, mass_max] and clamped outside (the
    solver drops a 6 g object between 33-58 g finger links); a density mass the same way."""
    import dataclasses

    box = SimObject.from_mesh(trimesh.creation.box((0.1, 0.1, 0.1)))  # 1e-3 m^3
    s = SimSettings()
    assert dataclasses.replace(box, mass_kg=0.411).mass(s.density, s.mass_min, s.mass_max) == 0.411
    assert dataclasses.replace(box, mass_kg=0.0062).mass(s.density, s.mass_min, s.mass_max) == s.mass_min
    assert dataclasses.replace(box, mass_kg=5.0).mass(s.density, s.mass_min, s.mass_max) == s.mass_max
    assert box.mass(500.0, s.mass_min, s.mass_max) == pytest.approx(0.5)
    assert box.mass(1.0, s.mass_min, s.mass_max) == s.mass_min
