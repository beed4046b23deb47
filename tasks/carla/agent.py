"""Leaderboard 2.0 agent that drives with a gabril-bench policy.

The evaluator loads this file by path (``--agent=.../agent.py``), calls :func:`get_entry_point`
and builds ``GabrilAgent(host, port, debug)``, then ``setup(path_to_conf_file)``, ``sensors()``,
``run_step(input_data, timestamp)`` every tick and ``destroy()``. ``GabrilAgent`` derives from
``leaderboard.autoagents.autonomous_agent.AutonomousAgent`` when that is importable (it is built on
first access, so importing this module imports neither CARLA nor torch); :class:`StandaloneGabrilAgent`
has the same behaviour on a minimal local base, for use and tests without CARLA.

Per tick, as the official GABRIL-CARLA BC agent does it:

1. ``input_data['rgb_front'][1]`` is the camera's BGRA uint8 ``(H, W, 4)`` buffer; channels ``[2, 1, 0]``
   give RGB; ``cv2.resize`` (default bilinear) to 320x180; grayscale = channel mean truncated to uint8.
2. A rolling stack of ``k=2`` frames (the first frame repeated; oldest first, current last) is passed
   to the policy as uint8 ``(1, k, 180, 320)``; the policy returns 7 floats.
3. Decoding: throttle = clip(v0, 0, 1); steer = clip(v1, -1, 1); brake = 1.0 if v2 > 0.8 else 0.0
   (``brake_mode="faithful"``, the default, as the official) or clip(v2, 0, 1)
   (``brake_mode="continuous"``, a corrected option); hand_brake = v3 > 0.5; reverse = v4 > 0.5;
   manual_gear_shift = False (forced, as the leaderboard does); gear = int(v6).

Step counting. The official agent's checks read "brake while the step counter is < 10, give up once it
is > fps*100" (official ``my_agents/bc_agent.py``), but its counter is incremented twice per tick (once
in its ``run_step``, once in the base ``__call__``, ``my_agents/autonomous_agent.py``). So in the official
runs the first **5** ticks are no-ops and the agent raises "failed to finish" at tick **1001** (about 50 s
at 20 FPS), which the leaderboard records as "Failed - Agent crashed" and scores on the completion
reached so far. ``step_counting="official_double"`` (the default, and what the launcher writes into every
agent conf) reproduces that exactly. ``step_counting="single"`` (an option: what the official checks
appear to intend) counts each tick once: ticks 1-9 are no-ops and the agent gives up at tick 2001
(100 s), which raises route completion and driving score on slow runs. ``give_up_seconds: null`` in the
conf file disables giving up.

Conf file (YAML; ``--agent-config``): ``checkpoint`` (path handed to the policy loader) plus the fields of
:class:`AgentOptions`. The policy loader is ``gabril_bench.runner.restore:load_policy`` unless the
conf names another ``loader: "module:function"``; it is called as ``loader(checkpoint, **policy_options)``
and must return a callable ``np.ndarray (1, k, H, W) uint8 -> 7 floats``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from gabril_bench.errors import ConfigError  # absolute: the evaluator imports this file as a top-level module

DEFAULT_LOADER = "gabril_bench.runner.restore:load_policy"
BRAKE_MODES = ("faithful", "continuous")
STEP_COUNTINGS = ("official_double", "single")
#: The official agent's counting (two steps per tick); the launcher writes it into every agent conf.
DEFAULT_STEP_COUNTING = "official_double"
ACTION_DIM = 7


def get_entry_point() -> str:
    """The class name the Leaderboard evaluator instantiates."""
    return "GabrilAgent"


class AgentGaveUp(RuntimeError):
    """Raised from ``run_step`` when the agent's own time limit is reached (the leaderboard records
    "Failed - Agent crashed" and scores the route on the completion reached)."""


@dataclass
class VehicleControlData:
    """Stand-in for ``carla.VehicleControl`` when the CARLA client is not installed."""

    throttle: float = 0.0
    steer: float = 0.0
    brake: float = 0.0
    hand_brake: bool = False
    reverse: bool = False
    manual_gear_shift: bool = False
    gear: int = 0


@dataclass(frozen=True)
class AgentOptions:
    """Settings of the agent (the keys of its YAML conf file)."""

    checkpoint: str | None = None
    loader: str | None = None  # "module:function"; default DEFAULT_LOADER
    policy_options: dict[str, Any] = field(default_factory=dict)
    brake_mode: str = "faithful"
    step_counting: str = DEFAULT_STEP_COUNTING
    stack: int = 2
    grayscale: bool = True
    obs_width: int = 320
    obs_height: int = 180
    sensor_id: str = "rgb_front"
    camera_width: int = 1920
    camera_height: int = 1080
    fov: float = 60.0
    fps: float = 20.0
    warmup_threshold: int = 10  # step counter values below this return the full-brake no-op
    give_up_seconds: float | None = 100.0  # step counter above fps*this raises AgentGaveUp; None: never
    agent_log: str | None = None  # JSON file written by destroy() with tick statistics
    # Informational (written by the launcher, copied into the agent log).
    route_id: str | None = None
    seed: int | None = None

    def __post_init__(self) -> None:
        if self.brake_mode not in BRAKE_MODES:
            raise ConfigError(f"brake_mode {self.brake_mode!r} is invalid; choose one of {', '.join(BRAKE_MODES)}")
        if self.step_counting not in STEP_COUNTINGS:
            raise ConfigError(
                f"step_counting {self.step_counting!r} is invalid; choose one of {', '.join(STEP_COUNTINGS)}"
            )
        if self.stack < 1:
            raise ConfigError(f"stack must be >= 1, got {self.stack}")
        if self.fps <= 0:
            raise ConfigError(f"fps must be positive, got {self.fps}")
        if not isinstance(self.policy_options, Mapping):
            raise ConfigError(f"policy_options must be a mapping, got {self.policy_options!r}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "agent config") -> AgentOptions:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(
                f"unknown key(s) {', '.join(map(repr, unknown))} in {source}; valid keys: {', '.join(sorted(names))}"
            )
        return cls(**dict(data))

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> AgentOptions:
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text()) or {}
        except OSError as exc:
            raise ConfigError(f"cannot read the agent config {path}: {exc}") from None
        if not isinstance(data, Mapping):
            raise ConfigError(f"the agent config {path} must hold a mapping, got {type(data).__name__}")
        return cls.from_mapping(data, source=str(path))

    def camera(self) -> dict[str, Any]:
        """The single front RGB camera of the official setup (x=0.7, z=1.60, no rotation, fov 60)."""
        return {
            "type": "sensor.camera.rgb",
            "x": 0.7, "y": 0.0, "z": 1.60,
            "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
            "width": self.camera_width, "height": self.camera_height, "fov": self.fov,
            "id": self.sensor_id,
        }


# ----------------------------------------------------------------------------- per-tick pieces


def preprocess_frame(bgra: np.ndarray, *, width: int = 320, height: int = 180, grayscale: bool = True) -> np.ndarray:
    """CARLA BGRA(/BGR) uint8 ``(H, W, 4)`` -> uint8 ``(height, width)`` gray (or ``(height, width, 3)`` RGB).

    Channels ``[2, 1, 0]`` (RGB), ``cv2.resize`` with its default bilinear interpolation when the size
    differs, then the channel mean truncated to uint8 (not luminance weights).
    """
    a = np.asarray(bgra)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.dtype != np.uint8:
        raise ValueError(f"expected a uint8 BGRA image of shape (H, W, 4), got {a.dtype} {a.shape}")
    rgb = np.ascontiguousarray(a[:, :, 2::-1])
    if rgb.shape[:2] != (height, width):
        import cv2

        rgb = cv2.resize(rgb, (width, height))
    if not grayscale:
        return rgb
    # floor((r+g+b)/3) in integers equals the float mean truncated to uint8.
    return (rgb.astype(np.uint16).sum(axis=2) // 3).astype(np.uint8)


class FrameStack:
    """Rolling stack of the last ``k`` frames: the first frame fills the stack, the newest is last."""

    def __init__(self, k: int):
        self.k = int(k)
        self._frames: list[np.ndarray] = []

    def reset(self) -> None:
        self._frames = []

    def push(self, frame: np.ndarray) -> np.ndarray:
        """Add ``frame`` ((H, W) or (H, W, 3)) and return uint8 ``(1, k*C, H, W)`` (frame-major channels)."""
        if not self._frames:
            self._frames = [frame.copy() for _ in range(self.k)]
        else:
            self._frames.append(frame.copy())
            self._frames.pop(0)
        arr = np.stack(self._frames, axis=0)
        if arr.ndim == 4:  # (k, H, W, 3) -> (k*3, H, W)
            arr = arr.transpose(0, 3, 1, 2).reshape(-1, arr.shape[1], arr.shape[2])
        return arr[None]


def decode_action(action: Any, brake_mode: str = "faithful") -> VehicleControlData:
    """Policy output (7 floats) -> control, as in the module docstring."""
    v = np.asarray(action, dtype=np.float64).reshape(-1)
    if v.size != ACTION_DIM:
        raise ValueError(f"the policy must return {ACTION_DIM} values per step, got shape {np.shape(action)}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"the policy returned non-finite values: {v.tolist()}")
    if brake_mode == "faithful":
        brake = 1.0 if v[2] > 0.8 else 0.0
    elif brake_mode == "continuous":
        brake = float(np.clip(v[2], 0.0, 1.0))
    else:
        raise ConfigError(f"brake_mode {brake_mode!r} is invalid; choose one of {', '.join(BRAKE_MODES)}")
    return VehicleControlData(
        throttle=float(np.clip(v[0], 0.0, 1.0)),
        steer=float(np.clip(v[1], -1.0, 1.0)),
        brake=brake,
        hand_brake=bool(v[3] > 0.5),
        reverse=bool(v[4] > 0.5),
        manual_gear_shift=False,  # v5 is ignored: the leaderboard forces it off
        gear=int(v[6]),
    )


def noop_control() -> VehicleControlData:
    """Full brake, everything else off (the official warm-up control)."""
    return VehicleControlData(brake=1.0)


class StepSchedule:
    """The agent's step counter: warm-up no-ops, then acting, then giving up.

    Each tick adds 1 before the checks; ``official_double`` adds another 1 after them (the official
    agent's second increment in the base ``__call__``), so the checks see 2n-1 at tick n.
    """

    def __init__(self, counting: str = DEFAULT_STEP_COUNTING, *, fps: float = 20.0, warmup_threshold: int = 10,
                 give_up_seconds: float | None = 100.0):
        if counting not in STEP_COUNTINGS:
            raise ConfigError(f"step_counting {counting!r} is invalid; choose one of {', '.join(STEP_COUNTINGS)}")
        self.counting = counting
        self.warmup_threshold = warmup_threshold
        self.limit = None if give_up_seconds is None else fps * give_up_seconds
        self.count = 0

    def tick(self) -> str:
        """Advance one tick; return "warmup", "act" or "give_up"."""
        self.count += 1
        value = self.count
        if self.counting == "official_double":
            self.count += 1
        if value < self.warmup_threshold:
            return "warmup"
        if self.limit is not None and value > self.limit:
            return "give_up"
        return "act"


class DrivingPolicyAdapter:
    """Simulator-free core of the agent: BGRA frame in, control out (see the module docstring)."""

    def __init__(self, policy: Callable[[np.ndarray], Any], options: AgentOptions | None = None):
        self.policy = policy
        self.options = options or AgentOptions()
        o = self.options
        self.stack = FrameStack(o.stack)
        self.schedule = StepSchedule(o.step_counting, fps=o.fps, warmup_threshold=o.warmup_threshold,
                                     give_up_seconds=o.give_up_seconds)
        self.ticks = 0
        self.warmup_ticks = 0
        self.gave_up = False

    def observe(self, bgra: np.ndarray) -> np.ndarray:
        """Preprocess ``bgra`` and push it on the stack; the policy input ``(1, k*C, H, W)`` uint8."""
        o = self.options
        frame = preprocess_frame(bgra, width=o.obs_width, height=o.obs_height, grayscale=o.grayscale)
        return self.stack.push(frame)

    def step(self, bgra: np.ndarray) -> VehicleControlData:
        """One tick. Like the official agent, the policy runs on warm-up ticks too (output discarded)."""
        self.ticks += 1
        obs = self.observe(bgra)
        control = decode_action(self.policy(obs), self.options.brake_mode)
        phase = self.schedule.tick()
        if phase == "warmup":
            self.warmup_ticks += 1
            return noop_control()
        if phase == "give_up":
            self.gave_up = True
            raise AgentGaveUp(
                f"GABRIL agent gave up at tick {self.ticks} (step counter {self.schedule.count} > "
                f"{self.schedule.limit:g} = fps*give_up_seconds, step_counting={self.schedule.counting!r})"
            )
        return control

    def stats(self) -> dict[str, Any]:
        return {
            "ticks": self.ticks,
            "warmup_ticks": self.warmup_ticks,
            "gave_up": self.gave_up,
            "step_counter": self.schedule.count,
        }


# ----------------------------------------------------------------------------- the agent classes


def _import_object(path: str) -> Any:
    from gabril_bench.registry import load_object

    if ":" not in path:  # checked here too, to name the option the user set (the registry speaks of factories)
        raise ConfigError(f"loader {path!r} must look like 'package.module:function'")
    return load_object(path)


def _resolve_conf_path(path_to_conf_file: str) -> tuple[str, str | None]:
    """Bench2Drive's evaluator appends ``+<save_name>`` to ``--agent-config``: strip it if needed."""
    if path_to_conf_file and not os.path.exists(path_to_conf_file) and "+" in path_to_conf_file:
        base, _, save_name = path_to_conf_file.rpartition("+")
        if os.path.exists(base):
            return base, save_name
    return path_to_conf_file, None


def _default_control_factory() -> Callable[[], Any]:
    try:
        import carla  # only where the CARLA client is installed
    except ImportError:
        return VehicleControlData
    return carla.VehicleControl


class LocalAutonomousAgent:
    """Minimal stand-in for Leaderboard 2.0's ``AutonomousAgent`` (same method names, no CARLA)."""

    def __init__(self, carla_host: str = "localhost", carla_port: int = 2000, debug: bool = False):
        self.track = "SENSORS"
        self._global_plan = None
        self._global_plan_world_coord = None
        self.wallclock_t0 = None

    def setup(self, path_to_conf_file: str) -> None:
        pass

    def sensors(self) -> list[dict[str, Any]]:
        return []

    def run_step(self, input_data: Mapping[str, Any], timestamp: float) -> Any:
        return VehicleControlData()

    def destroy(self) -> None:
        pass

    def __call__(self, input_data: Mapping[str, Any], timestamp: float = 0.0) -> Any:
        control = self.run_step(input_data, timestamp)
        control.manual_gear_shift = False
        return control

    @staticmethod
    def get_ros_version() -> int:
        return -1

    def set_global_plan(self, global_plan_gps: Any, global_plan_world_coord: Any) -> None:
        self._global_plan = global_plan_gps
        self._global_plan_world_coord = global_plan_world_coord


class _GabrilAgentMixin:
    """The agent behaviour, mixed into either base class."""

    def __init__(self, *args: Any, policy: Callable[[np.ndarray], Any] | None = None,
                 policy_loader: Callable[..., Callable[[np.ndarray], Any]] | None = None,
                 control_factory: Callable[[], Any] | None = None, **kwargs: Any):
        self._injected_policy = policy
        self._injected_loader = policy_loader
        self._control_factory = control_factory
        self.options = AgentOptions()
        self.adapter: DrivingPolicyAdapter | None = None
        self.save_name: str | None = None
        self.conf_path: str | None = None
        super().__init__(*args, **kwargs)

    def setup(self, path_to_conf_file: str) -> None:
        """Read the YAML conf, load the policy, pick the control type."""
        path, self.save_name = _resolve_conf_path(path_to_conf_file)
        self.conf_path = path or None
        self.options = AgentOptions.from_yaml(path) if path else AgentOptions()
        policy = self._injected_policy
        if policy is None:
            if not self.options.checkpoint:
                raise ConfigError(
                    f"the agent config {path or '(none)'} names no 'checkpoint': add 'checkpoint: <path>' "
                    f"(written by gabril_bench_tasks.carla.launcher)"
                )
            loader = self._injected_loader or _import_object(self.options.loader or DEFAULT_LOADER)
            policy = loader(self.options.checkpoint, **dict(self.options.policy_options))
        if not callable(policy):
            raise ConfigError(f"the policy loader returned {type(policy).__name__}, which is not callable")
        if self._control_factory is None:
            self._control_factory = _default_control_factory()
        self.adapter = DrivingPolicyAdapter(policy, self.options)

    def sensors(self) -> list[dict[str, Any]]:
        return [self.options.camera()]

    def _to_control(self, data: VehicleControlData) -> Any:
        assert self._control_factory is not None
        control = self._control_factory()
        for name, value in asdict(data).items():
            setattr(control, name, value)
        return control

    def run_step(self, input_data: Mapping[str, Any], timestamp: float) -> Any:
        if self.adapter is None:
            raise RuntimeError("run_step called before setup()")
        sensor_id = self.options.sensor_id
        if sensor_id not in input_data:
            raise KeyError(f"sensor {sensor_id!r} missing from input_data (got {sorted(input_data)})")
        _frame_id, image = input_data[sensor_id]
        return self._to_control(self.adapter.step(image))

    def destroy(self) -> None:
        if self.adapter is not None and self.options.agent_log:
            record = {
                **self.adapter.stats(),
                "brake_mode": self.options.brake_mode,
                "step_counting": self.options.step_counting,
                "route_id": self.options.route_id,
                "seed": self.options.seed,
                "save_name": self.save_name,
            }
            log = Path(self.options.agent_log)
            log.parent.mkdir(parents=True, exist_ok=True)
            log.write_text(json.dumps(record, indent=2))
        if self.adapter is not None:
            self.adapter.policy = None  # release the model
        super().destroy()


class StandaloneGabrilAgent(_GabrilAgentMixin, LocalAutonomousAgent):
    """The GABRIL agent on the local base class (no CARLA or leaderboard needed)."""


def _build_leaderboard_agent_class() -> type:
    try:
        from leaderboard.autoagents.autonomous_agent import AutonomousAgent
    except ImportError:
        return StandaloneGabrilAgent

    class GabrilAgent(_GabrilAgentMixin, AutonomousAgent):
        """The GABRIL agent on Leaderboard 2.0's ``AutonomousAgent``."""

    GabrilAgent.__module__ = __name__
    return GabrilAgent


def __getattr__(name: str) -> Any:
    # Built on first access so that importing this module stays cheap; the evaluator's
    # getattr(module, get_entry_point()) triggers it.
    if name == "GabrilAgent":
        cls = _build_leaderboard_agent_class()
        globals()["GabrilAgent"] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
