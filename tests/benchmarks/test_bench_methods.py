"""Training-step cost of every method relative to BC (Atari encoder, batch 512, one session, same batch).

Run with ``pytest -m benchmark --benchmark-enable tests/benchmarks/test_bench_methods.py -s``.

Each method does one full update (Batch construction, loss, backward, Adam step) on the same random uint8
batch of 512 samples, in channels_last as the engine runs. Per-sample tensors that ``prepare`` would
compute once (predicted masks, OREO code indices) are given as random tensors, so the timing is the
per-step cost only. The ratio (best round / BC's best round) goes to ``benchmark.extra_info["ratio_to_bc"]``
and a table is printed at the end. Rounds are few (the project machines have 2 shared cores).

Expected: GABRIL, GRIL, CGL close to BC (one encoder pass plus a small head); AGIL about 2x (two
encoders); Contrastive about 3x (three encoder passes, plus the per-batch blur); GMD about 1x (a
resize and a mask); OREO: the encoder runs once and only the small head sees 5 x 512 rows, so well below
5x.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.benchmark

BATCH = 512
ROUNDS = 3
METHODS = ["bc", "visarl", "agil", "contrastive", "cgl", "gril", "gabril", "gmd", "gmd+gabril", "oreo",
           "oreo+gabril"]
RESULTS: dict[str, float] = {}


@pytest.fixture(scope="module")
def setup():
    from gabril_bench.data.demos import DemoSet
    from gabril_bench.testing import tiny_info
    from gabril_bench.training.data import build_training_data

    rng = np.random.default_rng(0)
    episodes, length = 6, 100
    n = episodes * length
    demo = DemoSet(frames=rng.integers(0, 256, size=(n, 84, 84), dtype=np.uint8),
                   actions=rng.integers(0, 6, size=n).astype(np.int64),
                   gaze_xy=rng.random((n, 2)).astype(np.float32), gaze_valid=rng.random(n) > 0.1,
                   lengths=np.full(episodes, length), returns=np.zeros(episodes), meta={"source": "benchmark"})
    info = tiny_info("atari", num_actions=6)
    data = build_training_data(demo, info, seed=0)
    data.mask_frames()  # human masks built once, outside the timing (as the engine's first batch would)
    idx = data.train_idx[:BATCH]
    assert len(idx) == BATCH
    gen = torch.Generator().manual_seed(0)
    extras = {"pred_masks": torch.rand((data.num_samples, 1, 84, 84), generator=gen).half(),
              "codes": torch.randint(0, 512, (data.num_samples, 64), generator=gen)}
    return info, data, idx, extras


def _artefacts(needs):
    from gabril_bench.method import Artefacts
    from gabril_bench.pretrain.predictor import GazePredictor
    from gabril_bench.pretrain.vqvae import VQVAE

    torch.manual_seed(0)
    return Artefacts(gaze_predictor=GazePredictor(1) if needs.gaze_predictor else None,
                     vqvae=VQVAE(1) if needs.vqvae else None)


def _step_fn(name: str, setup):
    """One full update of ``name`` on the shared batch, as a zero-argument callable."""
    from gabril_bench import registry
    from gabril_bench.method import Batch
    from gabril_bench.training.engine import gather_extras

    info, data, idx, extras = setup
    spec = registry.methods.get(name)
    cls = spec.load()
    params = spec.params.resolve({}, domain="atari")
    torch.manual_seed(0)
    method = cls(params, info, _artefacts(cls.requirements_for(params)))
    method.to(memory_format=torch.channels_last).train()
    wanted = {k: v for k, v in extras.items() if k in cls.extras}
    opt = torch.optim.Adam([p for p in method.parameters() if p.requires_grad], lr=1e-3)
    obs_u8 = data.obs_uint8(idx)

    def step():
        batch = Batch(data, idx, obs_u8, gather_extras(wanted, idx), channels_last=True)
        out = method.loss(batch)
        opt.zero_grad(set_to_none=True)
        out.loss.backward()
        opt.step()

    return step


def _manual_best(step) -> float:
    step()
    times = []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    return min(times)


@pytest.fixture(scope="module", autouse=True)
def table():
    yield
    if "bc" not in RESULTS:
        return
    bc = RESULTS["bc"]
    print(f"\n\nTraining-step time, Atari encoder, batch {BATCH}, {torch.get_num_threads()} threads (best of {ROUNDS})")
    print(f"{'method':<14}{'s/step':>9}{'x BC':>8}")
    for name in METHODS:
        if name in RESULTS:
            print(f"{name:<14}{RESULTS[name]:>9.3f}{RESULTS[name] / bc:>8.2f}")


@pytest.mark.parametrize("name", METHODS)
def test_step_time_relative_to_bc(benchmark, setup, name):
    if "bc" not in RESULTS and name != "bc":  # selected without BC: measure the reference first
        RESULTS["bc"] = _manual_best(_step_fn("bc", setup))
    step = _step_fn(name, setup)
    benchmark.pedantic(step, rounds=ROUNDS, iterations=1, warmup_rounds=1)
    best = benchmark.stats.stats.min if benchmark.stats is not None else _manual_best(step)
    RESULTS[name] = best
    ratio = best / RESULTS["bc"]
    benchmark.extra_info.update({"seconds_per_step": best, "ratio_to_bc": ratio, "batch": BATCH})
    assert np.isfinite(ratio)
