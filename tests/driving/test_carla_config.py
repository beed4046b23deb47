"""CARLA configuration and the carla-server requirement check (no CARLA needed)."""

import socket
import subprocess
import sys

import pytest
from gabril_bench_tasks.carla import config as carla_config
from gabril_bench_tasks.carla.config import (
    CONFIG_FILE_ENV,
    ENV_VARS,
    CarlaConfig,
    check_carla_server,
    load_carla_config,
)

from gabril_bench.errors import ConfigError


@pytest.fixture
def clean_env(monkeypatch):
    for var in [*ENV_VARS.values(), CONFIG_FILE_ENV]:
        monkeypatch.delenv(var, raising=False)
    return monkeypatch


def make_tree(tmp_path, *, carla_sh=True):
    """A fake CARLA install and Bench2Drive checkout with the files the check looks for."""
    carla = tmp_path / "carla"
    carla.mkdir()
    if carla_sh:
        (carla / "CarlaUE4.sh").write_text("#!/bin/sh\n")
    b2d = tmp_path / "Bench2Drive"
    (b2d / "leaderboard" / "leaderboard").mkdir(parents=True)
    (b2d / "leaderboard" / "leaderboard" / "leaderboard_evaluator.py").write_text("")
    (b2d / "leaderboard" / "data").mkdir()
    (b2d / "leaderboard" / "data" / "bench2drive220.xml").write_text("<routes/>")
    (b2d / "scenario_runner").mkdir()
    return carla, b2d


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unconfigured_message(clean_env):
    ok, reason = check_carla_server()
    assert not ok
    assert reason.startswith("CARLA server not configured: set GABRIL_BENCH_CARLA_ROOT")
    assert "docs/driving.md" in reason


def test_requirement_registered(clean_env):
    from gabril_bench.requirements import check_requirements

    ok, reason = check_requirements(["carla-server"])
    assert not ok and "GABRIL_BENCH_CARLA_ROOT" in reason


def test_missing_carla_root_names_path_and_source(clean_env, tmp_path):
    clean_env.setenv("GABRIL_BENCH_CARLA_ROOT", str(tmp_path / "nope"))
    ok, reason = check_carla_server()
    assert not ok
    assert "CARLA root does not exist" in reason and str(tmp_path / "nope") in reason
    assert "GABRIL_BENCH_CARLA_ROOT" in reason


def test_missing_leaderboard(clean_env, tmp_path):
    carla, b2d = make_tree(tmp_path)
    clean_env.setenv("GABRIL_BENCH_CARLA_ROOT", str(carla))
    ok, reason = check_carla_server()
    assert not ok and "GABRIL_BENCH_BENCH2DRIVE_ROOT" in reason
    clean_env.setenv("GABRIL_BENCH_BENCH2DRIVE_ROOT", str(tmp_path / "missing_b2d"))
    ok, reason = check_carla_server()
    assert not ok and "Bench2Drive root does not exist" in reason
    (b2d / "leaderboard" / "leaderboard" / "leaderboard_evaluator.py").unlink()
    clean_env.setenv("GABRIL_BENCH_BENCH2DRIVE_ROOT", str(b2d))
    ok, reason = check_carla_server()
    assert not ok and "leaderboard_evaluator.py" in reason


def test_missing_routes_xml(clean_env, tmp_path):
    carla, b2d = make_tree(tmp_path)
    (b2d / "leaderboard" / "data" / "bench2drive220.xml").unlink()
    clean_env.setenv("GABRIL_BENCH_CARLA_ROOT", str(carla))
    clean_env.setenv("GABRIL_BENCH_BENCH2DRIVE_ROOT", str(b2d))
    ok, reason = check_carla_server()
    assert not ok and "bench2drive220.xml" in reason


def test_closed_port(clean_env, tmp_path):
    carla, b2d = make_tree(tmp_path)
    port = free_port()
    clean_env.setenv("GABRIL_BENCH_CARLA_ROOT", str(carla))
    clean_env.setenv("GABRIL_BENCH_BENCH2DRIVE_ROOT", str(b2d))
    clean_env.setenv("GABRIL_BENCH_CARLA_EVALUATOR", "leaderboard2")  # connects to a running server
    clean_env.setenv("GABRIL_BENCH_CARLA_HOST", "127.0.0.1")
    clean_env.setenv("GABRIL_BENCH_CARLA_PORT", str(port))
    ok, reason = check_carla_server()
    assert not ok
    assert f"no CARLA server at 127.0.0.1:{port}" in reason and "CarlaUE4.sh" in reason


def test_open_port(clean_env, tmp_path):
    carla, b2d = make_tree(tmp_path)
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        port = listener.getsockname()[1]
        clean_env.setenv("GABRIL_BENCH_CARLA_ROOT", str(carla))
        clean_env.setenv("GABRIL_BENCH_LEADERBOARD_ROOT", str(b2d / "leaderboard"))
        clean_env.setenv("GABRIL_BENCH_SCENARIO_RUNNER_ROOT", str(b2d / "scenario_runner"))
        clean_env.setenv("GABRIL_BENCH_CARLA_HOST", "127.0.0.1")
        clean_env.setenv("GABRIL_BENCH_CARLA_PORT", str(port))
        cfg = load_carla_config()
        assert cfg.evaluator_kind == "leaderboard2"
        assert check_carla_server(cfg) == (True, "")


def test_bench2drive_evaluator_starts_its_own_server(clean_env, tmp_path):
    carla, b2d = make_tree(tmp_path)
    clean_env.setenv("GABRIL_BENCH_CARLA_ROOT", str(carla))
    clean_env.setenv("GABRIL_BENCH_BENCH2DRIVE_ROOT", str(b2d))
    clean_env.setenv("GABRIL_BENCH_CARLA_PORT", str(free_port()))  # nothing listens: not needed
    cfg = load_carla_config()
    assert cfg.evaluator_kind == "bench2drive"
    assert cfg.evaluator_cwd == b2d
    assert check_carla_server(cfg) == (True, "")
    (carla / "CarlaUE4.sh").unlink()
    ok, reason = check_carla_server(cfg)
    assert not ok and "CarlaUE4.sh" in reason


def test_yaml_file_and_env_override(clean_env, tmp_path):
    carla, b2d = make_tree(tmp_path)
    conf = tmp_path / "carla.yaml"
    conf.write_text(f"carla_root: {carla}\nbench2drive_root: {b2d}\nport: 3000\ntraffic_manager_port: 3100\n"
                    "timeout: 120\nseed_data_provider: false\n")
    clean_env.setenv(CONFIG_FILE_ENV, str(conf))
    cfg = load_carla_config()
    assert cfg.carla_root == carla and cfg.port == 3000 and cfg.traffic_manager_port == 3100
    assert cfg.timeout == 120.0 and cfg.seed_data_provider is False
    assert cfg.source_of("port") == str(conf)
    assert cfg.resolved_leaderboard_root == b2d / "leaderboard"
    assert cfg.resolved_scenario_runner_root == b2d / "scenario_runner"
    assert cfg.resolved_routes_xml == b2d / "leaderboard" / "data" / "bench2drive220.xml"
    clean_env.setenv("GABRIL_BENCH_CARLA_PORT", "4000")
    cfg = load_carla_config()
    assert cfg.port == 4000 and cfg.source_of("port") == "GABRIL_BENCH_CARLA_PORT"
    assert cfg.source_of("host") == "default"


def test_bad_values(clean_env, tmp_path):
    with pytest.raises(ConfigError, match="GABRIL_BENCH_CARLA_PORT"):
        load_carla_config(env={"GABRIL_BENCH_CARLA_PORT": "two thousand"})
    with pytest.raises(ConfigError, match="port number"):
        load_carla_config(env={"GABRIL_BENCH_CARLA_PORT": "70000"})
    with pytest.raises(ConfigError, match="evaluator"):
        load_carla_config(env={"GABRIL_BENCH_CARLA_EVALUATOR": "scenario_runner"})
    conf = tmp_path / "bad.yaml"
    conf.write_text("carla_rot: /x\n")
    with pytest.raises(ConfigError, match="carla_rot"):
        load_carla_config(env={}, path=conf)
    clean_env.setenv("GABRIL_BENCH_CARLA_PORT", "nope")
    ok, reason = check_carla_server()
    assert not ok and "GABRIL_BENCH_CARLA_PORT" in reason


def test_defaults():
    cfg = CarlaConfig()
    assert (cfg.host, cfg.port, cfg.traffic_manager_port) == ("localhost", 2000, 8000)
    assert not cfg.configured and cfg.evaluator_script is None


def test_port_open_helper():
    ok, why = carla_config.port_open("127.0.0.1", free_port(), 1.0)
    assert not ok and why


def test_light_imports():
    code = (
        "import sys\n"
        "import gabril_bench_tasks.carla, gabril_bench_tasks.driving_common, gabril_bench_tasks.carla.config\n"
        "import gabril_bench_tasks.carla.agent\n"
        "import gabril_bench_tasks.carla.leaderboard_results, gabril_bench_tasks.carla.launcher\n"
        "from gabril_bench_tasks.carla.config import check_carla_server\n"
        "check_carla_server()\n"
        "bad = [m for m in ('torch', 'cv2', 'carla', 'gymnasium', 'leaderboard', 'srunner') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
