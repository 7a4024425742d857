"""`plan_grasps`: the GraspIt!-style annealing planner on one object (config `baseline=annealing`).

Initial states: ``n_chains`` uniformly random palm orientations, each placed so that the palm
faces the object's centre of mass (approach direction through it) with the palm centre at
``max_radius + init.standoff`` from it; posture at the eigengrasp origin (GraspIt's
``init.posture=origin``) or uniform in the posture box (``random``).  Class-seeded labelling
passes ``initial_q`` (a preshape, (7,) or (n_chains, 7)) and optionally ``initial_pose``
((M, 4, 4) poses drawn with replacement, or a callable ``(n, generator) -> (n, 4, 4)``).

The result holds the best unique accepted states (open-hand preshapes: the lead closes the hand
on each with the close-hand primitive and scores them), their energies and energy terms
re-evaluated in one batch, the per-iteration best energy and the wall time.
"""

from __future__ import annotations

import dataclasses
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable

import torch

from ..geometry import pose_matrix, random_rotations
from ..schemas import BaselineConfig, settings
from .annealing import BestUniqueKeeper, SearchSpace, SearchState, anneal
from .eigengrasps import ORIGIN_DOF, dof_to_q, make_posture
from .energies import make_energy, object_center

Tensor = torch.Tensor


@dataclass
class PlanResult:
    """Candidates of one planner run, best (lowest energy) first.

    poses (K,4,4) T_object_palm, q (K,7) rad (open preshape), posture (K,P) search variables,
    energies (K,), terms {name: (K,)} of the energy re-evaluated at the candidates, steps (K,)
    iteration found (-1 = initial state), chains (K,); history (I+1,) best energy so far;
    wall_time_s of the whole call; n_evaluations energy evaluations in the annealing.
    """

    poses: Tensor
    q: Tensor
    posture: Tensor
    energies: Tensor
    terms: dict[str, Tensor]
    steps: Tensor
    chains: Tensor
    history: Tensor
    wall_time_s: float
    n_evaluations: int
    n_iterations: int
    n_chains: int
    acceptance_rate: float
    energy: str
    search: str
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.energies.shape[0])


def _limits(hand, dtype) -> tuple[Tensor, Tensor]:
    lo = torch.as_tensor(hand.joint_lower, dtype=dtype).flatten().cpu()
    hi = torch.as_tensor(hand.joint_upper, dtype=dtype).flatten().cpu()
    return lo, hi


def palm_facing_poses(hand, center: Tensor, distance: float, rotations: Tensor) -> Tensor:
    """Poses (n,4,4) with the given rotations (n,3,3) whose approach direction points at ``center``
    (3,) and whose palm centre lies ``distance`` (m) from it (uses hand.approach_direction/palm_center)."""
    dev = getattr(hand, "device", rotations.device)
    zero = torch.zeros(rotations.shape[0], 3, dtype=rotations.dtype, device=dev)
    T0 = pose_matrix(zero, rotations.to(dev))
    a = hand.approach_direction(T0).to(rotations.device)
    a = a / a.norm(dim=-1, keepdim=True)
    p0 = hand.palm_center(T0).to(rotations.device)  # palm centre offset, rotated
    t = center.to(rotations)[None, :] - distance * a - p0
    return pose_matrix(t, rotations)


def initial_states(
    hand,
    obj,
    posture,
    n: int,
    *,
    generator: torch.Generator,
    standoff: float = 0.05,
    posture_init: str = "origin",
    initial_q: Tensor | None = None,
    initial_pose: Tensor | Callable | None = None,
    dtype=torch.float32,
    device=None,
) -> SearchState:
    """n starting `SearchState` s (see module doc), on ``device`` (default CPU).  Random numbers
    are drawn on the CPU from ``generator`` so a seed gives the same states on every device."""
    center = object_center(obj).to(dtype)
    if initial_pose is None:
        R = random_rotations(n, generator=generator, dtype=dtype)
        poses = palm_facing_poses(hand, center, float(obj.max_radius) + standoff, R)
    elif callable(initial_pose):
        poses = torch.as_tensor(initial_pose(n, generator), dtype=dtype)
    else:
        P = torch.as_tensor(initial_pose, dtype=dtype)
        P = P[None] if P.dim() == 2 else P
        poses = P[torch.randint(P.shape[0], (n,), generator=generator)] if P.shape[0] != n else P
    if poses.shape != (n, 4, 4):
        raise ValueError(f"initial poses must be ({n}, 4, 4), got {tuple(poses.shape)}")
    if initial_q is not None:
        q0 = torch.as_tensor(initial_q, dtype=dtype)
        q0 = q0.expand(n, 7) if q0.dim() == 1 else q0
        if q0.shape != (n, 7):
            raise ValueError(f"initial_q must be (7,) or ({n}, 7), got {tuple(q0.shape)}")
        x = posture.from_q(q0)
    elif posture_init == "origin":
        x = posture.from_q(dof_to_q(torch.tensor(ORIGIN_DOF, dtype=dtype)).expand(n, 7))
    elif posture_init == "random":
        u = torch.rand(n, posture.dim, generator=generator, dtype=torch.float64).to(dtype)
        x = posture.lower.to(dtype) + u * (posture.upper - posture.lower).to(dtype)
    else:
        raise ValueError(f"unknown init.posture {posture_init!r}: use 'origin' or 'random'")
    return SearchState(
        poses[:, :3, 3].clone().to(device), poses[:, :3, :3].clone().to(device), x.clone().to(device)
    )


def build_search_space(hand, obj, cfg, dtype=torch.float32, joint_limits=None) -> SearchSpace:
    """The `SearchSpace` of a `baseline=annealing` config for this hand and object.

    joint_limits: optional (lower (7,), upper (7,)) inside the hand's limits that the posture
    search keeps to (class-seeded labelling holds the spread in its class's band this way)."""
    cfg = settings(BaselineConfig, cfg)
    jumps = cfg.max_jump
    lo, hi = _limits(hand, dtype)
    if joint_limits is not None:
        lo = torch.maximum(lo, torch.as_tensor(joint_limits[0], dtype=dtype).flatten())
        hi = torch.minimum(hi, torch.as_tensor(joint_limits[1], dtype=dtype).flatten())
        if bool((lo > hi).any()):
            raise ValueError(f"joint_limits leave an empty range: lower {lo.tolist()} > upper {hi.tolist()}")
    posture = make_posture(
        cfg.search,
        lo,
        hi,
        eigengrasp_jump_fraction=jumps.eigengrasp_fraction,
        joint_jump_fraction=jumps.joint_fraction,
        dtype=dtype,
    )
    center = object_center(obj)
    return SearchSpace(
        posture,
        translation_jump=jumps.translation,
        rotation_jump=jumps.rotation,
        center=tuple(center.tolist()),
        half_width=float(obj.max_radius) + cfg.translation_margin,
        resample_rounds=cfg.resample_rounds,
    )


def build_energy(hand, obj, cfg) -> Callable:
    """The energy function of a `baseline=annealing` config (``cfg.energy`` and its parameter block)."""
    cfg = settings(BaselineConfig, cfg)
    name = cfg.energy
    params = (
        dataclasses.asdict(getattr(cfg, name)) if dataclasses.is_dataclass(getattr(cfg, name, None)) else {}
    )
    params["collision"] = dataclasses.asdict(cfg.collision)
    return make_energy(name, hand, obj, **params)


@contextmanager
def torch_threads(n: int | None):
    """Temporarily set torch's intra-op thread count (None/0: leave it)."""
    if not n:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(old)


def plan_grasps(
    hand,
    obj,
    cfg_baseline,
    *,
    seed: int,
    initial_q: Tensor | None = None,
    initial_pose: Tensor | Callable | None = None,
    joint_limits=None,
) -> PlanResult:
    """Run the annealing planner of ``cfg_baseline`` (the `baseline=annealing` node) on one object.

    hand: a `fingan.hand.HandModel` (virtual_contacts, approach_direction, palm_center,
    joint_lower/upper; surface_points when collision.points=surface); obj: a `GraspObject`
    (sdf.query, center_of_mass, max_radius).  Returns a `PlanResult`, candidates sorted by
    energy (at most ``keep_best``).  Deterministic for ``seed``.  ``torch_threads`` (default 1)
    bounds torch's intra-op threads during the run: the per-iteration batches are small, and on a
    busy 2-core machine extra threads cost more in synchronisation than they gain (measured: a
    (16, 360) elementwise op 28 ms with 2 threads under load vs 10 us with 1).
    ``joint_limits`` (lower (7,), upper (7,)) narrows the posture search (see `build_search_space`).
    """
    cfg_baseline = settings(BaselineConfig, cfg_baseline)
    with torch_threads(cfg_baseline.torch_threads):
        return _plan(
            hand,
            obj,
            cfg_baseline,
            seed=seed,
            initial_q=initial_q,
            initial_pose=initial_pose,
            joint_limits=joint_limits,
        )


def _plan(hand, obj, cfg_baseline, *, seed, initial_q, initial_pose, joint_limits=None) -> PlanResult:
    t_start = time.perf_counter()
    cfg = cfg_baseline
    dtype = torch.float32
    space = build_search_space(hand, obj, cfg, dtype, joint_limits)
    energy_fn = build_energy(hand, obj, cfg)
    n_chains = cfg.n_chains
    init = cfg.init
    gen = torch.Generator().manual_seed(int(seed) * 7919 + 17)  # init stream, independent of the chains'
    state = initial_states(
        hand,
        obj,
        space.posture,
        n_chains,
        generator=gen,
        standoff=init.standoff,
        posture_init=init.posture,
        initial_q=initial_q,
        initial_pose=initial_pose,
        dtype=dtype,
        device=getattr(hand, "device", None),
    )
    uniq = cfg.unique
    keeper = BestUniqueKeeper(
        cfg.keep_best, translation=uniq.translation, rotation=uniq.rotation, joints=uniq.joints
    )
    res = anneal(
        energy_fn,
        state,
        space,
        steps_total=cfg.steps,
        k0=cfg.k0,
        n_chains=n_chains,
        seed=int(seed),
        t0=cfg.t0,
        yc=cfg.yc,
        hc=cfg.hc,
        dim=cfg.dim,
        err_adj=cfg.err_adj,
        nbr_adj=cfg.nbr_adj,
        neighbour_t0=cfg.neighbour_t0,
        count_from_k0=cfg.count_from_k0,
        compress_schedule=cfg.compress_schedule,
        keeper=keeper,
    )
    if res.kept:
        k = res.kept
        poses = pose_matrix(k["translation"], k["rotation"])
        q = k["q"]
        with torch.no_grad():
            terms = {name: v.detach() for name, v in energy_fn(poses, q).items()}
        energies, posture, steps, chains = k["energy"], k["posture"], k["step"], k["chain"]
    else:  # every state collided: no candidate
        P = space.posture.dim
        poses, q = torch.zeros(0, 4, 4, dtype=dtype), torch.zeros(0, 7, dtype=dtype)
        posture, energies = torch.zeros(0, P, dtype=dtype), torch.zeros(0, dtype=torch.float64)
        steps = chains = torch.zeros(0, dtype=torch.long)
        terms = {}
    return PlanResult(
        poses=poses,
        q=q,
        posture=posture,
        energies=energies,
        terms=terms,
        steps=steps,
        chains=chains,
        history=res.history_best,
        wall_time_s=time.perf_counter() - t_start,
        n_evaluations=res.n_evaluations,
        n_iterations=res.n_iterations,
        n_chains=res.n_chains,
        acceptance_rate=res.acceptance_rate,
        energy=cfg.energy,
        search=cfg.search,
        info=dict(
            anneal_wall_time_s=res.wall_time_s, history_mean=res.history_mean, temperatures=res.temperatures
        ),
    )
