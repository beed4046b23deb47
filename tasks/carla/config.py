"""Where CARLA, the Leaderboard 2.0 / Bench2Drive evaluator and its server live, and whether they answer.

Configuration comes from a YAML file named by ``GABRIL_BENCH_CARLA_CONFIG`` (keys = the field names of
:class:`CarlaConfig`), overridden by the environment variables in :data:`ENV_VARS`. Light module: it
never imports ``carla`` (the server check is a plain TCP connect) and imports PyYAML only to read a file.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from gabril_bench.errors import ConfigError

CONFIG_FILE_ENV = "GABRIL_BENCH_CARLA_CONFIG"

#: field -> environment variable that sets it (the environment wins over the YAML file).
ENV_VARS: dict[str, str] = {
    "carla_root": "GABRIL_BENCH_CARLA_ROOT",
    "host": "GABRIL_BENCH_CARLA_HOST",
    "port": "GABRIL_BENCH_CARLA_PORT",
    "traffic_manager_port": "GABRIL_BENCH_CARLA_TM_PORT",
    "leaderboard_root": "GABRIL_BENCH_LEADERBOARD_ROOT",
    "bench2drive_root": "GABRIL_BENCH_BENCH2DRIVE_ROOT",
    "scenario_runner_root": "GABRIL_BENCH_SCENARIO_RUNNER_ROOT",
    "routes_xml": "GABRIL_BENCH_CARLA_ROUTES_XML",
    "timeout": "GABRIL_BENCH_CARLA_TIMEOUT",
    "evaluator": "GABRIL_BENCH_CARLA_EVALUATOR",
    "python": "GABRIL_BENCH_CARLA_PYTHON",
}

EVALUATORS = ("leaderboard2", "bench2drive")
DOCS_HINT = "see docs/driving.md"

_PATH_FIELDS = ("carla_root", "leaderboard_root", "bench2drive_root", "scenario_runner_root", "routes_xml")
_INT_FIELDS = ("port", "traffic_manager_port", "gpu_rank")
_FLOAT_FIELDS = ("timeout",)
_BOOL_FIELDS = ("seed_data_provider",)


@dataclass(frozen=True)
class CarlaConfig:
    """Paths and ports for running Leaderboard 2.0 routes.

    ``evaluator`` picks the evaluator flavour: ``"leaderboard2"`` (carla-simulator/leaderboard 2.0: it
    connects to a CARLA server that is already running at ``host:port``) or ``"bench2drive"``
    (Bench2Drive's fork: it starts ``CarlaUE4.sh`` itself on the first free port from ``port``, and takes
    ``--gpu-rank``). Unset, it is ``"bench2drive"`` when only ``bench2drive_root`` is given, else
    ``"leaderboard2"``. ``seed_data_provider`` (default True) also seeds ScenarioRunner's
    ``CarlaDataProvider`` RNG with the route seed, as the official GABRIL evaluator does (the stock
    evaluators seed only the traffic manager). ``sources`` records where each value came from.
    """

    carla_root: Path | None = None
    host: str = "localhost"
    port: int = 2000
    traffic_manager_port: int = 8000
    leaderboard_root: Path | None = None
    bench2drive_root: Path | None = None
    scenario_runner_root: Path | None = None
    routes_xml: Path | None = None
    timeout: float = 300.0
    evaluator: str | None = None
    python: str | None = None  # interpreter for the evaluator (default: the current one)
    gpu_rank: int = 0
    seed_data_provider: bool = True
    sources: dict[str, str] = field(default_factory=dict, compare=False)

    # ----------------------------------------------------------------- derived paths
    @property
    def configured(self) -> bool:
        return self.carla_root is not None

    @property
    def evaluator_kind(self) -> str:
        if self.evaluator:
            return self.evaluator
        if self.bench2drive_root is not None and self.leaderboard_root is None:
            return "bench2drive"
        return "leaderboard2"

    @property
    def resolved_leaderboard_root(self) -> Path | None:
        """The directory holding the ``leaderboard`` package (Bench2Drive: ``<root>/leaderboard``)."""
        if self.leaderboard_root is not None:
            return self.leaderboard_root
        if self.bench2drive_root is not None:
            return self.bench2drive_root / "leaderboard"
        return None

    @property
    def resolved_scenario_runner_root(self) -> Path | None:
        """The directory holding the ``srunner`` package."""
        if self.scenario_runner_root is not None:
            return self.scenario_runner_root
        if self.bench2drive_root is not None:
            return self.bench2drive_root / "scenario_runner"
        if self.leaderboard_root is not None:  # the usual side-by-side checkout
            return self.leaderboard_root.parent / "scenario_runner"
        return None

    @property
    def evaluator_script(self) -> Path | None:
        root = self.resolved_leaderboard_root
        return None if root is None else root / "leaderboard" / "leaderboard_evaluator.py"

    @property
    def resolved_routes_xml(self) -> Path | None:
        if self.routes_xml is not None:
            return self.routes_xml
        root = self.resolved_leaderboard_root
        return None if root is None else root / "data" / "bench2drive220.xml"

    @property
    def evaluator_cwd(self) -> Path | None:
        """Bench2Drive's evaluator reads ``leaderboard/data/weather.xml`` relative to its checkout root."""
        root = self.resolved_leaderboard_root
        if self.evaluator_kind == "bench2drive":
            if self.bench2drive_root is not None:
                return self.bench2drive_root
            return None if root is None else root.parent
        return root

    def source_of(self, name: str) -> str:
        return self.sources.get(name, "default")


def _convert(name: str, value: Any, source: str) -> Any:
    if value is None or (isinstance(value, str) and value.strip() == ""):
        return None
    try:
        if name in _PATH_FIELDS:
            return Path(os.path.expanduser(str(value)))
        if name in _INT_FIELDS:
            if isinstance(value, bool):
                raise ValueError(value)
            number = int(str(value).strip())
            if name != "gpu_rank" and not 0 < number < 65536:
                raise ValueError(value)
            return number
        if name in _FLOAT_FIELDS:
            number = float(value)
            if not number > 0:
                raise ValueError(value)
            return number
        if name in _BOOL_FIELDS:
            if isinstance(value, bool):
                return value
            text = str(value).strip().lower()
            if text in ("1", "true", "yes", "on"):
                return True
            if text in ("0", "false", "no", "off"):
                return False
            raise ValueError(value)
        if name == "evaluator":
            text = str(value).strip().lower()
            if text not in EVALUATORS:
                raise ValueError(value)
            return text
        return str(value)
    except (TypeError, ValueError):
        kind = {"evaluator": f"one of {', '.join(EVALUATORS)}"}.get(
            name, "a port number (1-65535)" if name in _INT_FIELDS else "a positive number" if name in _FLOAT_FIELDS
            else "true or false" if name in _BOOL_FIELDS else "a value"
        )
        raise ConfigError(f"CARLA config {name}={value!r} (from {source}) is invalid: expected {kind}") from None


def _read_yaml(path: Path) -> dict[str, Any]:
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read the CARLA config file {path} (from {CONFIG_FILE_ENV}): {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"the CARLA config file {path} is not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"the CARLA config file {path} must hold a mapping of settings, got {type(data).__name__}")
    return data


def load_carla_config(env: Mapping[str, str] | None = None, path: str | os.PathLike | None = None) -> CarlaConfig:
    """Build the :class:`CarlaConfig`: defaults, then the YAML file, then the environment.

    ``path`` (or ``$GABRIL_BENCH_CARLA_CONFIG``) names the YAML file; ``env`` defaults to ``os.environ``.
    Raises :class:`~gabril_bench.errors.ConfigError` for an unreadable file, an unknown key or a bad value.
    """
    env = os.environ if env is None else env
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    names = [f.name for f in fields(CarlaConfig) if f.name != "sources"]
    file_path = path if path is not None else env.get(CONFIG_FILE_ENV) or None
    if file_path:
        file_path = Path(os.path.expanduser(str(file_path)))
        data = _read_yaml(file_path)
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ConfigError(
                f"unknown key(s) {', '.join(map(repr, unknown))} in the CARLA config file {file_path}; "
                f"valid keys: {', '.join(names)}"
            )
        for name, value in data.items():
            converted = _convert(name, value, f"{file_path}")
            if converted is not None:
                values[name] = converted
                sources[name] = str(file_path)
    for name, var in ENV_VARS.items():
        raw = env.get(var)
        if raw is None or raw.strip() == "":
            continue
        values[name] = _convert(name, raw, var)
        sources[name] = var
    return CarlaConfig(**values, sources=sources)


def with_overrides(config: CarlaConfig, **overrides: Any) -> CarlaConfig:
    """A copy of ``config`` with some fields replaced (values converted like the file's)."""
    converted = {k: _convert(k, v, "override") for k, v in overrides.items()}
    sources = dict(config.sources)
    sources.update({k: "override" for k in converted})
    return replace(config, **converted, sources=sources)


def _describe(config: CarlaConfig, name: str) -> str:
    return f"{name}={getattr(config, name)} (from {config.source_of(name)})"


def port_open(host: str, port: int, timeout: float = 1.0) -> tuple[bool, str]:
    """(True, "") if a TCP connection to host:port succeeds within ``timeout`` seconds, else (False, why)."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True, ""
    except TimeoutError:
        return False, f"no answer within {timeout:g} s"
    except OSError as exc:
        return False, exc.strerror or str(exc)


def check_carla_server(config: CarlaConfig | None = None, *, connect_timeout: float = 1.0) -> tuple[bool, str]:
    """Whether driving routes can run here: (True, "") or (False, what is missing and how to fix it).

    Checks that CARLA and the evaluator are configured and their paths exist, then (for the
    ``leaderboard2`` evaluator) that a CARLA server accepts a TCP connection at ``host:port`` within
    ``connect_timeout`` seconds, or (for ``bench2drive``, which starts its own server) that
    ``CarlaUE4.sh`` is there. Never imports ``carla``.
    """
    if config is None:
        try:
            config = load_carla_config()
        except ConfigError as exc:
            return False, str(exc)
    if not config.configured:
        return False, (
            f"CARLA server not configured: set {ENV_VARS['carla_root']} to the CARLA 0.9.15 install and "
            f"{ENV_VARS['bench2drive_root']} (or {ENV_VARS['leaderboard_root']}) to the evaluator checkout, "
            f"or point {CONFIG_FILE_ENV} at a YAML file ({DOCS_HINT})"
        )
    assert config.carla_root is not None
    if not config.carla_root.is_dir():
        return False, f"CARLA root does not exist: {_describe(config, 'carla_root')}; fix the path ({DOCS_HINT})"
    lb_root = config.resolved_leaderboard_root
    if lb_root is None:
        return False, (
            f"Leaderboard 2.0 evaluator not configured: set {ENV_VARS['bench2drive_root']} to a Bench2Drive "
            f"checkout or {ENV_VARS['leaderboard_root']} to a carla-simulator/leaderboard checkout ({DOCS_HINT})"
        )
    src = "leaderboard_root" if config.leaderboard_root is not None else "bench2drive_root"
    if config.bench2drive_root is not None and not config.bench2drive_root.is_dir():
        return False, f"Bench2Drive root does not exist: {_describe(config, 'bench2drive_root')} ({DOCS_HINT})"
    if not lb_root.is_dir():
        return False, f"leaderboard root {lb_root} does not exist (derived from {_describe(config, src)}) ({DOCS_HINT})"
    script = config.evaluator_script
    assert script is not None
    if not script.is_file():
        return False, (
            f"evaluator script {script} is missing (derived from {_describe(config, src)}): the leaderboard "
            f"root must contain leaderboard/leaderboard_evaluator.py ({DOCS_HINT})"
        )
    sr_root = config.resolved_scenario_runner_root
    if sr_root is None or not sr_root.is_dir():
        return False, (
            f"ScenarioRunner checkout not found at {sr_root}: set {ENV_VARS['scenario_runner_root']} ({DOCS_HINT})"
        )
    routes = config.resolved_routes_xml
    if routes is None or not routes.is_file():
        return False, (
            f"routes file {routes} is missing: set {ENV_VARS['routes_xml']} to Bench2Drive's "
            f"leaderboard/data/bench2drive220.xml ({DOCS_HINT})"
        )
    if config.evaluator_kind == "bench2drive":
        launcher = config.carla_root / "CarlaUE4.sh"
        if not launcher.is_file():
            return False, (
                f"{launcher} is missing: Bench2Drive's evaluator starts the CARLA server from "
                f"{_describe(config, 'carla_root')} ({DOCS_HINT})"
            )
        return True, ""
    ok, why = port_open(config.host, config.port, connect_timeout)
    if not ok:
        return False, (
            f"no CARLA server at {config.host}:{config.port} ({why}; host from {config.source_of('host')}, "
            f"port from {config.source_of('port')}): start one with "
            f"'{config.carla_root / 'CarlaUE4.sh'} -RenderOffScreen -nosound -carla-rpc-port={config.port}' "
            f"or fix {ENV_VARS['host']}/{ENV_VARS['port']} ({DOCS_HINT})"
        )
    return True, ""
