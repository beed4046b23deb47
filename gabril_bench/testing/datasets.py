"""Small demonstration sets in the real GABRIL Atari layout, played in the real ALE environment.

For tests and plugin CI: a random-but-persistent policy (each action held for a few steps) and
gaze that follows the frame's largest change. Not an expert; the Atari tasks' generator
(``gabril_bench_tasks.atari.synthetic``) is one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_random_play_dataset(root: str | Path, game: str, *, episodes: int = 2, max_steps: int = 60,
                              seed: int = 0) -> Path:
    """Play ``episodes`` capped episodes and write ``root/<Game>/num_episodes_<N>_fs4_human.pt``."""
    from ..data.demos import DemoSet
    from ..data.gabril_atari import gabril_atari_path, write_gabril_atari
    from ..envs.atari import make_atari_env

    rng = np.random.default_rng(seed)
    env = make_atari_env(game, frame_stack=1, max_episode_steps=max_steps)
    n_actions = int(env.action_space.n)
    frames, finals, actions, gaze, valid, lengths, returns, term, trunc = [], [], [], [], [], [], [], [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + 1000 * e)
        prev = obs[-1]
        total, t, action = 0.0, 0, 0
        while True:
            if t % 4 == 0:
                action = int(rng.integers(n_actions))
            frames.append(obs[-1])
            diff = np.abs(obs[-1].astype(np.int16) - prev.astype(np.int16))
            r, c = np.unravel_index(int(diff.argmax()), diff.shape) if diff.max() > 0 else (42, 42)
            gaze.append(((c + 0.5) / 84.0, (r + 0.5) / 84.0))
            valid.append(rng.random() > 0.05)
            actions.append(action)
            prev = obs[-1]
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            t += 1
            term.append(bool(terminated))
            trunc.append(bool(truncated))
            if terminated or truncated:
                break
        finals.append(obs[-1])
        lengths.append(t)
        returns.append(total)
    env.close()
    demo = DemoSet(frames=np.stack(frames), actions=np.asarray(actions, np.int64),
                   gaze_xy=np.clip(np.asarray(gaze, np.float32), 0, 1), gaze_valid=np.asarray(valid),
                   lengths=np.asarray(lengths), returns=np.asarray(returns), terminated=np.asarray(term),
                   truncated=np.asarray(trunc), meta={"game": game, "source": "test-random-play"})
    path = gabril_atari_path(root, game, episodes)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_gabril_atari(demo, path, final_frames=np.stack(finals), meta={"source": "test-random-play"})
