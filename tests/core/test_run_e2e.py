"""`gabril-bench run` end to end on tiny GABRIL-format data: results, report, resume, failures."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.runner.store import ResultStore
from gabril_bench.testing.datasets import write_random_play_dataset

sys.path.insert(0, str(Path(__file__).parents[1] / "report"))
from _abc_check import expected_table, parse_csv_report  # noqa: E402

TASKS = "Breakout-confounded-v0,Freeway-normal-v0"
FIXTURES = Path(__file__).parents[1] / "fixtures"


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("gabril-data")
    for game in ("Breakout", "Freeway"):
        write_random_play_dataset(root, game, episodes=2, max_steps=60, seed=1)
    return root


def _run(store, data_root, *extra, tasks=TASKS):
    return main(["run", "--methods", "bc,gabril", "--tasks", tasks, "--seeds", "0-1", "--budget", "smoke",
                 "--store", str(store), "--data-root", str(data_root), "--quiet", *extra])


def test_run_report_and_recompute_by_hand(tmp_path, data_root, capsys):
    store = tmp_path / "store"
    assert _run(store, data_root) == 0
    s = ResultStore(store)
    assert len(s.keys()) == 8 and all(s.state(k) == "done" for k in s.keys())
    df = s.collect()
    assert len(df) == 8 * 2  # 2 evaluation episodes per cell (smoke)
    assert set(df.columns) >= {"task", "game", "variant", "method", "params_hash", "train_seed", "eval_seed",
                               "score", "length"}
    assert sorted(df["eval_seed"].unique()) == [0, 1, 1000, 1001]  # seed + 1000*e
    capsys.readouterr()
    assert main(["report", str(store), "--format", "csv"]) == 0
    # Parse the report and recompute every score and the Mean/Median ABC from the per-episode rows.
    tables = parse_csv_report(capsys.readouterr().out)
    assert [t[0] for t in tables] == [["Environment", "BC", "GABRIL"]] * 2
    variants = sorted(df["variant"].unique())  # one table per variant, in order
    for variant, table in zip(variants, tables):
        assert table[1:] == expected_table(df, variant, {"BC": "bc", "GABRIL": "gabril"})
    assert main(["report", str(store)]) == 0
    md = capsys.readouterr().out
    assert "Mean ABC" in md and "Median ABC" in md and "seeds per cell: [2]" in md
    assert "test-random-play" in md  # the data source is stated


def test_rerun_skips_done_cells_and_same_seed_is_reproducible(tmp_path, data_root):
    store = tmp_path / "store"
    one = "Breakout-confounded-v0"
    assert _run(store, data_root, tasks=one) == 0
    s = ResultStore(store)
    first = {k: s.read_status(k)["finished"] for k in s.keys()}
    rows1 = s.collect().sort_values(["cell", "episode"]).reset_index(drop=True)
    assert _run(store, data_root, tasks=one) == 0
    assert {k: s.read_status(k)["finished"] for k in s.keys()} == first  # nothing recomputed
    assert _run(store, data_root, "--force", tasks=one) == 0
    rows2 = s.collect().sort_values(["cell", "episode"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(rows1[["cell", "score", "length"]], rows2[["cell", "score", "length"]])
    assert all(s.read_status(k)["attempts"] == 2 for k in s.keys())


def test_dry_run_lists_cells_with_state(tmp_path, data_root, capsys):
    assert _run(tmp_path / "store", data_root, "--dry-run", "-v") == 0
    out = capsys.readouterr().out
    assert out.count("pending") >= 8 and "total: 8 run" in out


def test_failing_methods_leave_failed_cells_and_grid_goes_on(tmp_path, data_root, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(FIXTURES))
    import faulty_methods

    for spec in faulty_methods.SPECS:
        registry.methods.register(spec)
    try:
        code = main(["run", "--methods", "raising,nan-loss,bc", "--tasks", "Breakout-normal-v0", "--seeds", "0",
                     "--budget", "smoke", "--store", str(tmp_path / "s"), "--data-root", str(data_root), "--quiet"])
        assert code == 1
        s = ResultStore(tmp_path / "s")
        states = {s.read_spec(k)["method"]: (s.state(k), s.read_status(k).get("error")) for k in s.keys()}
        assert states["bc"][0] == "done"
        assert states["raising"][0] == "failed" and "broken on purpose" in states["raising"][1]
        assert states["nan-loss"][0] == "failed" and "NonFiniteLossError" in states["nan-loss"][1]
        # failed cells are not retried unless asked
        capsys.readouterr()
        main(["run", "--methods", "raising", "--tasks", "Breakout-normal-v0", "--seeds", "0", "--budget", "smoke",
              "--store", str(tmp_path / "s"), "--data-root", str(data_root), "--quiet", "--dry-run"])
        assert "skip-failed" in capsys.readouterr().out
    finally:
        registry.reset_all()


def test_kill_minus_9_loses_at_most_the_cell_in_flight(tmp_path, data_root):
    store = tmp_path / "store"
    cmd = [sys.executable, "-m", "gabril_bench.cli.main", "run", "--methods", "bc", "--tasks", TASKS,
           "--seeds", "0-1", "--budget", "smoke", "--store", str(store), "--data-root", str(data_root), "--quiet",
           "--no-report"]
    env = dict(os.environ, GABRIL_BENCH_DATA=str(data_root))
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    s = ResultStore(store)
    deadline = time.time() + 240
    while time.time() < deadline:
        done = [k for k in s.keys() if s.state(k) == "done"]
        if len(done) >= 1:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = {k: s.read_status(k)["finished"] for k in s.keys() if s.state(k) == "done"}
    assert 1 <= len(done_before) < 4, "kill came too late to test resuming"
    assert subprocess.run(cmd, env=env).returncode == 0
    assert len(s.keys()) == 4 and all(s.state(k) == "done" for k in s.keys())
    for key, finished in done_before.items():
        assert s.read_status(key)["finished"] == finished and s.read_status(key)["attempts"] == 1
    df = s.collect()
    assert len(df) == 8 and not df.duplicated(["cell", "episode"]).any()
    assert not any(p.name.endswith(".tmp") for p in Path(store).rglob("*"))


@pytest.mark.slow  # out of the default run (keeps it under 15 minutes on 2 cores); `pytest -m slow`
def test_kill_minus_9_mid_training_resumes_from_the_last_epoch(tmp_path, data_root):
    """A cell killed while training resumes from its per-epoch state, with the uninterrupted result."""
    from gabril_bench.training.train_state import STATE_FILE, read_summary

    epochs = 30
    args = ["run", "--methods", "bc", "--tasks", "Breakout-confounded-v0", "--seeds", "0", "--budget", "smoke",
            "--epochs", str(epochs), "--data-root", str(data_root), "--quiet", "--no-report"]
    assert main([*args, "--store", str(tmp_path / "reference")]) == 0
    store = tmp_path / "store"
    cmd = [sys.executable, "-m", "gabril_bench.cli.main", *args, "--store", str(store)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    s = ResultStore(store)
    killed_at = 0
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        keys = s.keys() if s.cells_dir.is_dir() else []
        saved = (read_summary(s.cell_dir(keys[0]) / STATE_FILE) or {}) if keys else {}
        if 2 <= int(saved.get("epoch", 0)) < epochs - 5:
            proc.send_signal(signal.SIGKILL)
            killed_at = int(saved["epoch"])
            break
        time.sleep(0.05)
    proc.wait()
    assert killed_at, "the kill never landed mid-training (the cell finished too fast?)"
    (key,) = s.keys()
    assert s.state(key) != "done"
    assert subprocess.run(cmd).returncode == 0
    status = s.read_status(key)
    assert status["state"] == "done" and status["attempts"] == 2
    assert killed_at <= status["resumed_from_epoch"] < epochs
    a = ResultStore(tmp_path / "reference").collect().sort_values("episode").reset_index(drop=True)
    b = s.collect().sort_values("episode").reset_index(drop=True)
    pd.testing.assert_frame_equal(a[["cell", "episode", "eval_seed", "score", "length"]],
                                  b[["cell", "episode", "eval_seed", "score", "length"]])
    with open(s.cell_dir(key) / "train_log.csv") as fh:
        assert [line.split(",")[0] for line in fh.read().splitlines()[1:]] == [str(e) for e in range(1, epochs + 1)]
