"""Execution noise for synthetic demonstrations (DART-style): the car drives a perturbed control, the data record
the expert's own.

A perfect synthetic expert never leaves its own narrow band of states, so behaviour cloning from its
demonstrations has never seen what to do once it brakes late or drifts (covariate shift). Human demonstrations,
the paper's, contain such slips and their corrections. Following DART (Laskey et al., 2017, "DART: Noise
Injection for Robust Imitation Learning"), :class:`NoisyExecution` perturbs the control that *drives* the car,
while the recorded label stays the expert's intended control at the perturbed state:

* **late reactions**: when the expert starts to brake (its first brake after at least ``onset_gap_s`` without
  one), with probability ``late_prob`` the car keeps its previous throttle and does not brake for a delay drawn
  from ``late_s``; the expert's labels in those steps say *brake*, and the states after it are closer to the
  hazard than the expert alone would get;
* **steering drift**: an Ornstein-Uhlenbeck perturbation (stationary std ``steer_sigma``, time constant
  ``steer_tau_s``) added to the executed steer, so the lanes are seen from slightly off-centre with the pure
  pursuit's correction as the label.

Runs that collide or time out are still rejected by the generator; the perturbation is drawn from its own random
generator (seeded per episode), so the scene and the traffic of an episode seed are unchanged.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import POLICY_HZ

#: Names accepted by the ``demo_noise`` task option (and :func:`noise_preset`).
NOISE_PRESETS = ("none", "dart")


@dataclass(frozen=True)
class ExecutionNoise:
    """Parameters of :class:`NoisyExecution` (see the module doc)."""

    late_prob: float = 0.5
    late_s: tuple[float, float] = (0.3, 1.0)
    onset_gap_s: float = 1.0
    steer_sigma: float = 0.03
    steer_tau_s: float = 1.0

    def key(self) -> dict[str, Any]:
        """The parameters as plain JSON (part of the data's cache key)."""
        d = asdict(self)
        d["late_s"] = list(self.late_s)
        return d


def noise_preset(name: str | None) -> ExecutionNoise | None:
    """``"none"`` (or None): no noise, the expert drives its own controls; ``"dart"``: :class:`ExecutionNoise`'s
    defaults. Raises ``ValueError`` naming the presets for anything else."""
    if name in (None, "none"):
        return None
    if name == "dart":
        return ExecutionNoise()
    raise ValueError(f"demo_noise must be one of {', '.join(NOISE_PRESETS)}, got {name!r}")


class NoisyExecution:
    """Turns the expert's control into the control the car executes, one policy step at a time."""

    def __init__(self, noise: ExecutionNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self._steer_offset = 0.0
        self._late_steps = 0
        self._held_throttle = 0.0
        self._steps_without_brake = math.inf
        self._prev_executed_throttle = 0.0
        self._decay = math.exp(-1.0 / (POLICY_HZ * noise.steer_tau_s))

    def __call__(self, control: np.ndarray) -> np.ndarray:
        """The executed control for the expert's ``control`` (a 7-vector; not modified)."""
        n = self.noise
        out = np.array(control, dtype=np.float32, copy=True)
        brakes = out[2] > 0.5
        if brakes and self._late_steps == 0 and self._steps_without_brake >= n.onset_gap_s * POLICY_HZ:
            if self.rng.random() < n.late_prob:
                self._late_steps = int(round(self.rng.uniform(*n.late_s) * POLICY_HZ))
                self._held_throttle = self._prev_executed_throttle
        self._steps_without_brake = 0 if brakes else self._steps_without_brake + 1
        if self._late_steps > 0:
            self._late_steps -= 1
            out[0], out[2], out[3] = self._held_throttle, 0.0, 0.0
        # OU drift, exact discretisation with stationary std steer_sigma
        innovation = n.steer_sigma * math.sqrt(1.0 - self._decay ** 2) * self.rng.standard_normal()
        self._steer_offset = self._decay * self._steer_offset + innovation
        out[1] = float(np.clip(out[1] + self._steer_offset, -1.0, 1.0))
        self._prev_executed_throttle = float(out[0])
        return out
