"""The annealing planner with the project's real BH8-280 hand model and an SDF-grid object."""

from __future__ import annotations

import pytest
import torch
import trimesh
from omegaconf import OmegaConf

from fingan.hand import load_hand
from fingan.objects import build_object
from fingan.objects.sdf import SDFSettings
from fingan.schemas import group_config
from fingan.baseline.planning import plan_grasps


@pytest.fixture(scope="module")
def hand():
    return load_hand("bh280")


@pytest.fixture(scope="module")
def box():
    """A 6 x 6 x 10 cm box with a 3 mm SDF grid."""
    mesh = trimesh.creation.box(extents=(0.06, 0.06, 0.10))
    return build_object(mesh.vertices, mesh.faces, name="box", sdf=SDFSettings(pitch=0.003), cache=False)


def _cfg(**over):
    cfg = group_config("baseline", "annealing")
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
    from fingan.baseline.eigengrasps import DISTAL_RATIO

    assert torch.allclose(res.q[:, 4:], DISTAL_RATIO * res.q[:, 1:4], atol=1e-5)


def test_potential_quality_with_real_hand_finds_force_closure_states(hand, box):
    res = plan_grasps(hand, box, _cfg(energy="potential_quality", **{"init.standoff": 0.0}), seed=1)
    assert len(res) > 0
    # energies are -epsilon of the scaled virtual-contact wrenches (GraspIt), 1 when not force-closure
    eps = res.terms["epsilon"].double()
    assert torch.allclose(res.terms["total"].double(), res.energies, atol=1e-4)
    assert float(eps[0]) > 0 and float(res.energies[0]) == pytest.approx(-float(eps[0]), abs=1e-5)
    assert bool(res.terms["legal"].all())
