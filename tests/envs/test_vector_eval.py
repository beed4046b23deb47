"""Batched evaluation gives exactly the sequential (official-style) results, episode by episode."""

from __future__ import annotations

import os
import zlib

import numpy as np
import pytest

from gabril_bench.envs.vector_eval import episode_seed, evaluate_atari, evaluate_atari_sequential


class HashPolicy:
    """Deterministic and per-sample: the action is a hash of the sample's own observation bytes."""

    def __init__(self, num_actions: int, logits: bool = False):
        self.n = num_actions
        self.logits = logits
        self.batch_sizes: list[int] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        assert obs.dtype == np.uint8 and obs.ndim == 4 and obs.shape[2:] == (84, 84)
        self.batch_sizes.append(obs.shape[0])
        acts = np.array([zlib.crc32(o.tobytes()) % self.n for o in obs], dtype=np.int64)
        if self.logits:
            return np.eye(self.n, dtype=np.float32)[acts]
        return acts


def key(results):
    return [(r.episode, r.eval_seed, r.score, r.length) for r in results]


def test_vector_equals_sequential_natural_ends():
    # Qbert under this policy ends naturally after ~250-320 steps, at different steps per episode
    kw = dict(episodes=5, seed=3, max_episode_steps=400, progress=False)
    vec_policy = HashPolicy(6)
    vec = evaluate_atari(vec_policy, "Qbert", num_envs=2, num_workers=0, **kw)  # in-process: batches of 2
    seq = evaluate_atari_sequential(HashPolicy(6), "Qbert", **kw)
    assert key(vec) == key(seq)
    assert [r.episode for r in vec] == list(range(5))
    assert [r.eval_seed for r in vec] == [3 + 1000 * e for e in range(5)]
    assert max(vec_policy.batch_sizes) == 2 and min(vec_policy.batch_sizes) == 1
    lengths = [r.length for r in vec]
    assert len(set(lengths)) > 1  # slots restart out of step
    assert all(r.extra["terminated"] and r.length <= 401 for r in vec)
    assert sum(r.score for r in vec) > 0


def test_vector_equals_sequential_breakout_fire_reset():
    kw = dict(episodes=3, seed=0, max_episode_steps=60, progress=False)
    vec = evaluate_atari(HashPolicy(4), "Breakout", num_envs=2, **kw)
    seq = evaluate_atari_sequential(HashPolicy(4), "Breakout", **kw)
    assert key(vec) == key(seq)
    assert all(r.length == 61 for r in vec)


def test_vector_equals_sequential_confounded_stacked_with_logits():
    # Alien has 18 actions, so two-digit glyphs are drawn too
    kw = dict(episodes=4, seed=11, frame_stack=2, confounded=True, max_episode_steps=60, progress=False)
    vec = evaluate_atari(HashPolicy(18, logits=True), "Alien", num_envs=3, **kw)
    seq = evaluate_atari_sequential(HashPolicy(18, logits=True), "Alien", **kw)
    assert key(vec) == key(seq)
    assert all(r.length == 61 and r.extra["step_cap"] for r in vec)  # the cap is "exceeds": 60 + 1 steps
    assert sum(r.score for r in vec) > 0
    # the digit matters: the same policy sees different pixels without the confounder
    plain = evaluate_atari(HashPolicy(18, logits=True), "Alien", num_envs=3,
                           **{**kw, "confounded": False})
    assert key(plain) != key(vec)


def test_episode_e_uses_seed_plus_1000e():
    kw = dict(max_episode_steps=30, progress=False)
    many = evaluate_atari(HashPolicy(18), "Seaquest", episodes=3, seed=5, num_envs=3, **kw)
    for r in many:
        one = evaluate_atari(HashPolicy(18), "Seaquest", episodes=1, seed=episode_seed(5, r.episode), **kw)
        assert (one[0].score, one[0].length) == (r.score, r.length)
        assert one[0].eval_seed == r.eval_seed == 5 + 1000 * r.episode


def test_bad_policy_output_and_empty():
    assert evaluate_atari(HashPolicy(4), "Breakout", episodes=0, seed=0, progress=False) == []
    with pytest.raises(ValueError):
        evaluate_atari(lambda obs: np.zeros(obs.shape[0] + 1, np.int64), "Pong", episodes=2, seed=0,
                       max_episode_steps=3, progress=False)


def test_worker_processes_give_identical_results():
    kw = dict(episodes=3, seed=2, max_episode_steps=300, progress=False)
    workers = evaluate_atari(HashPolicy(6), "Qbert", num_envs=2, num_workers=2, **kw)
    seq = evaluate_atari_sequential(HashPolicy(6), "Qbert", **kw)
    assert key(workers) == key(seq)


def test_worker_failure_is_reported():
    with pytest.raises(RuntimeError, match="worker 0 failed"):
        evaluate_atari(HashPolicy(4), "Breakout", episodes=1, seed=0, num_workers=1, frame_stack=0,
                       progress=False)


def test_action_statistics_expose_a_copying_policy():
    """A constant policy (what a fully confused, copying policy does) repeats every action; a varied one does not.
    The statistics are the same batched and sequential."""
    kw = dict(episodes=2, seed=0, max_episode_steps=40, progress=False)
    const = evaluate_atari(lambda obs: np.full(len(obs), 3, np.int64), "Breakout", num_envs=2, **kw)
    assert all(r.extra["action_repeat_rate"] == 1.0 and r.extra["top_action_share"] == 1.0 for r in const)
    assert all(r.extra["top_action"] == 3 for r in const)
    vec = evaluate_atari(HashPolicy(4), "Breakout", num_envs=2, **kw)
    seq = evaluate_atari_sequential(HashPolicy(4), "Breakout", **kw)
    stats = lambda rs: [(r.extra["action_repeat_rate"], r.extra["top_action_share"], r.extra["top_action"])  # noqa: E731
                        for r in rs]
    assert stats(vec) == stats(seq)
    assert all(rate < 1.0 and share < 1.0 and top in range(4) for rate, share, top in stats(vec))


def test_vector_equals_sequential_with_confounder_randomness():
    kw = dict(episodes=3, seed=4, frame_stack=1, confounded=True, max_episode_steps=40, progress=False)
    rand = {**kw, "confound_randomness": 0.5}
    vec = evaluate_atari(HashPolicy(18), "Alien", num_envs=2, **rand)
    assert key(vec) == key(evaluate_atari_sequential(HashPolicy(18), "Alien", **rand))
    assert key(vec) != key(evaluate_atari(HashPolicy(18), "Alien", num_envs=2, **kw))  # the random digits matter


def test_one_worker_two_lanes_with_slots_grown_lazily():
    """One worker: two lanes, each starting with one env and growing while the parent runs the policy;
    more episodes than slots, so freed slots take new episodes too."""
    kw = dict(episodes=7, seed=1, max_episode_steps=300, progress=False)
    policy = HashPolicy(6)
    one = evaluate_atari(policy, "Qbert", num_envs=4, num_workers=1, **kw)
    assert key(one) == key(evaluate_atari_sequential(HashPolicy(6), "Qbert", **kw))
    assert max(policy.batch_sizes) == 2  # 4 envs over 2 lanes
    assert min(policy.batch_sizes) == 1  # a lane starts with one env


def test_auto_layout_follows_the_threads_and_the_device():
    from gabril_bench.envs.vector_eval import EvalLayout, auto_layout

    torch = pytest.importorskip("torch")

    def cpu_policy(obs):
        return np.zeros(len(obs), np.int64)

    cpu_policy.device = torch.device("cpu")
    undeclared = HashPolicy(4)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        assert auto_layout(cpu_policy, 16) == EvalLayout()  # one core: in-process
        torch.set_num_threads(2)
        assert auto_layout(cpu_policy, 16) == EvalLayout(processes=2)  # a CPU policy: episode shares
        assert auto_layout(undeclared, 16) == EvalLayout(workers=2, policy_threads=1)  # not known forkable
        assert auto_layout(cpu_policy, 1) == EvalLayout()
        torch.set_num_threads(8)
        assert auto_layout(undeclared, 16) == EvalLayout(workers=4, policy_threads=4)
        assert auto_layout(cpu_policy, 3) == EvalLayout(processes=3)
        cuda_like = lambda obs: obs  # noqa: E731
        cuda_like.device = "cuda"
        assert auto_layout(cuda_like, 16).processes == 1
    finally:
        torch.set_num_threads(before)


def test_forked_shares_equal_sequential_and_report_failures():
    kw = dict(episodes=5, seed=3, max_episode_steps=200, progress=False)
    split = evaluate_atari(HashPolicy(6), "Qbert", num_envs=4, processes=2, **kw)
    assert key(split) == key(evaluate_atari_sequential(HashPolicy(6), "Qbert", **kw))

    parent = os.getpid()

    def fails_in_child(obs):
        if os.getpid() != parent:
            raise ValueError("boom in the child")
        return np.zeros(len(obs), np.int64)

    with pytest.raises(RuntimeError, match="process 1 failed:(.|\n)*boom in the child"):
        evaluate_atari(fails_in_child, "Pong", episodes=2, seed=0, max_episode_steps=5, processes=2,
                       progress=False)


def test_default_mode_restores_threads_and_matches_sequential():
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    seen: list[int] = []

    def policy(obs):  # undeclared device: env workers, not forks
        seen.append(torch.get_num_threads())
        return HashPolicy(4)(obs)

    kw = dict(episodes=3, seed=0, max_episode_steps=50, progress=False)
    try:
        torch.set_num_threads(2)
        auto = evaluate_atari(policy, "Breakout", num_envs=3, **kw)
        assert set(seen) == {1}  # the policy ran with one thread; the other core stepped envs
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    assert key(auto) == key(evaluate_atari_sequential(HashPolicy(4), "Breakout", **kw))
