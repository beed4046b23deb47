"""Training throughput side by side in one process, against the machine's measured matmul peak.

    python scripts/bench_training.py                       # ours only
    python scripts/bench_training.py --official DIR        # and the official GABRIL-Atari loop

``DIR`` is your own checkout of the official code (github.com/HACkerrr121/GABRIL-Atari); its ``models`` and
``gaze`` modules are imported from there at run time, nothing of it is part of this project. Variants, all at
batch 512 on 84x84 single frames, rounds interleaved so machine noise hits them alike (median per variant):

* ``official-bc``: its Encoder and heads, its data path (a DataLoader over ``list(zip(...))``, float32 masks);
* ``ours-bc`` / ``ours-gabril`` (preset ``reg``): the engine's ``optimisation_step`` (uint8 gather,
  channels_last), fp32; ``ours-bc-bf16``: the same under bf16 autocast (``--precision bf16``);
* ``ours-bc-mb64``: BC at batch 512 as eight micro-batches of 64 with summed gradients (the same update up to
  float rounding): how much the batch size alone changes CPU throughput. Not an engine option: several
  methods have batch-coupled losses (contrastive terms, gaze-valid means) that micro-batching would change.

It prints the cores, torch threads and load average, samples/s, the ratios to the official loop, and the FLOP
rate each variant reaches (3 x the forward multiply-adds x 2, counted by hooks on every conv and linear layer)
against fp32 and bf16 matmul peaks measured here (2048^3 GEMM).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import torch
import torch.nn.functional as F
from torch import nn

from gabril_bench.method import Batch
from gabril_bench.registry import methods
from gabril_bench.task import TaskInfo
from gabril_bench.testing import tiny_demo
from gabril_bench.training.data import build_training_data
from gabril_bench.training.engine import optimisation_step

BATCH, ACTIONS = 512, 6


def matmul_peak(dtype: torch.dtype, n: int = 2048, reps: int = 8) -> float:
    """GFLOP/s of an n^3 GEMM in ``dtype`` with the current thread count."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(2):
        a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n ** 3 * reps / (time.perf_counter() - t) / 1e9


def forward_macs(model: nn.Module, x: torch.Tensor) -> int:
    """Multiply-adds of one forward pass of ``model`` on ``x`` (conv and linear layers), per sample."""
    total = 0

    def hook(mod, inp, out):
        nonlocal total
        if isinstance(mod, nn.Conv2d):
            total += out.numel() * (mod.in_channels // mod.groups) * mod.kernel_size[0] * mod.kernel_size[1]
        elif isinstance(mod, nn.Linear):
            total += out.numel() * mod.in_features

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, (nn.Conv2d, nn.Linear))]
    with torch.no_grad():
        model(x)
    for h in handles:
        h.remove()
    return total // x.shape[0]


def _data():
    info = TaskInfo("atari", (1, 84, 84), True, ACTIONS, drop_first=True, confounded=True, val_ratio=1.0)
    demo = tiny_demo("atari", episodes=4, length=2 * BATCH // 4 + 1, num_actions=ACTIONS)
    data = build_training_data(demo, info, seed=0)
    data.mask_frames()
    return data


def _method(name: str, info, preset: str | None = None):
    spec = methods.get(name)
    torch.manual_seed(0)
    values = {"preset": preset} if preset else {}
    return spec.load()(spec.params.resolve(values, domain="atari"), info)


def ours(name: str, data, precision: str = "fp32", preset: str | None = None):
    m = _method(name, data.info, preset).to(memory_format=torch.channels_last)
    m.train()
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)

    def step():
        idx = data.train_idx[torch.randperm(len(data.train_idx), generator=gen)[:BATCH]]
        optimisation_step(m, opt, Batch(data, idx, data.obs_uint8(idx), {}, channels_last=True),
                          precision=precision, device=torch.device("cpu"))
    return step, m


def micro_batched_bc(data, micro: int = 64):
    m = _method("bc", data.info).to(memory_format=torch.channels_last)
    m.train()
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)

    def step():
        idx = data.train_idx[torch.randperm(len(data.train_idx), generator=gen)[:BATCH]]
        opt.zero_grad(set_to_none=True)
        for i in range(0, BATCH, micro):
            part = idx[i:i + micro]
            x = data.obs_uint8(part).float().div_(255.0).contiguous(memory_format=torch.channels_last)
            loss = F.cross_entropy(m(x), data.actions[part], reduction="sum") / BATCH
            loss.backward()
        opt.step()
    return step


def official(data, official_dir: str):
    sys.path.insert(0, official_dir)
    from models.linear_models import Encoder, weight_init  # noqa: E402  (the user's own checkout)

    torch.manual_seed(0)
    enc = Encoder(1, 64, 128, 2, 32)
    pre = nn.Sequential(nn.Flatten(1), nn.Linear(8 * 8 * 64, 256))
    pre.apply(weight_init)
    act = nn.Sequential(nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, ACTIONS))
    act.apply(weight_init)
    opt = torch.optim.Adam([*enc.parameters(), *pre.parameters(), *act.parameters()], lr=1e-3)
    idx = torch.arange(2 * BATCH)
    items = list(zip(data.obs_uint8(idx), data.actions[idx], data.gaze_masks(idx).float()))
    loader = torch.utils.data.DataLoader(items, batch_size=BATCH, shuffle=True)
    it = iter(loader)

    def step():
        nonlocal it
        try:
            xx, aa, _ = next(it)
        except StopIteration:
            it = iter(loader)
            xx, aa, _ = next(it)
        xx = torch.as_tensor(xx, dtype=torch.float32) / 255.0
        opt.zero_grad()
        loss = F.cross_entropy(act(pre(enc(xx))), aa.long())
        loss.backward()
        opt.step()
    return step


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--official", metavar="DIR", help="a checkout of the official GABRIL-Atari code")
    ap.add_argument("--threads", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=2, help="timed steps per variant and round")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    load = os.getloadavg()
    print(f"cores {len(os.sched_getaffinity(0))}, torch threads {torch.get_num_threads()}, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    if load[0] > len(os.sched_getaffinity(0)) / 2:
        print("WARNING: load average above half the cores: these timings are not results")
    peak32, peak16 = matmul_peak(torch.float32), matmul_peak(torch.bfloat16)
    print(f"matmul peak: fp32 {peak32:.0f} GFLOP/s, bf16 {peak16:.0f} GFLOP/s")

    data = _data()
    bc_step, bc_model = ours("bc", data)
    x = data.obs_uint8(data.train_idx[:8]).float().div_(255.0)
    train_flop = 3 * 2 * forward_macs(bc_model, x)  # forward, input gradient, weight gradient
    print(f"BC network: {train_flop / 6e6:.1f}M multiply-adds per sample forward; "
          f"{train_flop / 1e6:.0f} MFLOP per training sample")
    variants = {"ours-bc": bc_step, "ours-gabril": ours("gabril", data, preset="reg")[0],
                "ours-bc-bf16": ours("bc", data, "bf16")[0], "ours-bc-mb64": micro_batched_bc(data)}
    if args.official:
        variants = {"official-bc": official(data, args.official), **variants}
    for step in variants.values():
        step()  # warm-up
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(args.rounds):
        for name, step in variants.items():
            t = time.perf_counter()
            for _ in range(args.steps):
                step()
            times[name].append((time.perf_counter() - t) / args.steps)
    sps = {k: BATCH / statistics.median(v) for k, v in times.items()}
    for name, rate in sps.items():
        peak = peak16 if "bf16" in name else peak32
        gflops = rate * train_flop / 1e9
        vs = f", {rate / sps['official-bc']:.2f}x official" if "official-bc" in sps else ""
        print(f"{name:14s} {rate:7.0f} samples/s  {gflops:6.0f} GFLOP/s = {100 * gflops / peak:4.1f}% of the "
              f"{'bf16' if 'bf16' in name else 'fp32'} peak{vs}")
    print(f"fp32 bound at the measured peak: {peak32 * 1e9 / train_flop:.0f} samples/s; "
          f"GABRIL/BC step time {sps['ours-bc'] / sps['ours-gabril']:.2f}")


if __name__ == "__main__":
    main()
