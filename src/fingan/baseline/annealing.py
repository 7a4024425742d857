"""GraspIt!-style simulated annealing, batched over many chains (GraspIt `SimAnn`, ANNEAL_DEFAULT).

Pure pieces (unit-tested against the formulas):

- `temperature(k, t0, c, dim)`: Ingber's schedule ``T(k) = t0 * exp(-c * k**(1/dim))``;
  GraspIt's defaults ``t0 = 1e6``, ``c = YC = HC = 7``, ``dim = 8`` (GraspIt's comment: "the
  default parameters that experimentation shows work best over 8 dimensions"), step counter
  starting at ``K0 = 30000``.
- `acceptance_probability(e_old, e_new, T, err_adj)`: ``1`` when ``e_new < e_old``, else
  ``exp(err_adj * (e_old - e_new) / T)`` with ``err_adj = 1e-6`` (GraspIt's ERR_ADJ, sized for
  energies of "1-100 mm").
- `ingber_step(u, T)`: Ingber's generating function ``y = sign(u - 1/2) * T * ((1 + 1/T)**|2u - 1| - 1)``
  for ``u ~ U(0, 1)``; ``|y| <= 1`` always, and each search variable moves by ``y * max_jump``.

Neighbour temperature.  GraspIt computes the neighbour temperature with the *same* schedule,
``T0`` included (``stateNeighbor(current, cooling(mT0, YC, k, YDIMS) * NBR_ADJ)``, NBR_ADJ = 1).
The generating function's mean step is ``E|y| = 1/ln(1 + 1/T) - T``: for ``T >> 1`` (the schedule
near k = 0 with T0 = 1e6) ``y`` is uniform on [-1, 1] and steps would not shrink at all, but from
K0 = 30000 on, ``T(K0) = 1e6 * exp(-7 * 30000**(1/8)) = 9.4e-6``, so ``E|y|`` is already 0.086 and
falls to 0.068 at k = 75000 (median ``|y| ~ sqrt(T)``: 3e-3 -> 7e-4).  Dropping T0 inside the
generating function (``T = exp(-7 k^(1/8))``, 9.4e-12 at K0) gives ``E|y|`` 0.039 -> 0.035:
steps shrink in both cases, only the overall step scale differs (a factor ~2.2).  We keep
GraspIt's choice as the default (``neighbour_t0 = t0``) so the max jumps below mean what they
mean in GraspIt, and expose ``neighbour_t0`` (set it to 1.0 for the normalised variant).

Batched chains (`anneal`): all chains are advanced together, one energy call per iteration for
the whole batch.  Budget: GraspIt counts its step counter from K0 to ``steps_total`` (the paper's
"75000 steps" from K0 = 30000 are 45000 energy evaluations, see DESIGN.md), so by default
(``count_from_k0=True``) the total number of energy evaluations across chains is
``steps_total - k0`` (else ``steps_total``), the initial evaluation of every chain included:
``n_iterations = budget // n_chains - 1``.  With ``compress_schedule=True`` (default) every chain
traverses the whole GraspIt schedule k = K0 ... steps_total in its n_iterations (k advances by
``(steps_total - k0) / n_iterations`` per iteration), so each chain cools to GraspIt's final
temperature; with False each chain's counter advances by 1 per iteration (k = K0 ... K0 + n_it).

Illegal states: GraspIt regenerates a neighbour (up to 10 tries) when the energy calculator
flags it illegal (hand in collision).  Here the energy dict may carry ``legal`` (B,) bool; an
illegal proposal is never accepted from a legal current state (it still counts as an
evaluation), and a chain whose current state is illegal (a colliding start) accepts by the
usual rule on the total, whose collision penalty then leads it out of the object.

Best unique states: GraspIt's planners keep a sorted list of the best *accepted* states and
insert a new one only if no similar state (`stateDistance` below a threshold) with lower energy
is already there, removing similar worse ones.  `BestUniqueKeeper` does the same in batch; two
states are "similar" when their translations are closer than ``translation`` (m), their
rotations closer than ``rotation`` (rad, geodesic angle) and their joints closer than ``joints``
(rad, max over the 7 joints).  GraspIt's list holds 20 states; the paper reports ~360 candidates
per run, our default capacity.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import torch

from ..geometry import axis_angle_to_matrix, pose_matrix

Tensor = torch.Tensor
EnergyFn = Callable[[Tensor, Tensor], dict]

# GraspIt ANNEAL_DEFAULT
T0 = 1.0e6
K0 = 30000
YC = 7.0
HC = 7.0
DIM = 8
ERR_ADJ = 1.0e-6
NBR_ADJ = 1.0


# --------------------------------------------------------------------------- pure functions


def temperature(k, t0: float = T0, c: float = YC, dim: int = DIM):
    """Ingber's schedule ``t0 * exp(-c * k**(1/dim))`` (t0: the initial temperature, GraspIt's T0);
    k float/int or tensor (any shape)."""
    if isinstance(k, Tensor):
        return t0 * torch.exp(-c * k.to(torch.float64) ** (1.0 / dim))
    return t0 * math.exp(-c * float(k) ** (1.0 / dim))


def acceptance_probability(e_old: Tensor, e_new: Tensor, T: float, err_adj: float = ERR_ADJ) -> Tensor:
    """Metropolis probability of moving e_old -> e_new (B,) at temperature T: 1 when better, else
    ``exp(err_adj * (e_old - e_new) / T)``."""
    e_old = torch.as_tensor(e_old, dtype=torch.float64)
    e_new = torch.as_tensor(e_new, dtype=torch.float64)
    p = torch.exp((err_adj * (e_old - e_new) / T).clamp(max=0.0))
    return torch.where(e_new < e_old, torch.ones_like(p), p)


def ingber_step(u: Tensor, T: float) -> Tensor:
    """Ingber's generating function for u ~ U(0,1) (any shape) -> y in [-1, 1], same shape.

    ``y = sign(u - 0.5) * T * ((1 + 1/T)**|2u - 1| - 1)``, evaluated as
    ``T * expm1(|2u-1| * log1p(1/T))`` so tiny and huge T are both exact; u < 0.5 gives y <= 0.
    """
    u = torch.as_tensor(u, dtype=torch.float64)
    v = (2.0 * u - 1.0).abs()
    y = T * torch.expm1(v * math.log1p(1.0 / T))
    return torch.where(u < 0.5, -y, y).clamp(-1.0, 1.0)


def mean_abs_ingber_step(T: float) -> float:
    """E|y| of `ingber_step` for u ~ U(0,1): ``1/ln(1 + 1/T) - T`` (closed form)."""
    return 1.0 / math.log1p(1.0 / T) - T


# --------------------------------------------------------------------------- state and space


@dataclass
class SearchState:
    """A batch of annealing states: hand pose relative to the object plus posture variables.

    translation (B, 3) m (palm frame origin in the object frame), rotation (B, 3, 3)
    (T_object_palm's rotation), posture (B, P) eigengrasp amplitudes or joints (rad).
    """

    translation: Tensor
    rotation: Tensor
    posture: Tensor

    @property
    def batch(self) -> int:
        return self.translation.shape[0]

    def pose(self) -> Tensor:
        """(B, 4, 4) T_object_palm."""
        return pose_matrix(self.translation, self.rotation)

    def where(self, mask: Tensor, other: "SearchState") -> "SearchState":
        """Per chain: self where mask (B,) else other."""
        m = mask.to(self.translation.device)
        return SearchState(
            torch.where(m[:, None], self.translation, other.translation),
            torch.where(m[:, None, None], self.rotation, other.rotation),
            torch.where(m[:, None], self.posture, other.posture),
        )

    def index(self, idx) -> "SearchState":
        return SearchState(self.translation[idx], self.rotation[idx], self.posture[idx])

    def clone(self) -> "SearchState":
        return SearchState(self.translation.clone(), self.rotation.clone(), self.posture.clone())


def _orthonormalize(R: Tensor) -> Tensor:
    """Gram-Schmidt on the columns of (B, 3, 3) rotations: removes float drift after many products."""
    x = R[..., :, 0]
    x = x / x.norm(dim=-1, keepdim=True)
    y = R[..., :, 1] - (R[..., :, 1] * x).sum(-1, keepdim=True) * x
    y = y / y.norm(dim=-1, keepdim=True)
    z = torch.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


class SearchSpace:
    """The annealing search variables and their neighbour function.

    - translation: 3 variables (m), max jump ``translation_jump``, kept in the box
      ``center +- half_width`` (GraspIt keeps Tx, Ty, Tz in [-250, 250] mm).
    - rotation: 3 axis-angle increments, ``R_new = exp(delta) R`` with each component of delta
      ``y * rotation_jump`` (rad); no bounds (SO(3) is closed).
    - posture: ``posture.dim`` variables with ``posture.lower/upper/jump`` (an
      `EigengraspPosture` or `JointPosture`), mapped to q (B, 7) by ``posture.to_q``.

    Out-of-range values are redrawn as in GraspIt (``variableNeighbor`` loops until legal), for at
    most ``resample_rounds`` rounds, then clamped.
    """

    def __init__(
        self,
        posture,
        *,
        translation_jump: float = 0.1,
        rotation_jump: float = math.pi / 4,
        center=(0.0, 0.0, 0.0),
        half_width: float | tuple = 0.35,
        resample_rounds: int = 10,
    ):
        self.posture = posture
        self.translation_jump = float(translation_jump)
        self.rotation_jump = float(rotation_jump)
        self.center = torch.as_tensor(center, dtype=torch.float64).flatten()
        hw = torch.as_tensor(half_width, dtype=torch.float64).flatten()
        self.half_width = hw.expand(3).clone() if hw.numel() == 1 else hw
        self.resample_rounds = int(resample_rounds)

    @property
    def dim(self) -> int:
        """Number of search variables: 6 pose + posture."""
        return 6 + self.posture.dim

    def q(self, state: SearchState) -> Tensor:
        return self.posture.to_q(state.posture)

    def _bounded(
        self, x: Tensor, jump: Tensor, lo: Tensor, hi: Tensor, T: float, generator: torch.Generator
    ) -> Tensor:
        """x (B, D) + y*jump, out-of-range entries redrawn, finally clamped."""
        B, D = x.shape
        lo, hi, jump = lo.to(x), hi.to(x), jump.to(x)
        new = x + ingber_step(torch.rand(B, D, generator=generator, dtype=torch.float64), T).to(x) * jump
        for _ in range(self.resample_rounds):
            bad = (new < lo) | (new > hi)
            if not bool(bad.any()):
                break
            redraw = (
                x + ingber_step(torch.rand(B, D, generator=generator, dtype=torch.float64), T).to(x) * jump
            )
            new = torch.where(bad, redraw, new)
        return torch.minimum(torch.maximum(new, lo), hi)

    def neighbour(self, state: SearchState, T: float, generator: torch.Generator) -> SearchState:
        """A random neighbour of every chain at neighbour temperature T (GraspIt `stateNeighbor`)."""
        t = state.translation
        jt = torch.full((3,), self.translation_jump, dtype=t.dtype, device=t.device)
        t_new = self._bounded(
            t, jt, self.center - self.half_width, self.center + self.half_width, T, generator
        )
        u = torch.rand(state.batch, 3, generator=generator, dtype=torch.float64)
        delta = (ingber_step(u, T) * self.rotation_jump).to(state.rotation)
        R_new = _orthonormalize(axis_angle_to_matrix(delta) @ state.rotation)
        p = state.posture
        p_new = self._bounded(p, self.posture.jump, self.posture.lower, self.posture.upper, T, generator)
        return SearchState(t_new, R_new, p_new)


# --------------------------------------------------------------------------- best unique states


def similar_states(
    t1: Tensor,
    R1: Tensor,
    q1: Tensor,
    t2: Tensor,
    R2: Tensor,
    q2: Tensor,
    *,
    translation: float,
    rotation: float,
    joints: float,
) -> Tensor:
    """(n, m) bool: state i of set 1 and j of set 2 are within all three thresholds.

    t (n|m, 3) m, R (n|m, 3, 3), q (n|m, 7) rad; rotation distance = geodesic angle.
    """
    dt = torch.cdist(t1.to(torch.float64), t2.to(torch.float64))
    tr = torch.einsum("nij,mij->nm", R1.to(torch.float64), R2.to(torch.float64))
    ang = torch.acos(((tr - 1.0) / 2.0).clamp(-1.0, 1.0))
    dq = (q1.to(torch.float64)[:, None, :] - q2.to(torch.float64)[None, :, :]).abs().amax(-1)
    return (dt < translation) & (ang < rotation) & (dq < joints)


class BestUniqueKeeper:
    """The best ``capacity`` mutually dissimilar states seen, sorted by energy (ascending).

    Insertion rule (GraspIt's ``addToListOfUniqueSolutions``, batched): a candidate worse than the
    worst kept state of a full list is dropped; a candidate similar to a kept state with lower or
    equal energy is dropped; otherwise it is inserted and the similar kept states (all worse) are
    removed.  Within one batch, a candidate similar to a better candidate of the same batch is
    dropped first (ties: the lower index wins).  The kept states stay pairwise dissimilar.
    """

    def __init__(
        self, capacity: int = 360, *, translation: float = 0.01, rotation: float = 0.2, joints: float = 0.2
    ):
        if capacity < 1:
            raise ValueError(f"keep_best must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.thresholds = dict(translation=float(translation), rotation=float(rotation), joints=float(joints))
        self._data: dict[str, Tensor] | None = None

    def __len__(self) -> int:
        return 0 if self._data is None else int(self._data["energy"].shape[0])

    @property
    def data(self) -> dict[str, Tensor]:
        """translation (K,3), rotation (K,3,3), q (K,7), posture (K,P), energy (K,), step (K,), chain (K,)."""
        if self._data is None:
            raise RuntimeError("no state kept yet")
        return self._data

    def worst(self) -> float:
        return float(self._data["energy"][-1]) if len(self) else math.inf

    def add(
        self,
        translation: Tensor,
        rotation: Tensor,
        q: Tensor,
        posture: Tensor,
        energy: Tensor,
        step: Tensor,
        chain: Tensor,
    ) -> int:
        """Insert candidates (n, ...) ; returns how many were inserted."""
        new = dict(
            translation=translation,
            rotation=rotation,
            q=q,
            posture=posture,
            energy=energy.to(torch.float64),
            step=step.to(torch.long),
            chain=chain.to(torch.long),
        )
        n = int(energy.shape[0])
        if n == 0:
            return 0
        keep = torch.isfinite(new["energy"])
        if len(self) >= self.capacity:
            keep &= new["energy"] < self.worst()
        if not bool(keep.any()):
            return 0
        new = {k: v[keep] for k, v in new.items()}
        e = new["energy"]
        n = int(e.shape[0])
        # within-batch: drop a candidate similar to a better one (ties broken by index)
        S = similar_states(
            new["translation"],
            new["rotation"],
            new["q"],
            new["translation"],
            new["rotation"],
            new["q"],
            **self.thresholds,
        )
        idx = torch.arange(n, device=e.device)
        better = (e[None, :] < e[:, None]) | ((e[None, :] == e[:, None]) & (idx[None, :] < idx[:, None]))
        survive = ~(S & better).any(1)
        if self._data is None:
            self._data = {k: v[survive] for k, v in new.items()}
            self._truncate()
            return int(survive.sum())
        old = self._data
        Sk = similar_states(
            new["translation"],
            new["rotation"],
            new["q"],
            old["translation"],
            old["rotation"],
            old["q"],
            **self.thresholds,
        )
        blocked = (Sk & (old["energy"][None, :] <= e[:, None])).any(1)
        survive &= ~blocked
        removed = (Sk & survive[:, None]).any(0)
        merged = {k: torch.cat([old[k][~removed], new[k][survive]]) for k in old}
        self._data = merged
        self._truncate()
        return int(survive.sum())

    def _truncate(self) -> None:
        order = torch.sort(self._data["energy"], stable=True).indices[: self.capacity]
        self._data = {k: v[order] for k, v in self._data.items()}


# --------------------------------------------------------------------------- the annealer


@dataclass
class AnnealResult:
    """Outcome of `anneal`.

    kept: the best unique states (`BestUniqueKeeper.data`), sorted by energy;
    final: the chains' last states and energies (B,); history_best (I+1,): best legal energy
    accepted so far after each iteration (inf before any), history_mean (I+1,): mean current
    energy; temperatures (I, 2): [neighbour, acceptance] per iteration; counts and wall time (s).
    """

    kept: dict[str, Tensor]
    final: SearchState
    final_energy: Tensor
    history_best: Tensor
    history_mean: Tensor
    temperatures: Tensor
    steps: Tensor
    n_chains: int
    n_iterations: int
    n_evaluations: int
    acceptance_rate: float
    wall_time_s: float
    extra: dict = field(default_factory=dict)


def schedule_steps(
    steps_total: int, k0: int, n_chains: int, *, count_from_k0: bool = True, compress_schedule: bool = True
) -> tuple[int, Tensor]:
    """(n_iterations, k (n_iterations,) float64): the step counter of every iteration (see module doc)."""
    budget = steps_total - k0 if count_from_k0 else steps_total
    if budget < 2 * n_chains:
        raise ValueError(
            f"annealing budget {budget} evaluations is too small for {n_chains} chains "
            f"(need >= 2 per chain: one initial evaluation and one step); raise "
            f"baseline.steps or lower baseline.n_chains"
        )
    n_it = budget // n_chains - 1
    if compress_schedule:
        span = (steps_total - k0) if count_from_k0 else steps_total
        ks = k0 + torch.arange(n_it, dtype=torch.float64) * (span / n_it)
    else:
        ks = k0 + torch.arange(n_it, dtype=torch.float64)
    return n_it, ks


def _energy(energy_fn: EnergyFn, space: SearchSpace, state: SearchState) -> tuple[Tensor, Tensor]:
    out = energy_fn(state.pose(), space.q(state))
    if "total" not in out:
        raise KeyError("an energy function must return a dict with a 'total' (B,) entry")
    e = out["total"].to(torch.float64)
    legal = out.get("legal")
    legal = torch.ones_like(e, dtype=torch.bool) if legal is None else legal.to(torch.bool)
    return e, legal


def anneal(
    energy_fn: EnergyFn,
    init_state: SearchState,
    space: SearchSpace,
    *,
    steps_total: int = 75000,
    k0: int = K0,
    n_chains: int | None = None,
    seed: int = 0,
    t0: float = T0,
    yc: float = YC,
    hc: float = HC,
    dim: int = DIM,
    err_adj: float = ERR_ADJ,
    nbr_adj: float = NBR_ADJ,
    neighbour_t0: float | None = None,
    count_from_k0: bool = True,
    compress_schedule: bool = True,
    keeper: BestUniqueKeeper | None = None,
) -> AnnealResult:
    """Run B = n_chains annealing chains as one batch.

    energy_fn(pose (B,4,4), q (B,7)) -> {"total": (B,), optional "legal": (B,) bool, terms...};
    init_state: (B, ...) `SearchState` (or batch 1, broadcast to n_chains).  The total number of
    energy evaluations is the budget of `schedule_steps` (all chains, initial states included);
    one energy call per iteration.  Deterministic for a seed (one CPU torch.Generator draws every
    random number).  Returns an `AnnealResult` whose ``kept`` are the best unique accepted legal
    states (``keeper``, default: 360 states, thresholds 1 cm / 0.2 rad / 0.2 rad).
    """
    t_start = time.perf_counter()
    B0 = init_state.batch
    n_chains = B0 if n_chains is None else int(n_chains)
    if B0 == 1 and n_chains > 1:
        init_state = init_state.index(torch.zeros(n_chains, dtype=torch.long))
    elif B0 != n_chains:
        raise ValueError(
            f"init_state has {B0} chains but n_chains={n_chains}; pass one state or n_chains states"
        )
    B = n_chains
    gen = torch.Generator().manual_seed(int(seed))
    keeper = keeper if keeper is not None else BestUniqueKeeper()
    nbr_t0 = t0 if neighbour_t0 is None else float(neighbour_t0)
    n_it, ks = schedule_steps(
        steps_total, k0, B, count_from_k0=count_from_k0, compress_schedule=compress_schedule
    )

    cur = init_state.clone()
    device = cur.translation.device
    chain_ids = torch.arange(B, device=device)
    e_cur, legal_cur = _energy(energy_fn, space, cur)
    n_eval = B
    best = float(e_cur[legal_cur].min()) if bool(legal_cur.any()) else math.inf
    if bool(legal_cur.any()):
        keeper.add(
            cur.translation[legal_cur],
            cur.rotation[legal_cur],
            space.q(cur)[legal_cur],
            cur.posture[legal_cur],
            e_cur[legal_cur],
            torch.full((int(legal_cur.sum()),), -1, dtype=torch.long),
            chain_ids[legal_cur],
        )
    hist_best = torch.empty(n_it + 1, dtype=torch.float64)
    hist_mean = torch.empty(n_it + 1, dtype=torch.float64)
    temps = torch.empty(n_it, 2, dtype=torch.float64)
    hist_best[0], hist_mean[0] = best, float(e_cur.mean())
    n_accept = 0
    for i in range(n_it):
        k = float(ks[i])
        T_nbr = temperature(k, nbr_t0, yc, dim) * nbr_adj
        T_acc = temperature(k, t0, hc, dim)
        temps[i, 0], temps[i, 1] = T_nbr, T_acc
        prop = space.neighbour(cur, T_nbr, gen)
        e_new, legal_new = _energy(energy_fn, space, prop)
        n_eval += B
        p = acceptance_probability(e_cur.cpu(), e_new.cpu(), T_acc, err_adj)
        u = torch.rand(B, generator=gen, dtype=torch.float64)
        accept = (u < p).to(device) & (legal_new | ~legal_cur)
        n_accept += int(accept.sum())
        cur = prop.where(accept, cur)
        e_cur = torch.where(accept, e_new, e_cur)
        legal_cur = torch.where(accept, legal_new, legal_cur)
        ins = accept & legal_new
        if bool(ins.any()):
            keeper.add(
                prop.translation[ins],
                prop.rotation[ins],
                space.q(prop)[ins],
                prop.posture[ins],
                e_new[ins],
                torch.full((int(ins.sum()),), i, dtype=torch.long),
                chain_ids[ins],
            )
            best = min(best, float(e_new[ins].min()))
        hist_best[i + 1], hist_mean[i + 1] = best, float(e_cur.mean())
    kept = keeper.data if len(keeper) else {}
    return AnnealResult(
        kept=kept,
        final=cur,
        final_energy=e_cur,
        history_best=hist_best,
        history_mean=hist_mean,
        temperatures=temps,
        steps=ks,
        n_chains=B,
        n_iterations=n_it,
        n_evaluations=n_eval,
        acceptance_rate=n_accept / max(1, n_it * B),
        wall_time_s=time.perf_counter() - t_start,
    )
