"""Every method's batched evaluation equals its one-episode-at-a-time evaluation, episode by episode.

The official evaluator runs one episode at a time with batch-1 policy calls; the benchmark steps 16 envs
together and calls the policy on the whole batch. That is only the official protocol if a sample's action
does not depend on the rest of the batch (GMD's keep map once did: its min-max normalisation ran over the
batch of concurrent episodes). Each method is a freshly initialised policy (with the tiny pretrained
artefacts it needs) on a real game, 16 concurrent episodes of at most 7 agent steps, compared on score,
length and the per-episode action statistics. Because 16 episodes that start together see near-identical
frames at first, the same property is also checked directly on 16 distinct observations (the policy's raw
output for the batch equals its outputs one sample at a time), which is what catches a batch-coupled
normalisation.
"""

from __future__ import annotations

import pytest
import torch

from gabril_bench import registry
from gabril_bench.envs.vector_eval import evaluate_atari, evaluate_atari_sequential
from gabril_bench.testing import tiny_demo, tiny_info
from gabril_bench.training.engine import policy_fn

GAME = "MsPacman"  # 9 actions: varied, observation-dependent answers from an untrained policy
EPISODES = 16
KW = dict(episodes=EPISODES, seed=7, max_episode_steps=6, progress=False)


def _method(name: str):
    from gabril_bench.envs.atari import num_actions
    from gabril_bench.pretrain.artefacts import build_tiny_artefacts

    spec = registry.methods.get(name)
    cls = spec.load()
    params = spec.params.resolve({}, domain="atari")
    info = tiny_info("atari", num_actions=num_actions(GAME))
    needs = cls.requirements_for(params)
    artefacts = None
    if needs.gaze_predictor or needs.vqvae:
        artefacts = build_tiny_artefacts(needs, info=info, demo=tiny_demo("atari", num_actions=info.num_actions))
    torch.manual_seed(0)
    return cls(params, info, artefacts)


def _key(results):
    return [(r.episode, r.eval_seed, r.score, r.length, r.extra["action_repeat_rate"],
             r.extra["top_action_share"], r.extra["top_action"]) for r in results]


class _EnvPool:
    """Hands out protocol envs again across evaluations (creating one costs about as much as a reset).

    Reuse is sound because every episode starts with ``reset(seed=...)``, which re-seeds ALE and the
    sticky-action RNG and reloads the ROM; ``close`` returns the env to the pool."""

    def __init__(self, make):
        self.make, self.free, self.made = make, {}, []

    def __call__(self, game, **kwargs):
        kwargs.pop("preload_seed", None)  # a pooled env is reset with its own seed: the ROM reloads as usual
        key = (game, tuple(sorted(kwargs.items())))
        free = self.free.setdefault(key, [])
        if not free:
            env = self.make(game, **kwargs)
            self.made.append((env, env.close))
            env.close = lambda: free.append(env)
            return env
        return free.pop()


@pytest.fixture(scope="module", autouse=True)
def env_pool():
    import gabril_bench.envs.env_group as vector_eval  # where the env groups make their envs

    pool = _EnvPool(vector_eval.make_atari_env)
    mp = pytest.MonkeyPatch()
    mp.setattr(vector_eval, "make_atari_env", pool)
    yield
    mp.undo()
    for _env, close in pool.made:
        close()


@pytest.fixture(autouse=True)
def one_thread():
    # batch-1 calls on a shared 2-core machine are ~10x faster on one thread
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


ATARI_METHODS = [s.name for s in registry.methods.all() if "atari" in s.requirements.domains]


def test_every_method_is_covered():
    assert len(ATARI_METHODS) == 11, ATARI_METHODS


@pytest.mark.parametrize("name", ATARI_METHODS)
def test_batched_evaluation_equals_sequential(name):
    method = _method(name)
    sizes: list[int] = []
    policy = policy_fn(method, torch.device("cpu"))
    vec = evaluate_atari(lambda obs: sizes.append(len(obs)) or policy(obs), GAME, num_envs=EPISODES, **KW)
    seq = evaluate_atari_sequential(policy, GAME, **KW)
    assert max(sizes) == EPISODES and len(vec) == EPISODES
    assert _key(vec) == _key(seq)


@pytest.mark.parametrize("name", ATARI_METHODS)
def test_policy_output_does_not_depend_on_the_batch(name):
    method = _method(name).eval()
    demo = tiny_demo("atari", episodes=1, length=EPISODES, seed=3)
    obs = torch.from_numpy(demo.frames[:, None]).float() / 255.0  # 16 distinct observations
    with torch.inference_mode():
        together = method.policy_output(obs)
        alone = torch.cat([method.policy_output(obs[i:i + 1]) for i in range(EPISODES)])
        acts = method.act(obs)
        acts_alone = torch.cat([method.act(obs[i:i + 1]) for i in range(EPISODES)])
    assert not torch.allclose(together[0], together[1:]), f"{name}: identical outputs would make this vacuous"
    torch.testing.assert_close(together, alone, rtol=1e-5, atol=1e-6)
    assert torch.equal(acts, acts_alone)


@pytest.mark.parametrize("name", ATARI_METHODS)
def test_parallel_layouts_equal_sequential(name):
    """The layouts used with two or more threads: env workers, and episode shares in forked processes."""
    policy = policy_fn(_method(name), torch.device("cpu"))
    kw = {**KW, "episodes": 4}
    seq = _key(evaluate_atari_sequential(policy, GAME, **kw))
    assert _key(evaluate_atari(policy, GAME, num_envs=4, num_workers=2, **kw)) == seq
    assert _key(evaluate_atari(policy, GAME, num_envs=4, processes=2, **kw)) == seq  # forked episode shares
