"""How an evaluation spreads over the cores: in-process, forked shares of the episodes, or env worker processes.

Shared by the Atari evaluation (:mod:`.vector_eval`) and the embedded driving backend
(:mod:`gabril_bench_tasks.driving.embedded.evaluate`); it imports neither, nor any simulator.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass


@contextlib.contextmanager
def policy_threads(threads: int | None) -> Iterator[None]:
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


@dataclass(frozen=True)
class EvalLayout:
    """How an evaluation spreads its work: ``processes`` > 1 forks episode shares, else ``workers``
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


def torch_threads() -> int:
    """The policy's intra-op torch threads (1 when torch is not loaded: a numpy policy uses one core)."""
    torch = sys.modules.get("torch")
    return torch.get_num_threads() if torch is not None else 1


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
    threads = torch_threads()
    if threads < 2 or episodes < 2:
        return EvalLayout()
    if can_fork(policy):
        return EvalLayout(processes=min(threads, episodes))
    workers = min(max(2, threads // 2), episodes)
    return EvalLayout(workers=workers, policy_threads=max(1, threads - workers))
