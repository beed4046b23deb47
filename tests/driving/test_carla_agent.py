"""The Leaderboard agent adapter on synthetic sensor data (no CARLA, no torch)."""

import json

import cv2
import numpy as np
import pytest
from gabril_bench_tasks.carla import agent as carla_agent
from gabril_bench_tasks.carla.agent import (
    AgentGaveUp,
    AgentOptions,
    DrivingPolicyAdapter,
    FrameStack,
    StandaloneGabrilAgent,
    StepSchedule,
    VehicleControlData,
    decode_action,
    noop_control,
    preprocess_frame,
)

from gabril_bench.errors import ConfigError

H, W = 1080, 1920


def bgra(r, g, b, h=H, w=W):
    img = np.empty((h, w, 4), np.uint8)
    img[..., 0], img[..., 1], img[..., 2], img[..., 3] = b, g, r, 255
    return img


class FakePolicy:
    """Records its inputs and returns a fixed action."""

    def __init__(self, action=(0.5, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0)):
        self.inputs = []
        self.action = np.asarray(action, np.float32)

    def __call__(self, obs):
        self.inputs.append(obs.copy())
        return self.action[None]


def test_channel_order_and_mean_grayscale():
    img = bgra(r=200, g=20, b=10)
    gray = preprocess_frame(img)
    assert gray.shape == (180, 320) and gray.dtype == np.uint8
    assert np.all(gray == 76)  # (200 + 20 + 10) / 3 = 76.67, truncated
    red = preprocess_frame(bgra(255, 0, 0))
    assert np.all(red == 85)  # plain mean, not luminance (0.299*255 = 76)
    rgb = preprocess_frame(img, grayscale=False)
    assert rgb.shape == (180, 320, 3)
    assert tuple(rgb[0, 0]) == (200, 20, 10)  # BGRA channels [2, 1, 0] -> RGB


def test_resize_bilinear_keeps_a_sharp_edge():
    img = bgra(0, 0, 0)
    img[:, W // 2:, :3] = 255  # right half white
    gray = preprocess_frame(img)
    # 1920 -> 320 is a factor 6; destination column 159 samples source 956.5, column 160 samples 962.5
    assert np.all(gray[:, :160] == 0) and np.all(gray[:, 160:] == 255)
    # and matches cv2's default (bilinear) resize of the RGB image, then the truncated mean
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, size=(H, W, 4), dtype=np.uint8)
    expected = cv2.resize(np.ascontiguousarray(noise[:, :, [2, 1, 0]]), (320, 180), interpolation=cv2.INTER_LINEAR)
    expected = np.floor(expected.astype(np.float32).mean(axis=2)).astype(np.uint8)
    assert np.array_equal(preprocess_frame(noise), expected)


def test_preprocess_rejects_bad_input():
    with pytest.raises(ValueError):
        preprocess_frame(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError):
        preprocess_frame(np.zeros((10, 10, 4), np.float32))


def test_frame_stack_first_frame_repeated_current_last():
    stack = FrameStack(2)
    f = [np.full((180, 320), v, np.uint8) for v in (1, 2, 3)]
    o1 = stack.push(f[0])
    assert o1.shape == (1, 2, 180, 320) and o1.dtype == np.uint8
    assert np.all(o1[0, 0] == 1) and np.all(o1[0, 1] == 1)
    o2 = stack.push(f[1])
    assert np.all(o2[0, 0] == 1) and np.all(o2[0, 1] == 2)
    o3 = stack.push(f[2])
    assert np.all(o3[0, 0] == 2) and np.all(o3[0, 1] == 3)
    f[2][:] = 9  # the stack keeps copies
    assert np.all(stack.push(f[2])[0, 0] == 3)


def test_frame_stack_rgb_is_frame_major():
    stack = FrameStack(2)
    frame = np.zeros((4, 5, 3), np.uint8)
    frame[..., 0], frame[..., 1], frame[..., 2] = 10, 20, 30
    out = stack.push(frame)
    assert out.shape == (1, 6, 4, 5)
    assert [int(out[0, c, 0, 0]) for c in range(6)] == [10, 20, 30, 10, 20, 30]


def test_decode_faithful_and_continuous_brake():
    v = [1.5, -2.0, 0.81, 0.6, 0.4, 0.9, 2.7]
    c = decode_action(v)
    assert c == VehicleControlData(throttle=1.0, steer=-1.0, brake=1.0, hand_brake=True, reverse=False,
                                   manual_gear_shift=False, gear=2)
    assert decode_action([0.3, 0.2, 0.8, 0.5, 0.51, 0.0, -0.5]) == VehicleControlData(
        throttle=pytest.approx(0.3), steer=pytest.approx(0.2), brake=0.0, hand_brake=False, reverse=True,
        manual_gear_shift=False, gear=0)
    assert decode_action([-0.1, 0.0, 0.5, 0, 0, 0, 0]).brake == 0.0  # faithful: binary at 0.8
    assert decode_action([-0.1, 0.0, 0.5, 0, 0, 0, 0]).throttle == 0.0
    assert decode_action([0, 0, 0.5, 0, 0, 0, 0], "continuous").brake == pytest.approx(0.5)
    assert decode_action([0, 0, 1.3, 0, 0, 0, 0], "continuous").brake == 1.0
    assert decode_action([0, 0, -0.2, 0, 0, 0, 0], "continuous").brake == 0.0
    with pytest.raises(ValueError):
        decode_action([0.0] * 6)
    with pytest.raises(ValueError):
        decode_action([np.nan] + [0.0] * 6)
    assert noop_control() == VehicleControlData(brake=1.0)


def test_single_step_counting():
    s = StepSchedule("single", fps=20, give_up_seconds=1.0)  # limit 20 counted steps
    phases = [s.tick() for _ in range(21)]
    assert phases[:9] == ["warmup"] * 9 and phases[9:20] == ["act"] * 11 and phases[20] == "give_up"


def test_official_double_step_counting():
    s = StepSchedule("official_double", fps=20, give_up_seconds=1.0)  # checks see 2n-1
    phases = [s.tick() for _ in range(11)]
    assert phases[:5] == ["warmup"] * 5 and phases[5:10] == ["act"] * 5 and phases[10] == "give_up"
    # with the official limit (fps*100 = 2000 counted steps) it gives up at tick 1001 (~50 s at 20 FPS)
    s = StepSchedule("official_double", fps=20, give_up_seconds=100.0)
    phases = [s.tick() for _ in range(1001)]
    assert phases.count("warmup") == 5 and phases[999] == "act" and phases[1000] == "give_up"
    never = StepSchedule("single", give_up_seconds=None)
    assert all(never.tick() != "give_up" for _ in range(3000))


def test_default_step_counting_is_the_official_double_count():
    """Official bc_agent.py + autonomous_agent.py: two increments per tick -> 5 no-op ticks, gives up at 1001."""
    assert AgentOptions().step_counting == "official_double"
    assert StepSchedule().counting == "official_double"
    adapter = DrivingPolicyAdapter(FakePolicy(), AgentOptions())
    img = bgra(5, 5, 5, h=180, w=320)
    outs = [adapter.step(img) for _ in range(1000)]
    assert all(o == noop_control() for o in outs[:5]) and outs[5] != noop_control()
    assert adapter.stats()["warmup_ticks"] == 5
    with pytest.raises(AgentGaveUp):  # tick 1001: counter 2001 > 20 fps x 100 s (about 50 s simulated)
        adapter.step(img)


def test_adapter_feeds_policy_and_warms_up():
    policy = FakePolicy()
    adapter = DrivingPolicyAdapter(policy, AgentOptions(step_counting="single"))
    frames = [bgra(v, v, v) for v in (30, 60, 90)]
    outs = [adapter.step(frames[i % 3]) for i in range(10)]
    assert all(o == noop_control() for o in outs[:9])  # single counting: counter < 10 for 9 ticks
    assert outs[9] == VehicleControlData(throttle=0.5, steer=pytest.approx(0.1), brake=0.0, gear=1)
    assert len(policy.inputs) == 10  # the policy runs on warm-up ticks too, as in the official agent
    first, second = policy.inputs[0], policy.inputs[1]
    assert first.shape == (1, 2, 180, 320) and first.dtype == np.uint8
    assert np.all(first == 30)  # first frame repeated
    assert np.all(second[0, 0] == 30) and np.all(second[0, 1] == 60)  # oldest first, current last
    assert adapter.stats()["warmup_ticks"] == 9


def test_adapter_gives_up():
    adapter = DrivingPolicyAdapter(FakePolicy(), AgentOptions(step_counting="official_double", give_up_seconds=0.5))
    img = bgra(1, 2, 3)
    for _ in range(5):  # 2n-1 <= 10
        adapter.step(img)
    with pytest.raises(AgentGaveUp, match="official_double"):
        adapter.step(img)
    assert adapter.gave_up


def write_conf(tmp_path, **data):
    import yaml

    path = tmp_path / "agent.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_standalone_agent_interface(tmp_path):
    log = tmp_path / "log.json"
    conf = write_conf(tmp_path, checkpoint=str(tmp_path / "policy.pt"), brake_mode="continuous", warmup_threshold=1,
                      agent_log=str(log), route_id="3100", seed=400, policy_options={"device": "cpu"})
    policy = FakePolicy((0.2, -0.3, 0.4, 0.0, 0.0, 0.0, 0.0))
    calls = []

    def loader(path, **options):
        calls.append((path, options))
        return policy

    agent = StandaloneGabrilAgent("localhost", 2000, False, policy_loader=loader)
    agent.setup(str(conf))
    assert calls == [(str(tmp_path / "policy.pt"), {"device": "cpu"})]
    assert agent.sensors() == [{
        "type": "sensor.camera.rgb", "x": 0.7, "y": 0.0, "z": 1.60, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
        "width": 1920, "height": 1080, "fov": 60.0, "id": "rgb_front",
    }]
    control = agent.run_step({"rgb_front": (17, bgra(10, 20, 30))}, 0.05)
    assert control.throttle == pytest.approx(0.2) and control.steer == pytest.approx(-0.3)
    assert control.brake == pytest.approx(0.4)  # continuous brake
    assert control.manual_gear_shift is False
    assert np.all(policy.inputs[0] == 20)
    assert agent(({"rgb_front": (18, bgra(10, 20, 30))}), 0.1).throttle == pytest.approx(0.2)
    with pytest.raises(KeyError, match="rgb_front"):
        agent.run_step({"Center": (1, bgra(0, 0, 0))}, 0.0)
    agent.destroy()
    record = json.loads(log.read_text())
    assert record["ticks"] == 2 and record["gave_up"] is False and record["brake_mode"] == "continuous"
    assert record["route_id"] == "3100" and record["seed"] == 400


def test_agent_with_injected_policy_and_bench2drive_conf_suffix(tmp_path):
    conf = write_conf(tmp_path, checkpoint="unused.pt")
    made = []

    def factory():
        made.append(1)
        return VehicleControlData()

    agent = StandaloneGabrilAgent(policy=FakePolicy((0.0, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0)), control_factory=factory)
    agent.setup(f"{conf}+RouteScenario_3100_rep0_Town12_CrossingBicycleFlow_1_04_01_12_00_00")
    assert agent.save_name.startswith("RouteScenario_3100_rep0")
    assert agent.conf_path == str(conf)
    out = agent.run_step({"rgb_front": (0, bgra(0, 0, 0))}, 0.0)
    assert out.brake == 1.0 and made == [1]


def test_agent_config_errors(tmp_path):
    agent = StandaloneGabrilAgent()
    with pytest.raises(ConfigError, match="checkpoint"):
        agent.setup(str(write_conf(tmp_path, brake_mode="faithful")))
    with pytest.raises(ConfigError, match="brake_mode"):
        agent.setup(str(write_conf(tmp_path, checkpoint="x", brake_mode="soft")))
    with pytest.raises(ConfigError, match="unknown key"):
        agent.setup(str(write_conf(tmp_path, checkpoint="x", brakemode="soft")))
    with pytest.raises(RuntimeError):
        StandaloneGabrilAgent().run_step({}, 0.0)


def test_entry_point_and_lazy_class():
    assert carla_agent.get_entry_point() == "GabrilAgent"
    cls = getattr(carla_agent, carla_agent.get_entry_point())
    assert issubclass(cls, carla_agent._GabrilAgentMixin)
    assert cls.get_ros_version() == -1
