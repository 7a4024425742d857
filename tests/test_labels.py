"""Grasp-type rules on hand-made configurations."""

import pytest
import torch

from fingan.data.classes import CLASS_INDEX, GRASP_CLASSES
from fingan.data.class_rules import DISTAL, PALM, PROXIMAL, class_rule_mask, preshape_q, summarize_contacts
from fingan.schemas import group_config

LABELS = group_config("labels", "default")
# Links: 0 palm, then (proximal, distal) for fingers 1, 2, 3.
LINK_ROLE = torch.tensor([PALM, PROXIMAL, DISTAL, PROXIMAL, DISTAL, PROXIMAL, DISTAL])
LINK_FINGER = torch.tensor([-1, 0, 0, 1, 1, 2, 2])


def _classes(spread, contacts):
    """contacts: list of (link index, (x, y, z) in palm frame)."""
    q = torch.tensor([[spread, 1.0, 1.0, 1.0, 0.3, 0.3, 0.3]])
    pts = torch.tensor([[p for _, p in contacts]], dtype=torch.float32)
    link = torch.tensor([[l for l, _ in contacts]])
    mask = torch.ones_like(link, dtype=torch.bool)
    s = summarize_contacts(q, pts, link, mask, LINK_ROLE, LINK_FINGER)
    m = class_rule_mask(s, LABELS)[0]
    return {GRASP_CLASSES[i] for i in range(len(GRASP_CLASSES)) if m[i]}


def _wrap(width):
    h = width / 2
    return [(0, (0, 0, 0.08)), (1, (0.025, h, 0.1)), (3, (-0.025, h, 0.1)), (5, (0, -h, 0.1))]


@pytest.mark.parametrize("width,cls", [(0.03, "small_wrap"), (0.06, "medium_wrap"), (0.1, "large_wrap")])
def test_wraps_by_width(width, cls):
    assert _classes(0.0, _wrap(width)) == {cls}


def test_power_sphere_needs_palm_and_three_fingers():
    c = [(0, (0, 0, 0.08)), (2, (0.03, 0.02, 0.12)), (4, (-0.03, 0.02, 0.12)), (6, (0, -0.04, 0.12))]
    assert _classes(1.05, c) == {"power_sphere"}
    assert _classes(1.05, c[:3]) == set()  # finger 3 missing


def test_precision_classes_use_fingertips_only():
    tips = [(2, (0.025, 0.02, 0.15)), (4, (-0.025, 0.02, 0.15)), (6, (0, -0.02, 0.15))]
    assert _classes(0.1, tips) == {"precision_grasp"}
    assert _classes(1.0, tips) == {"precision_sphere"}
    # A proximal contact makes it no longer a fingertip grasp.
    assert _classes(0.1, tips + [(1, (0.025, 0.02, 0.11))]) == set()
    pinch = [(2, (0.02, 0.0, 0.15)), (4, (-0.02, 0.0, 0.15))]
    assert _classes(3.0, pinch) == {"pinch_grasp"}
    assert _classes(3.0, pinch + [(0, (0, 0, 0.08))]) == set()  # palm contact: not a pinch


def test_spread_out_of_every_band_gets_no_class():
    assert _classes(0.6, _wrap(0.06)) == set()


def test_preshape_layout():
    q = preshape_q(LABELS, "pinch_grasp")
    assert q.shape == (7,)
    assert q[0] == pytest.approx(3.1)
    assert torch.allclose(q[4:], q[1:4] * 0.344)
    assert set(LABELS.rules) == set(CLASS_INDEX) == set(LABELS.preshapes)
