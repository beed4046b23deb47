"""A game-agnostic look-ahead expert for Atari, planning on the ALE emulator through state cloning.

How it decides (no game-specific training, labels or RAM addresses):

* **Rolling-horizon search with macro actions.** A *plan* is a sequence of macro actions (one action held for
  2-6 agent steps). At each decision point the expert snapshots the emulator (``ale.cloneState()``), rolls out
  a set of candidate plans on the emulator (raw frames, 4 per agent step, no sticky actions), restores the
  snapshot and commits to the first macro of the best plan. Candidates: the previous best plan shifted by the
  steps already executed, a few mutations of it, and one plan per action of the minimal action set (that action
  held first, then a random continuation that tends to repeat its previous macro action).
* **Score** of a rollout: discounted reward (divided by a running estimate of the game's typical non-zero reward,
  so games with 1-point and 1000-point rewards weigh the same), plus a **novelty** bonus in the spirit of IW(1)
  (Lipovetzky et al. 2015): the distinct (RAM byte, value) pairs visited by the rollout that the real trajectory
  has not visited recently (counts decay exponentially), minus a **life-loss penalty** (``ale.lives()`` dropped or
  game over), discounted by when it happens. The rollout stops at the loss. Novelty is what moves the expert in
  reward-sparse games (Freeway's chicken climbing, Enduro's speed), because bytes the agent does not control
  produce the same novelty for every candidate and cancel out.
* **Human-like persistence.** Executing whole macros (2-6 agent steps) means the chosen action repeats over
  several agent steps, as a human playing at 10-20 FPS does. A small bonus for keeping the current action breaks
  ties in its favour.
* **Human-like idling** (``human_idle``, generator version 2). A planner that sees no difference between its
  candidates (game openings, respawn and level-transition pauses: every rollout scores the same) would rest on
  whatever it tried first, NOOP. A person holds or presses a movement key instead. So when every candidate scores
  within ``idle_tol`` of the best, the expert follows an *idle model* with per-episode randomness: it keeps holding
  its current movement key, and at each such decision switches (with a per-episode probability drawn from
  ``idle_switch_range``) to a movement key drawn from a per-episode preference (a Dirichlet draw over the
  movement keys). Outside such pauses, NOOP (release every key) is chosen only when it beats the best
  non-NOOP candidate by more than ``noop_margin``: people rarely release the stick when any key would do as well.

Rollouts are read from a :class:`~.rollout_tree.RolloutTree` (``reuse=True``, the default): each distinct agent
step from the current real state is emulated once and shared by candidates with a common prefix, by the next
decisions (while the real state matches) and by the gaze probe. It returns exactly what re-simulating would, so
it changes no decision; ``reuse=False`` is the original path (every candidate simulated from the root).

The caller records the *real* trajectory through the protocol env (sticky actions decided per raw frame by the
env's own RNG); the expert only ever restores the emulator to the state it cloned, so planning never perturbs the
recorded episode. ALE's sticky probability is 0 for ``<Game>NoFrameskip-v4`` (stickiness lives in the Python
wrapper), so ``cloneState()`` without the RNG is an exact snapshot of everything the emulator uses.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .rollout_tree import RolloutTree

__all__ = ["PlannerConfig", "LookaheadExpert", "movement_keys"]


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of :class:`LookaheadExpert` (all documented in docs/synthetic-data.md)."""

    horizon: int = 32  # agent steps per rollout
    frame_skip: int = 4  # raw frames per agent step (the protocol's)
    macro_min: int = 2  # macro-action duration range, agent steps
    macro_max: int = 6
    commit_max: int = 4  # replan at least every this many agent steps
    repeat_prob: float = 0.5  # continuation: probability a macro repeats the previous macro's action
    n_mutations: int = 3  # mutated copies of the previous best plan per decision
    max_first_actions: int = 8  # per-action candidates per decision (a random subset when the set is larger)
    gamma: float = 0.98  # per agent step
    life_penalty: float = 10.0  # in units of a typical reward
    novelty_weight: float = 0.05  # per novel (byte, value) pair
    novelty_decay: float = 1.0  # per real agent step, of the visit counts (1 = no decay)
    novelty_reset_on_reward: bool = True  # clear the novelty memory when a real reward arrives
    novelty_cap: int = 16  # value distance at which a novel pair counts fully
    novelty_final_only: bool = False
    novelty_every: int = 2  # sample RAM every this many agent steps in a rollout
    persist_bonus: float = 0.02  # tie-break in favour of keeping the current action
    # Human-like idling (generator version 2; False reproduces version 1's NOOP resting).
    human_idle: bool = True
    idle_tol: float = 1e-6  # candidates scoring within this of each other are indistinguishable
    idle_switch_range: tuple[float, float] = (0.05, 0.3)  # per-episode P(switch the held key) per idle decision
    noop_margin: float = 0.1  # NOOP must beat the best non-NOOP candidate by this much to be chosen
    # Opt-in speedup that changes the data (0 = off, the default): when the committed macro is used up and the
    # real trajectory has stayed exactly on the simulated one since the decision (no sticky deviation, no
    # reward, no life lost), commit to the plan's next macro without replanning, up to this many times in a
    # row, while at least half the horizon of the plan is left. Needs the rollout tree (``reuse=True``).
    extend_macros: int = 0
    # Sequential halving (changes the data; () = off, the default): the candidates are rolled out together, depth
    # segment by depth segment, and at each depth listed here only the best ``halving_keep`` fraction of them
    # (by their value so far) is rolled out further; the decision is taken among those that reach the horizon.
    # Candidates that all score the same so far are all kept (no evidence to prune on). Needs ``reuse=True``.
    halving_depths: tuple[int, ...] = ()
    halving_keep: float = 0.5
    # Common random numbers (changes the data; False = off, the default): the per-action candidates share one
    # first-macro length and one stream of continuation draws, so a decision compares first actions under the
    # same continuation noise, and candidates whose states meet again share their rollouts on the tree.
    common_tails: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if d["extend_macros"] == 0:
            del d["extend_macros"]  # off: the settings hash (and so the cached and shipped data) stays as before
        if not d["common_tails"]:
            del d["common_tails"]  # off: as above
        if not d["halving_depths"]:
            del d["halving_depths"], d["halving_keep"]  # off: as above
        else:
            d["halving_depths"] = list(d["halving_depths"])
        return d


class _TreeRollout:
    """A candidate plan's rollout on the tree, resumable depth segment by depth segment."""

    __slots__ = ("plan", "node", "lives0", "t", "ret", "disc", "loss", "rams", "done")

    def __init__(self, plan: list[int], root: Any) -> None:
        self.plan = plan
        self.node = root
        self.lives0 = root.lives
        self.t = 0
        self.ret = 0.0
        self.disc = 1.0
        self.loss = 0.0
        self.rams: list[np.ndarray] = []
        self.done = False


class LookaheadExpert:
    """Plans on ``ale`` (an ``ale_py.ALEInterface``) and returns indices into ``action_set``.

    Use: call :meth:`reset` at the start of each episode, :meth:`act` before every real step (it plans when the
    current macro is used up, leaving the emulator exactly as it found it), and :meth:`observe` after every real
    step (it updates the novelty counts from the emulator's RAM).
    """

    def __init__(self, ale: Any, action_set: Any, *, config: PlannerConfig | None = None, seed: int = 0,
                 reuse: bool = True) -> None:
        self.ale = ale
        self.action_set = list(action_set)
        self.n_actions = len(self.action_set)
        self.cfg = config or PlannerConfig()
        self.rng = np.random.default_rng(seed)
        self.ram_size = int(ale.getRAMSize())
        self._byte_offsets = np.arange(self.ram_size, dtype=np.int64) * 256
        self.movement_keys = movement_keys(self.action_set)
        self.frames_simulated = 0
        self.decisions = 0
        self.idle_decisions = 0
        # reuse: read rollouts from a prefix tree of simulated steps (rollout_tree.py) instead of re-simulating
        # each candidate from the root. Exact, so it changes no decision; False is the original code path.
        self.tree: RolloutTree | None = RolloutTree(ale, self.action_set, self.cfg.frame_skip) if reuse else None
        if self.cfg.halving_depths and not reuse:
            raise ValueError("PlannerConfig.halving_depths needs the rollout tree (reuse=True): its candidates are "
                             "rolled out segment by segment from the tree's nodes")
        self._taken: int | None = None  # action index of the real step observe() has not seen yet
        self._on_track = False  # extend_macros: the real trajectory followed the simulation since the decision
        self._extended = 0  # extend_macros: macros committed since the last decision without replanning
        self.extensions = 0
        self.reset()

    # ------------------------------------------------------------------ episode state
    def reset(self) -> None:
        """Forget the plan and the novelty counts (call at every episode start)."""
        self.counts = np.zeros(self.ram_size * 256, dtype=np.float64)
        self.plan: list[int] = []  # one action index per agent step
        self.commit = 0  # agent steps left before replanning
        self.current = 0  # action being executed
        self.reward_scale = 0.0  # running mean of |non-zero reward| seen in rollouts
        self._reward_seen = 0
        self._lives = self.ale.lives()
        # The idle model's per-episode draws: which movement keys this player tends to rest on, how restless.
        lo, hi = self.cfg.idle_switch_range
        self.idle_switch = float(self.rng.uniform(lo, hi))
        self.idle_pref = self.rng.dirichlet(np.ones(len(self.movement_keys)))
        self._taken = None
        if self.tree is not None:
            self.tree.reset()
        self.observe()

    def observe(self, reward: float = 0.0) -> None:
        """Update the novelty memory after a real step that earned ``reward``.

        The memory holds the (RAM byte, value) pairs visited since the last reward or life loss: novelty then
        measures progress since the last success, which is what matters in reward-sparse games.
        """
        if self.tree is not None:
            fresh = self.tree.roots_new
            self.tree.sync(self._taken)  # keep what the planner simulated beyond this real step, if still valid
            if self.tree.roots_new != fresh:
                self._on_track = False
        self._taken = None
        lives = self.ale.lives()
        if reward != 0 or lives < self._lives:
            self._on_track = False
        if (reward != 0 and self.cfg.novelty_reset_on_reward) or lives < self._lives:
            self.counts[:] = 0.0
        self._lives = lives
        if self.cfg.novelty_decay < 1.0:
            self.counts *= self.cfg.novelty_decay
        self.counts[self._byte_offsets + self.ale.getRAM()] += 1.0

    # ------------------------------------------------------------------ plans
    def _random_tail(self, plan: list[int], length: int, last: int | None) -> list[int]:
        cfg, rng = self.cfg, self.rng
        while len(plan) < length:
            if last is not None and rng.random() < cfg.repeat_prob:
                a = last
            else:
                a = int(rng.integers(self.n_actions))
            d = int(rng.integers(cfg.macro_min, cfg.macro_max + 1))
            plan.extend([a] * d)
            last = a
        return plan[:length]

    def _mutate(self, plan: list[int]) -> list[int]:
        """Change the action of one macro-length stretch, or resample the tail."""
        cfg, rng = self.cfg, self.rng
        out = list(plan)
        if rng.random() < 0.5 or len(out) <= cfg.macro_min:
            start = int(rng.integers(0, len(out)))
            d = int(rng.integers(cfg.macro_min, cfg.macro_max + 1))
            a = int(rng.integers(self.n_actions))
            out[start:start + d] = [a] * len(out[start:start + d])
        else:
            cut = int(rng.integers(cfg.macro_min, len(out)))
            out = self._random_tail(out[:cut], len(out), out[cut - 1])
        return out

    def _candidates(self) -> list[list[int]]:
        cfg, rng = self.cfg, self.rng
        H = cfg.horizon
        cands: list[list[int]] = []
        if self.plan:
            base = self._random_tail(list(self.plan), H, self.plan[-1])
            cands.append(base)
            cands.extend(self._mutate(base) for _ in range(cfg.n_mutations))
        firsts = list(range(self.n_actions))
        if self.n_actions > cfg.max_first_actions:
            # the current action always, the rest a fresh random subset each decision
            others = [a for a in rng.permutation(self.n_actions).tolist() if a != self.current]
            firsts = [self.current] + others[: cfg.max_first_actions - 1]
        if cfg.common_tails:
            # Common random numbers: one first-macro length and one stream of continuation draws for every
            # per-action candidate, so they differ in their first action only (as far as the repeat draws allow)
            d = int(rng.integers(cfg.macro_min, cfg.macro_max + 1))
            draws = self._tail_draws(H)
            cands.extend(self._tail_from_draws([a] * d, H, a, draws) for a in firsts)
            return cands
        for a in firsts:
            d = int(rng.integers(cfg.macro_min, cfg.macro_max + 1))
            cands.append(self._random_tail([a] * d, H, a))
        return cands

    def _tail_draws(self, length: int) -> list[tuple[float, int, int]]:
        """(repeat draw, random action, macro length) per macro, enough for a continuation of ``length`` steps."""
        cfg, rng = self.cfg, self.rng
        n = -(-length // cfg.macro_min)
        return [(float(rng.random()), int(rng.integers(self.n_actions)),
                 int(rng.integers(cfg.macro_min, cfg.macro_max + 1))) for _ in range(n)]

    def _tail_from_draws(self, plan: list[int], length: int, last: int,
                         draws: list[tuple[float, int, int]]) -> list[int]:
        """:meth:`_random_tail` on pre-drawn randomness (shared by the candidates of a decision)."""
        for u, a_rand, d in draws:
            if len(plan) >= length:
                break
            a = last if u < self.cfg.repeat_prob else a_rand
            plan.extend([a] * d)
            last = a
        return plan[:length]

    # ------------------------------------------------------------------ rollouts
    def _rollout(self, root: Any, plan: list[int]) -> tuple[float, float, list[np.ndarray]]:
        """Return (discounted reward, discount at a life loss or 0, RAM samples) of ``plan`` from ``root``."""
        ale, cfg = self.ale, self.cfg
        ale.restoreState(root)
        lives0 = ale.lives()
        ret = 0.0
        disc = 1.0
        loss = 0.0
        rams: list[np.ndarray] = []
        fs = cfg.frame_skip
        acts = self.action_set
        every = cfg.novelty_every
        frames = 0
        for t, a in enumerate(plan):
            A = acts[a]
            r = 0
            for _ in range(fs):
                r += ale.act(A)
            frames += fs
            if r:
                ret += disc * r
                self._reward_seen += 1
                self.reward_scale += (abs(r) - self.reward_scale) / min(self._reward_seen, 200)
            if ale.game_over() or ale.lives() < lives0:
                loss = disc
                rams.append(ale.getRAM())
                break
            if t % every == every - 1:
                rams.append(ale.getRAM())
            disc *= cfg.gamma
        self.frames_simulated += frames
        return ret, loss, rams

    def _rollout_tree(self, plan: list[int]) -> tuple[float, float, list[np.ndarray]]:
        """:meth:`_rollout` on the tree: the same arithmetic in the same order on the same per-step values."""
        ro = self._start_rollout(plan)
        self._advance(ro, len(plan))
        return ro.ret, ro.loss, ro.rams

    def _start_rollout(self, plan: list[int]) -> _TreeRollout:
        tree = self.tree
        assert tree is not None and tree.root is not None
        return _TreeRollout(plan, tree.root)

    def _advance(self, ro: _TreeRollout, depth: int) -> None:
        """Continue ``ro`` on the tree up to ``depth`` agent steps of its plan (or its end: a life loss)."""
        tree, cfg = self.tree, self.cfg
        assert tree is not None
        fs = cfg.frame_skip
        every = cfg.novelty_every
        node, plan = ro.node, ro.plan
        frames = 0
        t = ro.t
        stop = min(depth, len(plan))
        while not ro.done and t < stop:
            a = plan[t]
            parent = node
            node = tree.step(parent, a)
            r = parent.rewards[a]
            frames += fs
            if r:
                ro.ret += ro.disc * r
                self._reward_seen += 1
                self.reward_scale += (abs(r) - self.reward_scale) / min(self._reward_seen, 200)
            if node.over or node.lives < ro.lives0:
                ro.loss = ro.disc
                ro.rams.append(node.ram)
                ro.done = True
            else:
                if t % every == every - 1:
                    ro.rams.append(node.ram)
                ro.disc *= cfg.gamma
            t += 1
        ro.t, ro.node = t, node
        if t >= len(plan):
            ro.done = True
        self.frames_simulated += frames

    def _distance_table(self) -> np.ndarray:
        """(RAM size, 256) distance from each value to the nearest value visited since the last reset."""
        visited = (self.counts > 0).reshape(self.ram_size, 256)
        pos = np.arange(256, dtype=np.float64)[None, :]
        big = 1e9
        left = np.where(visited, pos, -big)
        left = np.maximum.accumulate(left, axis=1)
        right = np.where(visited, pos, big)
        right = np.minimum.accumulate(right[:, ::-1], axis=1)[:, ::-1]
        return np.minimum(pos - left, right - pos)

    def _novelty(self, rams: list[np.ndarray], dist: np.ndarray) -> float:
        """Distinct (byte, value) pairs of the rollout, each weighted by how far the value lies from the
        values that byte took since the last reset (capped): reaching new extremes is progress."""
        if not rams:
            return 0.0
        if self.cfg.novelty_final_only:
            rams = rams[-1:]
        idx = np.unique((np.stack(rams).astype(np.int64) + self._byte_offsets).ravel())
        cap = float(self.cfg.novelty_cap)
        return float(np.sum(np.minimum(dist.ravel()[idx], cap)) / cap)

    def _values(self, raw: list[tuple[float, float, list[np.ndarray]]], dist: np.ndarray) -> np.ndarray:
        """Value of each rollout: scaled discounted reward, life-loss penalty, novelty bonus (``dist``:
        :meth:`_distance_table`)."""
        cfg = self.cfg
        scale = self.reward_scale if self.reward_scale > 0 else 1.0
        return np.array([ret / scale - cfg.life_penalty * loss + cfg.novelty_weight * self._novelty(rams, dist)
                         for ret, loss, rams in raw])

    def _halving(self, cands: list[list[int]], dist: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Sequential halving over ``cands`` (see ``PlannerConfig.halving_depths``).

        Returns the values of every candidate (those pruned: their value when pruned) and the mask of the
        pruned ones, or None when none was pruned (then the decision is taken as without pruning; the values
        can still differ from the unpruned planner's in the last digits, because the running reward scale is
        updated in another order).
        """
        cfg = self.cfg
        ros = [self._start_rollout(p) for p in cands]
        live = np.ones(len(cands), dtype=bool)
        firsts = np.array([p[0] for p in cands])
        value = np.zeros(len(cands))
        for depth in (*sorted(d for d in cfg.halving_depths if 0 < d < cfg.horizon), cfg.horizon):
            for i in np.flatnonzero(live):
                self._advance(ros[i], depth)
            idx = np.flatnonzero(live)
            value[idx] = self._values([(ros[i].ret, ros[i].loss, ros[i].rams) for i in idx], dist)
            if depth >= cfg.horizon:
                break
            scores = value[idx] + cfg.persist_bonus * (firsts[idx] == self.current)
            if scores.max() - scores.min() <= cfg.idle_tol:
                continue  # nothing tells them apart yet
            keep = max(1, int(np.ceil(cfg.halving_keep * len(idx))))
            order = np.argsort(-scores, kind="stable")  # ties: the earlier candidate, as the final choice
            live[idx[order[keep:]]] = False
        return value, (~live if not live.all() else None)

    def _plan(self) -> None:
        ale, cfg, tree = self.ale, self.cfg, self.tree
        if tree is None:
            root = ale.cloneState()
            cands = self._candidates()
            raw = [self._rollout(root, p) for p in cands]
            ale.restoreState(root)
        else:
            tree.sync()  # normally a no-op: observe() synced after the last real step
            cands = self._candidates()
            raw = None if cfg.halving_depths else [self._rollout_tree(p) for p in cands]
        # the novelty distances depend only on the real trajectory's counts, constant while planning
        dist = self._distance_table()
        if raw is None:
            value, pruned = self._halving(cands, dist)
        else:
            value, pruned = self._values(raw, dist), None
        if tree is not None:
            tree.restore_root()
        firsts = np.array([p[0] for p in cands])
        if cfg.human_idle and pruned is None and value.max() - value.min() <= cfg.idle_tol:
            plan = self._idle_plan(cands, firsts)
        else:
            scores = value + cfg.persist_bonus * (firsts == self.current)
            if pruned is not None:
                scores[pruned] = -np.inf
            if cfg.human_idle:
                scores = self._noop_averse(scores, firsts)
            best = int(np.flatnonzero(scores >= scores.max() - 1e-9)[0])
            plan = cands[best]
        # Commit to the first macro (its run of equal actions), at most commit_max steps.
        run = 1
        while run < len(plan) and plan[run] == plan[0]:
            run += 1
        self.commit = min(run, cfg.commit_max)
        self.plan = plan
        self.decisions += 1
        self._on_track = tree is not None
        self._extended = 0

    # ------------------------------------------------------------------ human-like idling
    def _idle_key(self) -> int:
        """The movement key a person holds while nothing they press matters (see module docstring)."""
        keys = self.movement_keys
        if not keys:
            return self.current
        if self.current in keys and self.rng.random() >= self.idle_switch:
            return self.current
        return int(keys[int(self.rng.choice(len(keys), p=self.idle_pref))])

    def _idle_plan(self, cands: list[list[int]], firsts: np.ndarray) -> list[int]:
        self.idle_decisions += 1
        a = self._idle_key()
        hits = np.flatnonzero(firsts == a)
        if len(hits):
            return cands[int(hits[0])]
        d = int(self.rng.integers(self.cfg.macro_min, self.cfg.macro_max + 1))
        return self._random_tail([a] * d, self.cfg.horizon, a)

    def _noop_averse(self, scores: np.ndarray, firsts: np.ndarray) -> np.ndarray:
        """Pass over NOOP unless it beats every other first action by ``noop_margin``."""
        noop = firsts == 0
        if noop.all() or not noop.any():
            return scores
        best_other = scores[~noop].max()
        if scores[noop].max() - best_other > self.cfg.noop_margin:
            return scores
        out = scores.copy()
        out[noop] = -np.inf
        return out

    # ------------------------------------------------------------------ public step
    def act(self) -> int:
        """Action index for the next real step (plans first if the committed macro is used up)."""
        if self.commit <= 0 or not self.plan:
            if not self._extend():
                self._plan()
        a = self.plan.pop(0)
        self.commit -= 1
        self.current = a
        self._taken = a
        return a

    def _extend(self) -> bool:
        """``extend_macros``: commit to the plan's next macro without replanning, when allowed (see the config)."""
        cfg = self.cfg
        if not (cfg.extend_macros and self._on_track and self._extended < cfg.extend_macros
                and len(self.plan) >= cfg.horizon // 2):
            return False
        run = 1
        while run < len(self.plan) and self.plan[run] == self.plan[0]:
            run += 1
        self.commit = min(run, cfg.commit_max)
        self._extended += 1
        self.extensions += 1
        return True

    def stats(self) -> dict[str, Any]:
        out = {"frames_simulated": self.frames_simulated, "decisions": self.decisions,
               "idle_decisions": self.idle_decisions, "reward_scale": self.reward_scale,
               "extensions": self.extensions}
        if self.tree is not None:
            out.update(self.tree.stats())
        return out


_DIRECTIONS = ("UP", "DOWN", "LEFT", "RIGHT")


def movement_keys(action_set: Any) -> list[int]:
    """Indices of the pure movement actions (a direction, no FIRE) of a minimal action set.

    Falls back to the directions with FIRE, then to every non-NOOP action, for games without plain
    directions. Action names come from ``ale_py.Action`` (``UPLEFT``, ``RIGHTFIRE``, ...).
    """
    names = [getattr(a, "name", str(a)).upper() for a in action_set]
    plain = [i for i, n in enumerate(names) if any(d in n for d in _DIRECTIONS) and "FIRE" not in n]
    if plain:
        return plain
    with_fire = [i for i, n in enumerate(names) if any(d in n for d in _DIRECTIONS)]
    return with_fire or [i for i, n in enumerate(names) if n != "NOOP"]
