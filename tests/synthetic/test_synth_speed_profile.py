"""``experiments/synthetic_data/synth_speed.py --profile``: the emulator-call timing that splits the generator's
CPU time."""

from __future__ import annotations

import time

import pytest
from _script_loader import load_script


@pytest.fixture(scope="module")
def synth_speed():
    return load_script("experiments/synthetic_data/synth_speed.py")


class _FakeALE:
    frames = 3

    def act(self, action: int) -> int:
        end = time.process_time() + 0.002  # burn CPU time, as emulation does
        while time.process_time() < end:
            pass
        return action * 2

    def lives(self) -> int:
        return 5


def test_timed_ale_forwards_calls_and_sums_their_cpu_time(synth_speed):
    seconds: dict[str, float] = {}
    calls: dict[str, int] = {}
    ale = synth_speed._TimedALE(_FakeALE(), seconds, calls)
    assert [ale.act(a) for a in (1, 2, 3)] == [2, 4, 6]
    assert ale.lives() == 5
    assert ale.frames == 3  # attributes pass through untimed
    assert calls == {"act": 3, "lives": 1}
    assert seconds["act"] >= 0.006 - 1e-4
    assert seconds["lives"] < seconds["act"]


@pytest.mark.slow
def test_profile_splits_a_real_episode(synth_speed, capsys):
    pytest.importorskip("ale_py")
    from gabril_bench_tasks.atari.synthetic.generate import SynthSettings

    assert synth_speed.profile(["Breakout"], 1, SynthSettings(max_steps=20)) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| Breakout")]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[1] == "20"  # steps recorded
    shares = [float(c.rstrip("%")) for c in cells[3:6]]
    assert abs(sum(shares) - 100) <= 2 and shares[0] > 0  # emulation measured, shares add up
    assert int(cells[6]) > 4  # the planner emulates more than the recorded steps' own frames
