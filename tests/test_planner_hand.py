"""The annealing planner with the project's real BH8-280 hand model and an SDF-grid object."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from fingan.paths import CONF_DIR
from fingan.planner.planning import plan_grasps

hand_mod = pytest.importorskip("fingan.hand")
sdf_mod = pytest.importorskip("fingan.objects.sdf")


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def hand():
    try:
        return hand_mod.load_hand("bh280")
    except Exception as exc:  # the hand assets are another engineer's work in progress
        pytest.skip(f"fingan.hand.load_hand('bh280') unavailable: {exc}")


class BoxObject:
    """A 6 x 6 x 10 cm box with a real `SDFGrid`, exposing the GraspObject contract the planner uses."""

    def __init__(self):
        import trimesh

        mesh = trimesh.creation.box(extents=(0.06, 0.06, 0.10))
        self.mesh = mesh
        self.sdf = sdf_mod.build_sdf(mesh.vertices, mesh.faces, sdf_mod.SDFSettings(pitch=0.003), mesh=mesh)
        self.center_of_mass = np.asarray(mesh.center_mass, dtype=np.float64)
        self.max_radius = float(np.linalg.norm(mesh.vertices - self.center_of_mass, axis=1).max())


@pytest.fixture(scope="module")
def box():
    return BoxObject()


def _cfg(**over):
    cfg = OmegaConf.load(CONF_DIR / "baseline" / "annealing.yaml")
    for k, v in {"steps": 30000 + 32 * 41, "n_chains": 32, "keep_best": 50, **over}.items():
        OmegaConf.update(cfg, k, v)
    return cfg


def test_hand_contacts_with_real_hand_improves_and_stays_legal(hand, box):
    res = plan_grasps(hand, box, _cfg(energy="hand_contacts"), seed=0)
    assert len(res) > 0
    assert float(res.energies[0]) < 0.6 * float(res.info["history_mean"][0])
    # kept candidates are collision-free: no hand surface sample deeper than the tolerance
    d, _ = box.sdf.query(hand.surface_points(res.poses, res.q)[0])
    assert float(d.min()) >= -0.002 - 1e-4
    assert torch.all(res.q >= hand.joint_lower - 1e-6) and torch.all(res.q <= hand.joint_upper + 1e-6)
    # the eigengrasp coupling holds for every candidate: distal = ratio * proximal
    from fingan.planner.eigengrasps import DISTAL_RATIO

    assert torch.allclose(res.q[:, 4:], DISTAL_RATIO * res.q[:, 1:4], atol=1e-5)


def test_potential_quality_with_real_hand_finds_force_closure_states(hand, box):
    res = plan_grasps(hand, box, _cfg(energy="potential_quality", **{"init.standoff": 0.0}), seed=1)
    assert len(res) > 0
    # energies are -epsilon of the scaled virtual-contact wrenches (GraspIt), 1 when not force-closure
    eps = res.terms["epsilon"].double()
    assert torch.allclose(res.terms["total"].double(), res.energies, atol=1e-4)
    assert float(eps[0]) > 0 and float(res.energies[0]) == pytest.approx(-float(eps[0]), abs=1e-5)
    assert bool(res.terms["legal"].all())
