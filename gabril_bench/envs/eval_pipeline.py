"""Pipelined evaluation: env stepping in worker processes overlaps the policy in this process.

Each worker (:mod:`._eval_worker`) holds its envs in *lanes*, each an :class:`~.env_group.EnvGroup` (two
lanes for a lone worker, one each when there are several). The parent visits the lanes in a fixed cycle,
``(w0, lane 0), (w1, lane 0), ..., (w0, lane 1), ...``: it receives a lane's observations, runs the policy on
them and sends the actions back; a worker steps its lane while the parent computes another lane's actions. So
env stepping and the policy overlap: a step costs about max(env, policy) per core instead of env + policy.

A worker answers its requests in the order they came (one pipe, one loop), so the parent's cycle always knows
which lane the next message from a worker belongs to; every message still carries its lane and is checked.
Episode e goes to lane e mod L (L lanes in all); an episode's trajectory depends only on its seed and on the
policy's answers for its own observations, so the results equal the in-process and sequential paths.

ALE holds the GIL while it emulates (measured: two threads stepping two envs run 0.7x as fast as one), so the
envs need processes, not threads.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from multiprocessing.connection import Connection

from ..task import EpisodeResult, PolicyFn

#: Lanes per worker when there is one worker: two let its stepping overlap the parent's policy call. With two
#: or more workers one lane each is enough (one worker steps while the parent computes another's actions).
LANES_ONE_WORKER = 2


class _Worker:
    """A worker subprocess talking over two inherited pipes (a plain subprocess: the parent's ``__main__`` is
    never re-imported, unlike multiprocessing's spawn)."""

    def __init__(self, init: tuple):
        down_r, down_w = os.pipe()
        up_r, up_w = os.pipe()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "gabril_bench.envs._eval_worker", str(down_r), str(up_w)],
            pass_fds=(down_r, up_w), env=env, stdin=subprocess.DEVNULL,
        )
        os.close(down_r)
        os.close(up_w)
        self.tx = Connection(down_w, readable=False)
        self.rx = Connection(up_r, writable=False)
        self.tx.send(init)

    def close(self) -> None:
        for conn in (self.tx, self.rx):
            try:
                conn.close()
            except OSError:
                pass
        try:
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
            self.proc.wait()


def lanes_per_worker(workers: int) -> int:
    """Two lanes for a lone worker, one each otherwise (see :data:`LANES_ONE_WORKER`)."""
    return LANES_ONE_WORKER if workers == 1 else 1


def lane_episodes(episodes: int, workers: int) -> list[list[list[int]]]:
    """``plan[w][lane]``: the episodes of each worker's lanes (episode e -> global lane e mod L); empty lanes
    are dropped, so a worker may hold fewer lanes than :func:`lanes_per_worker` says."""
    total = workers * lanes_per_worker(workers)
    plan: list[list[list[int]]] = [[] for _ in range(workers)]
    for k in range(total):  # global lane k = (worker k mod W, lane k // W): lane 0 of every worker fills first
        eps = list(range(k, episodes, total))
        if eps:
            plan[k % workers].append(eps)
    return plan


def run_pipeline(policy: PolicyFn, game: str, episodes: int, seed: int, num_envs: int, workers: int,
                 env_kwargs: dict, collect: Callable[[list[EpisodeResult]], None]) -> None:
    """Evaluate ``episodes`` episodes on ``workers`` worker processes with two lanes each (module docstring).

    ``num_envs`` envs in all are split evenly over the lanes; ``collect`` receives the finished episodes as
    they end. Raises RuntimeError naming the worker when one fails or exits.
    """
    from .env_group import to_actions

    plan = [p for p in lane_episodes(episodes, workers) if p]
    slots = max(1, -(-num_envs // sum(len(p) for p in plan)))
    procs: list[_Worker] = []
    try:
        for lanes in plan:
            procs.append(_Worker((game, lanes, seed, slots, env_kwargs)))
        # the cycle: lane 0 of every worker, then lane 1 of every worker, and again
        cycle = [(w, lane) for lane in range(lanes_per_worker(workers)) for w in range(len(plan)) if lane < len(plan[w])]
        live_lanes = [len(p) for p in plan]
        while cycle:
            still = []
            for w, lane in cycle:
                try:
                    status, got_lane, batch, finished = procs[w].rx.recv()
                except EOFError:
                    raise RuntimeError(f"Atari eval worker {w} exited unexpectedly (see its stderr above)") from None
                if status != "ok":
                    raise RuntimeError(f"Atari eval worker {w} failed:\n{batch}")
                if got_lane != lane:
                    raise RuntimeError(f"Atari eval worker {w} answered for lane {got_lane}, expected {lane}")
                collect(finished)
                if len(batch):
                    procs[w].tx.send((lane, to_actions(policy(batch), len(batch))))
                    still.append((w, lane))
                else:
                    live_lanes[w] -= 1
                    if live_lanes[w] == 0:
                        procs[w].tx.send(None)  # all its lanes are done: let the worker exit
            cycle = still
    finally:
        for proc in procs:
            proc.close()
