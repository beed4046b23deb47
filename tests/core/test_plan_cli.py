"""`run`'s plan (issue 34, items 1-3): cheap and writes nothing, readable at a glance, suites carry their
budget and seeds, the guard asks whatever the load, warnings are notes and the emulator is quiet."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import warnings

import pytest

from gabril_bench.cli.main import main
from gabril_bench.runner import estimate

SMALL = ["--tasks", "atari-confounded", "--methods", "bc,gabril", "--seeds", "0-1", "--budget", "quick"]


def _in_fresh_process(code: str, tmp_path, *, home=None, data=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, HOME=str(home or tmp_path / "home"), GABRIL_BENCH_DATA=str(data or tmp_path / "data"))
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)


def test_a_dry_run_measures_nothing_writes_nothing_and_says_where_its_estimate_comes_from(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    code = ("import sys; from gabril_bench.cli.main import main; "
            "rc = main(['run', '--tasks', 'atari-confounded', '--methods', 'all', '--dry-run']); "
            "print('TORCH', 'torch' in sys.modules, 'ALE', 'ale_py' in sys.modules); sys.exit(rc)")
    done = _in_fresh_process(code, tmp_path, home=home)
    assert done.returncode == 0, done.stderr
    assert list(home.iterdir()) == [] and not (tmp_path / "data").exists()  # no data root, no costs.json
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]  # no store folder either
    out = done.stdout
    assert "TORCH False ALE False" in out  # no BC update timed, no emulator started
    assert "from shipped costs for " in out and "run 'gabril-bench calibrate' to measure" in out
    assert out.splitlines()[0] == "plan: 15 tasks x 11 methods x 8 seeds = 1320 cells: 1320 to run, 0 done"
    assert done.stderr == ""


def test_the_plan_is_a_summary_then_a_table_and_cells_only_with_v(tmp_path, capsys):
    store = str(tmp_path / "s")
    assert main(["run", *SMALL, "--store", store, "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "plan: 15 tasks x 2 methods x 2 seeds = 60 cells: 60 to run, 0 done"
    assert lines[1] == "  seeds: 0,1 (--seeds)"
    head = next(i for i, line in enumerate(lines) if line.startswith("cells to run per task and method"))
    assert lines[head + 1].split() == ["task", "bc", "gabril"]
    assert lines[head + 2].split() == ["Alien-confounded-v0", "2", "2"] and lines[-1] == "total: 60 run"
    assert not any(" / seed " in line for line in lines)  # no per-cell rows
    assert main(["run", *SMALL, "--store", store, "--dry-run", "-v"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if " / seed " in line]
    assert len(rows) == 60 and rows[0].split()[1:3] == ["pending", "run"]


def test_cached_costs_are_used_and_said_and_calibrate_measures_them(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(estimate, "busy_load", lambda: None)
    monkeypatch.setattr(estimate, "_measure_update", lambda *a, **k: 0.5)
    monkeypatch.setattr(estimate, "_measure_atari_step", lambda: 0.002)
    args = ["run", "--tasks", "Breakout-normal-v0", "--methods", "bc", "--budget", "smoke",
            "--store", str(tmp_path / "s"), "--dry-run"]
    assert main(args) == 0
    assert "from shipped costs for" in capsys.readouterr().out
    assert main(["calibrate", "--tasks", "Breakout-normal-v0", "--budget", "smoke"]) == 0
    out = capsys.readouterr().out
    assert "BC update, atari frames 1x84x84, fp32, batch 64, 1 thread: 0.500 s (shipped table:" in out
    assert "Atari evaluation step (no policy): 2.00 ms" in out
    table = json.loads((tmp_path / "data" / "costs.json").read_text())
    assert sorted(v["seconds"] for v in table.values()) == [0.002, 0.5]
    assert main(args) == 0
    out = capsys.readouterr().out
    from gabril_bench.runner.hardware import KIND_WORDS, cpu_kind

    assert f"from this machine's measured costs ({KIND_WORDS[cpu_kind()]})" in out and "shipped" not in out


def test_the_guard_refuses_a_big_plan_off_a_terminal_even_on_a_busy_machine(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(os, "getloadavg", lambda: (40.0, 40.0, 40.0))  # "measured under load": asked anyway
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))  # not a terminal
    started = []
    monkeypatch.setattr("gabril_bench.runner.executors.InProcessExecutor.run",
                        lambda self, *a, **k: started.append(a) or {})
    monkeypatch.setattr("gabril_bench.cli.run.prepare_data", lambda *a, **k: started.append(a))
    store = tmp_path / "s"
    code = main(["run", *SMALL, "--epochs", "2000", "--store", str(store), "--no-report"])
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("gabril-bench: error: not started: it would take")
    assert "Pass --yes" in err[0]
    assert started == [] and not store.exists()  # nothing ran, nothing was written


def test_a_suite_runs_at_its_own_budget_and_seeds_unless_told(tmp_path, capsys):
    store = str(tmp_path / "s")
    assert main(["run", "--tasks", "ci", "--store", store, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "  seeds: 0-2 (the suite's; --seeds to change)" in out
    assert "  budget: ci (" in out and "(the suite's; --budget to change)" in out
    assert main(["run", "--tasks", "ci", "--budget", "smoke", "--seeds", "4", "--store", store, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "  budget: smoke (" in out and "  seeds: 4 (--seeds)" in out
    assert main(["run", "--tasks", "Breakout-normal-v0", "--store", store, "--dry-run"]) == 0
    assert "  budget: quick (" in capsys.readouterr().out  # task ids: the default budget


def test_suites_of_different_budgets_without_budget_are_one_error(tmp_path, capsys):
    assert main(["run", "--tasks", "ci,quickstart", "--store", str(tmp_path / "s"), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["gabril-bench: error: the suites in --tasks have different budgets (ci: ci, quickstart: starter); "
                   "pass --budget to choose one for all of them, or run each suite on its own"]


def test_a_paper_suite_asks_for_confirmation(tmp_path, capsys):
    assert main(["run", "--tasks", "atari-normal", "--methods", "bc", "--seeds", "0", "--store",
                 str(tmp_path / "s"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "  budget: paper (" in out
    confirm = next(line for line in out.splitlines() if "this plan needs confirmation" in line)
    assert "suite 'atari-normal' runs at its own budget, paper" in confirm


def test_run_help_states_every_default(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for default in ("(default: the suite's methods, else bc,gabril)", "(default: the suite's seeds, else 0)",
                    "(default: the suite's own", "quick for task ids", "else results/default",
                    "(default 1: one cell after another in this process)", "writes nothing"):
        assert default in text, default


def test_warnings_print_as_one_note_each(tmp_path, capsys, monkeypatch):
    from gabril_bench.cli import plan_summary

    real = plan_summary._data_sources

    def warn_twice(*a, **k):
        for _ in range(2):
            warnings.warn("the frobnicator is\n   cold", RuntimeWarning, stacklevel=1)
        return real(*a, **k)

    monkeypatch.setattr(plan_summary, "_data_sources", warn_twice)
    assert main(["run", *SMALL, "--store", str(tmp_path / "s"), "--dry-run"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["note: the frobnicator is cold"]  # once, one line, no file name or code line


def test_the_plans_precision_line_is_the_only_bf16_fallback_message(tmp_path, capsys, monkeypatch):
    """Where bf16 runs fp32, the plan says so; the cells' fallback warning (each pool worker raised it once,
    so a -j 2 log showed it twice) is then counted as said, here and in the workers, which inherit it."""
    from gabril_bench import notes
    from gabril_bench.runner import hardware
    from gabril_bench.training.bf16_fallback import bf16_fallback_text

    monkeypatch.setattr(hardware, "precision_here", lambda device, precision: "fp32")
    assert main(["run", *SMALL, "--budget", "quick", "--store", str(tmp_path / "s"), "--dry-run"]) == 0
    out, err = capsys.readouterr()
    assert "runs fp32 here" in out and err == ""
    text = bf16_fallback_text("cpu")
    assert " ".join(text.split()) in notes.seen_texts()  # what the launcher hands its workers
    warnings.warn(text, RuntimeWarning, stacklevel=1)  # what training/precision.py raises in a cell
    assert capsys.readouterr().err == ""


def test_the_emulator_prints_no_banner(tmp_path):
    done = _in_fresh_process("from gabril_bench.envs.atari import make_atari_env; make_atari_env('Breakout').close()",
                             tmp_path)
    assert done.returncode == 0, done.stderr
    assert "A.L.E" not in done.stdout + done.stderr and "Stella" not in done.stdout + done.stderr


def test_hardware_kinds_and_the_shipped_table(monkeypatch):
    from gabril_bench.runner import cost_table, hardware
    from gabril_bench.training.precision import FORCE_BF16_ENV

    assert hardware.FORCE_BF16_ENV == FORCE_BF16_ENV
    for flags, kind, native in ((["avx2", "amx_bf16", "avx512_bf16"], "amx", True),
                                (["avx2", "avx512_bf16"], "avx512-bf16", True),
                                (["avx2", "avx512bw", "avx512vl", "avx512dq"], "avx2", True),
                                (["avx", "avx2"], "avx2", False)):
        monkeypatch.setattr(hardware, "cpu_flags", lambda flags=flags: frozenset(flags))
        hardware.cpu_kind.cache_clear()
        assert (hardware.cpu_kind(), hardware.cpu_native_bf16()) == (kind, native)
        assert hardware.precision_here("cpu", "bf16") == ("bf16" if native else "fp32")
    hardware.cpu_kind.cache_clear()
    for kind in hardware.CPU_KINDS:
        for domain in ("atari", "driving"):
            fp32 = cost_table.update_seconds(kind, domain, "fp32", 84 * 84)
            assert 0 < cost_table.update_seconds(kind, domain, "bf16", 84 * 84) <= fp32
            assert cost_table.update_seconds(kind, domain, "fp32", 84 * 84, threads=2) == pytest.approx(fp32 / 2)
        assert 0 < cost_table.atari_step_seconds(kind) < 0.01
    assert cost_table.update_seconds("avx2", "atari", "fp32", 84 * 84) == pytest.approx(
        cost_table.AVX2_ATARI_FP32_UPDATE_SECONDS, rel=1e-12)


def test_the_estimate_counts_every_evaluated_checkpoint(tmp_path, monkeypatch):
    """--eval-every N evaluates after every N-th epoch before the last as well: each is one more evaluation's
    steps in the estimate (5 epochs, every 2: epochs 2 and 4 besides the final one)."""
    from gabril_bench.runner.grid import expand_grid

    monkeypatch.setenv("GABRIL_BENCH_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(estimate, "seconds_per_sample", lambda *a, **k: 0.0)  # training costs nothing here
    monkeypatch.setattr(estimate, "seconds_per_atari_step", lambda costs=None: 0.001)

    def seconds(every):
        cells = expand_grid("Breakout-normal-v0", "bc", "0", "quick", epochs=5, eval_every=every)
        return estimate.estimate_plan(cells, data_root=None).seconds

    one = 8 * 1500 * 0.001  # quick: 8 episodes of at most 1500 steps
    assert seconds(None) == pytest.approx(one)
    assert seconds(2) == pytest.approx(3 * one)
    assert seconds(5) == pytest.approx(one)  # the final checkpoint is the cell's own evaluation
