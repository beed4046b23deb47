"""Worker process for :func:`gabril_bench.envs.eval_pipeline.run_pipeline`.

Started as ``python -m gabril_bench.envs._eval_worker READ_FD WRITE_FD``. Messages are pickled
:class:`multiprocessing.connection.Connection` frames over the two inherited pipe fds:

* in: ``(game, [episodes of lane 0, episodes of lane 1, ...], seed, slots per lane, env kwargs)``, then
  ``(lane, actions)`` requests, then ``None`` to stop;
* out: ``("ok", lane, observations, finished episodes)`` once per lane as soon as its first env is made, then one
  per request, in request order. The lanes' other envs are made while no request is waiting (the parent is
  running the policy), so ROM loading overlaps the policy too; each joins its lane's batch after a step;
  ``("error", lane, traceback, [])`` on failure.
"""

from __future__ import annotations

import os
import sys
import traceback
from multiprocessing.connection import Connection


def serve(read_fd: int, write_fd: int) -> None:
    rx, tx = Connection(read_fd, writable=False), Connection(write_fd, readable=False)
    groups: list = []
    lane = -1
    try:
        import cv2

        cv2.setNumThreads(1)  # one core per worker: no nested thread pools (the results do not depend on it)
        from gabril_bench.envs.env_group import EnvGroup

        game, lanes, seed, n_slots, env_kwargs = rx.recv()
        for lane, episodes in enumerate(lanes):  # one env per lane first: the parent can start at once
            groups.append(EnvGroup(game, episodes, seed, n_slots, env_kwargs, built=1))
            tx.send(("ok", lane, groups[lane].start(), []))
        while True:
            growing = [g for g in groups if g.can_grow]
            if growing and not rx.poll():  # idle while the parent runs the policy: load the next ROM
                min(growing, key=lambda g: len(g.slots)).grow()
                continue
            msg = rx.recv()
            if msg is None:
                break
            lane, actions = msg
            batch, finished = groups[lane].step(actions)
            tx.send(("ok", lane, batch, finished))
    except EOFError:  # the parent went away
        pass
    except Exception:
        try:
            tx.send(("error", lane, traceback.format_exc(), []))
        except OSError:
            pass
    finally:
        for group in groups:
            group.close()
        rx.close()
        tx.close()


if __name__ == "__main__":
    os.dup2(2, 1)  # stray prints (ALE's banner) go to stderr; the protocol uses its own fds
    serve(int(sys.argv[1]), int(sys.argv[2]))
