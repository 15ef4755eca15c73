"""The DQN agent of paper Sec. V / Algorithm 3: Q-network, replay memory, training loop, presets.

Reads top to bottom like CleanRL's ``dqn.py`` but importable: :class:`DQNConfig` (one documented
field per knob), :data:`PRESETS`, the :class:`QNetwork`, the :class:`Replay` memory, the greedy
:meth:`DQNPolicy.rollout`, and :func:`train` (one explicit loop over a
:class:`~lavp_bench.env.VectorLAVPEnv`).
:func:`train_multi` / :func:`train_dqn` train one model over many instances and save it with
:func:`save_model`; :func:`load_model` brings it back for roll-outs only.

Presets (``DQNConfig.from_preset``):

- ``paper`` reproduces Table I exactly: layers [400, 300, 300], Adam lr 3e-4, gamma 0.99, replay
  1e6, batch 256, soft target update tau 0.001, greedy probability 0.9 (epsilon 0.1 throughout),
  3500 episodes of T_max 100, p 10, eq. (20) rewards as written, one env, one gradient step per
  env step, MSE TD loss, the paper's state vector as input, no masking. It learns very slowly (see
  benchmarks/bench_dqn.py): a step costs less than an invalid move, so early policies collect a
  bonus or two and then bounce between two cells until T_max.
- ``tuned`` (the default, because it converges) is the paper's DQN plus standard remedies, each an
  option: invalid moves masked when acting and in the target max; double DQN; potential-based
  shaping with the admissible ``bound`` potential (the path layer's distances, not the exact
  optimum); exploring starts (half the episodes start at a random cell with random statuses, a
  reverse curriculum that reaches CP early); 32 numpy-vectorised env copies; a one-hot cell and
  status input beside the paper's state vector; rewards scaled by 0.1; bonus steps charged, so
  the undiscounted return is exactly bonuses minus distance; epsilon 0.2 -> 0.02 over 300
  episodes; hard target copies every 100 gradient steps; a smaller [128, 128] network and batch 128
  (more gradient steps per second); greedy evaluation every 64 episodes keeping the best walk's
  weights (training-time model selection) and stopping after 30 evaluations (1920 episodes) without
  improvement. One-step targets on purpose: n-step returns (an option) carried the bias of early
  looping policies and slowed learning here.
  **Undiscounted shaping** (``undiscounted_shaping``): F = Phi(s') - Phi(s) instead of Ng's
  gamma*Phi(s') - Phi(s). With eq. (20)'s bonuses and any gamma < 1 a bonus is worth more the
  sooner it comes, and on obstacle maps the discounted optimum is then not the shortest walk:
  value iteration on eq. (20) at gamma 0.99 gives 44.627 on fig5b-city (optimum 44.385), 49.213
  on fig5c-city (48.971) and 85.841 on table2-case5 (83.598), and a DQN with Ng's form stopped
  at exactly the first two. Without gamma in F, Phi's bonus part cancels the bonuses, every shaped
  step reward is minus the step's excess over the bound's decrease (<= 0, the bound being
  consistent), and value iteration at gamma 0.99 on these shaped rewards gives the exact optimum
  on all eight Table II instances. F without gamma keeps the optimal policies of the undiscounted
  objective, the total distance; gamma 0.99 then only weighs the excess distance by time. (gamma 1
  also reached the Fig. 5 optima, but with 5 users its greedy walks never finished within 3500
  episodes: optimistic zero-initialised values take long to fall without discounting.)
- ``small``: ``tuned`` with 1500 episodes and 10 evaluations' patience, for quick sweeps (the
  project's small-budget paper reproduction).
- ``pretrain``: ``tuned`` for one model over many instances of one map (``lavp-bench train dqn``):
  15000 episodes, no patience, and ``paths`` features (per user the exact path distance to the spot
  it heads for next and each move's change of it), which a model needs to generalise over spots:
  on 50 held-out 3-user instances of the stand-in city map they raised completed roll-outs from
  0 (``onehot``) to 10-24 at 6000 episodes, the more so the more training instances (512: 10,
  2048: 24; results/dqn/README.md).

Reproducibility: same seed, same result on CPU when training is bounded by ``episodes`` (all
presets are); a ``time_budget`` cuts training by wall time, so there the number of episodes, and
so the result, depends on the machine and its load.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import json
import math
import time
import weakref
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from lavp_bench.env import SERVED, InstanceTable, LAVPEnv, VectorLAVPEnv, cost_to_go, encode_status, status_codes
from lavp_bench.grid import MOVES
from lavp_bench.instance import Instance

_FUSED = True
SHAPINGS = ("none", "bound", "nearest", "exact")
FEATURES = ("paper", "onehot", "paths")


@dataclass
class DQNConfig:
    """Every knob of the agent. ``DQNConfig.from_preset(name, **overrides)`` builds one."""

    preset: str = field(default="tuned", metadata={"help": 'Which preset the other values came from (recorded with the model).'})
    # -- network and optimiser (Table I)
    hidden: tuple[int, ...] = field(default=(400, 300, 300), metadata={"help": 'Hidden layer widths of the Q-network (ReLU).'})
    lr: float = field(default=3e-4, metadata={"help": "Adam learning rate (Table I; the paper's text says 0.003)."})
    loss: str = field(default="mse", metadata={"help": 'TD loss: "mse" (Alg. 3) or "huber" (smooth L1).'})
    features: str = field(default="paper", metadata={"help": 'Network input: "paper" = the env\'s state vector; "onehot" adds a one-hot AV cell and per-user status; "paths" adds to onehot, for each user\'s next spot (pick-up while waiting, drop-off on board) and CP, the exact path distance from the AV and the change of it by each of the 8 moves (for one model over many instances).'})
    # -- RL
    gamma: float = field(default=0.99, metadata={"help": 'Discount factor.'})
    n_step: int = field(default=1, metadata={"help": "n-step returns (1 = the paper's one-step target)."})
    double: bool = field(default=False, metadata={"help": 'Double DQN target (online net picks, target net evaluates).'})
    mask: bool = field(default=False, metadata={"help": "Mask illegal moves when acting and in the target max (the env's info action_mask)."})
    shaping: str = field(default="none", metadata={"help": 'Potential-based shaping F = gamma*Phi(s\') - Phi(s), which keeps optimal policies (Ng et al. 1999; undiscounted_shaping drops gamma); Phi = bonuses still to come - a distance-to-go estimate: "none"; "bound" = the admissible A*-style bound max(d(AV, CP), max over users of the path still needed through their open spots to CP), from the exact path layer; "nearest" = distance to the nearest spot that earns a bonus; "exact" = the exact remaining distance (an oracle from exact DP, for ablations only).'})
    undiscounted_shaping: bool = field(default=False, metadata={"help": "Shape with F = Phi(s') - Phi(s), without gamma: it keeps the optimal policies of the undiscounted objective (the total distance), and Phi's bonus part then cancels eq. (20)'s bonuses exactly, so discounting no longer pays for collecting them sooner. False: Ng's F = gamma*Phi(s') - Phi(s), which keeps those of the discounted objective."})
    reward_scale: float = field(default=1.0, metadata={"help": "Multiply (shaped) rewards by this before learning; keeps Q-values O(1)."})
    # -- environment
    p: float = field(default=10.0, metadata={"help": 'Reward unit of eq. (20).'})
    t_max: int = field(default=100, metadata={"help": 'Steps per episode (0 = auto: max(100, (2N+1) * max(X, Y))).'})
    charge_bonus_steps: bool = field(default=False, metadata={"help": 'Charge bonus steps their length too (the paper does not).'})
    n_envs: int = field(default=1, metadata={"help": 'Env copies stepped together (numpy-vectorised).'})
    random_start: float = field(default=0.0, metadata={"help": 'Fraction of episodes starting from a random free cell with random statuses (exploring starts).'})
    # -- exploration
    eps_start: float = field(default=0.1, metadata={"help": 'Exploration probability at the start (the paper: greedy probability 0.9, i.e. 0.1).'})
    eps_end: float = field(default=0.1, metadata={"help": 'Exploration probability after the decay.'})
    eps_decay: int = field(default=0, metadata={"help": 'Episodes over which epsilon decays linearly from eps_start to eps_end (0 = constant eps_start).'})
    # -- replay and updates
    buffer_size: int = field(default=1_000_000, metadata={"help": 'Replay memory capacity (transitions).'})
    batch_size: int = field(default=256, metadata={"help": 'Minibatch size K.'})
    learning_starts: int = field(default=256, metadata={"help": 'Transitions stored before the first gradient step.'})
    train_freq: int = field(default=1, metadata={"help": 'Env iterations (each steps all n_envs copies) between gradient rounds.'})
    gradient_steps: int = field(default=1, metadata={"help": 'Gradient steps per round.'})
    tau: float = field(default=0.001, metadata={"help": 'Soft target update rate per gradient step (used when target_update is 0).'})
    target_update: int = field(default=0, metadata={"help": 'Hard target copy every this many gradient steps (0 = soft updates with tau).'})
    grad_clip: float = field(default=0.0, metadata={"help": 'Clip the gradient norm (0 = off).'})
    # -- budget, evaluation, selection
    episodes: int = field(default=3500, metadata={"help": 'Training episodes (all copies together).'})
    time_budget: float = field(default=0.0, metadata={"help": 'Stop training after this many seconds (0 = no limit).'})
    eval_every: int = field(default=0, metadata={"help": 'Greedy roll-out from IS every this many episodes (0 = only after training).'})
    patience: int = field(default=0, metadata={"help": 'Stop after this many evaluations without a shorter complete walk, once one exists (0 = never).'})
    select: str = field(default="final", metadata={"help": 'Returned policy: "final" (after training) or "best" (best evaluated greedy walk and its weights).'})
    # -- system
    threads: int = field(default=1, metadata={"help": 'torch CPU threads during training (1: deterministic, fastest for these small nets on 2 cores).'})
    device: str = field(default="auto", metadata={"help": '"auto" (CUDA when available), "cpu" or "cuda".'})

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        checks = [
            (self.loss in ("mse", "huber"), f"loss must be mse or huber, got {self.loss!r}"),
            (self.features in FEATURES, f"features must be one of {FEATURES}, got {self.features!r}"),
            (self.shaping in SHAPINGS, f"shaping must be one of {SHAPINGS}, got {self.shaping!r}"),
            (self.select in ("final", "best"), f"select must be final or best, got {self.select!r}"),
            (self.device in ("auto", "cpu", "cuda"), f"device must be auto, cpu or cuda, got {self.device!r}"),
            (0 < self.gamma <= 1, "gamma must be in (0, 1]"),
            (self.n_step >= 1 and self.n_envs >= 1 and self.batch_size >= 1 and self.buffer_size >= 1, "sizes must be >= 1"),
            (self.train_freq >= 1 and self.gradient_steps >= 0, "train_freq >= 1 and gradient_steps >= 0"),
            (0 <= self.random_start <= 1 and 0 <= self.eps_end <= 1 and 0 <= self.eps_start <= 1, "probabilities in [0, 1]"),
            (self.episodes >= 0 and self.t_max >= 0 and self.lr > 0 and 0 < self.tau <= 1, "bad budget, lr or tau"),
            (all(h > 0 for h in self.hidden), "hidden widths must be positive"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(msg)

    @classmethod
    def from_preset(cls, preset: str = "tuned", **overrides: Any) -> DQNConfig:
        """The preset's values (:data:`PRESETS`) with ``overrides`` (None values are ignored)."""
        if preset not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
        values = {**PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None}}
        return cls(preset=preset, **values)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d


#: Preset values; every field not named keeps the :class:`DQNConfig` default (= Table I).
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "tuned": dict(
        hidden=(128, 128), lr=1e-3, loss="huber", features="onehot", gamma=0.99, n_step=1, double=True, mask=True,
        shaping="bound", undiscounted_shaping=True, reward_scale=0.1, charge_bonus_steps=True, t_max=0, n_envs=32, random_start=0.5,
        eps_start=0.2, eps_end=0.02, eps_decay=300, buffer_size=200_000, batch_size=128, learning_starts=2_000,
        train_freq=1, gradient_steps=2, target_update=100, grad_clip=0.0, episodes=20_000, time_budget=0.0,
        eval_every=64, patience=30, select="best",
    ),
}
# small: the paper reproduction's short budget; bounded by episodes (not seconds) so it is reproducible.
PRESETS["small"] = {**PRESETS["tuned"], "episodes": 1_500, "patience": 10}
# pretrain: one model over many instances of one map (`lavp-bench train dqn`), see the module docstring.
PRESETS["pretrain"] = {**PRESETS["tuned"], "features": "paths", "episodes": 15_000, "patience": 0}


# ------------------------------------------------------------------------------------ features


class Encoder:
    """Turns env states ``(instance k, cell, status)`` into network input for one instance table.

    ``dense``: the env's observation vector; with ``paths`` features also, per user and for CP,
    the path distance to the spot it heads for next and each move's change of it (zeros once served).
    With ``onehot`` or ``paths`` also ``sparse`` indices: the AV cell ``x*Y + y`` and, per user n,
    ``X*Y + 3n + status_n``; the network embeds and sums them, which equals a linear layer over the
    one-hot vector at a fraction of the cost.
    """

    def __init__(self, shape: tuple[int, int], n_users: int, features: str):
        self.shape, self.n_users, self.features = tuple(shape), int(n_users), features
        X, Y = self.shape
        self.scale = np.array([max(X - 1, 1), max(Y - 1, 1)], dtype=np.float32)
        self.dense_dim = 4 + 5 * self.n_users + (9 * (self.n_users + 1) if features == "paths" else 0)
        self.n_sparse = X * Y + 3 * self.n_users if features in ("onehot", "paths") else 0
        self._fields: weakref.WeakKeyDictionary[InstanceTable, np.ndarray] = weakref.WeakKeyDictionary()  # spot_features

    def encode(self, table: InstanceTable, k: np.ndarray, cell: np.ndarray, status: np.ndarray):
        parts = [cell.astype(np.float32) / self.scale, table.static_obs[k], status.astype(np.float32) / 2.0]
        if self.features == "paths":
            parts.append(self._path_features(table, k, cell, status))
        dense = np.concatenate(parts, axis=1)
        if not self.n_sparse:
            return dense, None
        X, Y = self.shape
        sparse = np.concatenate([(cell[:, 0] * Y + cell[:, 1])[:, None],
                                 X * Y + 3 * np.arange(self.n_users)[None, :] + status.astype(np.int64)], axis=1)
        return dense, sparse

    def _path_features(self, table: InstanceTable, k: np.ndarray, cell: np.ndarray, status: np.ndarray) -> np.ndarray:
        feats = self._fields.get(table)
        if feats is None:
            feats = self._fields[table] = spot_features(table)
        M = self.n_users
        users = np.arange(M)
        # the spot each user heads for: pick-up while waiting, drop-off on board; CP (index 2M) last
        spot = np.concatenate([np.where(status == 0, users, M + users), np.full((len(k), 1), 2 * M)], axis=1)
        open_ = np.concatenate([status < SERVED, np.ones((len(k), 1), bool)], axis=1)
        out = feats[k[:, None], spot, cell[:, 0, None], cell[:, 1, None]] * open_[:, :, None]  # (B, M+1, 9)
        return out.reshape(len(k), -1)


def spot_features(table: InstanceTable) -> np.ndarray:
    """Float32 ``(K, 2M+1, X, Y, 9)``: for each instance, spot (pick-ups, drop-offs, CP; padded users'
    spots are CP) and cell, the exact path distance to the spot divided by ``X + Y``, then the
    change of the distance by each of the 8 moves (+2 where the move leaves the grid or the map)."""
    from lavp_bench.paths import distance_field

    K, M = len(table), table.n_users
    X, Y = table.shape
    out = np.zeros((K, 2 * M + 1, X, Y, 9), np.float32)
    padded = np.full((X + 2, Y + 2), np.inf)
    for k, inst in enumerate(table.instances):
        spots = [tuple(c) for c in table.pickup[k]] + [tuple(c) for c in table.dropoff[k]] + [inst.car_park]
        for j, c in enumerate(spots):
            padded[1:-1, 1:-1] = distance_field(inst.blocked, c, inst.corner_cutting)
            here = padded[1:-1, 1:-1]
            with np.errstate(invalid="ignore"):  # inf - inf off the map
                moves = np.stack([padded[1 + dx:1 + dx + X, 1 + dy:1 + dy + Y] - here for dx, dy in MOVES], axis=-1)
            out[k, j, :, :, 0] = np.where(np.isfinite(here), here, 0.0) / (X + Y)
            out[k, j, :, :, 1:] = np.clip(np.nan_to_num(moves, nan=2.0, posinf=2.0, neginf=2.0), -2.0, 2.0)
    return out


class QNetwork(nn.Module):
    """MLP Q-network: ``dense -> hidden... -> 8`` action values, plus optional embedded one-hot input."""

    def __init__(self, dense_dim: int, n_sparse: int, hidden: Sequence[int], n_actions: int = 8):
        super().__init__()
        self.first = nn.Linear(dense_dim, hidden[0])
        self.embed = nn.Embedding(n_sparse, hidden[0]) if n_sparse else None
        if self.embed is not None:
            nn.init.normal_(self.embed.weight, std=1.0 / math.sqrt(hidden[0]))
        layers: list[nn.Module] = []
        for a, b in zip(hidden, hidden[1:]):
            layers += [nn.ReLU(), nn.Linear(a, b)]
        layers += [nn.ReLU(), nn.Linear(hidden[-1], n_actions)]
        self.rest = nn.Sequential(*layers)

    def forward(self, dense: torch.Tensor, sparse: torch.Tensor | None = None) -> torch.Tensor:
        h = self.first(dense)
        if self.embed is not None and sparse is not None:
            h = h + self.embed(sparse).sum(dim=1)
        return self.rest(h)


# ------------------------------------------------------------------------------------ potentials


def potential_table(instance: Instance, kind: str, p: float = 10.0) -> np.ndarray | None:
    """``Phi`` over ``(X, Y, 3**N)`` (cell, status code) for shaping ``kind``, or None for "none".

    ``Phi(s) = (bonuses still to come in s) - (estimate of the distance still to go from s)``. The
    bonus part makes a shaped return measure only the distance beyond the estimate, so the values
    the network learns are small and near 0 on good moves; any potential keeps the optimal policies
    (Ng et al. 1999), since shaped returns differ from the originals by ``-Phi(s_0)`` alone.
    Distances come from the exact path layer (:func:`lavp_bench.paths.distance_field`); "exact" uses
    the exact remaining distance (:func:`lavp_bench.env.cost_to_go`), an oracle kept for ablations.
    Unreachable cells get the table's finite minimum, so Phi stays finite.
    """
    if kind == "none":
        return None
    if kind == "exact":
        phi = -cost_to_go(instance)
    else:
        from lavp_bench.paths import distance_field

        field = lambda cell: distance_field(instance.blocked, cell, instance.corner_cutting)  # noqa: E731
        codes = status_codes(instance.n_users)  # (S, N)
        to_cp = field(instance.car_park)
        fp = [field(u.pickup) for u in instance.users]
        fd = [field(u.dropoff) for u in instance.users]
        phi = np.empty(instance.shape + (codes.shape[0],))
        for s, code in enumerate(codes):
            if kind == "bound":  # the rest of the walk visits P_n (if waiting), then D_n, then ends at CP
                terms = [to_cp]
                for n, u in enumerate(instance.users):
                    if code[n] == 0:
                        terms.append(fp[n] + fd[n][u.pickup] + to_cp[u.dropoff])
                    elif code[n] == 1:
                        terms.append(fd[n] + to_cp[u.dropoff])
                phi[:, :, s] = -np.max(terms, axis=0)
            else:  # "nearest": the closest spot that would earn a bonus, CP once all are served
                terms = [fp[n] if code[n] == 0 else fd[n] for n in range(instance.n_users) if code[n] < 2]
                phi[:, :, s] = -np.min(terms, axis=0) if terms else -to_cp
    finite = np.isfinite(phi)
    phi[~finite] = phi[finite].min() if finite.any() else 0.0
    codes = status_codes(instance.n_users)
    to_come = p * (2.0 * (codes == 0).sum(1) + 4.0 * (codes < 2).sum(1) + 10.0)
    return phi + to_come[None, None, :]


# ------------------------------------------------------------------------------------ replay


class Replay:
    """Ring buffer of n-step transitions stored compactly as env states (features built on sampling)."""

    def __init__(self, capacity: int, n_users: int):
        self.capacity, self.size, self.pos = int(capacity), 0, 0
        c, M = self.capacity, n_users
        self.k = np.zeros(c, np.int32)
        self.cell = np.zeros((c, 2), np.int16)
        self.status = np.zeros((c, M), np.int8)
        self.action = np.zeros(c, np.int64)
        self.ret = np.zeros(c, np.float32)
        self.next_cell = np.zeros((c, 2), np.int16)
        self.next_status = np.zeros((c, M), np.int8)
        self.discount = np.zeros(c, np.float32)  # gamma**m, 0 where the episode terminated

    def add(self, k, cell, status, action, ret, next_cell, next_status, discount) -> None:
        n = len(action)
        if n > self.capacity:  # keep the newest
            sl = slice(n - self.capacity, n)
            k, cell, status, action, ret = k[sl], cell[sl], status[sl], action[sl], ret[sl]
            next_cell, next_status, discount = next_cell[sl], next_status[sl], discount[sl]
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        self.k[idx], self.cell[idx], self.status[idx], self.action[idx] = k, cell, status, action
        self.ret[idx], self.next_cell[idx], self.next_status[idx], self.discount[idx] = ret, next_cell, next_status, discount
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int) -> np.ndarray:
        return rng.integers(self.size, size=batch)


# ------------------------------------------------------------------------------------ policy


@dataclass
class Rollout:
    """One greedy episode from IS: the walk, whether it finished, its distance and env return."""

    walk: list[tuple[int, int]]
    complete: bool
    distance: float
    reward: float
    steps: int
    reason: str  # "done", "loop" (a state repeated: a deterministic policy cycles), "t_max"


class DQNPolicy:
    """A Q-network with its encoder: greedy actions for any instance of its grid shape and user count."""

    def __init__(self, net: QNetwork, encoder: Encoder, config: DQNConfig, device: torch.device):
        self.net, self.encoder, self.config, self.device = net, encoder, config, device
        self._envs: dict[str, tuple[LAVPEnv, InstanceTable]] = {}

    @torch.inference_mode()
    def q_values(self, table: InstanceTable, k: np.ndarray, cell: np.ndarray, status: np.ndarray) -> np.ndarray:
        dense, sparse = self.encoder.encode(table, k, cell, status)
        d = torch.from_numpy(dense).to(self.device)
        s = torch.from_numpy(sparse).to(self.device) if sparse is not None else None
        return self.net(d, s).cpu().numpy()

    def rollout(self, instance: Instance, t_max: int | None = None) -> Rollout:
        """Greedy episode from IS (masked if the config masks), stopped at a repeated state or t_max.

        Runs with ``config.threads`` torch threads: one-row forwards on several threads spend more
        time synchronising than computing (40x slower on a busy 2-core machine).
        """
        with torch_threads(self.config.threads):
            return self._rollout(instance, t_max)

    def _rollout(self, instance: Instance, t_max: int | None) -> Rollout:
        # the plain-Python LAVPEnv: a one-copy roll-out is 10x faster there than in the numpy vector env
        cfg, M = self.config, self.encoder.n_users
        cached = self._envs.get(instance.content_hash)
        if cached is None:  # building env and table costs more than a short roll-out: keep them
            if len(self._envs) > 64:
                self._envs.clear()
            cached = self._envs[instance.content_hash] = (
                LAVPEnv(instance, p=cfg.p, t_max=10**9, charge_bonus_steps=cfg.charge_bonus_steps, max_users=M),
                InstanceTable([instance], M))
        env, table = cached
        _, info = env.reset()
        t_max = t_max or resolve_t_max(cfg, instance)
        k = np.zeros(1, np.int64)
        pad = [SERVED] * (M - instance.n_users)
        walk = [env.cell]
        seen = {(env.cell, tuple(env.status))}
        total, reason = 0.0, "t_max"
        for _ in range(t_max):
            q = self.q_values(table, k, np.array([env.cell]), np.array([env.status + pad], np.int8))[0]
            if cfg.mask:
                q = np.where(info["action_mask"], q, -np.inf)
            _, r, term, _, info = env.step(int(np.argmax(q)))
            total += r
            if env.cell != walk[-1]:
                walk.append(env.cell)
            if term:
                return Rollout(walk, True, env.distance, total, len(walk) - 1, "done")
            key = (env.cell, tuple(env.status))
            if key in seen:  # a deterministic policy in a deterministic env cycles from here on
                reason = "loop"
                break
            seen.add(key)
        return Rollout(walk, False, env.distance, total, len(walk) - 1, reason)


def _device(cfg: DQNConfig) -> torch.device:
    if cfg.device == "cuda" or (cfg.device == "auto" and torch.cuda.is_available()):
        return torch.device("cuda")
    return torch.device("cpu")


@contextlib.contextmanager
def torch_threads(n: int):
    """Run the block with ``n`` torch CPU threads (0: leave as is), restoring the old count after."""
    old = torch.get_num_threads()
    if n > 0 and n != old:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if n > 0 and n != old:
            torch.set_num_threads(old)


def resolve_t_max(cfg: DQNConfig, instance: Instance) -> int:
    """The episode limit: ``cfg.t_max``, or with 0 ``max(100, (2N+1) * max(X, Y))``."""
    if cfg.t_max:
        return cfg.t_max
    return max(100, (2 * instance.n_users + 1) * max(instance.shape))


# ------------------------------------------------------------------------------------ training


@dataclass
class TrainResult:
    """What :func:`train` returns: the policy to use, the best greedy walk seen, and the curves."""

    policy: DQNPolicy
    best: Rollout | None  # best complete greedy walk among evaluations (instance 0), or None
    best_episode: int | None
    final: Rollout | None  # greedy walk of the final weights (instance 0)
    history: dict[str, Any]
    train_s: float


class _EpisodeLog:
    """Per-copy trajectories of the running episodes (states, actions, rewards) until they end."""

    def __init__(self, B: int, T: int, M: int):
        self.k = np.zeros(B, np.int64)
        self.cell = np.zeros((B, T + 1, 2), np.int16)
        self.status = np.zeros((B, T + 1, M), np.int8)
        self.action = np.zeros((B, T), np.int64)
        self.reward = np.zeros((B, T), np.float64)
        self.len = np.zeros(B, np.int64)
        self.from_start = np.zeros(B, bool)


def train(instances: Sequence[Instance], cfg: DQNConfig, *, seed: int = 0, progress: bool = False,
          callback: Callable[[dict[str, Any]], bool] | None = None, eval_instances: Sequence[int] | None = None,
          time_budget: float | None = None) -> TrainResult:
    """Train one Q-network over ``instances`` (one grid shape and user count) with ``cfg``.

    Every ``cfg.eval_every`` episodes the greedy policy rolls out from IS on the ``eval_instances``
    (default: instance 0 only); ``callback(record)`` sees each evaluation record and may return True
    to stop (the benchmark's "first time optimal" clock uses it). Reproducible by ``seed`` on CPU.
    """
    t_start = time.perf_counter()
    budget = min(b for b in (cfg.time_budget or math.inf, time_budget or math.inf))
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    device = _device(cfg)
    old_threads, old_det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        return _train(instances, cfg, rng, device, progress, callback, eval_instances, budget, t_start)
    finally:
        torch.set_num_threads(old_threads)
        torch.use_deterministic_algorithms(old_det)


def _train(instances, cfg, rng, device, progress, callback, eval_instances, budget, t_start) -> TrainResult:
    instances = list(instances)
    M = max(i.n_users for i in instances)
    t_max = max(resolve_t_max(cfg, i) for i in instances)
    env = VectorLAVPEnv(instances, cfg.n_envs, p=cfg.p, t_max=t_max, charge_bonus_steps=cfg.charge_bonus_steps,
                        max_users=M, random_start=cfg.random_start, resample=True)
    table = env.table
    B, gamma = cfg.n_envs, cfg.gamma
    encoder = Encoder(table.shape, M, cfg.features)
    net = QNetwork(encoder.dense_dim, encoder.n_sparse, cfg.hidden).to(device)
    target = copy.deepcopy(net)
    for prm in target.parameters():
        prm.requires_grad_(False)
    try:  # the fused kernel is a third faster on CPU for these small nets, and deterministic
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, fused=_FUSED)
    except (RuntimeError, TypeError):
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    policy = DQNPolicy(net, encoder, cfg, device)

    # potentials per instance, looked up by (k, x, y, status code); padded users are served
    phis = [potential_table(inst, cfg.shaping, cfg.p) for inst in instances]
    phi = None if phis[0] is None else np.stack([_pad_phi(p, inst.n_users, M) for p, inst in zip(phis, instances)])
    real_users = table.real

    def potential(k, cell, status):
        if phi is None:
            return np.zeros(len(k))
        return phi[k, cell[:, 0], cell[:, 1], encode_status(np.where(real_users[k], status, 0))]

    cap = min(cfg.buffer_size, max(cfg.episodes, 1) * t_max)
    replay = Replay(cap, M)
    log = _EpisodeLog(B, t_max, M)
    env.reset(seed=int(rng.integers(2**31)))
    log.k[:] = env.inst
    log.cell[:, 0], log.status[:, 0] = env.cell, env.status
    log.from_start[:] = (env.cell == table.start[env.inst]).all(1)
    eval_ids = list(eval_instances) if eval_instances is not None else [0]

    history: dict[str, Any] = {"episode_rewards": [], "episode_distance": [], "episode_complete": [],
                               "evals": [], "losses": []}
    best: Rollout | None = None
    best_episode = best_state = best_score = None
    since_best = 0
    episodes = steps = grad_steps = 0
    stop_reason = "episodes"
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=cfg.episodes, desc="dqn", unit="ep", leave=False)
    next_eval = cfg.eval_every or None
    loss_acc, loss_n = 0.0, 0

    def epsilon() -> float:
        if cfg.eps_decay <= 0:
            return cfg.eps_start
        frac = min(1.0, episodes / cfg.eps_decay)
        return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)

    def evaluate() -> bool:
        nonlocal best, best_episode, best_state, since_best, best_score
        outs = [policy.rollout(instances[i], t_max) for i in eval_ids]
        main = outs[0]
        rec = {"episode": episodes, "steps": steps, "seconds": time.perf_counter() - t_start,
               "complete": main.complete, "distance": main.distance if main.complete else None,
               "reward": main.reward, "n_complete": sum(o.complete for o in outs),
               "mean_distance": float(np.mean([o.distance for o in outs if o.complete])) if any(o.complete for o in outs) else None}
        history["evals"].append(rec)
        # score: more evaluated instances finished first, then a shorter total (one instance: its distance)
        score = (rec["n_complete"], -sum(o.distance for o in outs if o.complete))
        if rec["n_complete"] and (best_score is None or score > (best_score[0], best_score[1] + 1e-9)):
            best_score, best_episode, since_best = score, episodes, 0
            if main.complete and (best is None or main.distance < best.distance - 1e-9):
                best = main
            if cfg.select == "best":
                best_state = copy.deepcopy(net.state_dict())
        elif best_score is not None:
            since_best += 1
        rec["best_distance"] = best.distance if best else None
        return bool(callback and callback(rec))

    while episodes < cfg.episodes:
        if time.perf_counter() - t_start > budget:
            stop_reason = "time_budget"
            break
        eps = epsilon()
        # -- act
        mask = env.action_mask()
        q = policy.q_values(table, env.inst, env.cell, env.status)
        if cfg.mask:
            q = np.where(mask, q, -np.inf)
        act = q.argmax(axis=1)
        explore = rng.random(B) < eps
        if explore.any():
            scores = rng.random((B, 8))
            if cfg.mask:
                scores = np.where(mask, scores, -1.0)
            act = np.where(explore, scores.argmax(axis=1), act)
        _, reward, term, trunc, info = env.step(act)
        steps += B
        # -- log the step; ended episodes read their last state from final_*
        rows = np.arange(B)
        L = log.len
        log.action[rows, L] = act
        log.reward[rows, L] = reward
        ended = term | trunc
        cell_after = np.where(ended[:, None], info["final_cell"], env.cell) if ended.any() else env.cell
        status_after = np.where(ended[:, None], info["final_status"], env.status) if ended.any() else env.status
        log.cell[rows, L + 1] = cell_after
        log.status[rows, L + 1] = status_after
        log.len += 1
        for b in np.flatnonzero(ended):
            _push_episode(log, b, bool(term[b]), replay, gamma, cfg.n_step, potential, cfg.reward_scale,
                          1.0 if cfg.undiscounted_shaping else gamma)
            if log.from_start[b]:
                history["episode_rewards"].append(float(log.reward[b, :log.len[b]].sum()))
                history["episode_distance"].append(float(info["final_distance"][b]))
                history["episode_complete"].append(bool(term[b]))
            episodes += 1
            log.len[b] = 0
            log.k[b] = env.inst[b]
            log.cell[b, 0], log.status[b, 0] = env.cell[b], env.status[b]
            log.from_start[b] = bool((env.cell[b] == table.start[env.inst[b]]).all())
        if ended.any() and bar is not None:
            bar.update(int(ended.sum()))
            rewards = history["episode_rewards"][-20:]
            bar.set_postfix(reward=f"{np.mean(rewards):.1f}" if rewards else "-", eps=f"{eps:.3f}",
                            sps=f"{steps / (time.perf_counter() - t_start):.0f}",
                            best=f"{best.distance:.3f}" if best else "-")
        # -- learn
        if replay.size >= max(cfg.learning_starts, cfg.batch_size) and (steps // B) % cfg.train_freq == 0:
            for _ in range(cfg.gradient_steps):
                loss_acc += _gradient_step(net, target, opt, replay, table, encoder, cfg, rng, device)
                loss_n += 1
                grad_steps += 1
                if cfg.target_update:
                    if grad_steps % cfg.target_update == 0:
                        target.load_state_dict(net.state_dict())
                else:
                    with torch.no_grad():
                        for tp, op in zip(target.parameters(), net.parameters()):
                            tp.mul_(1 - cfg.tau).add_(op, alpha=cfg.tau)
        # -- evaluate
        if next_eval is not None and episodes >= next_eval:
            next_eval = episodes + cfg.eval_every
            if loss_n:
                history["losses"].append(loss_acc / loss_n)
                loss_acc, loss_n = 0.0, 0
            if evaluate():
                stop_reason = "callback"
                break
            if cfg.patience and best_score is not None and since_best >= cfg.patience:
                stop_reason = "patience"
                break
    if bar is not None:
        bar.close()
    final = policy.rollout(instances[0], t_max)
    if len(eval_ids) == 1 and final.complete and (best is None or final.distance < best.distance - 1e-9):
        best, best_episode, best_state = final, episodes, None  # the final weights are the best: keep them
    weights_from = "final weights"
    if cfg.select == "best" and best_state is not None:
        net.load_state_dict(best_state)
        weights_from = f"best greedy evaluation (episode {best_episode})"
    history.update(weights_from=weights_from, episodes=episodes, env_steps=steps, gradient_steps=grad_steps, stop_reason=stop_reason,
                   best_episode=best_episode, t_max=t_max)
    return TrainResult(policy, best, best_episode, final, history, time.perf_counter() - t_start)


def _pad_phi(phi: np.ndarray, n: int, M: int) -> np.ndarray:
    """Extend a ``3**n`` potential table to ``3**M`` codes (padded users' digits are ignored: 0)."""
    if n == M:
        return phi
    out = np.empty(phi.shape[:2] + (3 ** M,))
    out[:] = np.tile(phi, (1, 1, 3 ** (M - n)))
    return out


def _push_episode(log: _EpisodeLog, b: int, terminated: bool, replay: Replay, gamma: float, n: int,
                  potential: Callable, scale: float = 1.0, shaping_gamma: float | None = None) -> None:
    """Turn copy ``b``'s finished episode into n-step transitions with shaped rewards
    ``r + shaping_gamma * Phi(s') - Phi(s)`` (``shaping_gamma`` defaults to ``gamma``)."""
    shaping_gamma = gamma if shaping_gamma is None else shaping_gamma
    L = int(log.len[b])
    k = np.full(L + 1, log.k[b])
    cells, status = log.cell[b, :L + 1].astype(np.int64), log.status[b, :L + 1]
    phi = potential(k, cells, status)
    if terminated:
        phi[L] = 0.0  # Ng et al.: the terminal state's potential is 0
    r = (log.reward[b, :L] + shaping_gamma * phi[1:] - phi[:-1]) * scale
    t = np.arange(L)
    m = np.minimum(n, L - t)
    ret = np.zeros(L)
    for i in range(n):
        ok = i < m
        ret[ok] += gamma ** i * r[t[ok] + i]
    nxt = t + m
    disc = gamma ** m.astype(np.float64)
    if terminated:
        disc[nxt == L] = 0.0
    replay.add(k[:L], cells[:L], status[:L], log.action[b, :L], ret, cells[nxt], status[nxt], disc)


def _gradient_step(net, target, opt, replay: Replay, table: InstanceTable, encoder: Encoder, cfg: DQNConfig,
                   rng: np.random.Generator, device: torch.device) -> float:
    idx = replay.sample(rng, cfg.batch_size)
    k = replay.k[idx].astype(np.int64)
    cell, nxt = replay.cell[idx].astype(np.int64), replay.next_cell[idx].astype(np.int64)
    d0, s0 = encoder.encode(table, k, cell, replay.status[idx])
    d1, s1 = encoder.encode(table, k, nxt, replay.next_status[idx])
    tt = lambda a: None if a is None else torch.from_numpy(a).to(device)  # noqa: E731
    d0, s0, d1, s1 = tt(d0), tt(s0), tt(d1), tt(s1)
    act = torch.from_numpy(replay.action[idx]).to(device)
    ret = torch.from_numpy(replay.ret[idx]).to(device)
    disc = torch.from_numpy(replay.discount[idx]).to(device)
    with torch.no_grad():
        q_next_t = target(d1, s1)
        if cfg.mask:
            legal = torch.from_numpy(table.legal[k, nxt[:, 0], nxt[:, 1]]).to(device)
            neg = torch.tensor(-1e9, device=device)
            q_next_t = torch.where(legal, q_next_t, neg)
        if cfg.double:
            q_next_o = net(d1, s1)
            if cfg.mask:
                q_next_o = torch.where(legal, q_next_o, neg)
            v = q_next_t.gather(1, q_next_o.argmax(1, keepdim=True)).squeeze(1)
        else:
            v = q_next_t.max(1).values
        y = ret + disc * v
    q = net(d0, s0).gather(1, act[:, None]).squeeze(1)
    loss = nn.functional.smooth_l1_loss(q, y) if cfg.loss == "huber" else nn.functional.mse_loss(q, y)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if cfg.grad_clip:
        nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
    opt.step()
    return float(loss.detach())


# ------------------------------------------------------------------------------------ save / load


def save_model(policy: DQNPolicy, out: str | Path, history: dict[str, Any] | None = None,
               instances: Sequence[Instance] = ()) -> Path:
    """Write weights to ``out`` (.pt) and config + history JSON next to it (``out`` with ``.json``)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"format": "lavp-dqn/1", "config": policy.config.to_dict(),
            "encoder": {"shape": list(policy.encoder.shape), "n_users": policy.encoder.n_users,
                        "features": policy.encoder.features},
            "instances": [{"name": i.name, "hash": i.content_hash} for i in instances]}
    torch.save({"state_dict": policy.net.state_dict(), "meta": meta}, out)
    out.with_suffix(".json").write_text(json.dumps({**meta, "history": history or {}}, indent=1) + "\n")
    return out


def load_model(path: str | Path, device: str = "auto") -> DQNPolicy:
    """A :class:`DQNPolicy` from :func:`save_model`'s file (roll-outs only)."""
    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    meta = blob["meta"]
    cfg_d = dict(meta["config"])
    cfg_d["device"] = device
    cfg = DQNConfig(**cfg_d)
    enc = Encoder(tuple(meta["encoder"]["shape"]), meta["encoder"]["n_users"], meta["encoder"]["features"])
    dev = _device(cfg)
    net = QNetwork(enc.dense_dim, enc.n_sparse, cfg.hidden).to(dev)
    net.load_state_dict(blob["state_dict"])
    net.eval()
    return DQNPolicy(net, enc, cfg, dev)


def write_curve(rewards: Sequence[float], out: str | Path, title: str = "DQN training") -> tuple[Path, Path]:
    """Accumulated reward per episode (paper Fig. 4) as ``out``.csv and ``out``.png (matplotlib Agg)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    csv_path, png_path = out.with_suffix(".csv"), out.with_suffix(".png")
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "reward"])
        w.writerows((i + 1, f"{r:.6g}") for i, r in enumerate(rewards))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(np.arange(1, len(rewards) + 1), rewards, lw=0.6, color="tab:blue")
    if len(rewards) >= 20:
        w = max(10, len(rewards) // 50)
        ax.plot(np.arange(w, len(rewards) + 1), np.convolve(rewards, np.ones(w) / w, "valid"), color="tab:red", lw=1.2)
    ax.set_xlabel("episode")
    ax.set_ylabel("accumulated reward")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return csv_path, png_path


def train_multi(instances: list[Instance], config: DQNConfig, out: Path | str | None = None, progress: bool = True,
                *, seed: int = 0) -> dict[str, Any]:
    """Train one model over many instances on one map; save weights, JSON and curve next to ``out``.

    Greedy evaluations roll out on up to 16 of the instances; the history records how many finish
    and their mean distance. Returns the training history.
    """
    if not instances:
        raise ValueError("train_multi needs at least one instance")
    res = train(instances, config, seed=seed, progress=progress, eval_instances=range(min(16, len(instances))))
    history = {**res.history, "train_s": res.train_s}
    if out is not None:
        save_model(res.policy, out, history, instances)
        write_curve(history["episode_rewards"], Path(out).with_name(Path(out).stem + "_rewards"))
    return history


def train_dqn(instances_or_generator: Iterable[Instance] | Callable[[], Instance], config: DQNConfig | dict[str, Any] | None,
              out_path: Path | str, *, n_instances: int = 256, seed: int = 0, progress: bool = True) -> dict[str, Any]:
    """:func:`train_multi` over a list/iterable of instances, or ``n_instances`` drawn from a generator."""
    if callable(instances_or_generator):
        instances = [instances_or_generator() for _ in range(n_instances)]
    else:
        instances = list(instances_or_generator)
    if config is None or isinstance(config, dict):
        config = DQNConfig.from_preset(**(config or {}))
    return train_multi(instances, config, out_path, progress, seed=seed)
