"""Which grasps a robot at the table can execute: the first half of the paper's real-robot rule
("the first physically reachable grasp with lowest intersection and highest quality").

A grasp (palm pose T_world_palm in the table world: +z up, the table top at z = `table_z`) is
reachable when
- table: the hand clears the table along the whole motion a robot makes: the pre-shaped hand (the
  joints the sampler gave, before the close primitive) `pregrasp_distance` back along -approach, the
  pre-shaped hand at the grasp, and `closing_steps` configurations from the pre-shape to the closed
  fingers; every hand surface sample stays `table_clearance` above the table top;
- workspace: with `workspace=camera`, the palm lies on the camera's side of the object (the robot
  stands behind the camera): the horizontal direction from the object centre to the palm centre makes
  a cosine of at least `min_alignment` with the horizontal direction to the camera (a palm within
  ABOVE_RADIUS of the vertical through the centre is above the object, reachable from the robot's
  side); `any` skips it.

`fit_above_table` turns a sampled grasp into one a robot at the table would execute: the hand slid
back along -approach by each of `fit_backoffs`, the fingers opened (the spread kept) and closed against
the object and the table top (`fingan.grasp.TableField`), so a finger that reaches the table stops
there instead of wrapping under the object; each fit scored on the object and tested as above; per
grasp the fit the ranking prefers is kept. Grasps planned for a free-floating object (both methods'
samplers are) put the fingers under an object resting on a table; the fit is what lets them clear it.

`workspace_rotations` draws hand rotations whose approach lies in the robot's workspace (from above,
at most `sample_max_tilt_deg` from straight down, from the camera's side): the pick test starts both
methods' searches there (`pick.reach.sample_in_workspace`), as a robot would only ask for grasps it can
reach.

The execution ranking (`fingan.results`) then takes, among the reachable grasps, those within the
penetration-depth limit, by epsilon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..geometry import random_rotations
from ..grasp import GraspRecord, TableField, evaluate_grasps
from ..results import grasp_table, ranking_score
from ..schemas import RankingLimits, ReachConfig, settings

WORKSPACES = ("camera", "any")
ABOVE_RADIUS = 0.02  # m: a palm centre this close to the vertical through the object centre is "above"


@dataclass
class Reachability:
    """Per grasp (B,): `reachable` bool (both tests), `table_clear` bool, `in_workspace` bool,
    `min_height_m` float (the lowest hand surface sample over the motion, above the table top)."""

    reachable: np.ndarray
    table_clear: np.ndarray
    in_workspace: np.ndarray
    min_height_m: np.ndarray


@torch.no_grad()
def hand_motion_min_height(
    hand,
    T_world_palm: Tensor,
    q: Tensor,
    q_open: Tensor | None,
    pregrasp_distance: float,
    closing_steps: int,
) -> Tensor:
    """(B,) m: the lowest world z of any hand surface sample over the pick motion of each grasp
    (T_world_palm (B, 4, 4), q (B, dof) closed, q_open (B, dof) the pre-shape, None = the open hand,
    `HandModel.open_fingers`):
    the pre-shaped hand at the pre-grasp pose (backed off by `pregrasp_distance` m along -approach),
    then at the grasp with the fingers going from the pre-shape to q in `closing_steps` steps (both
    ends included)."""
    T = T_world_palm.to(hand.dtype)
    q = q.to(hand.dtype)
    q_open = hand.open_fingers(q) if q_open is None else q_open.to(hand.dtype)
    approach = hand.approach_direction(T)  # (B, 3) world
    T_pre = T.clone()
    T_pre[:, :3, 3] = T[:, :3, 3] - float(pregrasp_distance) * approach
    low = hand.surface_positions(T_pre, q_open)[..., 2].amin(dim=1)
    for u in np.linspace(0.0, 1.0, max(2, int(closing_steps) + 1)):
        qu = q_open + float(u) * (q - q_open)
        low = torch.minimum(low, hand.surface_positions(T, qu)[..., 2].amin(dim=1))
    return low


def reachability(
    hand,
    T_world_palm: Tensor,
    q: Tensor,
    q_open: Tensor | None = None,
    *,
    table_z: float,
    object_center: np.ndarray,
    camera_position: np.ndarray | None,
    cfg: ReachConfig | dict | None = None,
) -> Reachability:
    """The module doc's tests for B grasps: T_world_palm (B, 4, 4) world, q (B, dof) the closed joints,
    q_open (B, dof) the pre-shape (None: every finger open, `HandModel.open_fingers`), table_z the
    table top's height (m), object_center (3,) and camera_position (3,) world (m; needed for
    `workspace=camera`)."""
    c = settings(ReachConfig, cfg)
    if c.workspace not in WORKSPACES:
        raise ValueError(f"pick.reach.workspace={c.workspace!r}: use one of {', '.join(WORKSPACES)}")
    B = int(T_world_palm.shape[0])
    if B == 0:
        empty = np.zeros(0, dtype=bool)
        return Reachability(empty, empty, empty, np.zeros(0))
    low = hand_motion_min_height(hand, T_world_palm, q, q_open, c.pregrasp_distance, c.closing_steps)
    height = low.double().cpu().numpy() - float(table_z)
    clear = height >= float(c.table_clearance)
    if c.workspace == "any":
        inside = np.ones(B, dtype=bool)
    else:
        if camera_position is None:
            raise ValueError("pick.reach.workspace=camera needs the camera position")
        palm = hand.palm_center(T_world_palm.to(hand.dtype)).double().cpu().numpy()  # (B, 3)
        centre = np.asarray(object_center, dtype=np.float64)
        to_cam = np.asarray(camera_position, dtype=np.float64) - centre
        to_cam[2] = 0.0
        to_palm = palm - centre
        to_palm[:, 2] = 0.0
        n_cam, n_palm = np.linalg.norm(to_cam), np.linalg.norm(to_palm, axis=1)
        # A palm (nearly) straight above the object is reachable from any side.
        cos = np.where(n_palm > ABOVE_RADIUS, to_palm @ to_cam / (n_palm * max(n_cam, 1e-12) + 1e-300), 1.0)
        inside = cos >= float(c.min_alignment)
    return Reachability(clear & inside, clear, inside, height)


@torch.no_grad()
def fit_above_table(
    hand,
    obj,
    T_world_palm: Tensor,
    q: Tensor,
    *,
    table_z: float,
    camera_position: np.ndarray | None,
    grasp_cfg,
    cfg: ReachConfig | dict | None = None,
    rank_by: str = "execution",
    limits: RankingLimits | None = None,
) -> tuple[GraspRecord, Reachability, np.ndarray]:
    """The module doc's fit for B grasps on `obj` (a GraspObject in the table world: +z up, the top at
    `table_z` m): T_world_palm (B, 4, 4), q (B, dof) the sampler's joints (only the spread is kept).

    Per grasp and backoff d (`fit_backoffs`, m): the palm moved by -d x approach, the open hand
    (`HandModel.open_fingers`), the fingers closed (`grasp_cfg.close`) against the object and the
    plane `table_clearance` above the table, contacts and scores on the object alone, and
    `reachability` with that open hand as the pre-shape. The kept fit has the best `rank_by` score
    (`fingan.results.ranking_score`, the reachable fits only), then is reachable, then has the
    smaller backoff. Returns (GraspRecord (B,) of the kept fits: q the open pre-shape, q_closed the
    closed hand; the record's timings are the fit's scoring), their Reachability, backoff (B,) m)."""
    c = settings(ReachConfig, cfg)
    backoffs = np.asarray([float(b) for b in c.fit_backoffs], dtype=np.float64)
    if len(backoffs) == 0:
        raise ValueError("fit_above_table: pick.reach.fit_backoffs is empty (nothing to fit)")
    if (backoffs < 0).any() or not np.isfinite(backoffs).all():
        raise ValueError(f"pick.reach.fit_backoffs must be finite and >= 0 m, got {backoffs.tolist()}")
    B, K = int(T_world_palm.shape[0]), len(backoffs)
    T = T_world_palm.to(hand.dtype).repeat(K, 1, 1)  # fit k of grasp i at row k * B + i
    d = torch.as_tensor(backoffs, dtype=hand.dtype).repeat_interleave(B)
    T[:, :3, 3] -= d[:, None] * hand.approach_direction(T)
    q_open = hand.open_fingers(q.to(hand.dtype).repeat(K, 1))
    # the fingers stop a little above the clearance, so a finger resting on the table passes the test
    table = TableField(obj.sdf, (0.0, 0.0, 1.0), float(table_z) + float(c.table_clearance) + 1e-3)
    record = evaluate_grasps(hand, obj, T, q_open, grasp_cfg, close_field=table)
    reach = reachability(
        hand,
        T,
        record.q_closed,
        q_open,
        table_z=table_z,
        object_center=obj.center_of_mass.double().cpu().numpy(),
        camera_position=camera_position,
        cfg=c,
    )
    score = ranking_score(grasp_table(record, reachable=reach.reachable), rank_by, limits)
    score = np.nan_to_num(score.to_numpy(dtype=np.float64), nan=-np.inf).reshape(K, B)
    rows = np.arange(K * B).reshape(K, B)
    # best score, then reachable, then the smaller backoff (lexsort: the last key is the primary)
    order = np.lexsort((rows, -reach.reachable.reshape(K, B).astype(np.int8), -score), axis=0)
    keep = rows[order[0], np.arange(B)]
    idx = torch.as_tensor(keep, dtype=torch.long)
    kept = Reachability(
        *(getattr(reach, f)[keep] for f in ("reachable", "table_clear", "in_workspace", "min_height_m"))
    )
    return record.select(idx), kept, backoffs[keep // B]


def in_workspace_approach(
    approach: Tensor, camera_position: np.ndarray | None, object_center: np.ndarray, cfg: ReachConfig
) -> Tensor:
    """(N,) bool: approach directions (N, 3) world unit within `sample_max_tilt_deg` of straight down
    and, with `workspace=camera`, not coming from beyond the object as seen from the camera (the palm,
    behind the approach, on the camera's side: -approach . horizontal camera direction >= min_alignment,
    or the approach within 15 degrees of vertical)."""
    a = approach.double()
    ok = -a[:, 2] >= float(np.cos(np.radians(cfg.sample_max_tilt_deg)))
    if cfg.workspace == "camera" and camera_position is not None:
        h = np.asarray(camera_position, dtype=np.float64) - np.asarray(object_center, dtype=np.float64)
        h[2] = 0.0
        h = torch.as_tensor(h / max(np.linalg.norm(h), 1e-12), dtype=a.dtype)
        horiz = a.clone()
        horiz[:, 2] = 0.0
        n = horiz.norm(dim=1).clamp_min(1e-12)
        side = (-(horiz @ h) / n) >= float(cfg.min_alignment)
        ok &= side | (-a[:, 2] >= float(np.cos(np.radians(15.0))))
    return ok


def workspace_rotations(
    hand,
    n: int,
    generator: torch.Generator,
    *,
    camera_position: np.ndarray | None,
    object_center: np.ndarray,
    cfg: ReachConfig | dict | None = None,
    dtype=torch.float32,
) -> Tensor:
    """(n, 3, 3) world rotations, uniform on SO(3) restricted to `in_workspace_approach` of the hand's
    approach (rejection sampling, in rounds of 4n from `generator`)."""
    c = settings(ReachConfig, cfg)
    approach_local = hand.approach_local.double().cpu()
    out: list[Tensor] = []
    have = 0
    for _ in range(200):
        R = random_rotations(4 * n, generator=generator, dtype=torch.float64)
        keep = R[in_workspace_approach(R @ approach_local, camera_position, object_center, c)]
        out.append(keep)
        have += len(keep)
        if have >= n:
            return torch.cat(out)[:n].to(dtype)
    raise ValueError(
        f"pick.reach: no rotations in the workspace (sample_max_tilt_deg={c.sample_max_tilt_deg}, "
        f"min_alignment={c.min_alignment}): widen it"
    )
