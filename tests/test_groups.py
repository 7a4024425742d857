"""fingan.grasp.groups: the run expansion and sample groups the culls rely on, against plain loops."""

from __future__ import annotations

import pytest
import torch

from fingan.geometry import axis_angle_to_matrix
from fingan.grasp.groups import expand_runs, link_cell_groups, padded_groups, place_spheres, sorted_groups
from fingan.grasp.penetration import solid_sample_groups


@pytest.fixture(scope="module")
def hand():
    from fingan.hand import cached_hand
    from fingan.hand.model import hand_config

    return cached_hand(hand_config("bh280"))


def test_expand_runs_lists_each_run_in_order():
    start = torch.tensor([5, 0, 9, 3])
    count = torch.tensor([2, 0, 3, 1])
    run, index = expand_runs(start, count)
    want = [(k, int(s) + j) for k, (s, c) in enumerate(zip(start, count)) for j in range(int(c))]
    assert list(zip(run.tolist(), index.tolist())) == want
    run, index = expand_runs(torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.long))
    assert run.numel() == 0 and index.numel() == 0


def test_sorted_and_padded_groups_round_trip():
    g = torch.Generator().manual_seed(0)
    groups = torch.randint(0, 6, (40,), generator=g)
    groups[groups == 4] = 5  # group 4 left empty
    points = torch.randn(40, 3, generator=g)
    order, start, count = sorted_groups(groups, 7)
    assert count.tolist() == [int((groups == k).sum()) for k in range(7)]
    for k in range(7):  # each group's run in `order` holds exactly its members, in index order
        assert order[start[k] : start[k] + count[k]].tolist() == (groups == k).nonzero().squeeze(-1).tolist()
    padded, valid = padded_groups(points, (order, start, count))
    assert padded.shape == (7, int(count.max()), 3)
    assert valid.sum(1).tolist() == count.tolist()
    for k in range(7):
        assert torch.equal(padded[k][valid[k]], points[groups == k])
        assert not padded[k][~valid[k]].any()


def test_link_cell_groups_spheres_hold_their_samples_at_any_pose(hand):
    """The solid samples' groups (hand_depth's cull): placed by any link transforms, each group's
    sphere contains every one of its samples, and each group lies on one link and in one cell."""
    tab = solid_sample_groups(hand)
    link = hand.solid_sample_link
    assert torch.equal(tab.link[tab.groups], link)
    g = torch.Generator().manual_seed(1)
    B = 6
    pose = torch.eye(4).repeat(B, 1, 1)
    pose[:, :3, :3] = axis_angle_to_matrix(torch.randn(B, 3, generator=g))
    pose[:, :3, 3] = torch.randn(B, 3, generator=g) * 0.1
    q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(B, hand.dof, generator=g)
    T = hand.link_transforms(pose, q)
    pts = hand.solid_samples(T)  # (B, N, 3)
    centre, radius = place_spheres(tab, T)
    gap = (pts - centre[:, tab.groups]).norm(dim=-1) - radius[:, tab.groups]
    assert float(gap.max()) <= 0.0
    # the padded points are the samples in their links' frames
    eye = torch.eye(4).expand(1, len(hand.link_names), 4, 4)
    local = hand.solid_samples(eye)[0]
    order, start, count = tab.members
    k = int(count.argmax())
    assert torch.equal(tab.points[k][tab.valid[k]], local[order[start[k] : start[k] + count[k]]])
    cells = link_cell_groups(local, link, 0.02)
    assert torch.equal(cells.groups, tab.groups)
