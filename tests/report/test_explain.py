"""`gabril-bench explain`: attention maps beside human gaze and BC's, and the alignment numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.report.explain import alignment
from gabril_bench.runner.grid import expand_grid
from gabril_bench.runner.plan import plan
from gabril_bench.runner.store import ResultStore

TASK = "Breakout-confounded-v0"


@pytest.fixture(scope="module")
def store_with_checkpoints(tmp_path_factory):
    """Cells of bc, gabril[target=reg] and gabril (teacher, the Atari default) with (untrained) saved policies."""
    import torch

    from gabril_bench.method import Artefacts
    from gabril_bench.runner.cell import save_checkpoint
    from gabril_bench.testing.datasets import write_random_play_dataset

    root = tmp_path_factory.mktemp("explain")
    data = root / "data"
    write_random_play_dataset(data, "Breakout", episodes=2, max_steps=40, seed=1)
    store = ResultStore(root / "store")
    cells = expand_grid(TASK, "bc,gabril[target=reg],gabril", "0", "smoke", data_root=str(data))
    plan(cells, store, data_root=str(data))
    info = registry.tasks.get(TASK).load().info()
    keys = {}
    for cell in cells:
        spec = store.read_spec(cell.key)
        mspec = registry.methods.get(cell.method)
        torch.manual_seed(len(keys))
        method = mspec.load()(mspec.params.resolve(cell.params), info, Artefacts())
        save_checkpoint(store.cell_dir(cell.key) / "policy.pt", method, spec)
        keys["teacher" if cell.params.get("target") == "teacher" else cell.method] = cell.key
    return store, keys


def test_explain_renders_frames_and_alignment_with_bc_picked_from_the_store(store_with_checkpoints, tmp_path, capsys):
    store, keys = store_with_checkpoints
    out = tmp_path / "out"
    assert main(["explain", keys["gabril"][:8], "--store", str(store.root), "--frames", "3", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.glob("frame_*.png")) == ["frame_000.png", "frame_001.png", "frame_002.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["methods"]) == {"gabril[target=reg]", "BC"} and summary["frames"] == 3
    for row in summary["methods"].values():
        assert -1 <= row["pearson"] <= 1 and row["kl_gaze_attention"] >= 0
    assert len(summary["per_frame"]) == 3 and "BC" in summary["per_frame"][0]
    assert "| gabril[target=reg] |" in (out / "summary.md").read_text()
    assert "gabril[target=reg]: pearson" in capsys.readouterr().out


def test_explain_a_checkpoint_file_with_an_explicit_comparison(store_with_checkpoints, tmp_path):
    store, keys = store_with_checkpoints
    ckpt = store.cell_dir(keys["bc"]) / "policy.pt"
    out = tmp_path / "out"
    assert main(["explain", str(ckpt), "--compare", keys["gabril"], "--frames", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["methods"]) == {"bc", "gabril[target=reg]"}  # the store was found from the checkpoint's path


def test_explain_names_a_missing_artefact(store_with_checkpoints, tmp_path, capsys):
    store, keys = store_with_checkpoints
    code = main(["explain", keys["teacher"], "--store", str(store.root), "--frames", "1", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "gaze_predictor artefact" in err and "run-cell" in err


def test_explain_unknown_reference_says_how_to_fix(tmp_path, capsys):
    assert main(["explain", "nope", "--out", str(tmp_path)]) == 2
    assert "pass --store" in capsys.readouterr().err


def test_alignment_numbers():
    yy, xx = np.mgrid[0:84, 0:84]
    g = np.exp(-((yy - 40) ** 2 + (xx - 30) ** 2) / 50.0)
    same = alignment(g, g)
    assert same["pearson"] == pytest.approx(1.0) and same["kl_gaze_attention"] == pytest.approx(0.0, abs=1e-6)
    far = alignment(np.exp(-((yy - 5) ** 2 + (xx - 80) ** 2) / 50.0), g)
    assert far["pearson"] < 0.1 and far["kl_gaze_attention"] > same["kl_gaze_attention"] + 1


def test_explain_frames_of_a_rollout(store_with_checkpoints, tmp_path):
    store, keys = store_with_checkpoints
    out = tmp_path / "out"
    assert main(["explain", keys["bc"], "--store", str(store.root), "--source", "rollout", "--frames", "2",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["source"] == "rollout" and summary["frames"] == 2 and len(list(out.glob("frame_*.png"))) == 2
    assert "pearson" not in summary["methods"]["bc"]  # no human gaze in a rollout: no alignment numbers
