"""Approach to first contact: the open hand moved along its approach until it touches the object.

`first_contact` is batched: sphere tracing on the object's SDF over all hand samples
(`contact_points`: surface and feature samples) of all grasps at once (a step of `safety` x the
smallest signed distance, never less than `min_step`), then bisection of the last step until the bracket is below `precision` (on the
samples that can touch within it). `approach_standoff` gives the palm-centre distance at first
contact for rotations about an object centre; the heuristic baseline
(`fingan.evaluation.heuristic`) and the first-contact start of training (`train.t_init=first_contact`,
`fingan.model.sampling`) both use it. `retreat_to_contact` moves grasps whose open hand is inside
the object back along their approach to the first contact (the test-time `refine.palm=retreat`);
`approach_to_contact` moves every open hand to its first contact, forward as well as back
(`refine.palm=contact`, GraspIt's approach to contact); `place_palm` applies a `refine.palm` mode.
Executing a grasp on the true object (`fingan.pick`, `pick.execution=guarded`): `guarded_approach`
moves the open hand from the pre-grasp toward the planned pose and stops it at its first contact,
and `fingers_to_first_contact` stops each finger on its way from open to the planned closure.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from .fields import hand_cache
from .groups import LinkGroups, expand_runs, group_spheres, link_cell_groups, place_spheres, sorted_groups


class Contact(NamedTuple):
    """travel (B,) m along the direction to the last non-penetrating position (0 for a miss);
    hit (B,) bool; n_steps the sphere-tracing iterations; n_bisect the bisection iterations."""

    travel: Tensor
    hit: Tensor
    n_steps: int
    n_bisect: int


# Bound on the slope of the trilinearly interpolated grid distance along a line (each axis' finite
# difference of a distance field is <= 1, so |grad| <= sqrt(3)); 2 leaves room for grid error.
_LIPSCHITZ = 2.0


def _min_distance(sdf, points: Tensor, direction: Tensor, s: Tensor) -> Tensor:
    """min over samples of sdf(points + s d): points (A, N, 3), direction (A, 3), s (A,) -> (A,)."""
    return sdf.distance(points + s[:, None, None] * direction[:, None, :]).amin(-1)


def _near_samples(near: Tensor, members: tuple[Tensor, Tensor, Tensor]) -> tuple[Tensor, Tensor]:
    """The (row, sample) pairs of the groups marked in near (A, G) bool: (a (M,) long, n (M,) long),
    members = `sorted_groups(groups)`; costs the near groups' samples, not A x N."""
    order, start, count = members
    a, g = near.nonzero(as_tuple=True)
    pair, at = expand_runs(start[g], count[g])
    return a[pair], order[at]


def _bounded_min_distance(sdf, points, direction, s, idx, members, bounds, near_band: float) -> Tensor:
    """(A,) a lower bound of min_i sdf(points[b, i] + s_b d_b) over the active rows idx (A,):
    exact over the groups whose bounding sphere comes within `near_band`, the sphere's distance
    (centre distance minus radius) for the others. members: `sorted_groups` of the samples' groups."""
    centre, radius = bounds
    shift = s[idx, None] * direction[idx]  # (A, 3)
    lb = sdf.distance(centre[idx] + shift[:, None]) - radius[idx]  # (A, G)
    near = lb < near_band
    a, n = _near_samples(near, members)
    exact = torch.full((idx.numel(),), math.inf, dtype=points.dtype)
    if a.numel():
        d = sdf.distance(points[idx[a], n] + shift[a])
        exact = exact.scatter_reduce(0, a, d.to(exact.dtype), "amin")
    return torch.minimum(exact, torch.where(near, math.inf, lb).amin(-1))


@torch.no_grad()
def first_contact(
    sdf,
    points: Tensor,
    direction: Tensor,
    max_travel: Tensor | float,
    *,
    min_step: float = 5e-4,
    max_steps: int = 400,
    safety: float = 0.9,
    precision: float = 1e-5,
    groups: Tensor | None = None,
    bounds: tuple[Tensor, Tensor] | None = None,
    near_band: float = 0.01,
) -> Contact:
    """How far B rigid point sets can move along their directions before one point reaches the surface.

    sdf: an object's SDF (`distance(points (..., 3)) -> (...)` m, negative inside); points (B, N, 3)
    m the hand's surface samples at the start pose; direction (B, 3) unit; max_travel (B,) or a
    float m. Travel s of grasp b is the largest s in [0, max_travel] before the first s* with
    min_i sdf(points[b, i] + s* d_b) <= 0, to `precision` (the bracket of the bisection); a grasp
    already touching at s = 0 gets travel 0 and hit True. Sphere tracing: step `safety` x the
    smallest distance (a 1-Lipschitz bound; safety < 1 absorbs the grid's small overestimates),
    at least `min_step` (so grazing passes end; a surface feature thinner than min_step along d can
    be stepped over). No Python loop over grasps: each iteration queries all active grasps at once.
    groups (N,) long (e.g. each sample's hand link): a step's distance is then a lower bound that
    looks up only the groups near the surface: a group whose bounding sphere stays `near_band` m
    clear counts as its sphere's distance (centre distance minus radius, never more than its
    samples'), so the far hand costs one query per group; a contact is still only ever found on
    the samples themselves. bounds: the groups' bounding spheres at the start, (centre (B, G, 3) m,
    radius (B, G) m) (`contact_group_bounds` places cached ones), else computed from the points.
    """
    if points.dim() != 3 or points.shape[-1] != 3 or direction.shape != (points.shape[0], 3):
        raise ValueError(
            f"first_contact: points (B, N, 3) and direction (B, 3) expected, "
            f"got {tuple(points.shape)} and {tuple(direction.shape)}"
        )
    if not (0 < safety <= 1 and min_step > 0 and precision > 0 and max_steps >= 1):
        raise ValueError(
            f"first_contact: need 0 < safety <= 1, min_step > 0, precision > 0, max_steps >= 1; got "
            f"safety={safety}, min_step={min_step}, precision={precision}, max_steps={max_steps}"
        )
    B = points.shape[0]
    dev, dt = points.device, points.dtype
    limit = torch.as_tensor(max_travel, dtype=dt, device=dev).expand(B).clone()
    lo = torch.zeros(B, dtype=dt, device=dev)  # last position known to be outside
    hi = torch.full((B,), math.nan, dtype=dt, device=dev)  # first position found touching
    active = torch.ones(B, dtype=torch.bool, device=dev)
    s = torch.zeros(B, dtype=dt, device=dev)
    if groups is not None and bounds is None:
        bounds = group_spheres(points, groups)
    members = None if groups is None else sorted_groups(groups, bounds[0].shape[1])
    n_steps = 0
    while bool(active.any()) and n_steps < max_steps:
        n_steps += 1
        idx = active.nonzero().squeeze(-1)
        if bounds is None:
            D = _min_distance(sdf, points[idx], direction[idx], s[idx])
        else:
            D = _bounded_min_distance(sdf, points, direction, s, idx, members, bounds, near_band)
        touch = D <= 0
        hi[idx[touch]] = s[idx[touch]]
        go = idx[~touch]
        lo[go] = s[go]
        s[go] = s[go] + torch.clamp(safety * D[~touch], min=min_step)
        active[idx[touch]] = False
        active[go[s[go] > limit[go]]] = False  # passed beside the object: a miss
    hit = torch.isfinite(hi)
    # bisection of the bracket [lo, hi] of every hit: lo stays outside, hi touching
    n_bisect = 0
    b = hit.nonzero().squeeze(-1)
    if b.numel() and float((hi[b] - lo[b]).max()) > precision:
        # Only samples within LIPSCHITZ x the bracket of the surface at lo can touch inside the
        # bracket: bisect on the K nearest of each grasp (K = the most any grasp needs), all exact.
        band = (_LIPSCHITZ * (hi[b] - lo[b]) + precision)[:, None]  # (H, 1)
        shift = lo[b, None] * direction[b]  # (H, 3)
        if bounds is None:
            Dp = sdf.distance(points[b] + shift[:, None])  # (H, N)
        else:  # only the groups whose sphere can come within the band are looked up
            centre, radius = bounds
            lb = sdf.distance(centre[b] + shift[:, None]) - _LIPSCHITZ * radius[b]  # (H, G)
            a, n = _near_samples(lb <= band, members)
            Dp = torch.full((b.numel(), points.shape[1]), math.inf, dtype=dt, device=dev)
            Dp[a, n] = sdf.distance(points[b[a], n] + shift[a]).to(dt)
        near = Dp <= band
        k = max(int(near.sum(-1).max()), 1)
        nearest = Dp.topk(k, dim=-1, largest=False).indices
        pts_b = points[b].gather(1, nearest[..., None].expand(-1, -1, 3))
    while b.numel() and float((hi[b] - lo[b]).max()) > precision:
        n_bisect += 1
        mid = 0.5 * (lo[b] + hi[b])
        D = _min_distance(sdf, pts_b, direction[b], mid)
        touch = D <= 0
        hi[b[touch]] = mid[touch]
        lo[b[~touch]] = mid[~touch]
        if n_bisect >= 60:  # float precision exhausted
            break
    travel = torch.where(hit, lo, torch.zeros_like(lo))
    return Contact(travel=travel, hit=hit, n_steps=n_steps, n_bisect=n_bisect)


def contact_points(hand, pose: Tensor, q: Tensor, T_links: Tensor | None = None) -> Tensor:
    """(B, N, 3) m: the hand samples a first-contact search moves, pose (B, 4, 4), q (B, dof): the
    surface samples and the feature samples (the links' corners and sharp edges every 2.5 mm), so
    that a first contact agrees with `penetration_depth`'s hand side: area samples alone let a
    link's edge reach 2 mm and more past the surface between them. T_links (B, L, 4, 4): the
    pose's `link_transforms`, if the caller has them (one FK for both kinds of sample)."""
    T = hand.link_transforms(pose, q) if T_links is None else T_links
    return torch.cat([hand.surface_positions(pose, q, T), hand.feature_points(pose, q, T)], dim=1)


# contact_points are grouped by link and by cubic cells this wide (m) in the link's frame: small groups
# give tight bounding spheres for the sphere-traced first contact (`first_contact(groups=...)`)
CONTACT_GROUP_CELL = 0.02


def _contact_group_tables(hand) -> LinkGroups:
    """Cached on the hand: `contact_points`' samples grouped by link and CONTACT_GROUP_CELL cell of
    the link's frame (`groups.link_cell_groups`), with each group's bounding sphere there."""
    cache = hand_cache(hand)
    if "contact_groups" not in cache:
        link = torch.cat([hand.surface_link, hand.feature_link])
        T = hand.link_transforms(torch.eye(4, dtype=hand.dtype)[None], hand.joint_lower[None])[0]  # (L, 4, 4)
        world = contact_points(hand, torch.eye(4, dtype=hand.dtype)[None], hand.joint_lower[None])[0]
        local = torch.einsum("nj,nji->ni", world - T[link, :3, 3], T[link, :3, :3])  # R^T (p - t)
        cache["contact_groups"] = link_cell_groups(local, link, CONTACT_GROUP_CELL)
    return cache["contact_groups"]


def contact_point_groups(hand) -> Tensor:
    """(N,) long: a group per hand link and CONTACT_GROUP_CELL cell (link frame) of each of
    `contact_points`' samples (cached on the hand)."""
    return _contact_group_tables(hand).groups


def contact_group_bounds(hand, T_links: Tensor) -> tuple[Tensor, Tensor]:
    """The bounding spheres of `contact_point_groups` for hands placed by T_links (B, L, 4, 4)
    (`link_transforms`): centre (B, G, 3) m and radius (B, G) m, from spheres cached in the links'
    frames (the groups are rigid with their links), so a first-contact search skips computing
    them over every sample (`first_contact(bounds=...)`). The radius carries 1 um for rounding."""
    return place_spheres(_contact_group_tables(hand), T_links)


def start_distance(hand, points: Tensor, palm_center: Tensor, max_radius: float, margin: float) -> Tensor:
    """(B,) m: the palm-centre distance from the object centre at which no hand sample can touch:
    the object's max radius + the hand's reach (farthest surface sample from the palm centre,
    points (B, N, 3), palm_center (B, 3)) + `margin`."""
    reach = (points - palm_center[:, None]).norm(dim=-1).amax(-1)
    return float(max_radius) + reach + float(margin)


def approach_poses(hand, center: Tensor, R: Tensor, distance: Tensor) -> Tensor:
    """(B, 4, 4) T_object_palm with rotation R (B, 3, 3) and the palm centre at
    center - distance * d, d = R approach_local: the palm faces the centre from `distance` (B,) m."""
    d = R @ hand.approach_local.to(R)
    t = center[None] - distance[:, None] * d - R @ hand.palm_center_local.to(R)
    T = torch.eye(4, dtype=R.dtype, device=R.device).repeat(R.shape[0], 1, 1)
    T[:, :3, :3] = R
    T[:, :3, 3] = t
    return T


@torch.no_grad()
def approach_standoff(
    hand,
    sdf,
    center: Tensor,
    R: Tensor,
    q: Tensor,
    max_radius: float,
    *,
    backoff: float = 0.002,
    margin: float = 0.01,
    min_step: float = 5e-4,
    max_steps: int = 400,
    safety: float = 0.9,
    precision: float = 1e-5,
) -> tuple[Tensor, Contact]:
    """The first-contact standoff of B hands approaching one object's centre.

    sdf: the object's SDF; center (3,) m (object frame); R (B, 3, 3) hand rotations; q (B, 7) rad
    the joints approached with; max_radius m. Each hand starts with its palm centre on the line
    c - s d (d = R approach_local) far enough out that it cannot touch (`start_distance`), moves
    along +d to its first contact (`first_contact`) and backs off `backoff` m. Returns (distance
    (B,) m of the palm centre from c at that pose, the start distance for a miss; Contact)."""
    B = R.shape[0]
    pose0 = approach_poses(hand, center, R, torch.zeros(B, dtype=R.dtype, device=R.device))
    T0 = hand.link_transforms(pose0, q)
    pts0 = contact_points(hand, pose0, q, T0)  # palm centre at c: only the hand's reach is read from it
    dist0 = start_distance(hand, pts0, hand.palm_center(pose0), float(max_radius), margin)
    d = R @ hand.approach_local.to(R)
    out = -dist0[:, None] * d  # the hand moved out to the start distance
    pts = pts0 + out[:, None, :]
    centre, radius = contact_group_bounds(hand, T0)
    contact = first_contact(
        sdf,
        pts,
        d,
        2.0 * dist0,
        min_step=min_step,
        max_steps=max_steps,
        safety=safety,
        precision=precision,
        groups=contact_point_groups(hand),
        bounds=(centre + out[:, None, :], radius),
    )
    travel = torch.where(contact.hit, (contact.travel - float(backoff)).clamp(min=0.0), contact.travel)
    return dist0 - travel, contact


def _inbox_min_distance(sdf, pts: Tensor) -> Tensor:
    """(B,) m: the smallest signed distance of each row of pts (B, N, 3) among its samples inside
    the grid's `inside_bounds` (+inf for a row with none there): outside that box the distance is
    >= 0, so the result is <= 0 exactly where the row's true minimum is (a sample inside or on the
    surface), and hands clear of the object cost almost nothing."""
    if not hasattr(sdf, "inside_bounds"):
        return sdf.distance(pts).amin(-1)
    lo, hi = torch.as_tensor(sdf.inside_bounds(), dtype=pts.dtype)
    b, n = ((pts >= lo) & (pts <= hi)).all(-1).nonzero(as_tuple=True)
    out = torch.full((pts.shape[0],), math.inf, dtype=pts.dtype)
    if b.numel():
        out = out.scatter_reduce(0, b, sdf.distance(pts[b, n]).to(pts.dtype), "amin")
    return out


@torch.no_grad()
def retreat_to_contact(
    hand,
    sdf,
    pose: Tensor,
    q: Tensor,
    *,
    backoff: float = 0.002,
    max_retreat: float = 1.0,
    min_step: float = 5e-4,
    precision: float = 1e-5,
) -> tuple[Tensor, Tensor]:
    """Grasps whose open hand is inside the object, moved back along their approach to its first
    contact, `backoff` m short of it; the others unchanged.

    pose (B, 4, 4) T_object_palm; q (B, 7) rad: the hand checked is q with the fingers at their
    lower limits (the spread kept), as the refinement opens them before closing. Per penetrating
    grasp, a clear start is found behind it (2 x its depth + 1 mm back along -d, doubled until none
    of `contact_points` is inside, at most `max_retreat` m), and the hand goes forward from there to its
    first contact (`first_contact`): the nearest contact-free pose behind the generated one along
    the approach. Returns (pose (B, 4, 4), retreat (B,) m, 0 where nothing moved; a grasp still
    inside at `max_retreat` keeps its pose and reads NaN)."""
    pose = hand.pose_matrix(pose).to(hand.dtype)
    q_open = hand.open_fingers(q)
    B = pose.shape[0]
    retreat = torch.zeros(B, dtype=pose.dtype)
    T = hand.link_transforms(pose, q_open)
    pts = contact_points(hand, pose, q_open, T)  # (B, N, 3)
    depth = -_inbox_min_distance(sdf, pts)  # (B,) > 0: inside
    idx = (depth > 0).nonzero().squeeze(-1)
    if not idx.numel():
        return pose, retreat
    d = hand.approach_direction(pose[idx]).to(pose).contiguous()  # (P, 3) approach
    p = pts[idx]
    back = 2.0 * depth[idx] + 1e-3
    while True:
        blocked = _inbox_min_distance(sdf, p - back[:, None, None] * d[:, None, :]) <= 0
        if not bool(blocked.any()) or bool((back[blocked] >= max_retreat).all()):
            break
        back = torch.where(blocked, (2.0 * back).clamp(max=max_retreat), back)
    ok = ~blocked
    shift = -back[:, None] * d  # (P, 3) to the clear start
    start = p + shift[:, None]
    # the link groups' bounding spheres (one lookup per group) stand in for the hand far from the surface
    centre, radius = contact_group_bounds(hand, T[idx])
    contact = first_contact(
        sdf,
        start,
        d,
        back,
        min_step=min_step,
        precision=precision,
        groups=contact_point_groups(hand),
        bounds=(centre + shift[:, None], radius),
    )
    # the start is clear and the generated pose inside, so the way back hits unless its steps (>=
    # min_step) passed over a shallower overlap: then the clear start is kept
    travel = torch.where(
        contact.hit, (contact.travel - float(backoff)).clamp(min=0.0), torch.zeros_like(back)
    )
    moved = torch.where(ok, back - travel, torch.full_like(back, math.nan))
    retreat[idx] = moved
    out = pose.clone()
    out[idx, :3, 3] -= torch.nan_to_num(moved, nan=0.0)[:, None] * d
    return out, retreat


def open_hand_contact(
    hand,
    sdf,
    pose: Tensor,
    q_open: Tensor,
    direction: Tensor,
    max_travel: float,
    *,
    min_step: float,
    precision: float,
) -> Contact:
    """`first_contact` of the open hands (pose (B, 4, 4), q_open (B, dof)) moving along `direction`
    (B, 3) at most `max_travel` m, searched with their contact points and the cached link-group
    bounding spheres (`contact_group_bounds`)."""
    T = hand.link_transforms(pose, q_open)
    centre, radius = contact_group_bounds(hand, T)
    return first_contact(
        sdf,
        contact_points(hand, pose, q_open, T),
        direction,
        float(max_travel),
        min_step=min_step,
        precision=precision,
        groups=contact_point_groups(hand),
        bounds=(centre, radius),
    )


@torch.no_grad()
def approach_to_contact(
    hand,
    sdf,
    pose: Tensor,
    q: Tensor,
    *,
    backoff: float = 0.002,
    max_travel: float = 0.1,
    min_step: float = 5e-4,
    precision: float = 1e-5,
) -> tuple[Tensor, Tensor]:
    """Every grasp's open hand moved along its approach to its first contact, `backoff` m short of
    it (GraspIt's approach to contact, `Hand::approachToContact`, before the fingers close): a hand
    inside the object backs out (`retreat_to_contact`), a clear one moves forward at most
    `max_travel` m; a clear hand whose way forward meets nothing within `max_travel`, or that is
    already within `backoff`, stays where it is.

    pose (B, 4, 4) T_object_palm; q (B, 7) rad (the hand moved is q's spread with the fingers open,
    `hand.open_fingers`). Returns (pose (B, 4, 4), travel (B,) m along the approach: > 0 forward,
    < 0 backed out, 0 unmoved; NaN where `retreat_to_contact` found no clear start)."""
    if not max_travel > 0:
        raise ValueError(f"approach_to_contact: max_travel must be > 0 m, got {max_travel}")
    pose, back = retreat_to_contact(
        hand, sdf, pose, q, backoff=backoff, min_step=min_step, precision=precision
    )
    travel = -back
    idx = (back == 0).nonzero().squeeze(-1)  # clear from the start (a NaN retreat stays as it is)
    if not idx.numel():
        return pose, travel
    q_open = hand.open_fingers(q[idx].to(hand.dtype))
    d = hand.approach_direction(pose[idx]).to(pose).contiguous()
    contact = open_hand_contact(
        hand, sdf, pose[idx], q_open, d, max_travel, min_step=min_step, precision=precision
    )
    forward = torch.where(
        contact.hit, (contact.travel - float(backoff)).clamp(min=0.0), torch.zeros_like(contact.travel)
    )
    travel[idx] = forward.to(travel.dtype)
    out = pose.clone()
    out[idx, :3, 3] += forward[:, None].to(out.dtype) * d
    return out, travel


# refine.palm (the samplers' test-time tail and the planner's candidates): "keep" leaves the palm
# where the sampler or planner put it (the paper); "retreat" backs a palm whose open hand is inside
# the object out to first contact; "contact" moves every open hand along its approach to first
# contact (`approach_to_contact`), forward as well as back.
PALM_MODES = ("keep", "retreat", "contact")


def place_palm(
    hand, sdf, pose: Tensor, q: Tensor, mode: str, *, backoff: float, max_travel: float
) -> tuple[Tensor, Tensor]:
    """The palm of B grasps placed by `refine.palm` `mode` (PALM_MODES) before the fingers close:
    pose (B, 4, 4), q (B, 7) -> (pose (B, 4, 4), travel (B,) m along the approach, + forward)."""
    if mode == "keep":
        pose = hand.pose_matrix(pose).to(hand.dtype)
        return pose, torch.zeros(pose.shape[0], dtype=pose.dtype)
    if mode == "retreat":
        pose, back = retreat_to_contact(hand, sdf, pose, q, backoff=backoff)
        return pose, -back
    if mode == "contact":
        return approach_to_contact(hand, sdf, pose, q, backoff=backoff, max_travel=max_travel)
    raise ValueError(f"refine.palm must be one of {PALM_MODES}, got {mode!r}")


class GuardedStop(NamedTuple):
    """pose (B, 4, 4) where the open hand stopped; short (B,) m how far before the planned pose it
    stopped (0: it reached the plan); hit (B,) bool: it touched the object before the plan."""

    pose: Tensor
    short: Tensor
    hit: Tensor


@torch.no_grad()
def guarded_approach(
    hand,
    sdf,
    pose: Tensor,
    q: Tensor,
    distance: float,
    *,
    min_step: float = 5e-4,
    precision: float = 1e-5,
) -> GuardedStop:
    """A robot's guarded move: the open hand (q's spread, fingers at their lower limits) starts
    `distance` m back along the approach from each planned palm pose (B, 4, 4) and moves toward it,
    stopping at its first contact with the object (`sdf`, the object's field) or at the plan,
    whichever comes first. The world decides where the hand stops, so `sdf` is the true object's
    when a grasp planned on an estimated shape is executed. A start that already touches stops
    there (short = distance)."""
    if not distance > 0:
        raise ValueError(f"guarded_approach: distance must be > 0 m, got {distance}")
    pose = hand.pose_matrix(pose).to(hand.dtype)
    q_open = hand.open_fingers(q)
    d = hand.approach_direction(pose).to(pose).contiguous()  # (B, 3)
    start = pose.clone()
    start[:, :3, 3] -= float(distance) * d
    contact = open_hand_contact(hand, sdf, start, q_open, d, distance, min_step=min_step, precision=precision)
    hit = contact.hit & (contact.travel < float(distance))
    short = torch.where(hit, float(distance) - contact.travel, torch.zeros_like(contact.travel))
    out = pose.clone()
    out[:, :3, 3] -= short[:, None] * d
    return GuardedStop(out, short, hit)


@torch.no_grad()
def fingers_to_first_contact(
    hand, sdf, pose: Tensor, q_from: Tensor, q_to: Tensor, steps: int = 24
) -> Tensor:
    """Each finger moved from q_from toward q_to (B, dof) rad, both joints linearly in `steps` equal
    steps, and stopped one step before its first contact with the object (`sdf`), at the palm pose
    (B, 4, 4): a closing hand's finger stops where it meets the object, however the plan closed it.
    A finger that never touches ends at q_to; one touching already at q_from stays there. The spread
    (and any joint outside the fingers) is q_to's. Returns q (B, dof)."""
    if steps < 1:
        raise ValueError(f"fingers_to_first_contact: steps must be >= 1, got {steps}")
    pose = hand.pose_matrix(pose).to(hand.dtype)
    q_from, q_to = q_from.to(hand.dtype), q_to.to(hand.dtype)
    B, K = pose.shape[0], int(steps) + 1
    u = torch.linspace(0.0, 1.0, K, dtype=hand.dtype)  # 0: q_from, 1: q_to
    qk = q_from[:, None] + u[None, :, None] * (q_to - q_from)[:, None]  # (B, K, dof)
    others = [j for j in range(q_to.shape[1]) if j not in hand.finger_joints]
    qk[..., others] = q_to[:, None, others]  # the spread: as planned throughout
    link = torch.cat([hand.surface_link, hand.feature_link])
    finger_ids = [
        [hand.link_names.index(f.proximal_link), hand.link_names.index(f.distal_link)] for f in hand.fingers
    ]
    moves = torch.isin(link, torch.tensor(sum(finger_ids, [])))  # only the finger links' samples move
    pts = contact_points(hand, pose.repeat_interleave(K, 0), qk.reshape(B * K, -1))[:, moves]
    dist = sdf.distance(pts).reshape(B, K, -1)
    link = link[moves]
    out = q_to.clone()
    for f, ids in zip(hand.fingers, finger_ids):  # 3 fingers: a loop over the hand's fingers, not grasps
        touch = dist[:, :, torch.isin(link, torch.tensor(ids))].amin(-1) <= 0  # (B, K)
        first = torch.where(touch.any(1), touch.float().argmax(1), torch.full((B,), K, dtype=torch.long))
        k = (first - 1).clamp(min=0, max=K - 1)  # one step before the contact (K - 1: never touches)
        for j in (f.proximal_q, f.distal_q):
            out[:, j] = qk[torch.arange(B), k, j]
    return out
