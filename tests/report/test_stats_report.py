"""`gabril-bench report --stats` and the scaling section, on hand-made stores."""

from __future__ import annotations

import numpy as np
from _report_fakes import fake_store

from gabril_bench.cli.main import main


def _study(root):
    rng = np.random.default_rng(0)
    spec = {}
    for game in ("Alien", "Seaquest"):
        spec[(f"{game}-confounded-v0", "bc")] = [[100 + rng.normal(0, 5), 100 + rng.normal(0, 5)] for _ in range(3)]
        spec[(f"{game}-confounded-v0", "gabril")] = [[130 + rng.normal(0, 5), 120] for _ in range(3)]
    for f in (0.2, 0.6, 1.0):
        for m, base in (("bc", 100), ("gabril", 100 + 50 * f)):
            spec[(f"DemonAttack-confounded-gaze{f:.1f}-v0", m)] = [[base + s] for s in range(3)]
    for n in (1, 4):
        spec[(f"Seaquest-confounded-ep{n}-v0", "gabril")] = [[10.0 * n + s] for s in range(2)]
    return fake_store(root, spec)


def test_report_stats_prints_the_aggregate_table_with_its_protocol(tmp_path, capsys):
    store = _study(tmp_path / "s")
    assert main(["report", str(store.root), "--stats", "--bootstrap-reps", "300", "--allow-incomplete"]) == 0
    out = capsys.readouterr().out
    assert "## Aggregate statistics" in out and "BC-normalised" in out and "human-normalised" in out
    for phrase in ("training seeds per task: [3]", "checkpoint: final epoch", "300 resamples", "IQM", "P(>BC)"):
        assert phrase in out
    # scaling tasks are reported on their own and kept out of the per-game table
    main_table = out.split("## Aggregate statistics")[0]
    assert "DemonAttack" not in main_table and "| Alien |" in main_table
    assert "## Scaling: DemonAttack (confounded) vs fraction of frames with gaze" in out
    assert "## Scaling: Seaquest (confounded) vs gaze-included training episodes" in out
    scaling = out.split("## Scaling: DemonAttack")[1]
    assert "| 0.6 | 101.0 ± 1.0 (3) | 131.0 ± 1.0 (3) |" in scaling


def test_report_without_stats_is_unchanged_and_csv_stats(tmp_path, capsys):
    store = _study(tmp_path / "s")
    assert main(["report", str(store.root), "--allow-incomplete"]) == 0
    assert "Aggregate statistics" not in capsys.readouterr().out
    assert main(["report", str(store.root), "--stats", "--format", "csv", "--bootstrap-reps", "200",
                 "--allow-incomplete"]) == 0
    assert "table,method,tasks,seeds,mean,mean_lo,mean_hi" in capsys.readouterr().out


def test_report_stats_and_plots_with_driving_rows(tmp_path, capsys):
    spec = {}
    for split in ("seen", "unseen"):
        spec[(f"driving-{split}-mixed-v0", "bc")] = [[40.0 + s, 42.0] for s in range(3)]
        spec[(f"driving-{split}-mixed-v0", "gabril")] = [[50.0 + s, 47.0] for s in range(3)]
    store = fake_store(tmp_path / "s", spec, extra={"route_completion": 0.6, "infraction_penalty": 0.8,
                                                     "infractions": {}})
    figs = tmp_path / "figs"
    assert main(["report", str(store.root), "--stats", "--bootstrap-reps", "200", "--plots", str(figs)]) == 0
    out = capsys.readouterr().out
    assert "Driving, seen variant: BC-normalised" in out and "Driving, unseen variant: BC-normalised" in out
    assert "human-normalised" not in out  # no reference scores for driving
    assert (figs / "driving.png").exists() and (figs / "driving.pdf").exists()
