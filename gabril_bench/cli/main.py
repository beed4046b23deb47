"""``gabril-bench`` command line entry point.

Each subcommand lives in its own module in this package and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (a callable taking the parsed args, returning an exit code).
Modules are imported here, but they must keep heavy imports (torch, gymnasium) inside ``func``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from .. import __version__
from ..errors import GabrilBenchError
from ..termination import Terminated

# Order = order in --help.
SUBCOMMAND_MODULES = ["list_cmd", "show", "data", "run", "calibrate", "run_cell", "status", "report", "explain", "check",
                      "store"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gabril-bench",
        description="Benchmark suite for gaze-regularised imitation learning (GABRIL and baselines).",
    )
    parser.add_argument("--version", action="version", version=f"gabril-bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(f"{__package__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__package__}.{name}":  # subcommand not built yet
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .. import notes

    notes.install()  # warnings print as one `note:` line each, once per command
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except GabrilBenchError as exc:
        print(f"gabril-bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gabril-bench: interrupted", file=sys.stderr)
        return 130
    except Terminated as exc:  # SIGTERM or SIGHUP: the stack has unwound (locks released); exit 128 + signal
        print(f"gabril-bench: stopped by {exc.signal_name}", file=sys.stderr)
        raise
    except BrokenPipeError:  # `gabril-bench list | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a path that cannot be read or written (permissions, a file for a folder, full disk)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"gabril-bench: error: {exc.strerror or exc}{where}; check that the path exists, is the kind of path "
              "the command expects (a folder for a store) and is writable, and that the disk has space",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
