"""A synthetic eye tracker for the expert driver.

The expert reports, every step, the *attention targets* its decision depended on (:class:`.expert.Target`:
the leader, crossing traffic it checks for a gap, target-lane vehicles of a merge or lane change, broken-down cars,
the stop line, the lane ahead and far ahead, and, weakly, other traffic in view). The gaze model turns them into a
60 Hz-tracker-like sequence sampled at the policy rate (10 Hz):

* **Fixations** on one target at a time, chosen with probability proportional to its weight (halved for the target
  just left: inhibition of return). A fixation lasts 200-600 ms (a gamma-distributed duration, clipped), i.e.
  2-6 samples, and follows a moving target (smooth pursuit), with a per-fixation landing offset (~1 % of the
  frame) and slow drift.
* **Saccades** between fixations: the first sample of a new fixation undershoots (85 % of the way), as saccades do.
* **Tracker noise**: Gaussian, sigma 0.6 % of the frame, on every sample.
* **Missing samples**: blinks (about 15 per minute, 100-300 ms each) and 1 % isolated dropouts. The CARLA
  recorder holds the last valid sample; :func:`to_carla_gaze` encodes them like that (third entry = step of the
  last valid sample; ``(0.5, 0.5, 0)`` before the first one).

Positions are projected with the renderer's own world-to-image transform, so a fixated vehicle is where the
frame shows it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import POLICY_HZ


@dataclass(frozen=True)
class GazeParams:
    dwell_ms: tuple[float, float] = (200.0, 600.0)
    dwell_gamma: tuple[float, float] = (4.0, 85.0)  # shape, scale [ms] (+ 60 ms), then clipped to dwell_ms
    landing_sigma: float = 0.012  # per-fixation offset from the target centre (fraction of the frame)
    drift_sigma: float = 0.003  # per-sample random walk during a fixation
    tracker_sigma: float = 0.006  # per-sample measurement noise
    saccade_gain: float = 0.85  # first sample of a fixation: fraction of the way to the target
    inhibition: float = 0.5  # weight factor for the target just left
    blinks_per_min: float = 15.0
    blink_ms: tuple[float, float] = (100.0, 300.0)
    dropout: float = 0.01
    margin: float = 0.02  # targets must project inside the frame (with this margin) to be fixated


class SyntheticDrivingGaze:
    """Stateful gaze generator; :meth:`step` once per policy step, after the frame is rendered."""

    def __init__(self, rng: np.random.Generator, params: GazeParams | None = None, hz: int = POLICY_HZ) -> None:
        self.rng = rng
        self.p = params or GazeParams()
        self.hz = hz
        self.reset()

    def reset(self) -> None:
        self.key = None
        self.prev_key = None
        self.left = 0  # samples left in the current fixation
        self.offset = np.zeros(2)
        self.pos = np.array([0.5, 0.5])
        self.blink_left = 0
        self.fresh = False

    def _dwell_steps(self) -> int:
        shape, scale = self.p.dwell_gamma
        ms = float(np.clip(self.rng.gamma(shape, scale) + 60.0, *self.p.dwell_ms))
        return max(1, int(round(ms * self.hz / 1000.0)))

    def _choose(self, cands: list) -> None:
        w = np.array([c[2] for c in cands], dtype=np.float64)
        for k, c in enumerate(cands):
            if c[0] == self.key:
                w[k] *= self.p.inhibition
        k = int(self.rng.choice(len(cands), p=w / w.sum()))
        self.prev_key, self.key = self.key, cands[k][0]
        self.left = self._dwell_steps()
        self.offset = self.rng.normal(0.0, self.p.landing_sigma, 2)
        self.fresh = True

    def step(self, targets, renderer) -> tuple[float, float, bool]:
        """One sample ``(x, y, valid)`` in normalised image coordinates for the current frame."""
        p = self.p
        cands = []
        if targets:
            pts = renderer.world_to_normalized(np.array([t.position for t in targets], dtype=np.float64))
            for t, xy in zip(targets, pts):
                if -p.margin <= xy[0] <= 1 + p.margin and -p.margin <= xy[1] <= 1 + p.margin:
                    cands.append((t.key, xy, float(t.weight)))
        current = next((c for c in cands if c[0] == self.key), None)
        if self.left <= 0 or current is None:
            if cands:
                self._choose(cands)
                current = next(c for c in cands if c[0] == self.key)
        self.left -= 1
        if current is not None:
            goal = current[1] + self.offset
            if self.fresh:
                self.pos = self.pos + p.saccade_gain * (goal - self.pos)
                self.fresh = False
            else:
                self.offset = self.offset + self.rng.normal(0.0, p.drift_sigma, 2)
                self.pos = goal + self.rng.normal(0.0, p.drift_sigma, 2)
        sample = np.clip(self.pos + self.rng.normal(0.0, p.tracker_sigma, 2), 0.0, 1.0)
        # missing samples
        valid = True
        if self.blink_left > 0:
            self.blink_left -= 1
            valid = False
        elif self.rng.uniform() < p.blinks_per_min / 60.0 / self.hz:
            ms = self.rng.uniform(*p.blink_ms)
            self.blink_left = max(1, int(round(ms * self.hz / 1000.0))) - 1
            valid = False
        elif self.rng.uniform() < p.dropout:
            valid = False
        return float(sample[0]), float(sample[1]), valid


def to_carla_gaze(samples: list[tuple[float, float, bool]]) -> list[tuple[float, float, int]]:
    """Encode samples as the official CARLA recorder does: ``(x, y, step_of_last_valid)``, holding the last
    valid sample through missing ones; ``(0.5, 0.5, 0)`` until the first valid sample."""
    out = []
    last = (0.5, 0.5, 0)
    for t, (x, y, valid) in enumerate(samples):
        if valid:
            last = (float(x), float(y), t)
        out.append(last)
    return out
