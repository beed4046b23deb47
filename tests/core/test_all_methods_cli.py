"""All 11 methods of the paper in one `gabril-bench run --methods all --budget smoke` call."""

import csv
import json
import math

import pytest

from gabril_bench.cli.main import main
from gabril_bench.envs.eval_layout import can_fork
from gabril_bench.runner.restore import heldout_metrics, load_policy
from gabril_bench.runner.store import ResultStore
from gabril_bench.testing.datasets import write_random_play_dataset
from gabril_bench.training.validation import validation_keys

PAPER_COLUMNS = ["BC", "ViSaRL", "AGIL", "Contrastive", "CGL", "GRIL", "GABRIL", "GMD", "GMD + GABRIL", "OREO",
                 "OREO + GABRIL"]


@pytest.mark.slow  # out of the default run (keeps it under 15 minutes on 2 cores); `pytest -m slow`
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
    _check_validation(s, capsys)


def _check_validation(s: ResultStore, capsys) -> None:
    """Every method logs the held-out metrics; status.json has the final ones; policy.pt recomputes them."""
    for key in s.keys():
        spec = s.read_spec(key)
        with open(s.cell_dir(key) / "train_log.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert rows and set(validation_keys(True)) <= set(rows[0]), (spec["method"], list(rows[0]))
        last = {k: float(v) for k, v in rows[-1].items() if k.startswith("val_")}
        assert 0 <= last["val_acc"] <= 1 and 0 <= last["val_majority_acc"] <= 1 and last["val_ce"] > 0
        assert -1 <= last["val_gaze_alignment"] <= 1 and last["val_gaze_kl"] >= 0, spec["method"]
        recorded = s.read_status(key)["validation"]
        logged = {k: v for k, v in recorded.items() if k.startswith("val_")}
        assert logged == pytest.approx(last, rel=1e-12), spec["method"]
        # besides the engine's metrics, only the gaze predictor's and the VQ-VAE's (cells whose method uses one)
        assert set(recorded) - set(logged) <= {"predictor_val_kl", "predictor_val_cc", "predictor_epochs",
                                               "predictor_cc_gain", "vqvae_val_loss"}
        if spec["method"] in ("oreo", "oreo+gabril"):  # the VQ-VAE's held-out loss, read from its artefact
            assert recorded["vqvae_val_loss"] is not None and recorded["vqvae_val_loss"] > 0, spec["method"]
        again = heldout_metrics(s.cell_dir(key) / "policy.pt")  # rebuilt from the checkpoint alone
        # a policy loaded back declares its device (so re-evaluations fork it, as the cell's own) and its file
        loaded = load_policy(s.cell_dir(key) / "policy.pt")
        assert can_fork(loaded) and loaded.checkpoint_path == str(s.cell_dir(key) / "policy.pt"), spec["method"]
        assert again["val_acc"] == logged["val_acc"], spec["method"]
        assert again["val_majority_acc"] == logged["val_majority_acc"]
        for k in ("val_ce", "val_gaze_alignment"):
            assert math.isclose(again[k], logged[k], rel_tol=1e-5, abs_tol=1e-6), (spec["method"], k)
    capsys.readouterr()
    assert main(["report", str(s.root), "--metrics", "validation"]) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("| Breakout-confounded-v0")]
    assert len(lines) == 11 and "gaze alignment" in out
