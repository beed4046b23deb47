"""Batched Atari evaluation under the official protocol (notes §6.3), and the naive sequential baseline.

Episode ``e`` (0-based) is reset with seed ``seed + 1000*e`` in a protocol env
(:func:`gabril_bench.envs.atari.make_atari_env`); its score is the sum of unclipped rewards and its length the
number of agent steps (at most ``max_episode_steps + 1``, see the step-cap note in :mod:`.atari`).

:func:`evaluate_atari` keeps ``num_envs`` such envs in one process and, at every step, passes the observations
of all running episodes to the policy in ONE batched call; when an episode ends, the next pending episode starts
in its slot. With ``num_workers > 0`` the envs live in worker subprocesses instead, stepped in two lanes each so that
env stepping overlaps the policy (:mod:`.eval_pipeline`). Because every episode is reset with its own seed (which
re-seeds ALE and the sticky-action RNG and reloads the ROM), an episode's trajectory depends only on its seed and
on the policy's answers for its own observations. So for any policy whose answer for a sample does not depend on
the rest of the batch, the results equal :func:`evaluate_atari_sequential` (one env, batch-1 calls) episode by
episode; a float network can differ only where batched and batch-1 kernels round differently and the argmax is a
near-tie.

ale-py's ``AtariVectorEnv`` is not used: its sticky actions are ALE's own (``repeat_action_probability``, drawn
from ALE's RNG, not the env's ``np_random`` as the official wrapper does), it clips rewards, fire-resets every game
and noop-starts by default, and its frame preprocessing is its own C++ code, so its trajectories cannot be made
identical to the protocol's.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from ..task import EpisodeResult, PolicyFn
from .atari import make_atari_env
from .atari_games import MAX_EPISODE_STEPS, STICKY_PROB, canonical_game

#: Default number of envs stepped together (more envs: larger policy batches; 16 amortises the call overhead
#: of a GABRIL-sized CNN on CPU, see tests/benchmarks/test_bench_atari_eval.py).
DEFAULT_NUM_ENVS = 16


def episode_seed(seed: int, episode: int) -> int:
    """The official per-episode reset seed."""
    return int(seed) + 1000 * int(episode)


def _to_actions(out, batch: int) -> np.ndarray:
    """Policy output -> int64 actions ``(batch,)``; ``(B, A)`` scores/logits are argmax-ed."""
    arr = np.asarray(out.detach().cpu().numpy() if hasattr(out, "detach") else out)
    if arr.ndim == 2:
        arr = arr.argmax(axis=1)
    arr = arr.reshape(-1)
    if arr.shape[0] != batch:
        raise ValueError(f"policy returned {arr.shape[0]} actions for a batch of {batch} observations")
    return arr.astype(np.int64, copy=False)


@dataclass
class _Slot:
    env: object
    episode: int = -1
    obs: np.ndarray | None = None
    score: float = 0.0
    length: int = 0
    t0: float = 0.0
    # Action statistics: a policy that copies its previous action (causal confusion) shows as a repeat rate
    # near 1 and one dominant action.
    prev_action: int = -1
    repeats: int = 0
    counts: dict = field(default_factory=dict)

    def reset_stats(self) -> None:
        self.prev_action, self.repeats, self.counts = -1, 0, {}

    def record(self, action: int) -> None:
        self.repeats += int(action == self.prev_action)
        self.counts[action] = self.counts.get(action, 0) + 1
        self.prev_action = action


def _progress(total: int, enabled: bool, desc: str):
    from ..progress import on_terminal, progress_bar

    if not (enabled and on_terminal()):  # no bar in logs: callers test for None
        return None
    return progress_bar(total=total, desc=desc, unit="ep", leave=False)


def _result(slot: _Slot, seed: int, terminated: bool, truncated: bool, info: dict) -> EpisodeResult:
    return EpisodeResult(
        episode=slot.episode,
        eval_seed=episode_seed(seed, slot.episode),
        score=float(slot.score),
        length=int(slot.length),
        extra={
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "step_cap": bool(info.get("step_cap", False)),
            "seconds": time.perf_counter() - slot.t0,
            "action_repeat_rate": slot.repeats / max(1, slot.length - 1),
            "top_action_share": max(slot.counts.values(), default=0) / max(1, slot.length),
            # which action that share belongs to (ties: the lowest id), so a report can pool episodes
            "top_action": min(slot.counts, key=lambda a: (-slot.counts[a], a)) if slot.counts else None,
        },
    )


class _EnvGroup:
    """Up to ``n_slots`` protocol envs working through a fixed list of episodes (a slot takes the next one when
    free).

    ``built`` envs are made at once (default: all); the rest are added one by one with :meth:`grow`, so a worker
    can hand out its first observations while it is still loading ROMs (a seeded reset reloads the ROM: about
    0.1 s per env, and making the env costs as much again). A grown slot joins the batch after the next step.
    """

    def __init__(self, game: str, episodes: list[int], seed: int, n_slots: int, env_kwargs: dict,
                 built: int | None = None):
        self.seed = seed
        self.game, self.env_kwargs = game, env_kwargs
        self._episodes = list(episodes)
        self._pending: Iterator[int] = iter(self._episodes)
        self._left = len(episodes)  # episodes not started yet
        self.capacity = max(1, min(n_slots, len(episodes)))
        n = self.capacity if built is None else max(1, min(built, self.capacity))
        self.slots = [_Slot(self._make_env(i)) for i in range(n)]
        self.active: list[int] = []
        self._joining: list[int] = []

    def _start(self, i: int) -> bool:
        e = next(self._pending, None)
        if e is None:
            return False
        self._left -= 1
        slot = self.slots[i]
        slot.episode, slot.score, slot.length, slot.t0 = e, 0.0, 0, time.perf_counter()
        slot.reset_stats()
        slot.obs, _ = slot.env.reset(seed=episode_seed(self.seed, e))
        return True

    def _make_env(self, k: int):
        """An env whose ROM is loaded for pending episode ``k`` (0: the next one), the one it will start with.

        A wrong guess costs only the saving: a reset with another seed reloads the ROM as usual."""
        i = len(self._episodes) - self._left + k
        seed = episode_seed(self.seed, self._episodes[i]) if i < len(self._episodes) else None
        return make_atari_env(self.game, preload_seed=seed, **self.env_kwargs)

    @property
    def can_grow(self) -> bool:
        """Whether :meth:`grow` would add a slot (capacity left and an episode waiting for it)."""
        return len(self.slots) < self.capacity and self._left > 0

    def grow(self) -> None:
        """Make one more env and start the next pending episode in it; it joins the batch after the next step."""
        self.slots.append(_Slot(self._make_env(0)))
        if self._start(len(self.slots) - 1):
            self._joining.append(len(self.slots) - 1)

    def start(self) -> np.ndarray:
        self.active = [i for i in range(len(self.slots)) if self._start(i)]
        return self.batch()

    def batch(self) -> np.ndarray:
        """Observations of the running episodes, in ``self.active`` order (empty when all are done)."""
        if not self.active:
            return np.zeros((0,), np.uint8)
        return np.stack([self.slots[i].obs for i in self.active], axis=0)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, list[EpisodeResult]]:
        """Step every running episode with its action; returns the next batch and the episodes that ended."""
        finished: list[EpisodeResult] = []
        still: list[int] = []
        for i, action in zip(self.active, actions):
            slot = self.slots[i]
            slot.record(int(action))
            obs, reward, terminated, truncated, info = slot.env.step(int(action))
            slot.score += float(reward)
            slot.length += 1
            if terminated or truncated:
                finished.append(_result(slot, self.seed, terminated, truncated, info))
                if self._start(i):
                    still.append(i)
            else:
                slot.obs = obs
                still.append(i)
        self.active = still + self._joining
        self._joining = []
        return self.batch(), finished

    def close(self) -> None:
        for slot in self.slots:
            slot.env.close()


def evaluate_atari(
    policy: PolicyFn,
    game: str,
    *,
    episodes: int,
    seed: int,
    frame_stack: int = 1,
    confounded: bool = False,
    confound_randomness: float = 0.0,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    num_envs: int | None = None,
    sticky_prob: float = STICKY_PROB,
    num_workers: int | None = None,
    processes: int | None = None,
    progress: bool = True,
) -> list[EpisodeResult]:
    """Evaluate ``policy`` on ``episodes`` protocol episodes, stepping up to ``num_envs`` envs together.

    ``policy`` maps uint8 ``(B, frame_stack, 84, 84)`` observations to int actions ``(B,)`` (or ``(B, A)``
    scores, argmax-ed). With ``confounded=True`` each env draws its own previous chosen action's digit (a
    random action's with probability ``confound_randomness``, drawn from the episode's own seed).
    Returns one :class:`EpisodeResult` per episode, ordered by episode index.

    How the work is laid out on the cores (results are identical in every layout):

    * in-process (``num_workers=0``, ``processes`` unset): all envs here, one batched policy call per step;
    * ``processes=K > 1``: the episodes are split over this process and K - 1 forked copies of it, each with
      its own copy of the policy on one torch thread and its share of the envs in-process
      (:mod:`.eval_split`). Only for a policy that can be forked: a CPU policy (not CUDA);
    * ``num_workers=W > 0``: the envs live in W worker processes that step them while this process runs the
      policy on another worker's batch (:mod:`.eval_pipeline`); any policy (a GPU one included).

    By default (both unset) :func:`auto_layout` chooses from the policy's torch threads and its device.
    """
    if episodes <= 0:
        return []
    game = canonical_game(game)
    n = max(1, min(int(num_envs or DEFAULT_NUM_ENVS), episodes))
    env_kwargs = dict(frame_stack=frame_stack, sticky_prob=sticky_prob, max_episode_steps=max_episode_steps,
                      confounded=confounded, confound_randomness=confound_randomness)
    bar = _progress(episodes, progress, f"eval {game}")
    results: list[EpisodeResult] = []

    def collect(finished: list[EpisodeResult]) -> None:
        results.extend(finished)
        if bar is not None and finished:
            bar.update(len(finished))

    if num_workers is None and processes is None:
        layout = auto_layout(policy, episodes)
    else:
        workers = int(num_workers or 0)
        threads = sys.modules["torch"].get_num_threads() if "torch" in sys.modules else 1
        # the workers take cores from the policy: without this a 2-thread policy and 2 workers oversubscribe
        layout = EvalLayout(workers=workers, processes=int(processes or 1),
                            policy_threads=max(1, threads - workers) if workers and threads > 1 else None)
    try:
        if layout.processes > 1:
            from .eval_split import run_split

            run_split(policy, game, episodes, seed, n, min(layout.processes, episodes), env_kwargs, collect)
        elif layout.workers > 0:
            from .eval_pipeline import run_pipeline

            with policy_threads(layout.policy_threads):
                run_pipeline(policy, game, episodes, seed, n, min(layout.workers, episodes), env_kwargs, collect)
        else:
            run_in_process(policy, game, list(range(episodes)), seed, n, env_kwargs, collect)
    finally:
        if bar is not None:
            bar.close()
    results.sort(key=lambda r: r.episode)
    return results


def run_in_process(policy: PolicyFn, game: str, episodes: list[int], seed: int, num_envs: int, env_kwargs: dict,
                   collect: Callable[[list[EpisodeResult]], None]) -> None:
    """Evaluate ``episodes`` with ``num_envs`` envs in this process, one batched policy call per step."""
    group = _EnvGroup(game, episodes, seed, num_envs, env_kwargs)
    try:
        batch = group.start()
        while len(batch):
            batch, finished = group.step(_to_actions(policy(batch), len(batch)))
            collect(finished)
    finally:
        group.close()


@dataclass(frozen=True)
class EvalLayout:
    """How :func:`evaluate_atari` spreads its work: ``processes`` > 1 forks episode shares, else ``workers``
    > 0 env worker processes with the policy on ``policy_threads`` threads here, else all in-process."""

    workers: int = 0
    processes: int = 1
    policy_threads: int | None = None


def can_fork(policy) -> bool:
    """Whether ``policy`` declares itself safe to run in a forked copy of this process: its ``device``
    attribute (set by :func:`gabril_bench.training.engine.policy_fn`) is the CPU. A CUDA context does not
    survive a fork, an undeclared callable may hold anything, and a Ray worker's threads do not survive it
    either, so none of those is forked (they get env workers instead)."""
    device = getattr(policy, "device", None)
    if getattr(device, "type", device) != "cpu" or not hasattr(os, "fork"):
        return False
    ray = sys.modules.get("ray")  # a Ray worker runs gRPC threads, which do not survive a fork
    return not (ray is not None and getattr(ray, "is_initialized", lambda: False)())


def auto_layout(policy, episodes: int) -> EvalLayout:
    """The default layout for ``policy`` with the current torch thread count T.

    * T < 2 (a runner cell given one core, ``-j`` = cores), fewer than two episodes, or no torch: in-process.
    * A CPU policy (:func:`can_fork`): T processes, each with one thread and its share of the episodes. On 2
      cores it measured 2.6x the sequential loop, against 2.0x for env workers (docs/performance.md): every
      core steps its own envs and runs its own policy calls, with no per-step messages.
    * Any other policy: W = max(2, T // 2) env workers (at most one per episode) and max(1, T - W) policy
      threads here.

    The number of busy cores stays about T, which keeps a runner's core split valid.
    """
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else 1
    if threads < 2 or episodes < 2:
        return EvalLayout()
    if can_fork(policy):
        return EvalLayout(processes=min(threads, episodes))
    workers = min(max(2, threads // 2), episodes)
    return EvalLayout(workers=workers, policy_threads=max(1, threads - workers))


@contextlib.contextmanager
def policy_threads(threads: int | None):
    """Give the policy ``threads`` torch threads for the block (None: unchanged); restored after."""
    torch = sys.modules.get("torch")
    if threads is None or torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def evaluate_atari_sequential(
    policy: PolicyFn,
    game: str,
    *,
    episodes: int,
    seed: int,
    frame_stack: int = 1,
    confounded: bool = False,
    confound_randomness: float = 0.0,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    sticky_prob: float = STICKY_PROB,
    progress: bool = True,
) -> list[EpisodeResult]:
    """The naive official-style loop: one env, episodes one after another, batch-1 policy calls."""
    if episodes <= 0:
        return []
    game = canonical_game(game)
    env = make_atari_env(game, frame_stack=frame_stack, sticky_prob=sticky_prob,
                         max_episode_steps=max_episode_steps, confounded=confounded,
                         confound_randomness=confound_randomness, preload_seed=episode_seed(seed, 0))
    results: list[EpisodeResult] = []
    bar = _progress(episodes, progress, f"eval {game} (sequential)")
    try:
        for e in range(episodes):
            slot = _Slot(env, episode=e, t0=time.perf_counter())
            obs, _ = env.reset(seed=episode_seed(seed, e))
            while True:
                action = _to_actions(policy(obs[None]), 1)[0]
                slot.record(int(action))
                obs, reward, terminated, truncated, info = env.step(int(action))
                slot.score += float(reward)
                slot.length += 1
                if terminated or truncated:
                    break
            results.append(_result(slot, seed, terminated, truncated, info))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        env.close()
    return results
