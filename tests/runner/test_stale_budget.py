"""The resolved budget is part of a cell's identity; cells made under another definition are ``stale``."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest
from _runner_helpers import grid_args

from gabril_bench.cli.main import main
from gabril_bench.errors import ConfigError
from gabril_bench.runner.cell import cell_budget, resolved_spec
from gabril_bench.runner.grid import expand_grid, short_hash, stale_reason
from gabril_bench.runner.plan import plan
from gabril_bench.runner.store import ResultStore
from gabril_bench.training import budgets
from gabril_bench.training.budgets import get_budget, optim_for, resolve_budget

TASK = "Breakout-normal-v0"


def _cell(**kw):
    (cell,) = expand_grid(TASK, "bc", 0, "smoke", with_data_identity=False, **kw)
    return cell


def test_identity_holds_the_resolved_budget_and_optimiser():
    cell = _cell(epochs=7)
    ident = cell.identity()
    expected = dataclasses.replace(get_budget("smoke"), epochs=7)
    assert ident["budget"] == "smoke" and ident["train"] == {"epochs": 7}
    # every field after the override; ``threads``, ``eval_every`` and ``cpu_kernels`` only when set, so stores
    # made before they existed stay current
    late = ("threads", "eval_every", "cpu_kernels")
    unset = {k: v for k, v in dataclasses.asdict(expected).items() if k not in late}
    assert all(getattr(expected, k) is None for k in late) and ident["budget_resolved"] == unset
    assert ident["optim"] == dataclasses.asdict(optim_for("atari", expected))
    assert ident["optim"]["batch_size"] == 32 and ident["optim"]["lr"] == 1e-3
    # cell_budget rebuilds exactly that budget from the spec the runner stores
    spec = json.loads(json.dumps(resolved_spec(cell, None)))
    assert cell_budget(spec) == expected and unset == spec["budget_resolved"]
    assert stale_reason(spec) is None


def test_a_budget_that_fixes_threads_records_them():
    (ci,) = expand_grid(TASK, "bc", 0, "ci", with_data_identity=False)
    assert ci.identity()["budget_resolved"]["threads"] == 1
    spec = json.loads(json.dumps(resolved_spec(ci, None)))
    assert cell_budget(spec).threads == 1 and stale_reason(spec) is None


def test_a_changed_budget_definition_changes_the_key(monkeypatch):
    before = _cell().key
    monkeypatch.setitem(budgets.BUDGETS, "smoke", dataclasses.replace(get_budget("smoke"), predictor_epochs=5))
    after = _cell()
    assert after.key != before and after.identity()["budget_resolved"]["predictor_epochs"] == 5
    after_key = after.key
    # and the optimiser config is part of it too: a new StepLR gamma alone changes the key
    monkeypatch.setitem(budgets.DOMAIN_OPTIM, "atari", dataclasses.replace(budgets.DOMAIN_OPTIM["atari"], lr_gamma=0.1))
    assert _cell().key not in (before, after_key)


def test_resolve_budget_applies_overrides_and_rejects_bad_ones():
    assert resolve_budget("smoke", {"epochs": "3"}).epochs == 3  # from YAML/CLI text
    assert resolve_budget("smoke", {"precision": "bf16"}).precision == "bf16"  # a Budget field since quick is bf16
    assert resolve_budget("smoke", {"unknown": 1}) == get_budget("smoke")  # not a Budget field: left to its reader
    with pytest.raises(ConfigError, match="unknown precision"):
        resolve_budget("smoke", {"precision": "fp8"})
    with pytest.raises(ConfigError, match="not a number"):
        resolve_budget("smoke", {"epochs": "many"})
    with pytest.raises(ConfigError, match="unknown budget"):
        resolve_budget("tiny")
    with pytest.raises(ConfigError, match="retired"):  # the budgets this version dropped say why
        resolve_budget("study")


def test_stale_reasons():
    spec = resolved_spec(_cell(), None)
    assert stale_reason(spec) is None
    old = {k: v for k, v in spec.items() if k not in ("budget_resolved", "optim")}
    assert stale_reason(old) == "made under an older definition of budget 'smoke'"
    other = {**spec, "budget_resolved": {**spec["budget_resolved"], "eval_max_steps": 99}}
    assert stale_reason(other) == "made under an older definition of budget 'smoke'"
    other_optim = {**spec, "optim": {**spec["optim"], "lr": 0.5}}
    assert stale_reason(other_optim) == "made under an older definition of budget 'smoke'"
    assert "does not define" in stale_reason({**spec, "budget": "gone"})
    assert stale_reason({"key": "k", "eval": {"episodes": 1}}) is None  # hand-made specs are not judged


def test_plan_replaces_a_stale_spec_under_a_current_key(tmp_path):
    cell = _cell()
    store = ResultStore(tmp_path / "s")
    spec = resolved_spec(cell, None)
    store.write_spec(cell.key, {**spec, "budget_resolved": {**spec["budget_resolved"], "epochs": 99}})
    store.write_status(cell.key, state="done")
    store.episodes_path(cell.key).write_bytes(b"old")
    assert store.state(cell.key) == "stale"
    (planned,) = plan([cell], store)
    assert planned.action == "run" and planned.state == "stale"
    assert store.read_spec(cell.key)["budget_resolved"]["epochs"] == 1 and not store.episodes_path(cell.key).exists()
    assert store.state(cell.key) == "pending"


def _make_old(store: ResultStore, key: str, *, drop: bool = True) -> str:
    """Turn a done cell into one an older version made: its spec without the resolved budget (or another
    one), under the key that older identity hashed to."""
    spec = store.read_spec(key)
    if drop:
        old = {k: v for k, v in spec.items() if k not in ("budget_resolved", "optim")}
    else:
        old = {**spec, "budget_resolved": {**spec["budget_resolved"], "max_updates_per_epoch": 1}}
    ident = {k: old[k] for k in ("task", "task_version", "method", "method_version", "params", "seed", "budget",
                                 "eval", "data", "budget_resolved", "optim") if k in old}
    old_key = short_hash(ident)
    shutil.copytree(store.cell_dir(key), store.cell_dir(old_key))
    old["key"] = old_key
    (store.cell_dir(old_key) / "spec.json").write_text(json.dumps(old))
    shutil.rmtree(store.cell_dir(key))
    return old_key


@pytest.mark.parametrize("drop", [True, False], ids=["no-resolved-budget", "other-resolved-budget"])
def test_old_store_is_stale_excluded_and_recomputed(tmp_path, smoke_data, capsys, drop):
    root = tmp_path / "store"
    args = grid_args(root, smoke_data, TASK, "bc", "0", "--no-report")
    assert main(args) == 0
    store = ResultStore(root)
    (key,) = store.keys()
    old_key = _make_old(store, key, drop=drop)
    assert store.read_status(old_key)["state"] == "done" and store.episodes_path(old_key).exists()
    assert store.state(old_key) == "stale"
    assert list(store.iter_done()) == [] and store.collect().empty
    capsys.readouterr()

    assert main(["status", str(root)]) == 0
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if line.startswith("task"))
    row = next(line for line in out.splitlines() if line.startswith(TASK))
    assert header.split()[2:] == ["done", "failed", "running", "pending", "stale", "damaged", "degenerate"]
    assert row.split()[2:9] == ["0", "0", "0", "0", "1", "0", "0"]
    assert ("1 cell was made under an older definition of budget 'smoke'; they are not reused or reported; "
            "rerun to recompute") in out
    assert main(["status", str(root), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [c["state"] for c in data["cells"]] == ["stale"] and data["stale"][0]["cells"] == 1

    # nothing to report: a one-line error that names the stale cells, not a traceback
    assert main(["report", str(root)]) == 2
    err = capsys.readouterr().err
    assert "no finished cells" in err and "left out 1 stale cell" in err and "Traceback" not in err

    # run recomputes under the current definition (the old cell is not counted as done)
    assert main([*args, "--dry-run"]) == 0
    assert "total: 1 run" in capsys.readouterr().out
    assert main(args) == 0
    assert sorted(store.state(k) for k in store.keys()) == ["done", "stale"]
    new_key = next(k for k in store.keys() if k != old_key)
    assert set(store.collect()["cell"]) == {new_key}
    capsys.readouterr()
    assert main(["report", str(root)]) == 0
    md = capsys.readouterr().out
    assert "left out 1 stale cell" in md and "| Breakout |" in md
    assert main(["report", str(root), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["stale_left_out"] == 1 and [c["key"] for c in data["cells"]] == [new_key]
    assert main(["report", str(root), "--format", "csv"]) == 0
    captured = capsys.readouterr()
    assert "left out 1 stale cell" in captured.err and "left out" not in captured.out


def test_changing_a_budget_makes_existing_cells_stale(tmp_path, smoke_data, monkeypatch, capsys):
    root = tmp_path / "store"
    args = grid_args(root, smoke_data, TASK, "bc", "0", "--no-report", "--dry-run")
    assert main([*args[:-1], "--emit-commands"]) == 0  # writes the spec (a --dry-run writes nothing)
    store = ResultStore(root)
    (key,) = store.keys()
    assert store.state(key) == "pending"
    monkeypatch.setitem(budgets.BUDGETS, "smoke", dataclasses.replace(get_budget("smoke"), vqvae_epochs=3))
    assert store.state(key) == "stale" and "older definition of budget 'smoke'" in store.stale_reason(key)
    capsys.readouterr()
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "total: 1 run" in out and key not in out  # a new key, planned to run
