"""`gabril-bench check`: baselines from stores and files, seed-spread-aware tolerances, a weakened method fails."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest
import torch
from _report_fakes import fake_store
from gabril_bench_methods.bc.model import BC

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.params import MethodParams
from gabril_bench.registry import MethodSpec
from gabril_bench.report.regression import Tolerance, compare, load_baseline, per_seed_frame

TASK = "Alien-normal-v0"


def _seeds(store):
    return per_seed_frame(store.collect())


def test_same_results_pass_a_drop_fails_and_spread_gives_room(tmp_path):
    base = fake_store(tmp_path / "base", {(TASK, "bc"): [[100], [110], [90]]})
    same = fake_store(tmp_path / "same", {(TASK, "bc"): [[100], [110], [90]]})
    assert compare(_seeds(same), _seeds(base)).ok
    low = fake_store(tmp_path / "low", {(TASK, "bc"): [[60], [70], [50]]})
    result = compare(_seeds(low), _seeds(base))
    assert not result.ok and result.failed[0].status == "FAIL" and result.failed[0].delta == pytest.approx(-40)
    # a 15-point drop: outside rel=0.1 (10 points) with exact seeds, but inside 2 x SE when seeds are noisy
    small = fake_store(tmp_path / "small", {(TASK, "bc"): [[85], [95], [75]]})
    assert not compare(_seeds(small), _seeds(base), Tolerance(rel_tol=0.1, k=0)).ok
    noisy_base = fake_store(tmp_path / "nb", {(TASK, "bc"): [[40], [160], [100]]})
    noisy_new = fake_store(tmp_path / "nn", {(TASK, "bc"): [[25], [145], [85]]})
    r = compare(_seeds(noisy_new), _seeds(noisy_base), Tolerance(rel_tol=0.1, k=2))
    assert r.ok and r.rows[0].allowed > 15
    # improvements never fail
    high = fake_store(tmp_path / "high", {(TASK, "bc"): [[200], [210], [190]]})
    assert compare(_seeds(high), _seeds(base)).ok


def test_missing_and_new_settings_and_abc(tmp_path):
    base = fake_store(tmp_path / "base", {(TASK, "bc"): [[100], [100]], (TASK, "gabril"): [[150], [150]]})
    new = fake_store(tmp_path / "new", {(TASK, "bc"): [[100], [100]], (TASK, "gabril"): [[110], [110]],
                                        ("Breakout-normal-v0", "bc"): [[3], [4]]})
    r = compare(_seeds(new), _seeds(base), Tolerance(rel_tol=0.5), metric="both")
    by = {(row.task, row.label, row.metric): row for row in r.rows}
    assert by[(TASK, "gabril", "score")].status == "ok"  # within 50% of 150
    assert by[(TASK, "gabril", "abc")].status == "FAIL"  # ABC 50% -> 10%, more than 25 points down
    assert by[("Breakout-normal-v0", "bc", "setting")].status == "new"  # once per setting, not per signal
    only_bc = fake_store(tmp_path / "only", {(TASK, "bc"): [[100], [100]]})
    r = compare(_seeds(only_bc), _seeds(base))
    assert [row.status for row in r.failed] == ["missing"]
    assert compare(_seeds(only_bc), _seeds(base), allow_missing=True).ok
    assert compare(_seeds(only_bc), _seeds(base), methods=["bc"]).ok


@pytest.mark.parametrize("suffix", [".json", ".csv"])
def test_cli_write_baseline_then_check(tmp_path, capsys, suffix):
    base = fake_store(tmp_path / "base", {(TASK, "bc"): [[100], [110]], (TASK, "gabril"): [[120], [125]]})
    baseline = tmp_path / f"baseline{suffix}"
    assert main(["check", "--write-baseline", str(baseline), "--store", str(base.root)]) == 0
    assert len(load_baseline(baseline)) == 4 and len(load_baseline(base.root)) == 4
    assert main(["check", "--against", str(baseline), "--store", str(base.root)]) == 0
    assert "result: passed" in capsys.readouterr().out
    weak = fake_store(tmp_path / "weak", {(TASK, "bc"): [[100], [110]], (TASK, "gabril"): [[0], [0]]})
    assert main(["check", "--against", str(baseline), "--store", str(weak.root), "--tolerance", "abs=5,rel=0,k=2"]) == 1
    out = capsys.readouterr().out
    first = out.splitlines()[2]
    assert first.startswith("FAIL") and "gabril" in first and "result: FAILED (1 of 2" in out
    assert "score max(5, 0 x |baseline|)" in out and "failed: score)" in out  # says which signal failed


def test_cli_check_errors_are_readable(tmp_path, capsys):
    empty = tmp_path / "empty"
    base = fake_store(tmp_path / "base", {(TASK, "bc"): [[1]]})
    assert main(["check", "--against", str(tmp_path / "nope.json"), "--store", str(base.root)]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["check", "--against", str(base.root), "--store", str(empty)]) == 2
    assert "no finished cells" in capsys.readouterr().err
    assert main(["check", "--against", str(base.root), "--store", str(base.root), "--tolerance", "x=1"]) == 2
    (tmp_path / "bad.json").write_text(json.dumps({"rows": []}))
    assert main(["check", "--against", str(tmp_path / "bad.json"), "--store", str(base.root)]) == 2


# ----------------------------------------------------------------------------- real runs, a weakened plugin
class SampleBC(BC):
    """A plugin method: BC that samples its action (so it plays like a random agent at the smoke budget)."""

    def act(self, obs):
        return torch.distributions.Categorical(logits=self.forward(obs)).sample()


class NoopBC(SampleBC):
    """The same plugin after a "regression": it always returns NOOP."""

    def act(self, obs):
        return torch.zeros(obs.shape[0], dtype=torch.long, device=obs.device)


@dataclass(frozen=True)
class _Params(MethodParams):
    pass


def _register(cls_name: str) -> None:
    registry.reset_all()
    registry.methods.register(MethodSpec(name="sample-bc", version="1.0", summary="test plugin",
                                         factory=f"{__name__}:{cls_name}", params=_Params,
                                         distribution="test-plugin"))


def test_a_weakened_method_fails_the_baseline_of_a_normal_run(tmp_path, capsys):
    """Alien at the smoke budget: the sampling method scores (random play gets points), NOOP scores 0."""
    from gabril_bench.testing.datasets import write_random_play_dataset

    data = tmp_path / "data"
    write_random_play_dataset(data, "Alien", episodes=2, max_steps=40, seed=1)

    def run(store):
        return main(["run", "--tasks", TASK, "--methods", "sample-bc", "--seeds", "0", "--budget", "smoke",
                     "--eval-max-steps", "60", "--store", str(store), "--data-root", str(data), "--quiet",
                     "--no-report"])

    try:
        _register("SampleBC")
        assert run(tmp_path / "base") == 0
        assert main(["check", "--write-baseline", str(tmp_path / "baseline.json"),
                     "--store", str(tmp_path / "base")]) == 0
        assert load_baseline(tmp_path / "baseline.json")["score"].mean() > 0, "the normal run scored nothing"
        assert run(tmp_path / "again") == 0  # a normal rerun meets its baseline
        assert main(["check", "--against", str(tmp_path / "baseline.json"), "--store", str(tmp_path / "again")]) == 0
        _register("NoopBC")
        assert run(tmp_path / "weak") == 0
        capsys.readouterr()
        assert main(["check", "--against", str(tmp_path / "baseline.json"), "--store", str(tmp_path / "weak")]) == 1
        assert "FAIL" in capsys.readouterr().out
    finally:
        registry.reset_all()
