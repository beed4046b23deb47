"""All 11 methods of the paper in one `gabril-bench run --methods all --budget smoke` call."""

import json

from gabril_bench.cli.main import main
from gabril_bench.runner.store import ResultStore
from gabril_bench.testing.datasets import write_random_play_dataset

PAPER_COLUMNS = ["BC", "ViSaRL", "AGIL", "Contrastive", "CGL", "GRIL", "GABRIL", "GMD", "GMD + GABRIL", "OREO",
                 "OREO + GABRIL"]


def test_all_methods_one_call_artefacts_once_report_in_paper_order(tmp_path, capsys, monkeypatch):
    data = tmp_path / "data"
    write_random_play_dataset(data, "Breakout", episodes=2, max_steps=40, seed=3)
    store = tmp_path / "store"
    monkeypatch.setenv("GABRIL_BENCH_DISABLE_PLUGINS", "1")  # exactly the built-in 11
    code = main(["run", "--methods", "all", "--tasks", "Breakout-confounded-v0", "--seeds", "0", "--budget",
                 "smoke", "--store", str(store), "--data-root", str(data), "--quiet", "--no-report"])
    assert code == 0
    s = ResultStore(store)
    assert len(s.keys()) == 11 and all(s.state(k) == "done" for k in s.keys())
    kinds = {p.name: [d for d in p.iterdir() if d.is_dir()] for p in s.artefacts_dir.iterdir()}
    assert len(kinds) == 2, kinds  # the gaze predictor and the VQ-VAE
    for folders in kinds.values():
        assert len(folders) == 1  # trained once, shared by every method that needs it
        status = json.loads((folders[0] / "status.json").read_text())
        assert status.get("attempts", 1) == 1
    capsys.readouterr()
    assert main(["report", str(store)]) == 0
    header = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| Environment"))
    assert [c.strip() for c in header.strip("|").split("|")][1:] == PAPER_COLUMNS
