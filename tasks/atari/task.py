"""The Atari task object: data lookup (real GABRIL files, else the embedded synthetic set) and evaluation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gabril_bench.errors import ConfigError, DataNotFoundError
from gabril_bench.task import DataRequest, EpisodeResult, PolicyFn, TaskBase, TaskInfo

# Synthetic demonstrations per budget: (episodes, agent-step cap per episode).
SYNTHETIC_SETTINGS = {"smoke": (2, 150), "quick": (6, 1000), "starter": (6, 1000), "ci": (6, 1000),
                      "paper": (20, 5000)}
FRAME_STACK = 1  # the official Atari default (docs/fidelity.md#atari-preprocessing)


class AtariTask(TaskBase):
    """One game in one variant. Real data wins when present under the data root."""

    def __init__(self, spec):
        self.spec = spec
        self.game: str = spec.options["game"]
        self.variant: str = spec.options["variant"]
        self.stack: int = int(spec.options.get("stack", FRAME_STACK))
        # How the reader treats missing gaze in a real file: None = official clipping (or the file's sidecar)
        self.missing_gaze: str | None = spec.options.get("missing_gaze")
        # The official --randomness: a confounded sample shows a random action's digit with this probability.
        self.randomness: float = float(spec.options.get("randomness", 0.0))
        # Gaze rewritten before anything is built from it (gaze_variants.py); None: the recorded gaze.
        self.gaze_variant = None
        if spec.options.get("gaze_variant") is not None:
            from .gaze_variants import parse_gaze_variant

            self.gaze_variant = parse_gaze_variant(spec.options["gaze_variant"])
        # A named setting of the synthetic expert (expert_presets.py); None: the default expert. An unknown
        # name fails here, before any cell starts.
        self.expert: str | None = spec.options.get("expert")
        self.expert_overrides: dict[str, Any] | None = None
        if self.expert is not None:
            from .expert_presets import expert_overrides

            self.expert_overrides = expert_overrides(self.expert)

    def info(self) -> TaskInfo:
        from gabril_bench.envs.atari_games import NUM_ACTIONS

        # The table spares a plan (and a dry run) the emulator's start-up; another ALE game asks the emulator.
        actions = NUM_ACTIONS.get(self.game)
        if actions is None:
            from gabril_bench.envs.atari import num_actions

            actions = num_actions(self.game)
        return TaskInfo(domain="atari", obs_shape=(self.stack, 84, 84), discrete=True,
                        num_actions=actions, name=self.spec.name, drop_first=True,
                        confounded=self.variant == "confounded", val_ratio=0.95,
                        confound_randomness=self.randomness)

    def artefact_scope(self) -> tuple[str, str]:
        """Artefacts are named and shared per game and variant."""
        return self.game, self.variant

    def availability(self) -> tuple[bool, str]:
        return True, ""

    # ----------------------------------------------------------------- data
    def _real_file(self, request: DataRequest) -> Path | None:
        from gabril_bench.data.gabril_atari import find_gabril_atari
        from gabril_bench.data.roots import data_root

        root = data_root(request.data_root)
        found = find_gabril_atari(root / "gabril-atari", self.game) or find_gabril_atari(root, self.game)
        if found is not None and self.expert is not None:  # the preset would be silently ignored on human data
            raise ConfigError(f"{self.spec.name} sets the synthetic expert ({self.expert!r}), but real data for "
                              f"{self.game} is under the data root ({found}); run the plain task "
                              f"({self.game}-{self.variant}-v0) on real data, or point --data-root elsewhere")
        return found

    def _synthetic_settings(self, request: DataRequest) -> dict[str, Any]:
        episodes, max_steps = SYNTHETIC_SETTINGS.get(request.budget, SYNTHETIC_SETTINGS["quick"])
        if request.num_episodes is not None:
            episodes = request.num_episodes
        return {"game": self.game, "episodes": episodes, "max_steps": max_steps, "seed": 0}

    def _planner(self):
        """The synthetic expert's planner settings: None for the default, else this task's preset applied."""
        if self.expert_overrides is None:
            return None
        from gabril_bench_tasks.atari.synthetic.expert import PlannerConfig

        return PlannerConfig(**self.expert_overrides)

    def data_identity(self, request: DataRequest) -> dict[str, Any]:
        ident = self._source_identity(request)
        if self.gaze_variant is not None:  # only then, so the keys of the plain tasks stay as they were
            ident["gaze_variant"] = self.gaze_variant.text
        if self.expert is not None:  # the overrides too, so redefining a preset makes its cells stale
            ident["expert"] = {"preset": self.expert, "planner": dict(self.expert_overrides)}
        return ident

    def _source_identity(self, request: DataRequest) -> dict[str, Any]:
        path = self._real_file(request)
        if path is not None:
            from gabril_bench.data.gabril_atari import missing_gaze_rule

            st = path.stat()
            return {"source": "real", "file": path.name, "bytes": st.st_size,
                    "num_episodes": request.num_episodes, "gaze_fraction": request.gaze_fraction,
                    "missing_gaze": missing_gaze_rule(path, self.missing_gaze)}
        try:
            from gabril_bench_tasks.atari.synthetic.generate import GENERATOR_VERSION
        except ImportError as exc:  # a broken install: a placeholder version would silently change every key
            raise ConfigError(f"the synthetic Atari generator cannot be imported ({exc}); the data identity of "
                              f"{self.spec.name} needs its version. Reinstall gabril-bench (pip install -e .) "
                              "or put real data under the data root (gabril-bench data --help)") from exc
        return {"source": "synthetic", "generator": GENERATOR_VERSION, **self._synthetic_settings(request),
                "gaze_fraction": request.gaze_fraction}

    def load_demos(self, request: DataRequest, progress: bool = True):
        from gabril_bench.data.gabril_atari import read_gabril_atari
        from gabril_bench.data.roots import data_root

        path = self._real_file(request)
        synthetic = path is None
        if synthetic:
            try:
                from gabril_bench_tasks.atari.synthetic.generate import ensure_synthetic_dataset
            except ImportError:
                root = data_root(request.data_root)
                raise DataNotFoundError(
                    f"no GABRIL Atari data for {self.game}: looked for {root}/<gabril-atari/>{self.game}/"
                    f"num_episodes_<N>_fs4_human.pt. Put the official dataset there (or pass --data-root / set "
                    f"GABRIL_BENCH_DATA), or generate data with `gabril-bench data synthesize`."
                ) from None
            s = self._synthetic_settings(request)
            path = ensure_synthetic_dataset(self.game, episodes=s["episodes"], seed=s["seed"],
                                            max_steps=s["max_steps"], data_root=request.data_root, progress=progress,
                                            planner=self._planner())
        # the official loader clips gaze to [0, 1]; missing_gaze="invalid" marks values <= -1 missing instead
        demo = read_gabril_atari(path, clip_gaze=True, missing_gaze=self.missing_gaze)
        if synthetic:  # the cache may hold a larger file; its first episodes are the requested set
            n = s["episodes"]
        else:
            n = request.num_episodes if request.num_episodes is not None else min(20, demo.num_episodes)
        demo = demo.first_episodes(min(n, demo.num_episodes)) if n < demo.num_episodes else demo
        if self.gaze_variant is not None:
            from .gaze_variants import apply_gaze_variant

            demo = apply_gaze_variant(demo, self.gaze_variant)
        return demo

    # ------------------------------------------------------------ evaluation
    def evaluate(self, policy: PolicyFn, *, episodes: int, seed: int, max_steps: int | None = None,
                 progress: bool = True) -> list[EpisodeResult]:
        from gabril_bench.envs.vector_eval import evaluate_atari

        return evaluate_atari(policy, self.game, episodes=episodes, seed=seed, frame_stack=self.stack,
                              confounded=self.variant == "confounded", confound_randomness=self.randomness,
                              max_episode_steps=max_steps or 5000,
                              progress=progress)
