"""Episode-parallel evaluation: the episodes split over this process and forked copies of it.

:func:`run_forked` is the mechanism (any list of work items: Atari episodes here, embedded driving route runs
in :mod:`gabril_bench_tasks.driving.embedded.evaluate`); :func:`run_split` applies it to Atari.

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
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection

from ..task import EpisodeResult, PolicyFn


def _one_thread() -> None:
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    cv2 = sys.modules.get("cv2")
    if cv2 is not None:
        cv2.setNumThreads(1)


def _child(work: Callable[[Sequence[int], Callable[[list], None]], None], share: Sequence[int],
           write_fd: int) -> None:
    tx = Connection(write_fd, readable=False)
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        _one_thread()
        results: list = []
        work(share, results.extend)
        tx.send(("ok", results))
    except BaseException:
        tx.send(("error", traceback.format_exc()))
    finally:
        tx.close()


def run_forked(shares: Sequence[Sequence[int]], work: Callable[[Sequence[int], Callable[[list], None]], None],
               collect: Callable[[list], None], *, what: str = "eval") -> None:
    """Run ``work(shares[0], collect)`` here on one torch thread and ``work(shares[k], ...)`` in forked copies of
    this process; each child's collected results come back through a pipe and are passed to ``collect`` (share
    0's as they come, then child 1's, child 2's ...). The children's results must pickle; a child starts as a
    copy of this process, so ``work`` may close over anything (callers check :func:`.eval_layout.can_fork`
    first). Empty shares are skipped.

    Raises RuntimeError naming the process (``what`` process k) when a child fails or dies; children still
    running then are killed.
    """
    from .eval_layout import policy_threads

    kids: list[tuple[int, int, Connection]] = []
    done = False
    try:
        for k in range(1, len(shares)):
            if not shares[k]:
                continue
            read_fd, write_fd = os.pipe()
            pid = os.fork()
            if pid == 0:  # the child: do its share, send it, leave without the parent's exit handlers
                code = 1
                try:
                    os.close(read_fd)
                    _child(work, shares[k], write_fd)
                    code = 0
                finally:
                    os._exit(code)
            os.close(write_fd)
            kids.append((k, pid, Connection(read_fd, writable=False)))
        with policy_threads(1):  # this process is one of the K: one core, like each child
            if shares and shares[0]:
                work(shares[0], collect)
        for k, _pid, rx in kids:
            try:
                status, payload = rx.recv()
            except EOFError:
                raise RuntimeError(f"{what} process {k} exited unexpectedly (see its stderr above)") from None
            if status != "ok":
                raise RuntimeError(f"{what} process {k} failed:\n{payload}")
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


def run_split(policy: PolicyFn, game: str, episodes: int, seed: int, num_envs: int, processes: int,
              env_kwargs: dict, collect: Callable[[list[EpisodeResult]], None]) -> None:
    """Evaluate ``episodes`` Atari episodes on ``processes`` processes (this one and forks), ``num_envs`` envs in
    all (:func:`run_forked`).

    Raises RuntimeError naming the process when a child fails or dies; children still running then are killed.
    """
    from .env_group import run_in_process

    shares = [list(range(k, episodes, processes)) for k in range(processes)]
    slots = max(1, -(-num_envs // processes))

    def work(share: Sequence[int], out: Callable[[list[EpisodeResult]], None]) -> None:
        run_in_process(policy, game, list(share), seed, slots, env_kwargs, out)

    run_forked(shares, work, collect, what="Atari eval")
