"""Every benchmark states the conditions it ran under, and warns when they make its timings unreliable.

A ratio measured while other jobs compete for the cores is not a result: before each benchmark this prints
the machine's cores, torch's thread count and the load average, records them in the benchmark's
``extra_info`` (so they land in ``--benchmark-json`` output), and warns when the 1-minute load average
exceeds half the cores. Figures quoted in the docs come from runs without that warning.
"""

from __future__ import annotations

import os
import warnings

import pytest


def run_conditions() -> dict[str, float | int]:
    """Cores, torch threads and load averages now."""
    import torch

    one, five, _ = os.getloadavg()
    return {"cores": os.cpu_count() or 1, "torch_threads": torch.get_num_threads(), "load_avg_1min": one,
            "load_avg_5min": five}


class BusyMachineWarning(UserWarning):
    """The load average says other work competes with the benchmark for the cores."""


@pytest.fixture(autouse=True)
def _state_run_conditions(request):
    cond = run_conditions()
    line = (f"[conditions] {request.node.name}: {cond['cores']} cores, {cond['torch_threads']} torch threads, "
            f"load average {cond['load_avg_1min']:.2f} (1 min) {cond['load_avg_5min']:.2f} (5 min)")
    print("\n" + line)
    if cond["load_avg_1min"] > cond["cores"] / 2:
        warnings.warn(f"{line}: above half the cores; timings and ratios of this run are not results",
                      BusyMachineWarning, stacklevel=1)
    if "benchmark" in request.fixturenames:
        request.getfixturevalue("benchmark").extra_info.update(cond)
    yield
