"""Evaluator command line, environment and launch_route, with a fake evaluator instead of CARLA."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from gabril_bench_tasks.carla import launcher as carla_launcher
from gabril_bench_tasks.carla.config import CarlaConfig
from gabril_bench_tasks.carla.launcher import (
    AGENT_FILE,
    build_command,
    build_env,
    launch_route,
    write_agent_config,
)

from gabril_bench.errors import ConfigError, UnavailableError

FAKE_EVALUATOR = textwrap.dedent('''
    """Stand-in for leaderboard_evaluator.py: same arguments, the agent driven on synthetic frames."""
    import argparse, importlib, json, os, sys
    import numpy as np
    from srunner.scenariomanager.carla_data_provider import CarlaDataProvider


    class LeaderboardEvaluator:
        def _load_and_wait_for_world(self, args, town):
            self.town = town


    def main():
        p = argparse.ArgumentParser()
        p.add_argument("--host", default="localhost")
        p.add_argument("--port", default=2000, type=int)
        p.add_argument("--traffic-manager-port", default=8000, type=int)
        p.add_argument("--traffic-manager-seed", default=0, type=int)
        p.add_argument("--debug", type=int, default=0)
        p.add_argument("--record", type=str, default="")
        p.add_argument("--timeout", default=300.0, type=float)
        p.add_argument("--routes", required=True)
        p.add_argument("--routes-subset", default="", type=str)
        p.add_argument("--repetitions", type=int, default=1)
        p.add_argument("-a", "--agent", type=str, required=True)
        p.add_argument("--agent-config", type=str, default="")
        p.add_argument("--track", type=str, default="SENSORS")
        p.add_argument("--resume", type=bool, default=False)
        p.add_argument("--checkpoint", type=str, default="./simulation_results.json")
        p.add_argument("--debug-checkpoint", type=str, default="./live_results.txt")
        p.add_argument("--gpu-rank", type=int, default=0)
        args = p.parse_args()
        ev = LeaderboardEvaluator()
        ev._load_and_wait_for_world(args, "Town12")
        draw = int(CarlaDataProvider._rng.randint(1 << 30))
        sys.path.insert(0, os.path.dirname(args.agent))
        module = importlib.import_module(os.path.basename(args.agent).split(".")[0])
        agent = getattr(module, module.get_entry_point())(args.host, args.port, args.debug)
        agent.setup(args.agent_config)
        sensors = agent.sensors()
        frame = np.zeros((1080, 1920, 4), np.uint8)
        controls = [agent.run_step({"rgb_front": (i, frame)}, 0.05 * i).throttle for i in range(12)]
        agent.destroy()
        rc = 42.0
        record = {
            "index": 0, "route_id": f"RouteScenario_{args.routes_subset}_rep0", "status": "Failed - Agent crashed",
            "num_infractions": 1,
            "infractions": {"collisions_vehicle": ["Agent collided against object with type=vehicle.a and id=1"],
                            "red_light": [], "route_timeout": []},
            "scores": {"score_route": rc, "score_penalty": 0.6, "score_composed": round(rc * 0.6, 6)},
            "meta": {"route_length": 812.5, "duration_game": 0.6, "duration_system": 3.0},
        }
        with open(args.checkpoint, "w") as f:
            json.dump({"_checkpoint": {"global_record": {}, "progress": [1, 1], "records": [record]},
                       "entry_status": "Started", "eligible": False, "sensors": ["carla_camera"],
                       "values": [], "labels": []}, f)
        with open(os.path.join(os.path.dirname(args.checkpoint), "fake_eval.json"), "w") as f:
            json.dump({"argv": sys.argv[1:], "resume": args.resume, "draw": draw, "sensors": sensors,
                       "controls": controls, "cwd": os.getcwd(), "tm_seed": args.traffic_manager_seed,
                       "carla_root": os.environ.get("CARLA_ROOT")}, f)
        return 0


    if __name__ == "__main__":
        sys.exit(main())
''')


def make_tree(tmp_path):
    carla = tmp_path / "carla"
    (carla / "PythonAPI" / "carla" / "dist").mkdir(parents=True)
    (carla / "PythonAPI" / "carla" / "dist" / "carla-0.9.15-py3.7-linux-x86_64.egg").write_text("")
    (carla / "CarlaUE4.sh").write_text("")
    b2d = tmp_path / "Bench2Drive"
    pkg = b2d / "leaderboard" / "leaderboard"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "leaderboard_evaluator.py").write_text(FAKE_EVALUATOR)
    (b2d / "leaderboard" / "data").mkdir()
    (b2d / "leaderboard" / "data" / "bench2drive220.xml").write_text("<routes/>")
    sr = b2d / "scenario_runner" / "srunner" / "scenariomanager"
    sr.mkdir(parents=True)
    (sr.parent / "__init__.py").write_text("")
    (sr / "__init__.py").write_text("")
    (sr / "carla_data_provider.py").write_text(
        "from numpy import random\n\nclass CarlaDataProvider:\n    _rng = random.RandomState(2000)\n")
    (b2d / "scenario_runner" / "fake_policy.py").write_text(
        "import numpy as np\n\ndef load(path, **options):\n"
        "    return lambda obs: np.array([[0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])\n")
    return carla, b2d


def config(tmp_path, **kw):
    carla, b2d = make_tree(tmp_path)
    return CarlaConfig(carla_root=carla, bench2drive_root=b2d, **kw)


def test_command_line_plain(tmp_path):
    cfg = config(tmp_path, evaluator="leaderboard2", seed_data_provider=False, python="python3", port=2010,
                 traffic_manager_port=8010, timeout=120)
    lb = cfg.bench2drive_root / "leaderboard"
    cmd = build_command(cfg, route_id="24759", seed=400, agent_config="/o/agent_config.yaml",
                        results_json="/o/results.json", live_results="/o/live_results.txt")
    assert cmd == [
        "python3", str(lb / "leaderboard" / "leaderboard_evaluator.py"),
        f"--routes={lb / 'data' / 'bench2drive220.xml'}",
        "--routes-subset=24759", "--repetitions=1", "--track=SENSORS",
        "--checkpoint=/o/results.json", "--debug-checkpoint=/o/live_results.txt",
        f"--agent={AGENT_FILE}", "--agent-config=/o/agent_config.yaml",
        "--host=localhost", "--port=2010", "--traffic-manager-port=8010", "--traffic-manager-seed=400",
        "--debug=0", "--record=", "--timeout=120",
    ]
    assert not any(a.startswith("--resume") for a in cmd)  # type=bool: "False" would mean True
    assert AGENT_FILE.name == "agent.py" and AGENT_FILE.is_file()


def test_command_line_bench2drive_and_seeding_wrapper(tmp_path):
    cfg = config(tmp_path, python="py")
    assert cfg.evaluator_kind == "bench2drive"
    cmd = build_command(cfg, route_id=3100, seed=401, agent_config="a.yaml", results_json="r.json")
    script = cfg.bench2drive_root / "leaderboard" / "leaderboard" / "leaderboard_evaluator.py"
    assert cmd[:6] == ["py", "-m", "gabril_bench_tasks.carla.launcher", f"--evaluator={script}",
                       "--data-provider-seed=401", "--"]
    assert "--routes-subset=3100" in cmd and "--traffic-manager-seed=401" in cmd
    assert cmd[-1] == "--gpu-rank=0"
    assert not any(a.startswith("--debug-checkpoint") for a in cmd)


def test_environment(tmp_path):
    cfg = config(tmp_path)
    env = build_env(cfg, {"PYTHONPATH": "/old/a" + os.pathsep + "/old/b", "HOME": "/h"})
    api = cfg.carla_root / "PythonAPI" / "carla"
    assert env["PYTHONPATH"].split(os.pathsep) == [
        str(api), str(api / "dist" / "carla-0.9.15-py3.7-linux-x86_64.egg"),
        str(cfg.bench2drive_root / "scenario_runner"), str(cfg.bench2drive_root / "leaderboard"),
        "/old/a", "/old/b",
    ]
    assert env["CARLA_ROOT"] == str(cfg.carla_root)
    assert env["LEADERBOARD_ROOT"] == str(cfg.bench2drive_root / "leaderboard")
    assert env["SCENARIO_RUNNER_ROOT"] == str(cfg.bench2drive_root / "scenario_runner")
    assert env["HOME"] == "/h"


def test_agent_config_validated(tmp_path):
    path = write_agent_config(tmp_path / "a.yaml", "ckpt.pt", brake_mode="continuous")
    assert "brake_mode: continuous" in path.read_text()
    with pytest.raises(ConfigError):
        write_agent_config(tmp_path / "b.yaml", "ckpt.pt", brake_mod="continuous")


@pytest.mark.parametrize("seed_data_provider", [True, False])
def test_launch_route_end_to_end_with_fake_evaluator(tmp_path, seed_data_provider):
    cfg = config(tmp_path, seed_data_provider=seed_data_provider)
    out = tmp_path / "out"
    run = launch_route(cfg, "3100", 400, tmp_path / "policy.pt", out, check_server=False,
                       agent_options={"loader": "fake_policy:load"}, timeout_s=120)
    fake = json.loads((out / "fake_eval.json").read_text())
    assert fake["resume"] is False and fake["tm_seed"] == 400
    assert fake["cwd"] == str(cfg.bench2drive_root)
    assert fake["carla_root"] == str(cfg.carla_root)
    expected_seed = 400 if seed_data_provider else 2000  # only the wrapper reseeds CarlaDataProvider
    assert fake["draw"] == int(np.random.RandomState(expected_seed).randint(1 << 30))
    assert fake["sensors"][0]["id"] == "rgb_front" and fake["sensors"][0]["fov"] == 60
    # official step counting (two per tick): 5 warm-up ticks, then the policy
    assert fake["controls"] == [0.0] * 5 + [pytest.approx(0.7)] * 7
    assert "step_counting: official_double" in (out / "agent_config.yaml").read_text()
    assert run.route_id == "3100" and run.seed == 400
    assert run.status == "Failed - Agent crashed" and run.agent_crashed
    assert run.route_completion == 42.0 and run.driving_score == pytest.approx(25.2)
    assert run.score_check == "ok"
    assert run.route_length_m == 812.5
    assert run.extra["returncode"] == 0
    assert run.extra["agent"]["ticks"] == 12 and run.extra["agent"]["warmup_ticks"] == 5
    assert run.extra["agent"]["step_counting"] == "official_double"
    assert (out / "evaluator.log").is_file() and (out / "agent_config.yaml").is_file()


def test_launch_route_single_step_counting_option(tmp_path):
    cfg = config(tmp_path)
    out = tmp_path / "out"
    launch_route(cfg, "3100", 400, tmp_path / "policy.pt", out, check_server=False,
                 agent_options={"loader": "fake_policy:load", "step_counting": "single"}, timeout_s=120)
    fake = json.loads((out / "fake_eval.json").read_text())
    assert fake["controls"] == [0.0] * 9 + [pytest.approx(0.7)] * 3  # one step per tick: 9 warm-up ticks
    assert "step_counting: single" in (out / "agent_config.yaml").read_text()


def test_launch_route_with_fake_runner(tmp_path):
    cfg = config(tmp_path)
    seen = {}

    def runner(cmd, **kwargs):
        seen["cmd"], seen["kwargs"] = cmd, kwargs
        results = Path(next(a for a in cmd if a.startswith("--checkpoint=")).split("=", 1)[1])
        results.write_text(json.dumps({"_checkpoint": {"records": [{
            "route_id": "RouteScenario_24759_rep0", "index": 0, "status": "Perfect",
            "infractions": {}, "scores": {"score_route": 100.0, "score_penalty": 1.0, "score_composed": 100.0},
            "meta": {"route_length": 300.0, "duration_game": 20.0, "duration_system": 60.0}}]}}))
        return subprocess.CompletedProcess(cmd, 0)

    run = launch_route(cfg, "24759", 402, "ckpt.pt", tmp_path / "o", runner=runner, check_server=False)
    assert run.driving_score == 100.0 and run.seed == 402 and run.score_check == "ok"
    assert "agent" not in run.extra  # the fake runner wrote no agent log
    assert run.extra["command"] == seen["cmd"] and run.extra["returncode"] == 0
    assert seen["kwargs"]["cwd"] == str(cfg.bench2drive_root) and seen["kwargs"]["check"] is False
    assert "PYTHONPATH" in seen["kwargs"]["env"]


def test_launch_route_failures(tmp_path, monkeypatch):
    cfg = config(tmp_path)

    def silent(cmd, **kwargs):
        kwargs["stdout"].write("could not connect to the CARLA server\n")
        return subprocess.CompletedProcess(cmd, 255)

    with pytest.raises(UnavailableError, match="exit code 255") as err:
        launch_route(cfg, "24759", 400, "ckpt.pt", tmp_path / "o1", runner=silent, check_server=False)
    assert "could not connect" in str(err.value)

    def hangs(cmd, **kwargs):
        raise subprocess.TimeoutExpired(cmd, kwargs["timeout"])

    with pytest.raises(UnavailableError, match="exit code None"):
        launch_route(cfg, "24759", 400, "ckpt.pt", tmp_path / "o2", runner=hangs, check_server=False, timeout_s=1)

    def wrong_route(cmd, **kwargs):
        results = Path(next(a for a in cmd if a.startswith("--checkpoint=")).split("=", 1)[1])
        results.write_text(json.dumps({"_checkpoint": {"records": [{"route_id": "RouteScenario_1_rep0"}]}}))
        return subprocess.CompletedProcess(cmd, 0)

    with pytest.raises(UnavailableError, match="no record for route 24759"):
        launch_route(cfg, "24759", 400, "ckpt.pt", tmp_path / "o3", runner=wrong_route, check_server=False)

    for var in ("GABRIL_BENCH_CARLA_ROOT", "GABRIL_BENCH_CARLA_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(UnavailableError, match="not configured"):
        launch_route(CarlaConfig(), "24759", 400, "ckpt.pt", tmp_path / "o4", runner=silent)


def test_wrapper_refuses_unpatchable_evaluator():
    class Module:
        pass

    with pytest.raises(RuntimeError, match="seed_data_provider"):
        carla_launcher.seed_data_provider_patch(Module(), 1)


def test_wrapper_main_parses_arguments(monkeypatch):
    calls = {}

    class Evaluator:
        def _load_and_wait_for_world(self, args, town):
            return town

    class Module:
        LeaderboardEvaluator = Evaluator

        @staticmethod
        def main():
            calls["argv"] = list(sys.argv)
            return 0

    monkeypatch.setattr("importlib.import_module", lambda name: Module)
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    assert carla_launcher.main(["--evaluator=/x/leaderboard_evaluator.py", "--data-provider-seed=5", "--",
                                "--routes=r.xml", "--routes-subset=1"]) == 0
    assert calls["argv"] == ["/x/leaderboard_evaluator.py", "--routes=r.xml", "--routes-subset=1"]
    assert Evaluator._load_and_wait_for_world is not None
