"""Worker process for :func:`gabril_bench.envs.vector_eval.evaluate_atari` with ``num_workers > 0``.

Started as ``python -m gabril_bench.envs._eval_worker READ_FD WRITE_FD`` (a plain subprocess, so the parent's
``__main__`` is never re-imported, unlike multiprocessing's spawn). Messages are pickled
:class:`multiprocessing.connection.Connection` frames over the two inherited pipe fds.
"""

from __future__ import annotations

import os
import sys
import traceback
from multiprocessing.connection import Connection


def serve(read_fd: int, write_fd: int) -> None:
    rx, tx = Connection(read_fd, writable=False), Connection(write_fd, readable=False)
    group = None
    try:
        import cv2

        cv2.setNumThreads(1)  # several workers: no nested thread pools (the results do not depend on it)
        from gabril_bench.envs.vector_eval import _EnvGroup

        game, episodes, seed, n_slots, env_kwargs = rx.recv()
        group = _EnvGroup(game, episodes, seed, n_slots, env_kwargs)
        tx.send(("ok", group.start(), []))
        while True:
            actions = rx.recv()
            if actions is None:
                break
            batch, finished = group.step(actions)
            tx.send(("ok", batch, finished))
    except EOFError:  # the parent went away
        pass
    except Exception:
        try:
            tx.send(("error", traceback.format_exc(), []))
        except OSError:
            pass
    finally:
        if group is not None:
            group.close()
        rx.close()
        tx.close()


if __name__ == "__main__":
    os.dup2(2, 1)  # stray prints (ALE's banner) go to stderr; the protocol uses its own fds
    serve(int(sys.argv[1]), int(sys.argv[2]))
