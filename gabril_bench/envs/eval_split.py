"""Episode-parallel evaluation: the episodes split over this process and forked copies of it.

Process k of K evaluates episodes k, k + K, k + 2K, ... with its own envs in-process
(:func:`~.env_group.run_in_process`) and its own copy of the policy on one torch thread, so every core
steps envs and runs policy calls with no per-step messages. Each episode still starts from
``reset(seed + 1000 e)`` and sees only its own observations, so the results are the in-process ones.

Forking is for CPU policies only (:func:`~.vector_eval.can_fork`): a CUDA context does not survive a fork.
The children run nothing but the evaluation: signal handlers return to their defaults (a runner's handler
must not act in a child), torch and OpenCV get one thread (a forked child cannot use its parent's thread
pools), and a child leaves with ``os._exit`` so that none of the parent's exit handlers or buffers run twice.
"""

from __future__ import annotations

import os
import signal
import sys
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection

from ..task import EpisodeResult, PolicyFn


def _one_thread() -> None:
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    cv2 = sys.modules.get("cv2")
    if cv2 is not None:
        cv2.setNumThreads(1)


def _child(policy: PolicyFn, game: str, episodes: list[int], seed: int, num_envs: int, env_kwargs: dict,
           write_fd: int) -> None:
    from .env_group import run_in_process

    tx = Connection(write_fd, readable=False)
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        _one_thread()
        results: list[EpisodeResult] = []
        run_in_process(policy, game, episodes, seed, num_envs, env_kwargs, results.extend)
        tx.send(("ok", results))
    except BaseException:
        tx.send(("error", traceback.format_exc()))
    finally:
        tx.close()


def run_split(policy: PolicyFn, game: str, episodes: int, seed: int, num_envs: int, processes: int,
              env_kwargs: dict, collect: Callable[[list[EpisodeResult]], None]) -> None:
    """Evaluate ``episodes`` episodes on ``processes`` processes (this one and forks), ``num_envs`` envs in all.

    Raises RuntimeError naming the process when a child fails or dies; children still running then are killed.
    """
    from .env_group import policy_threads, run_in_process

    shares = [list(range(k, episodes, processes)) for k in range(processes)]
    slots = max(1, -(-num_envs // processes))
    kids: list[tuple[int, int, Connection]] = []
    done = False
    try:
        for k in range(1, processes):
            if not shares[k]:
                continue
            read_fd, write_fd = os.pipe()
            pid = os.fork()
            if pid == 0:  # the child: evaluate its share, send it, leave without the parent's exit handlers
                code = 1
                try:
                    os.close(read_fd)
                    _child(policy, game, shares[k], seed, slots, env_kwargs, write_fd)
                    code = 0
                finally:
                    os._exit(code)
            os.close(write_fd)
            kids.append((k, pid, Connection(read_fd, writable=False)))
        with policy_threads(1):  # this process is one of the K: one core, like each child
            run_in_process(policy, game, shares[0], seed, slots, env_kwargs, collect)
        for k, _pid, rx in kids:
            try:
                status, payload = rx.recv()
            except EOFError:
                raise RuntimeError(f"Atari eval process {k} exited unexpectedly (see its stderr above)") from None
            if status != "ok":
                raise RuntimeError(f"Atari eval process {k} failed:\n{payload}")
            collect(payload)
        done = True
    finally:
        for _k, pid, rx in kids:
            rx.close()
            if not done:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            os.waitpid(pid, 0)
