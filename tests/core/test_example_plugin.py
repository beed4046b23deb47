"""The example plugin of docs/plugins.md, installed with pip: conformance kit, show method, a smoke grid."""

from __future__ import annotations

import json

import pytest

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.testing import check_method
from gabril_bench.testing.datasets import write_random_play_dataset


@pytest.fixture
def example(example_plugin_path, with_sys_path):
    with_sys_path(example_plugin_path)
    return registry.methods.get("smooth-bc")


def test_registered_from_its_own_distribution(example, capsys):
    assert example.distribution == "gabril-bench-example-plugin"
    assert main(["show", "method", "smooth-bc", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["distribution_version"] == "0.1.0"
    assert {p["name"]: (p["type"], p["default"]) for p in info["parameters"]} == {
        "label_smoothing": ("float", 0.1), "balance": ("bool", False)}
    assert info["presets"]["balanced"] == {"balance": True}


def test_conformance_kit(example):
    report = check_method("smooth-bc", params={"balance": True})  # prepare() and the buffer are exercised
    assert "requirements agree with the spec" in report.checks and len(report.losses) >= 2


def test_prepare_reads_action_counts(example):
    import torch

    from gabril_bench.testing import tiny_demo, tiny_info
    from gabril_bench.training.data import build_training_data

    info = tiny_info()
    data = build_training_data(tiny_demo(), info, seed=0)
    model = example.load()(example.params.resolve({"balance": True}, domain="atari"), info)
    assert model.prepare(data) == {}
    counts = data.action_counts().float()
    assert torch.allclose(model.class_weight, counts.sum() / (len(counts) * counts))


def test_smoke_grid(example, tmp_path, capsys):
    root = tmp_path / "data"
    write_random_play_dataset(root, "Breakout", episodes=2, max_steps=40, seed=1)
    store = tmp_path / "store"
    assert main(["run", "--methods", "smooth-bc[label_smoothing=0.2]", "--tasks", "Breakout-normal-v0",
                 "--seeds", "0", "--budget", "smoke", "--store", str(store), "--data-root", str(root),
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "smooth-bc[label_smoothing=0.2]" in out  # the report column names the non-default setting


def test_plugins_doc_covers_the_api_and_matches_the_example():
    """docs/plugins.md names every MethodSpec / MethodRequirements field and TrainingView member, and its
    pyproject lines are the example's."""
    import dataclasses
    from pathlib import Path

    from gabril_bench.registry import MethodRequirements, MethodSpec
    from gabril_bench.training.view import TrainingView

    repo = Path(__file__).parents[2]
    doc = (repo / "docs" / "plugins.md").read_text()
    pyproject = (repo / "examples" / "gabril-bench-example-plugin" / "pyproject.toml").read_text()
    for line in ('[project.entry-points."gabril_bench.methods"]', 'smooth-bc = "gabril_bench_example:SPEC"'):
        assert line in doc and line in pyproject
    for cls in (MethodSpec, MethodRequirements):
        for f in dataclasses.fields(cls):
            assert f"| `{f.name}` |" in doc, f"docs/plugins.md does not document {cls.__name__}.{f.name}"
    members = set(TrainingView.__annotations__) | {n for n in vars(TrainingView) if not n.startswith("_")}
    for name in members:
        assert f"`{name}" in doc, f"docs/plugins.md does not document TrainingView.{name}"
    assert "GABRIL_BENCH_DISABLE_PLUGINS=1" in doc and "check_method" in doc
