"""Which CPU kernels a cell's torch arithmetic runs on: the CPU's best (native) or AVX2 on any x86 CPU.

fp32 training is not the same arithmetic on every x86 CPU: torch, oneDNN and MKL pick AVX-512 code where
the CPU has it, and their sums round differently from the AVX2 code. A policy trained 48 epochs then
scores differently on an AVX-512 machine than on an AVX2-only one from the same seed. A budget's (or
``run --cpu-kernels``) ``cpu_kernels="avx2"`` restricts all three libraries to their AVX2 code, so a cell
on any AVX2-capable x86 CPU does the arithmetic an AVX2-only machine does (measured: the same checkpoints,
docs/results/2026-12-25-portable-kernels.md), at the cost of the wider machine's speed.

The libraries read their limits once, at their first computation in a process, from environment
variables; so they are set before a cell's process computes anything: by the launcher before it measures
or starts workers (:func:`pin_process`; spawned workers inherit them, and ``GABRIL_BENCH_CPU_KERNELS``
reaches remote workers with the other ``GABRIL_BENCH_*`` variables), and again by each cell
(:func:`ensure_kernels`), which refuses to run where its process already computed on other kernels.
"""

from __future__ import annotations

import os

from ..errors import ConfigError

#: The environment variable that carries a run's kernel choice to its workers (forwarded as GABRIL_BENCH_*).
MARKER_ENV = "GABRIL_BENCH_CPU_KERNELS"
#: What restricts each library to a kernel family (read at its first computation in a process).
KERNEL_ENV: dict[str, dict[str, str]] = {
    "avx2": {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"},
}


def kernels_of_plan(cells: list) -> str | None:
    """The one kernel choice of the cells a run starts (None: native); a run that mixes them is refused, as
    a worker's kernels are fixed once it has computed."""
    chosen = {c.resolved_budget.cpu_kernels for c in cells}
    if len(chosen) > 1:
        raise ConfigError("the cells of this run ask for different CPU kernels "
                          f"({', '.join(sorted(k or 'native' for k in chosen))}); a worker runs one kind once it "
                          "has computed, so run them separately, or pass --cpu-kernels to choose one for all")
    return next(iter(chosen), None)


def pin_process(kernels: str | None) -> None:
    """Set ``kernels``' environment in this process (and so in the workers it spawns from now on)."""
    if kernels is None:
        return
    os.environ.update(KERNEL_ENV[kernels])
    os.environ[MARKER_ENV] = kernels


def capability() -> str:
    """The kernel family torch dispatches to in this process (``AVX2``, ``AVX512``, ...); calling it fixes it."""
    import torch

    return str(torch.backends.cpu.get_cpu_capability())


def ensure_kernels(kernels: str | None) -> str:
    """Make this process compute on ``kernels`` (None: native) and return the capability torch uses.

    Raises :class:`ConfigError` where that cannot hold: the CPU lacks the kernels, or this process already
    computed on others (a worker reused across runs of different kernels)."""
    pinned = os.environ.get(MARKER_ENV)
    if kernels is None:
        if pinned:
            raise ConfigError(f"this worker computes on {pinned} kernels ({MARKER_ENV}={pinned}) and the cell asks "
                              f"for native ones; unset {MARKER_ENV} or run the cell with --cpu-kernels {pinned}")
        return capability()
    pin_process(kernels)
    got = capability()
    if got != kernels.upper():
        if _cpu_lacks(kernels):
            raise ConfigError(f"this CPU has no {kernels.upper()} instructions, so the cell cannot run on "
                              f"{kernels} kernels; run it with --cpu-kernels native")
        raise ConfigError(f"this process already computed on {got} kernels before the cell began, so it cannot "
                          f"switch to {kernels}; start the run afresh (`gabril-bench run ... --cpu-kernels "
                          f"{kernels}`) or set {' '.join(f'{k}={v}' for k, v in KERNEL_ENV[kernels].items())} "
                          "before it starts")
    return got


def _cpu_lacks(kernels: str) -> bool:
    """Whether the CPU lacks ``kernels``' instructions (unknown: False)."""
    from .hardware import cpu_flags

    flags = cpu_flags()
    return flags is not None and kernels not in flags
