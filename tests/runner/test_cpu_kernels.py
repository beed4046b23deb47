"""``--cpu-kernels avx2``: a cell's arithmetic on AVX2 code whatever the x86 CPU, so fp32 results do not depend
on whether the machine has AVX-512. The libraries fix their kernels at their first computation in a process,
so every case that pins them runs in a fresh process."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
from _runner_helpers import grid_args

from gabril_bench.errors import ConfigError
from gabril_bench.runner.cpu_kernels import MARKER_ENV, ensure_kernels, kernels_of_plan
from gabril_bench.runner.grid import expand_grid
from gabril_bench.runner.store import ResultStore
from gabril_bench.training.budgets import describe_budget, resolve_budget

TASK = "Breakout-normal-v0"


def _python(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    import os

    clean = {k: v for k, v in os.environ.items()
             if k not in ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_ENABLE_INSTRUCTIONS", MARKER_ENV)}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env={**clean, **(env or {})}, timeout=300)


def native_capability() -> str:
    out = _python("import torch; print(torch.backends.cpu.get_cpu_capability())")
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_native_keeps_every_budgets_identity_and_avx2_is_its_own():
    plain = expand_grid(TASK, "bc", "0", "paper-cpu")[0]
    assert expand_grid(TASK, "bc", "0", "paper-cpu", cpu_kernels="native")[0].key == plain.key
    pinned = expand_grid(TASK, "bc", "0", "paper-cpu", cpu_kernels="avx2")[0]
    assert pinned.key != plain.key and pinned.train == {"cpu_kernels": "avx2"}
    assert "cpu_kernels" not in plain.identity()["budget_resolved"]  # stores made before kernels were chosen
    assert pinned.resolved_budget.cpu_kernels == "avx2"
    assert "AVX2 kernels" in describe_budget("paper-cpu", {"cpu_kernels": "avx2"})
    with pytest.raises(ConfigError, match="unknown cpu_kernels 'avx512'; choose native or avx2"):
        resolve_budget("quick", {"cpu_kernels": "avx512"})


def test_every_kernel_family_a_budget_may_name_has_its_environment():
    from gabril_bench.runner.cpu_kernels import KERNEL_ENV
    from gabril_bench.training.budgets import CPU_KERNEL_CHOICES

    assert set(CPU_KERNEL_CHOICES) - {"native"} == set(KERNEL_ENV)


def test_a_run_that_mixes_kernels_is_refused_before_it_writes(tmp_path, smoke_data, capsys):
    from gabril_bench.cli.main import main

    native = expand_grid(TASK, "bc", "0", "smoke")
    pinned = expand_grid(TASK, "bc", "1", "smoke", cpu_kernels="avx2")
    assert kernels_of_plan(native) is None and kernels_of_plan(pinned) == "avx2"
    with pytest.raises(ConfigError, match=r"different CPU kernels \(avx2, native\)"):
        kernels_of_plan(native + pinned)
    # a config file's kernels are checked like the flag's
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("cpu_kernels: avx512\n")
    assert main(["run", "--config", str(cfg), "--tasks", TASK, "--store", str(tmp_path / "s"), "--dry-run"]) == 2
    assert "avx512" in capsys.readouterr().err and not (tmp_path / "s").exists()


def test_a_cell_in_a_pinned_worker_that_asks_for_native_is_refused(monkeypatch):
    monkeypatch.setenv(MARKER_ENV, "avx2")
    with pytest.raises(ConfigError, match="unset GABRIL_BENCH_CPU_KERNELS or run the cell with --cpu-kernels avx2"):
        ensure_kernels(None)


def test_ensure_pins_a_fresh_process_and_refuses_one_that_already_computed():
    fresh = _python("""
        import torch
        from gabril_bench.runner.cpu_kernels import ensure_kernels
        print(ensure_kernels("avx2"), torch.ops.mkldnn._is_mkldnn_bf16_supported())
    """)
    assert fresh.returncode == 0, fresh.stderr
    assert fresh.stdout.split() == ["AVX2", "False"]  # and oneDNN has no bf16: AVX2 machines' fp32
    late = _python("""
        import torch
        from gabril_bench.runner.cpu_kernels import ensure_kernels
        torch.nn.functional.conv2d(torch.rand(2, 1, 16, 16), torch.rand(4, 1, 3, 3))  # natively, first
        try:
            print(ensure_kernels("avx2"))
        except Exception as exc:
            print(type(exc).__name__, exc)
    """)
    assert late.returncode == 0, late.stderr
    if native_capability() == "AVX2":  # an AVX2-only machine: native is AVX2 already
        assert late.stdout.strip() == "AVX2"
    else:
        assert late.stdout.startswith("ConfigError this process already computed on"), late.stdout


def test_a_pinned_run_trains_every_cell_on_avx2_kernels(tmp_path, smoke_data):
    """The real entry point in its own process, with 2 pool workers: each cell records the kernels it ran on."""
    store = tmp_path / "store"
    args = grid_args(store, smoke_data, TASK, "bc", "0-1", "--cpu-kernels", "avx2", "-j", "2", "--no-report")
    out = _python(f"import sys; from gabril_bench.cli.main import main; sys.exit(main({json.dumps(args)}))")
    assert out.returncode == 0, out.stderr
    s = ResultStore(store)
    statuses = [s.read_status(k) for k in s.keys()]
    assert len(statuses) == 2 and all(st["state"] == "done" for st in statuses)
    assert {(st["cpu_kernels"], st["cpu_capability"]) for st in statuses} == {("avx2", "AVX2")}
    assert all(st["precision_used"] == "fp32" for st in statuses)


def test_a_pinned_plan_is_priced_as_an_avx2_machine(monkeypatch, tmp_path):
    """Shipped costs: the AVX2 row for AVX2 kernels, whatever this CPU is, and the plan says so."""
    from gabril_bench.runner import estimate
    from gabril_bench.runner.cost_table import update_seconds

    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path / "data"))  # no cached measurement of this machine
    costs = estimate.Costs(kind="avx512-bf16")
    pinned = estimate.seconds_per_sample((1, 84, 84), "atari", "bf16", 1, "cpu", costs, kernels="avx2")
    assert pinned == pytest.approx(update_seconds("avx2", "atari", "fp32", 84 * 84) / 64)
    assert "(as an AVX2-only CPU for its AVX2 kernels)" in estimate.cost_source_phrase(costs)
    native = estimate.Costs(kind="avx512-bf16")
    estimate.seconds_per_sample((1, 84, 84), "atari", "fp32", 1, "cpu", native)
    assert "AVX2 kernels" not in estimate.cost_source_phrase(native)


def test_a_pinned_cell_keeps_its_own_learned_ratio(monkeypatch, tmp_path):
    """A cell on AVX2 kernels costs another machine's updates: it teaches, and is corrected by, its own ratio."""
    from gabril_bench.runner import estimate

    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(estimate, "oversubscribed", lambda: False)
    native = expand_grid(TASK, "bc", "0", "quick")
    pinned = expand_grid(TASK, "bc", "0", "quick", cpu_kernels="avx2")
    assert estimate.correction_budget(pinned[0].resolved_budget) == "quick@avx2"
    assert estimate.correction_budget(native[0].resolved_budget) == "quick"
    before = estimate.estimate_plan(native, data_root=None, threads=1).seconds
    estimate.record_finished_cell("atari", "quick@avx2", 100.0, 200.0)
    assert estimate.estimate_plan(native, data_root=None, threads=1).seconds == pytest.approx(before)
    plan = estimate.estimate_plan(pinned, data_root=None, threads=1)
    assert any("quick@avx2 bc: x2.00 from 1 cell" in n for n in plan.notes), plan.notes
