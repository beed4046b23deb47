"""Run the Leaderboard 2.0 / Bench2Drive evaluator on one route and one seed, and read back the result.

:func:`launch_route` writes the agent's YAML conf, runs::

    python ${LEADERBOARD_ROOT}/leaderboard/leaderboard_evaluator.py --routes=<bench2drive220.xml>
        --routes-subset=<route_id> --repetitions=1 --track=SENSORS --checkpoint=<out>/results.json
        --debug-checkpoint=<out>/live_results.txt --agent=<tasks/carla/agent.py>
        --agent-config=<out>/agent_config.yaml --host=<h> --port=<p> --traffic-manager-port=<tm>
        --traffic-manager-seed=<seed> --debug=0 --record= --timeout=<s> [--gpu-rank=<n>]

with ``CARLA_ROOT``, ``LEADERBOARD_ROOT``, ``SCENARIO_RUNNER_ROOT`` and a ``PYTHONPATH`` holding the
CARLA PythonAPI (and its egg, when there is one), ScenarioRunner and the leaderboard, then parses
``results.json`` into a :class:`~gabril_bench_tasks.driving_common.score.RouteRun`.

``--resume`` is left out on purpose: the evaluators declare it ``type=bool``, so any non-empty value,
"False" included, would turn resuming on. ``--gpu-rank`` exists only in Bench2Drive's evaluator.

With ``CarlaConfig.seed_data_provider`` (the default) the evaluator runs through this module's
``__main__`` wrapper, which also seeds ScenarioRunner's ``CarlaDataProvider`` RNG with the route seed
right after the world is loaded, as the official GABRIL evaluator (``env_manager.py``) does; the stock
evaluators seed only the traffic manager (``--traffic-manager-seed``).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from gabril_bench_tasks.driving_common.score import DEFAULT_SCORING, RouteRun, min_speed_penalty_for

from gabril_bench.errors import DataFormatError, UnavailableError

from .config import CarlaConfig, check_carla_server

AGENT_FILE = Path(__file__).with_name("agent.py")
EVALUATOR_MODULE = "leaderboard.leaderboard_evaluator"
RESULTS_NAME = "results.json"
LIVE_RESULTS_NAME = "live_results.txt"
AGENT_CONFIG_NAME = "agent_config.yaml"
AGENT_LOG_NAME = "agent_log.json"
EVALUATOR_LOG_NAME = "evaluator.log"

Runner = Callable[..., Any]


def _require(config: CarlaConfig) -> tuple[Path, Path, Path]:
    """(leaderboard root, evaluator script, routes xml) or UnavailableError."""
    lb_root = config.resolved_leaderboard_root
    script = config.evaluator_script
    routes = config.resolved_routes_xml
    if lb_root is None or script is None or routes is None:
        raise UnavailableError(
            "no Leaderboard 2.0 evaluator configured: set GABRIL_BENCH_BENCH2DRIVE_ROOT or "
            "GABRIL_BENCH_LEADERBOARD_ROOT (see docs/driving.md)"
        )
    return lb_root, script, routes


def evaluator_arguments(
    config: CarlaConfig,
    *,
    route_id: str | int,
    seed: int,
    agent_config: str | Path,
    results_json: str | Path,
    live_results: str | Path | None = None,
    agent_file: str | Path = AGENT_FILE,
) -> list[str]:
    """The evaluator's command-line arguments (without the interpreter and script)."""
    _, _, routes = _require(config)
    args = [
        f"--routes={routes}",
        f"--routes-subset={route_id}",
        "--repetitions=1",
        "--track=SENSORS",
        f"--checkpoint={results_json}",
    ]
    if live_results is not None:
        args.append(f"--debug-checkpoint={live_results}")
    args += [
        f"--agent={agent_file}",
        f"--agent-config={agent_config}",
        f"--host={config.host}",
        f"--port={config.port}",
        f"--traffic-manager-port={config.traffic_manager_port}",
        f"--traffic-manager-seed={int(seed)}",
        "--debug=0",
        "--record=",
        f"--timeout={config.timeout:g}",
    ]
    if config.evaluator_kind == "bench2drive":
        args.append(f"--gpu-rank={config.gpu_rank}")
    return args


def build_command(
    config: CarlaConfig,
    *,
    route_id: str | int,
    seed: int,
    agent_config: str | Path,
    results_json: str | Path,
    live_results: str | Path | None = None,
    agent_file: str | Path = AGENT_FILE,
) -> list[str]:
    """The full command for one route and seed (see the module docstring)."""
    _, script, _ = _require(config)
    python = config.python or sys.executable
    args = evaluator_arguments(config, route_id=route_id, seed=seed, agent_config=agent_config,
                               results_json=results_json, live_results=live_results, agent_file=agent_file)
    if config.seed_data_provider:
        return [python, "-m", "gabril_bench_tasks.carla.launcher", f"--evaluator={script}",
                f"--data-provider-seed={int(seed)}", "--", *args]
    return [python, str(script), *args]


def carla_pythonpath(config: CarlaConfig) -> list[str]:
    """PYTHONPATH entries: CARLA PythonAPI (+ its py3 egg if present), ScenarioRunner, the leaderboard."""
    entries: list[str] = []
    if config.carla_root is not None:
        api = config.carla_root / "PythonAPI" / "carla"
        entries.append(str(api))
        eggs = sorted(glob.glob(str(api / "dist" / "carla-*py3*.egg")))
        entries.extend(eggs[-1:])
    sr_root = config.resolved_scenario_runner_root
    if sr_root is not None:
        entries.append(str(sr_root))
    lb_root = config.resolved_leaderboard_root
    if lb_root is not None:
        entries.append(str(lb_root))
    return entries


def build_env(config: CarlaConfig, base_env: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for the evaluator: ``base_env`` (default ``os.environ``) plus the CARLA variables."""
    env = dict(os.environ if base_env is None else base_env)
    if config.carla_root is not None:
        env["CARLA_ROOT"] = str(config.carla_root)
    lb_root = config.resolved_leaderboard_root
    if lb_root is not None:
        env["LEADERBOARD_ROOT"] = str(lb_root)
    sr_root = config.resolved_scenario_runner_root
    if sr_root is not None:
        env["SCENARIO_RUNNER_ROOT"] = str(sr_root)
    old = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    new = carla_pythonpath(config)
    env["PYTHONPATH"] = os.pathsep.join(new + [p for p in old if p not in new])
    return env


def write_agent_config(path: str | Path, checkpoint: str | Path, **options: Any) -> Path:
    """Write the agent's YAML conf (``checkpoint`` plus :class:`~.agent.AgentOptions` fields)."""
    import yaml

    from .agent import AgentOptions

    data = {"checkpoint": str(checkpoint), **options}
    AgentOptions.from_mapping(data, source="agent options")  # validate before the simulator starts
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=True))
    return path


def _log_tail(path: Path, n: int = 40) -> str:
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        return "(no log)"
    return "\n".join(lines[-n:])


def launch_route(
    config: CarlaConfig,
    route_id: str | int,
    seed: int,
    checkpoint: str | Path,
    out_dir: str | Path,
    runner: Runner = subprocess.run,
    *,
    agent_options: Mapping[str, Any] | None = None,
    timeout_s: float | None = None,
    check_server: bool = True,
    scoring: str = DEFAULT_SCORING,
) -> RouteRun:
    """Evaluate ``checkpoint`` on one route with one seed; return the parsed :class:`RouteRun`.

    ``out_dir`` receives ``agent_config.yaml``, ``results.json``, ``live_results.txt``,
    ``agent_log.json`` and ``evaluator.log``. The agent conf gets ``step_counting: official_double`` (the
    official agent's two steps per tick) unless ``agent_options`` names another ``step_counting``. The run is
    scored by ``scoring``: ``"official"`` (default; min-speed penalty applied, as the official runner's
    statistics manager) or ``"bench2drive"`` (dropped), whichever rule the evaluator's own file used. ``runner`` is called like :func:`subprocess.run`
    (``runner(cmd, env=..., cwd=..., stdout=..., stderr=..., timeout=..., check=False)``) so tests can
    inject a fake. The run's ``extra`` holds the return code, the command and the agent's tick log.
    Raises :class:`~gabril_bench.errors.UnavailableError` when CARLA is not usable (checked first unless
    ``check_server=False``) or when the evaluator wrote no route record.
    """
    min_speed_penalty_for(scoring)  # an unknown rule fails before the simulator starts
    if check_server:
        ok, reason = check_carla_server(config)
        if not ok:
            raise UnavailableError(reason)
    from .leaderboard_results import parse_results

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results_json = out / RESULTS_NAME
    agent_log = out / AGENT_LOG_NAME
    for stale in (results_json, agent_log):  # never read a previous run's files
        if stale.exists():
            stale.unlink()
    from .agent import DEFAULT_STEP_COUNTING

    # Written explicitly (not left to the agent's default) so every conf records how its steps were counted.
    options = {"agent_log": str(agent_log), "route_id": str(route_id), "seed": int(seed),
               "step_counting": DEFAULT_STEP_COUNTING, **(agent_options or {})}
    agent_config = write_agent_config(out / AGENT_CONFIG_NAME, Path(checkpoint), **options)
    cmd = build_command(config, route_id=route_id, seed=seed, agent_config=agent_config, results_json=results_json,
                        live_results=out / LIVE_RESULTS_NAME)
    env = build_env(config)
    cwd = config.evaluator_cwd
    log_path = out / EVALUATOR_LOG_NAME
    with open(log_path, "w") as log:
        try:
            completed = runner(cmd, env=env, cwd=None if cwd is None else str(cwd), stdout=log,
                               stderr=subprocess.STDOUT, timeout=timeout_s, check=False)
            returncode = getattr(completed, "returncode", None)
        except subprocess.TimeoutExpired:
            returncode = None
            log.write(f"\n[gabril-bench] evaluator killed after {timeout_s} s\n")
    try:
        results = parse_results(results_json, seed=int(seed), scoring=scoring)
    except DataFormatError as exc:
        raise UnavailableError(
            f"the evaluator (exit code {returncode}) left no usable results for route {route_id} seed {seed}: "
            f"{exc}\nlast lines of {log_path}:\n{_log_tail(log_path)}"
        ) from None
    matching = [r for r in results.runs if r.route_id == str(route_id)]
    if not matching:
        raise UnavailableError(
            f"the evaluator (exit code {returncode}) wrote no record for route {route_id} in {results_json} "
            f"(records: {[r.route_id for r in results.runs]}); see {log_path}"
        )
    run = matching[-1]
    run.extra["returncode"] = returncode
    run.extra["command"] = cmd
    run.extra["results_json"] = str(results_json)
    run.extra["entry_status"] = results.entry_status
    if agent_log.is_file():
        try:
            run.extra["agent"] = json.loads(agent_log.read_text())
        except (OSError, json.JSONDecodeError):
            run.extra["agent"] = None
    return run


# ----------------------------------------------------------------------------- evaluator wrapper


def seed_data_provider_patch(evaluator_module: Any, seed: int) -> None:
    """Make ``LeaderboardEvaluator._load_and_wait_for_world`` also seed ``CarlaDataProvider._rng``."""
    cls = getattr(evaluator_module, "LeaderboardEvaluator", None)
    original = getattr(cls, "_load_and_wait_for_world", None)
    if original is None:
        raise RuntimeError(
            "this leaderboard_evaluator has no LeaderboardEvaluator._load_and_wait_for_world to patch; "
            "set seed_data_provider: false in the CARLA config"
        )

    def load_and_seed(self: Any, *args: Any, **kwargs: Any) -> Any:
        result = original(self, *args, **kwargs)
        import numpy as np
        from srunner.scenariomanager.carla_data_provider import CarlaDataProvider

        # The official evaluator reseeds this RNG per route, before the route scenario spawns anything.
        CarlaDataProvider._rng = np.random.RandomState(seed)
        return result

    cls._load_and_wait_for_world = load_and_seed


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gabril_bench_tasks.carla.launcher --evaluator=... --data-provider-seed=N -- ARGS``."""
    parser = argparse.ArgumentParser(prog="python -m gabril_bench_tasks.carla.launcher",
                                     description="Run a leaderboard_evaluator.py with CarlaDataProvider seeding.")
    parser.add_argument("--evaluator", required=True, help="path to leaderboard/leaderboard_evaluator.py")
    parser.add_argument("--data-provider-seed", type=int, required=True)
    parser.add_argument("evaluator_args", nargs=argparse.REMAINDER)
    ns = parser.parse_args(argv)
    rest = list(ns.evaluator_args)
    if rest and rest[0] == "--":
        rest = rest[1:]
    import importlib

    module = importlib.import_module(EVALUATOR_MODULE)
    seed_data_provider_patch(module, ns.data_provider_seed)
    sys.argv = [ns.evaluator, *rest]
    result = module.main()
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
