"""GABRIL: BC plus a regulariser pulling the final activation map towards the human gaze mask.

Parameters (notes section 4):

* ``lam``: weight of L_GP. Atari 10. Driving: the paper states 1e-4, the official CARLA code uses 10
  (notes 8.5); the driving default follows the paper, preset ``official-carla`` gives 10.
* ``beta``: softmax temperature on the channel-summed |z| (50).
* ``target``: ``"reg"`` (human masks; default, as the paper describes) or ``"teacher"`` (a pretrained
  gaze predictor's masks on every frame; the official Atari script's default, notes 4/8.6).
* ``distance``: ``mse`` (default), ``kl``, ``tv`` or ``js`` (sum-normalised with detached normalisers).
* ``norm``: per-sample normalisation of the predicted map: ``max`` (Atari) or ``minmax`` (driving).
"""

from dataclasses import dataclass

from gabril_bench.params import MethodParams
from gabril_bench.registry import MethodRequirements, MethodSpec


@dataclass(frozen=True)
class GabrilParams(MethodParams):
    lam: float = 10.0
    beta: float = 50.0
    target: str = "reg"
    distance: str = "mse"
    norm: str = "max"

    DOMAIN_DEFAULTS = {"atari": {"norm": "max"}, "driving": {"lam": 1e-4, "norm": "minmax"}}
    PRESETS = {
        "official-atari": {"target": "teacher"},
        "official-carla": {"lam": 10.0, "norm": "minmax"},
    }

    def __post_init__(self) -> None:
        from gabril_bench.errors import ConfigError

        if self.target not in ("reg", "teacher"):
            raise ConfigError(f"gabril: target must be 'reg' or 'teacher', got {self.target!r}")
        if self.distance not in ("mse", "kl", "tv", "js"):
            raise ConfigError(f"gabril: distance must be mse, kl, tv or js, got {self.distance!r}")
        if self.norm not in ("max", "minmax"):
            raise ConfigError(f"gabril: norm must be 'max' or 'minmax', got {self.norm!r}")


SPEC = MethodSpec(
    name="gabril",
    display_name="GABRIL",
    version="1.1",
    summary="Gaze-based regularisation of the final activation map (the paper's method)",
    factory="gabril_bench_methods.gabril.model:Gabril",
    params=GabrilParams,
    requirements=MethodRequirements(train_gaze=True),
    family="regularization",
    order=60,
)
