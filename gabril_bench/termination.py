"""A polite kill (SIGTERM, SIGHUP) as an exception, so that ``finally`` blocks run.

Python's default for SIGTERM ends the process on the spot: no ``finally`` runs. For a run that means a
cell's lock stays held until its heartbeat goes stale, and a pool's workers, which the signal never
reaches, go on training as orphans that hold their cells' locks. Raised as :class:`Terminated`, the kill
unwinds the stack like Ctrl-C does: locks are released, the pool stops its workers, and the command says
what it left behind.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator

#: The signals that ask a command to stop (``kill``, a closed terminal or ssh session).
TERMINATING_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(SystemExit):
    """The process was asked to stop by ``signum``; exits with the shell's code for it (128 + signum).

    A ``SystemExit``, not an ``Exception``: code that records a method's failure (``except Exception``) lets
    it through, and a process that does not catch it still ends with the right code.
    """

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name


@contextlib.contextmanager
def terminations_raise(signals: tuple[int, ...] = TERMINATING_SIGNALS) -> Iterator[None]:
    """Within the block, each of ``signals`` raises :class:`Terminated` in the main thread.

    A signal that is ignored (a hangup under ``nohup``) stays ignored; off the main thread, where Python
    cannot handle signals, the block runs unchanged. The previous handlers are put back after.
    """
    def raise_terminated(signum: int, _frame: object) -> None:
        raise Terminated(signum)

    old = {}
    try:
        for sig in signals:
            if signal.getsignal(sig) is not signal.SIG_IGN:
                old[sig] = signal.signal(sig, raise_terminated)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
