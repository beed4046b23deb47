"""The paper's driving protocol as the default: one training per method and seed, seen + unseen route runs.

Also the per-task rules of issue 13 (held gaze, step counting, scoring) as task options, and the report's
scoring line. No CARLA server: the launcher is replaced by a fake at its boundary.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from gabril_bench_tasks.driving_common.routes import SEEN_ROUTES, UNSEEN_ROUTES
from gabril_bench_tasks.driving_common.score import RouteRun

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.errors import ConfigError
from gabril_bench.registry import TaskSpec
from gabril_bench.report.driving import render_driving_report
from gabril_bench.runner.cell import episode_row
from gabril_bench.task import DataRequest, EpisodeResult


@pytest.fixture(autouse=True)
def _no_carla(monkeypatch):
    for var in ("GABRIL_BENCH_CARLA_ROOT", "GABRIL_BENCH_BENCH2DRIVE_ROOT", "GABRIL_BENCH_LEADERBOARD_ROOT",
                "GABRIL_BENCH_CARLA_CONFIG"):
        monkeypatch.delenv(var, raising=False)


def fake_launcher(monkeypatch):
    calls = []

    def launch(config, route_id, seed, checkpoint, out_dir, **kw):
        calls.append({"route": route_id, "seed": seed, "out": out_dir.name, **kw})
        return RouteRun(route_id=route_id, seed=seed, route_completion=100.0,
                        infractions={"min_speed_infractions": [50.0]}, route_length_m=500.0, duration_game_s=10.0,
                        min_speed_penalty=kw.get("scoring", "official") == "official")

    monkeypatch.setattr("gabril_bench_tasks.carla.launcher.launch_route", launch)
    return calls


def policy_with_checkpoint(tmp_path):
    def policy(obs):
        return obs

    policy.checkpoint_path = str(tmp_path / "policy.pt")
    return policy


def test_carla_default_suite_is_the_paper_protocol():
    suite = registry.suites.get("driving-carla")
    assert suite.tasks == ("carla-mixed-v0",) and suite.budget == "paper"
    spec = registry.tasks.get("carla-mixed-v0")
    assert spec.requires == ("carla-server",) and spec.options["split"] == "seen+unseen"
    # the per-route tasks stay, as an option
    assert len(registry.suites.get("driving-seen-carla").tasks) == 10
    assert len(registry.suites.get("driving-unseen-carla").tasks) == 10


def test_carla_protocol_grid_trains_once_per_method_and_seed(tmp_path, capsys):
    store = str(tmp_path / "s")
    assert main(["run", "--tasks", "driving-carla", "--methods", "bc,gabril", "--seeds", "0-1", "--budget", "smoke",
                 "--store", store, "--dry-run"]) == 0
    assert "total: 4 skip-unavailable" in capsys.readouterr().out  # 2 methods x 2 seeds, not x 20 routes


def test_carla_protocol_evaluates_seen_then_unseen_runs(monkeypatch, tmp_path):
    calls = fake_launcher(monkeypatch)
    task = registry.tasks.get("carla-mixed-v0").load()
    results = task.evaluate(policy_with_checkpoint(tmp_path), episodes=24, seed=3)  # 12 per split
    seen, unseen = [r.route_id for r in SEEN_ROUTES], [r.route_id for r in UNSEEN_ROUTES]
    assert [c["route"] for c in calls] == seen + seen[:2] + unseen + unseen[:2]
    assert [c["seed"] for c in calls] == ([403] * 10 + [404] * 2) * 2  # 400 + seed + e // 10
    assert [r.extra["split"] for r in results] == ["seen"] * 12 + ["unseen"] * 12
    assert [r.episode for r in results] == list(range(24))
    assert calls[0]["out"] == "seen_run_0" and calls[12]["out"] == "unseen_run_12"
    # the official rules by default, handed to the launcher
    assert all(c["agent_options"] == {"step_counting": "official_double"} and c["scoring"] == "official"
               for c in calls)
    assert results[0].score == pytest.approx(85.0) and results[0].extra["scoring"] == "official"


def test_carla_protocol_caps_at_the_papers_40_runs_per_split(monkeypatch, tmp_path):
    from gabril_bench.runner.grid import expand_grid

    # the paper budget's 100 evaluation episodes -> 40 seen + 40 unseen route runs per cell
    (cell,) = expand_grid("carla-mixed-v0", "bc", "0", "paper", with_data_identity=False)
    assert cell.eval["episodes"] == 80
    (small,) = expand_grid("carla-mixed-v0", "bc", "0", "smoke", with_data_identity=False)
    assert small.eval["episodes"] == 2 * 2  # smoke: 2 per split
    calls = fake_launcher(monkeypatch)
    task = registry.tasks.get("carla-mixed-v0").load()
    results = task.evaluate(policy_with_checkpoint(tmp_path), episodes=cell.eval["episodes"], seed=0)
    assert len(results) == 80 and sum(r.extra["split"] == "unseen" for r in results) == 40
    assert sorted({c["seed"] for c in calls}) == [400, 401, 402, 403]  # 4 runs per route, as routes.test_runs


def test_carla_task_options(monkeypatch, tmp_path):
    calls = fake_launcher(monkeypatch)
    base = registry.tasks.get("carla-seen-route3100-v0")
    spec = TaskSpec(name="carla-b2d-test", version="v0", summary="", factory=base.factory, domain="driving",
                    options={**base.options, "scoring": "bench2drive", "step_counting": "single",
                             "held_gaze": "invalid"})
    task = spec.load()
    results = task.evaluate(policy_with_checkpoint(tmp_path), episodes=1, seed=0)
    assert calls[0]["agent_options"] == {"step_counting": "single"} and calls[0]["scoring"] == "bench2drive"
    assert results[0].score == pytest.approx(100.0) and results[0].extra["scoring"] == "bench2drive"
    ident = task.data_identity(DataRequest(data_root=tmp_path))
    assert (ident["held_gaze"], ident["step_counting"], ident["scoring"]) == ("invalid", "single", "bench2drive")
    default = base.load().data_identity(DataRequest(data_root=tmp_path))
    assert (default["held_gaze"], default["step_counting"], default["scoring"]) == (
        "valid", "official_double", "official")
    bad = TaskSpec(name="carla-bad", version="v0", summary="", factory=base.factory, domain="driving",
                   options={**base.options, "scoring": "leaderboard"})
    with pytest.raises(ConfigError, match="scoring"):
        bad.load()


def test_embedded_default_suites_are_the_paper_protocol():
    for name in ("driving", "driving-mixed"):
        assert registry.suites.get(name).tasks == ("driving-mixed-v0",)
    assert registry.tasks.get("driving-mixed-v0").options["split"] == "seen+unseen"


def test_embedded_protocol_task_evaluates_both_splits():
    pytest.importorskip("highway_env")
    task = registry.tasks.get("driving-mixed-v0").load()
    info = task.info()
    assert info.extra["train_routes"] == [101, 102, 103, 104]
    assert info.extra["eval_splits"] == ["seen", "unseen"] and info.extra["scoring"] == "official"
    assert task.data_identity(DataRequest(budget="smoke"))["held_gaze"] == "valid"

    def policy(obs):
        out = np.zeros((len(obs), 7), np.float32)
        out[:, 0] = 0.4
        return out

    res = task.evaluate(policy, episodes=4, seed=0, max_steps=6, progress=False)  # 2 per split
    assert [r.extra["split"] for r in res] == ["seen", "seen", "unseen", "unseen"]
    assert [r.extra["route_id"] for r in res] == ["101", "102", "201", "202"]
    assert [r.eval_seed for r in res] == [400] * 4 and all(r.extra["scoring"] == "official" for r in res)


def test_embedded_protocol_cells_ask_for_the_budgets_runs_on_each_split(tmp_path):
    from gabril_bench.runner.grid import expand_grid
    from gabril_bench.runner.store import STATUS_DONE, ResultStore

    (cell,) = expand_grid("driving-mixed-v0", "bc", "0", "smoke", with_data_identity=False)
    (per_split,) = expand_grid("driving-seen-mixed-v0", "bc", "0", "smoke", with_data_identity=False)
    assert cell.eval["episodes"] == 2 * per_split.eval["episodes"]
    # a done cell holding that many rows is complete (not re-run)
    store = ResultStore(tmp_path / "s")
    store.write_spec(cell.key, {**cell.identity(), "key": cell.key})
    rows = pd.concat([_protocol_rows()] * (cell.eval["episodes"] // 4), ignore_index=True)
    store.write_episodes(cell.key, rows)
    _fake_policy(store, cell.key)
    store.write_status(cell.key, state="done", attempts=1, finished=0.0)
    assert store.state(cell.key) == STATUS_DONE


def test_embedded_bench2drive_scoring_option_drops_min_speed():
    from gabril_bench_tasks.driving.embedded.evaluate import to_episode_results

    def result():
        run = RouteRun(route_id="101", seed=400, route_completion=100.0,
                       infractions={"min_speed_infractions": [50.0]}, route_length_m=100.0)
        return [{"route_run": run, "steps": 10}]

    assert to_episode_results(result())[0].score == pytest.approx(85.0)  # 1 - 0.3 * 0.5
    b2d = to_episode_results(result(), scoring="bench2drive")[0]
    assert b2d.score == pytest.approx(100.0) and b2d.extra["scoring"] == "bench2drive"


def _fake_policy(store, key: str) -> None:
    """A stand-in ``policy.pt`` (a zip, as torch.save writes): a done cell needs its policy (docs: store)."""
    import zipfile

    with zipfile.ZipFile(store.policy_path(key), "w") as zf:
        zf.writestr("fake/data.pkl", b"")


def _protocol_rows():
    spec = {"key": "k", "task": "carla-mixed-v0", "method": "bc", "params_hash": "h", "params": {}, "budget": "smoke",
            "seed": 0}
    tspec = registry.tasks.get("carla-mixed-v0")

    class Demo:
        meta = {"source": "human"}

    rows = []
    for e, (split, score) in enumerate((("seen", 60.0), ("seen", 80.0), ("unseen", 20.0), ("unseen", 40.0))):
        ep = EpisodeResult(episode=e, eval_seed=400, score=score, length=5,
                           extra={"split": split, "route_completion": 100.0, "scoring": "official"})
        rows.append(episode_row(spec, tspec, Demo(), ep))
    return pd.DataFrame(rows)


def test_one_cell_reports_a_table_per_split():
    df = _protocol_rows()
    assert df["variant"].tolist() == ["seen", "seen", "unseen", "unseen"]  # from the run, not the task option
    text = render_driving_report(df)
    assert "Driving, seen routes" in text and "Driving, unseen routes" in text
    seen_part, unseen_part = text.split("## Driving, unseen routes")
    assert "| 70.0" in seen_part and "| 30.0" in unseen_part
    assert text.count("scoring: official runner (Leaderboard 2.0 statistics manager, min-speed penalty applied)") == 2


def test_report_says_bench2drive_scoring_and_unrecorded_rules():
    df = _protocol_rows()
    df.loc[2:, "extra"] = [json.dumps({"split": "unseen", "scoring": "bench2drive"}), "{}"]
    text = render_driving_report(df)
    assert "scoring: Bench2Drive (min-speed penalty dropped); not recorded for 1 route run\n" in text


def test_report_json_gives_a_group_per_split_of_a_protocol_cell(tmp_path):
    from gabril_bench.cli.report import build_report_data
    from gabril_bench.runner.grid import budget_identity
    from gabril_bench.runner.store import ResultStore

    store = ResultStore(tmp_path / "store")
    store.write_spec("k", {"key": "k", "task": "carla-mixed-v0", "method": "bc", "params": {}, "seed": 0,
                           "budget": "smoke", "eval": {"episodes": 4, "max_steps": 5}, "label": "x",
                           "params_hash": "h", "domain": "driving", **budget_identity("smoke", None, "driving")})
    store.write_episodes("k", _protocol_rows())
    _fake_policy(store, "k")
    store.write_status("k", state="done", attempts=1, finished=0.0)
    groups = {g["variant"]: g for g in build_report_data(store)["groups"]}
    assert sorted(groups) == ["seen", "unseen"]
    assert groups["seen"]["score"] == pytest.approx(70.0) and groups["unseen"]["score"] == pytest.approx(30.0)
