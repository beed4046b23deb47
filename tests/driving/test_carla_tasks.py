"""CARLA route tasks: listed with what they need, skipped in grids without a server, evaluate via the launcher."""

import pytest
from gabril_bench_tasks.driving_common.score import RouteRun

from gabril_bench import registry
from gabril_bench.cli.main import main
from gabril_bench.errors import DataNotFoundError
from gabril_bench.task import DataRequest


@pytest.fixture(autouse=True)
def _no_carla(monkeypatch):
    for var in ("GABRIL_BENCH_CARLA_ROOT", "GABRIL_BENCH_BENCH2DRIVE_ROOT", "GABRIL_BENCH_LEADERBOARD_ROOT",
                "GABRIL_BENCH_CARLA_CONFIG"):
        monkeypatch.delenv(var, raising=False)


def test_paper_routes_registered_with_requirement():
    carla = [s for s in registry.tasks.all() if s.options.get("backend") == "carla"]
    assert len(carla) == 21  # 20 per-route tasks and the paper's protocol task (carla-mixed-v0)
    assert {s.options["split"] for s in carla} == {"seen", "unseen", "seen+unseen"}
    assert all(s.requires == ("carla-server",) for s in carla)
    assert len(registry.suites.get("driving-seen-carla").tasks) == 10


def test_list_explains_what_is_missing(capsys):
    assert main(["list", "tasks", "--all"]) == 0
    out = capsys.readouterr().out
    line = next(row for row in out.splitlines() if "carla-seen-route24759-v0" in row)
    assert "unavailable (note 1)" in line
    assert out.count("GABRIL_BENCH_CARLA_ROOT") == 1  # the reason is said once, as note 1
    note = next(row for row in out.splitlines() if row.startswith("note 1: "))
    assert "CARLA server not configured" in note and "GABRIL_BENCH_CARLA_ROOT" in note


def test_grid_skips_carla_cells_without_a_server(tmp_path, capsys):
    store = str(tmp_path / "s")
    assert main(["run", "--tasks", "driving-unseen-carla", "--methods", "bc", "--budget", "smoke",
                 "--store", store, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "total: 10 skip-unavailable" in out and "CARLA server not configured" in out
    assert main(["run", "--tasks", "carla-seen-route3100-v0", "--methods", "bc", "--budget", "smoke",
                 "--store", store, "--no-report"]) == 0
    assert "skip" in capsys.readouterr().out


def test_missing_dataset_says_where_it_looked(tmp_path):
    task = registry.tasks.get("carla-seen-route3100-v0").load()
    with pytest.raises(DataNotFoundError, match="bench2drive220"):
        task.load_demos(DataRequest(data_root=tmp_path))


def test_evaluate_runs_one_launcher_call_per_episode(monkeypatch, tmp_path):
    calls = []

    def fake_launch(config, route_id, seed, checkpoint, out_dir, **kw):
        calls.append((route_id, seed, str(checkpoint)))
        return RouteRun(route_id=route_id, seed=seed, route_completion=80.0,
                        infractions={"collisions_vehicle": 1}, route_length_m=500.0, duration_game_s=10.0)

    monkeypatch.setattr("gabril_bench_tasks.carla.launcher.launch_route", fake_launch)
    task = registry.tasks.get("carla-unseen-route1852-v0").load()

    def policy(obs):
        return obs

    policy.checkpoint_path = str(tmp_path / "policy.pt")
    results = task.evaluate(policy, episodes=3, seed=1)
    assert [c[1] for c in calls] == [401, 402, 403] and all(c[0] == "1852" for c in calls)
    assert [r.score for r in results] == [pytest.approx(48.0)] * 3  # 80 x 0.6
