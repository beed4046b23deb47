"""The typed cell spec and the resolved cell context (issue "A house the next engineer can live in", item 2).

The fixtures under ``tests/fixtures/cell_specs/`` are spec.json files written by the runner before
``CellSpec`` existed: two of a real ``run --tasks Breakout-normal-v0 --methods bc,gabril --budget smoke``, and
one of a quick grid with every override (epochs, precision, predictor epochs, eval every N, a data root).
A store made then must read back byte for byte, keep its keys and not turn stale. (A deliberate change of
the smoke or quick budget, or of a method's version, changes the keys: regenerate these files then.)
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from gabril_bench.cell_spec import CellSpec
from gabril_bench.errors import ConfigError
from gabril_bench.runner import grid as grid_mod
from gabril_bench.runner.cell import cell_spec
from gabril_bench.runner.cell_context import resolve_cell
from gabril_bench.runner.data_request import cell_budget, data_request_for
from gabril_bench.runner.grid import Cell, stale_reason
from gabril_bench.runner.store import ResultStore

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "cell_specs"
SPECS = sorted(FIXTURES.glob("*.json"))
#: provenance of the checkout and interpreter that wrote a spec, not part of what the cell is
PROVENANCE = ("git_commit", "python", "suite_version", "method_distribution_version")


def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


def _cell_of(doc: dict) -> Cell:
    """The grid cell a spec was written for (its identity fields)."""
    return Cell(task=doc["task"], task_version=doc["task_version"], method=doc["method"],
                method_version=doc["method_version"], params=doc["params"], seed=doc["seed"], budget=doc["budget"],
                eval=doc["eval"], data=doc["data"], train=doc.get("train", {}))


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_a_spec_written_before_reads_and_writes_back_byte_for_byte(path, tmp_path):
    doc = _doc(path)
    spec = CellSpec.from_json(doc)
    assert spec.to_json() == doc and list(spec.to_json()) == list(doc)  # same keys, values and order
    store = ResultStore(tmp_path)
    store.write_spec(doc["key"], spec.to_json())
    assert (store.cell_dir(doc["key"]) / "spec.json").read_bytes() == path.read_bytes()


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_todays_writer_gives_the_same_spec_and_key(path):
    doc = _doc(path)
    cell = _cell_of(doc)
    assert cell.key == doc["key"]
    now = cell_spec(cell, doc["data_root"]).to_json()
    assert {k: v for k, v in now.items() if k not in PROVENANCE} == \
        {k: v for k, v in doc.items() if k not in PROVENANCE}
    assert stale_reason(doc) is None  # an old store's cells stay done, not stale


def test_absent_and_unknown_keys_stay_as_they_were():
    doc = _doc(FIXTURES / "smoke-bc.json")
    for key in ("budget_resolved", "optim", "method_distribution_version", "spec_version"):
        doc.pop(key)  # a spec of an older version
    doc["written_by_a_newer_version"] = {"x": [1, 2]}
    spec = CellSpec.from_json(doc)
    assert spec.budget_resolved is None and "budget_resolved" in spec.missing and "train" in spec.missing
    assert spec.extra == {"written_by_a_newer_version": {"x": [1, 2]}}
    assert spec.to_json() == doc and list(spec.to_json()) == list(doc)
    spec.to_json()["params"]["lam"] = 1  # copies: the spec itself never changes
    assert spec.params == {}


@pytest.mark.parametrize("key,value", [("task", None), ("seed", "3"), ("seed", True), ("params", [])])
def test_a_spec_without_a_valid_required_key_is_one_line(key, value):
    doc = {**_doc(FIXTURES / "smoke-bc.json"), key: value}
    with pytest.raises(ConfigError, match=f"'{key}' must be") as err:
        CellSpec.from_json(doc)
    assert "\n" not in str(err.value) and "rewrite the spec" in str(err.value)


def test_resolve_cell_resolves_what_the_run_and_the_checkpoint_share():
    doc = _doc(FIXTURES / "quick-overrides-gabril.json")
    cell = resolve_cell(doc, artefacts_dir="store/artefacts")
    assert cell.spec == CellSpec.from_json(doc) and cell.key == doc["key"] and cell.seed == 0
    assert cell.budget == cell_budget(doc) and cell.budget.epochs == 3 and cell.budget.precision == "fp32"
    assert cell.budget.predictor_epochs == 4
    assert cell.request == data_request_for(cell.tspec, cell.budget, "/data/root")
    assert cell.params == cell.mspec.params.resolve(doc["params"]) and cell.params.lam == 1.0
    assert cell.artefacts_dir == Path("store/artefacts")
    assert "task" not in cell.__dict__  # the task object (and the demonstrations) are made on first use


def test_a_spec_without_a_budget_is_one_line():
    doc = _doc(FIXTURES / "smoke-bc.json")
    doc.pop("budget")
    with pytest.raises(ConfigError, match="names no budget"):
        resolve_cell(doc)


def test_a_cell_resolves_its_budget_once(monkeypatch):
    calls = []
    real = grid_mod.resolve_budget
    monkeypatch.setattr(grid_mod, "resolve_budget", lambda *a, **k: calls.append(a) or real(*a, **k))
    cell = _cell_of(_doc(FIXTURES / "quick-overrides-gabril.json"))
    keys = {cell.key for _ in range(5)}
    cell.identity()
    assert keys == {"a0bc32cd78271e07"} and len(calls) == 1
    assert cell.resolved_budget.epochs == 3 and len(calls) == 1


def test_execute_cell_resolves_the_spec_once_and_hands_on_the_context(monkeypatch, tmp_path):
    from gabril_bench.runner import cell as cell_mod
    from gabril_bench.runner import data_request

    calls, got = [], []
    real = data_request.resolve_budget
    monkeypatch.setattr(data_request, "resolve_budget", lambda *a, **k: calls.append(a) or real(*a, **k))
    monkeypatch.setattr(cell_mod, "_execute_cell", lambda cell, store, **kw: got.append(cell) or ("frame", {}))
    store = ResultStore(tmp_path)
    doc = _doc(FIXTURES / "smoke-gabril.json")
    frame, extra = cell_mod.execute_cell(doc, store, progress=False)
    assert frame == "frame" and extra["cpu_kernels"] == "native" and extra["cpu_capability"]
    (cell,) = got
    assert len(calls) == 1 and cell.budget.name == "smoke" and cell.artefacts_dir == store.artefacts_dir


def _imports(path: Path) -> set[str]:
    package = "gabril_bench.training"
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[: 2 - (node.level - 1)] if node.level else []
            out.add(".".join(base + ([node.module] if node.module else [])))
        elif isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
    return out


@pytest.mark.parametrize("name", ["checkpoint", "heldout", "context", "engine"])
def test_training_receives_the_context_instead_of_reaching_up(name):
    path = Path(__file__).resolve().parents[2] / "gabril_bench" / "training" / f"{name}.py"
    up = sorted(m for m in _imports(path) if m.startswith(("gabril_bench.runner", "gabril_bench.pretrain",
                                                             "gabril_bench.report", "gabril_bench.cli")))
    assert not up, f"gabril_bench/training/{name}.py imports {up}"
