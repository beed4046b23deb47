"""Protocol envs working through a list of episodes in one process: the building block of every evaluation layout.

:class:`EnvGroup` holds up to N envs (slots); a slot takes the next pending episode when its episode ends, and
each episode starts from ``reset(seed + 1000 e)``. :func:`run_in_process` drives a group with one batched
policy call per step. The layouts of :mod:`.vector_eval` (in-process), :mod:`.eval_split` (forked episode
shares) and :mod:`.eval_pipeline` (env worker processes) are built from these.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from ..task import EpisodeResult, PolicyFn
from .atari import make_atari_env
from .eval_layout import policy_threads  # noqa: F401 - re-exported (the evaluation layouts import it here)


def episode_seed(seed: int, episode: int) -> int:
    """The official per-episode reset seed."""
    return int(seed) + 1000 * int(episode)


def to_actions(out, batch: int) -> np.ndarray:
    """Policy output -> int64 actions ``(batch,)``; ``(B, A)`` scores/logits are argmax-ed."""
    arr = np.asarray(out.detach().cpu().numpy() if hasattr(out, "detach") else out)
    if arr.ndim == 2:
        arr = arr.argmax(axis=1)
    arr = arr.reshape(-1)
    if arr.shape[0] != batch:
        raise ValueError(f"policy returned {arr.shape[0]} actions for a batch of {batch} observations")
    return arr.astype(np.int64, copy=False)


@dataclass
class Slot:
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


def episode_result(slot: Slot, seed: int, terminated: bool, truncated: bool, info: dict) -> EpisodeResult:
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


class EnvGroup:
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
        self.slots = [Slot(self._make_env(i)) for i in range(n)]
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
        self.slots.append(Slot(self._make_env(0)))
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
                finished.append(episode_result(slot, self.seed, terminated, truncated, info))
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


def run_in_process(policy: PolicyFn, game: str, episodes: list[int], seed: int, num_envs: int, env_kwargs: dict,
                   collect: Callable[[list[EpisodeResult]], None]) -> None:
    """Evaluate ``episodes`` with ``num_envs`` envs in this process, one batched policy call per step."""
    group = EnvGroup(game, episodes, seed, num_envs, env_kwargs)
    try:
        batch = group.start()
        while len(batch):
            batch, finished = group.step(to_actions(policy(batch), len(batch)))
            collect(finished)
    finally:
        group.close()
