"""`gabril-bench report --plots DIR`: every figure as PNG and PDF, driving bars included."""

from __future__ import annotations

import numpy as np
import pandas as pd
from _report_fakes import fake_store

from gabril_bench.cli.main import main
from gabril_bench.report.plots import plot_driving, write_all_plots


def _rows():
    rng = np.random.default_rng(0)
    spec = {}
    for game in ("Alien", "Breakout", "Seaquest"):
        for m, mu in (("bc", 50), ("gabril", 70)):
            spec[(f"{game}-normal-v0", m)] = [[mu + rng.normal(0, 5)] for _ in range(3)]
    for f in (0.2, 1.0):
        spec[(f"Seaquest-confounded-gaze{f:.1f}-v0", "gabril")] = [[100 * f + s] for s in range(2)]
    return spec


def test_report_plots_writes_png_and_pdf(tmp_path, capsys):
    store = fake_store(tmp_path / "s", _rows())
    out = tmp_path / "figs"
    assert main(["report", str(store.root), "--plots", str(out), "--bootstrap-reps", "200"]) == 0
    names = {p.name for p in out.iterdir()}
    for stem in ("scores_atari_normal", "aggregate_atari_normal_bc", "aggregate_atari_normal_human",
                 "profile_atari_normal_bc", "scaling_gaze_fraction_Seaquest_confounded"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names, (stem, names)
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    assert "wrote 12 figures" in capsys.readouterr().out


def test_driving_bars_for_seen_and_unseen_routes(tmp_path):
    rows = []
    for split in ("seen", "unseen"):
        for m, mu in (("bc", 40.0), ("gabril", 48.0)):
            for s in range(3):
                rows.append({"cell": f"{split}{m}{s}", "task": f"carla-{split}", "domain": "driving", "game": "mixed",
                             "variant": split, "method": m, "params_hash": m, "params": "{}", "budget": "smoke",
                             "train_seed": s, "episode": 0, "eval_seed": 0, "score": mu + s, "length": 100,
                             "data_source": "test", "extra": '{"route_completion": 0.5}'})
    df = pd.DataFrame(rows)
    paths = plot_driving(df, tmp_path)
    assert {p.name for p in paths} == {"driving.png", "driving.pdf"}
    assert write_all_plots(df, tmp_path / "all") and (tmp_path / "all" / "driving.png").exists()
