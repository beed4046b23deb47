"""Batched Atari evaluation under the official protocol (notes §6.3), and the naive sequential baseline.

Episode ``e`` (0-based) is reset with seed ``seed + 1000*e`` in a protocol env
(:func:`gabril_bench.envs.atari.make_atari_env`); its score is the sum of unclipped rewards and its length the
number of agent steps (at most ``max_episode_steps + 1``, see the step-cap note in :mod:`.atari`).

:func:`evaluate_atari` keeps ``num_envs`` such envs in one process and, at every step, passes the observations
of all running episodes to the policy in ONE batched call; when an episode ends, the next pending episode starts
in its slot. Because every episode is reset with its own seed (which re-seeds ALE and the sticky-action RNG and
reloads the ROM), an episode's trajectory depends only on its seed and on the policy's answers for its own
observations. So for any policy whose answer for a sample does not depend on the rest of the batch, the
results equal :func:`evaluate_atari_sequential` (one env, batch-1 calls) episode by episode; a float network can
differ only where batched and batch-1 kernels round differently and the argmax is a near-tie.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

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


def _progress(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is a dependency, but progress is optional
        return None
    return tqdm(total=total, desc=desc, unit="ep", leave=False)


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
        },
    )


def evaluate_atari(
    policy: PolicyFn,
    game: str,
    *,
    episodes: int,
    seed: int,
    frame_stack: int = 1,
    confounded: bool = False,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    num_envs: int | None = None,
    sticky_prob: float = STICKY_PROB,
    progress: bool = True,
) -> list[EpisodeResult]:
    """Evaluate ``policy`` on ``episodes`` protocol episodes, stepping up to ``num_envs`` envs together.

    ``policy`` maps uint8 ``(B, frame_stack, 84, 84)`` observations to int actions ``(B,)`` (or ``(B, A)``
    scores, argmax-ed). With ``confounded=True`` each env draws its own previous chosen action's digit.
    Returns one :class:`EpisodeResult` per episode, ordered by episode index.
    """
    if episodes <= 0:
        return []
    game = canonical_game(game)
    n = max(1, min(int(num_envs or DEFAULT_NUM_ENVS), episodes))
    envs = [
        make_atari_env(game, frame_stack=frame_stack, sticky_prob=sticky_prob,
                       max_episode_steps=max_episode_steps, confounded=confounded)
        for _ in range(n)
    ]
    pending: Iterator[int] = iter(range(episodes))
    results: list[EpisodeResult] = []
    bar = _progress(episodes, progress, f"eval {game}")

    def start(slot: _Slot) -> bool:
        e = next(pending, None)
        if e is None:
            return False
        slot.episode, slot.score, slot.length, slot.t0 = e, 0.0, 0, time.perf_counter()
        slot.obs, _ = slot.env.reset(seed=episode_seed(seed, e))
        return True

    active = [s for s in (_Slot(env) for env in envs) if start(s)]
    try:
        while active:
            batch = np.stack([s.obs for s in active], axis=0)
            actions = _to_actions(policy(batch), len(active))
            still: list[_Slot] = []
            for slot, action in zip(active, actions):
                obs, reward, terminated, truncated, info = slot.env.step(int(action))
                slot.score += float(reward)
                slot.length += 1
                if terminated or truncated:
                    results.append(_result(slot, seed, terminated, truncated, info))
                    if bar is not None:
                        bar.update(1)
                    if start(slot):
                        still.append(slot)
                else:
                    slot.obs = obs
                    still.append(slot)
            active = still
    finally:
        if bar is not None:
            bar.close()
        for env in envs:
            env.close()
    results.sort(key=lambda r: r.episode)
    return results


def evaluate_atari_sequential(
    policy: PolicyFn,
    game: str,
    *,
    episodes: int,
    seed: int,
    frame_stack: int = 1,
    confounded: bool = False,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    sticky_prob: float = STICKY_PROB,
    progress: bool = True,
) -> list[EpisodeResult]:
    """The naive official-style loop: one env, episodes one after another, batch-1 policy calls."""
    if episodes <= 0:
        return []
    game = canonical_game(game)
    env = make_atari_env(game, frame_stack=frame_stack, sticky_prob=sticky_prob,
                         max_episode_steps=max_episode_steps, confounded=confounded)
    results: list[EpisodeResult] = []
    bar = _progress(episodes, progress, f"eval {game} (sequential)")
    try:
        for e in range(episodes):
            slot = _Slot(env, episode=e, t0=time.perf_counter())
            obs, _ = env.reset(seed=episode_seed(seed, e))
            while True:
                action = _to_actions(policy(obs[None]), 1)[0]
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
