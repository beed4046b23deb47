"""Record synthetic expert demonstrations with synthetic gaze, in the official GABRIL Atari format.

Per game, :func:`synthesize_game` writes ``<out_dir>/<Game>/num_episodes_<N>_fs4_human.pt`` (through
:func:`gabril_bench.data.gabril_atari.write_gabril_atari`: atomic, with the terminal frame of every episode) plus

* ``<file>.meta.json``: the sidecar the reader merges into ``DemoSet.meta`` (``"source": "synthetic"``, the
  generator's name and version, seeds, settings, per-episode returns, speed);
* ``<file>.gaze-aux.npz``: per-step diagnostics of the gaze model (controllable-object centroid, fixation id,
  fixation kind), used by ``experiments/synthetic_data/gaze_relevance.py``. Loaders ignore it.

Recording protocol: the env is :func:`gabril_bench.envs.atari.make_atari_env` (``<Game>NoFrameskip-v4``,
sticky 0.25 per raw frame drawn from the env's RNG, max-and-skip 4, 84x84 INTER_AREA grey, Breakout fire-reset).
The expert plans on the same emulator through ``cloneState``/``restoreState`` and never touches the env's RNG,
so the recorded step is exactly a protocol step. Frame t is on screen when action t is chosen and gaze t sampled.

Determinism: episode ``e`` of game ``g`` with seed ``s`` draws its env seed, planner seed and gaze seed from
``numpy.random.SeedSequence([s, crc32(g), e])``. Episodes do not depend on how many are generated, so the first
k episodes of an N-episode file equal a k-episode file.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gabril_bench.errors import ConfigError

from .expert import LookaheadExpert, PlannerConfig
from .gaze_model import GazeConfig, GazeModel, probe_controllable

__all__ = [
    "GENERATOR_NAME", "GENERATOR_VERSION", "SynthSettings", "EpisodeRecord", "episode_seeds", "record_episode",
    "synthesize_game", "ensure_synthetic_dataset", "episode_digest", "synthetic_cache_dir", "settings_hash", "aux_path",
    "is_complete",
]

GENERATOR_NAME = "gabril-bench-synthetic-expert"
#: Bump whenever the same settings would produce different data (it is part of the cache path).
GENERATOR_VERSION = "2"  # 2: human-like idling (expert.py), no NOOP resting
DEFAULT_MAX_STEPS = 1000

ProgressArg = bool | Callable[[int], None]

#: Games whose emulation reads ALE's random generator (Stella's undriven TIA bits), which every emulated frame
#: advances: a rollout's outcome there depends on how many frames were emulated before it, so the rollout tree,
#: which emulates fewer, would change the data. They keep the original code path (``reuse=False``). Found by
#: ``scripts/synth_rng_check.py`` (the same emulator state continued with two RNG positions diverges).
RNG_DEPENDENT_GAMES = frozenset({"Qbert"})



def _uses_tree(game: str, settings: SynthSettings, reuse: bool) -> bool:
    """Whether the expert reads its rollouts from the rollout tree.

    RNG-dependent games keep the original path so that their data stay those of the code before the tree,
    unless the planner prunes (``halving_depths``): that needs the tree and changes the data of every game.
    """
    if settings.planner.halving_depths:
        return True
    return reuse and game not in RNG_DEPENDENT_GAMES


@dataclass(frozen=True)
class SynthSettings:
    """Everything (besides game and episode count) that determines the generated data."""

    seed: int = 0
    max_steps: int = DEFAULT_MAX_STEPS
    sticky_prob: float = 0.25
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    gaze: GazeConfig = field(default_factory=GazeConfig)
    probe_steps: tuple[int, ...] = (1, 3)  # hold lengths (agent steps) tried by the controllable-object probe
    probe_actions: int = 5  # at most this many actions are compared (NOOP, the current action, random others)

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "max_steps": self.max_steps, "sticky_prob": self.sticky_prob,
                "planner": self.planner.to_dict(), "gaze": self.gaze.to_dict(), "probe_steps": list(self.probe_steps),
                "probe_actions": self.probe_actions}


def settings_hash(settings: SynthSettings) -> str:
    """Short stable hash of the generator version and the settings (the cache folder name)."""
    blob = json.dumps({"generator": GENERATOR_NAME, "version": GENERATOR_VERSION, **settings.to_dict()},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def episode_seeds(seed: int, game: str, episode: int) -> tuple[int, int, int]:
    """(env seed, planner seed, gaze seed) of one episode."""
    ss = np.random.SeedSequence([int(seed), zlib.crc32(game.encode()), int(episode)])
    env_seed, planner_seed, gaze_seed = (int(v) for v in ss.generate_state(3, dtype=np.uint32))
    return env_seed, planner_seed, gaze_seed


@dataclass
class EpisodeRecord:
    """One recorded episode (T steps)."""

    frames: np.ndarray  # (T, 84, 84) uint8: frame t on screen when action t was chosen
    final_frame: np.ndarray  # (84, 84) uint8: the frame after the last step
    actions: np.ndarray  # (T,) int64
    gaze_xy: np.ndarray  # (T, 2) float32
    gaze_valid: np.ndarray  # (T,) bool
    control_xy: np.ndarray  # (T, 2) float32, NaN where no controllable object was identified
    fixation: np.ndarray  # (T,) int32
    kind: np.ndarray  # (T,) int8
    ret: float
    terminated: bool
    truncated: bool
    seconds: float  # wall clock
    cpu_seconds: float  # this process's CPU time (comparable across loaded and idle machines)
    env_seed: int


def episode_digest(rec: EpisodeRecord) -> str:
    """SHA-256 of everything a recorded episode writes (frames, actions, gaze, gaze diagnostics, outcome).

    Two implementations of the generator are interchangeable for the data exactly when their digests agree.
    """
    h = hashlib.sha256()
    for arr in (rec.frames, rec.final_frame, rec.actions, rec.gaze_xy, rec.gaze_valid, rec.control_xy,
                rec.fixation, rec.kind):
        a = np.ascontiguousarray(arr)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    h.update(json.dumps([float(rec.ret), bool(rec.terminated), bool(rec.truncated), int(rec.env_seed)]).encode())
    return h.hexdigest()


def _probe_actions(n_actions: int, current: int, k: int, rng: np.random.Generator) -> list[int]:
    if n_actions <= k:
        return list(range(n_actions))
    chosen = {0, int(current)}
    others = [a for a in rng.permutation(n_actions).tolist() if a not in chosen]
    return sorted(chosen) + others[: k - len(chosen)]


def record_episode(game: str, *, episode: int, settings: SynthSettings,
                   on_step: Callable[[int], None] | None = None, reuse: bool = True) -> EpisodeRecord:
    """Play one episode with the look-ahead expert through the protocol env and record it with gaze.

    ``reuse=False`` runs the original code path (every rollout and probe re-simulated from the root, no
    :class:`~.rollout_tree.RolloutTree`): the same bytes, more emulation; kept for comparisons. Games in
    :data:`RNG_DEPENDENT_GAMES` always run it.
    """
    from gabril_bench.envs.atari import make_atari_env

    env_seed, planner_seed, gaze_seed = episode_seeds(settings.seed, game, episode)
    env = make_atari_env(game, sticky_prob=settings.sticky_prob, max_episode_steps=settings.max_steps)
    try:
        obs, _ = env.reset(seed=env_seed)
        ale = env.unwrapped.ale
        action_set = env.unwrapped._action_set
        n_actions = int(env.action_space.n)
        reuse = _uses_tree(game, settings, reuse)
        expert = LookaheadExpert(ale, action_set, config=settings.planner, seed=planner_seed, reuse=reuse)
        gaze = GazeModel(settings.gaze, seed=gaze_seed)
        probe_rng = np.random.default_rng(gaze_seed ^ 0x5EED)
        frames, actions, gxy, gvalid, cxy, fix, kinds = [], [], [], [], [], [], []
        prev = None
        ret = 0.0
        terminated = truncated = False
        t0, c0 = time.perf_counter(), time.process_time()
        frame = obs[-1]
        for _ in range(settings.max_steps):
            ctrl_map = probe_controllable(
                ale, action_set, _probe_actions(n_actions, expert.current, settings.probe_actions, probe_rng),
                steps=settings.probe_steps, threshold=settings.gaze.control_threshold, tree=expert.tree,
            )
            a = expert.act()
            g = gaze.step(frame, prev, ctrl_map)
            frames.append(frame)
            actions.append(a)
            gxy.append((g.x, g.y))
            gvalid.append(g.valid)
            cxy.append(g.control_xy if g.control_xy is not None else (np.nan, np.nan))
            fix.append(g.fixation)
            kinds.append(g.kind)
            obs, r, terminated, truncated, _ = env.step(a)
            ret += float(r)
            expert.observe(float(r))
            prev, frame = frame, obs[-1]
            if on_step is not None:
                on_step(1)
            if terminated or truncated:
                break
        if not (terminated or truncated):
            truncated = True  # hit --max-steps
        if on_step is not None and len(actions) < settings.max_steps:
            on_step(settings.max_steps - len(actions))  # keep progress bars honest when an episode ends early
        return EpisodeRecord(
            frames=np.stack(frames), final_frame=np.asarray(frame, dtype=np.uint8).copy(),
            actions=np.asarray(actions, dtype=np.int64), gaze_xy=np.asarray(gxy, dtype=np.float32),
            gaze_valid=np.asarray(gvalid, dtype=bool), control_xy=np.asarray(cxy, dtype=np.float32),
            fixation=np.asarray(fix, dtype=np.int32), kind=np.asarray(kinds, dtype=np.int8), ret=ret,
            terminated=bool(terminated), truncated=bool(truncated and not terminated),
            seconds=time.perf_counter() - t0, cpu_seconds=time.process_time() - c0, env_seed=env_seed,
        )
    finally:
        env.close()


def play_episode(game: str, *, episode: int, settings: SynthSettings, policy: str = "expert",
                 reuse: bool = True) -> dict[str, Any]:
    """Play one episode without recording frames or gaze: ``{"return", "length", "actions", "seconds",
    "cpu_seconds"}``.

    ``policy="expert"`` takes the same actions as :func:`record_episode` (the gaze probe never changes the
    emulator or any RNG the expert or env uses); ``policy="random"`` is uniform over the minimal action set,
    on the same env seed.
    """
    from gabril_bench.envs.atari import make_atari_env

    if policy not in ("expert", "random"):
        raise ConfigError(f"policy must be 'expert' or 'random', got {policy!r}")
    env_seed, planner_seed, _ = episode_seeds(settings.seed, game, episode)
    env = make_atari_env(game, sticky_prob=settings.sticky_prob, max_episode_steps=settings.max_steps)
    try:
        env.reset(seed=env_seed)
        n_actions = int(env.action_space.n)
        expert = None
        rng = np.random.default_rng(planner_seed)
        if policy == "expert":
            expert = LookaheadExpert(env.unwrapped.ale, env.unwrapped._action_set, config=settings.planner,
                                     seed=planner_seed, reuse=_uses_tree(game, settings, reuse))
        actions: list[int] = []
        ret = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(settings.max_steps):
            a = expert.act() if expert is not None else int(rng.integers(n_actions))
            _, r, terminated, truncated, _ = env.step(a)
            ret += float(r)
            actions.append(a)
            if expert is not None:
                expert.observe(float(r))
            if terminated or truncated:
                break
        return {"return": ret, "length": len(actions), "actions": np.asarray(actions),
                "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0}
    finally:
        env.close()


def aux_path(path: str | os.PathLike) -> Path:
    """``<file>.gaze-aux.npz`` next to a data file."""
    return Path(f"{os.fspath(path)}.gaze-aux.npz")


def _save_npz_atomic(path: Path, **arrays: np.ndarray) -> None:
    import tempfile

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600; data files are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _progress_callback(progress: ProgressArg, total: int, desc: str) -> tuple[Callable[[int], None] | None, Any]:
    if callable(progress):
        return progress, None
    if not progress:
        return None, None
    from gabril_bench.progress import progress_bar

    bar = progress_bar(total=total, desc=desc, unit="step", dynamic_ncols=True)
    return bar.update, bar


def _settings(seed: int, max_steps: int, planner: PlannerConfig | None, gaze: GazeConfig | None) -> SynthSettings:
    if max_steps < 1:
        raise ConfigError(f"max_steps (--max-steps) must be >= 1, got {max_steps}")
    return SynthSettings(seed=int(seed), max_steps=int(max_steps), planner=planner or PlannerConfig(),
                         gaze=gaze or GazeConfig())


def synthesize_game(game: str, *, episodes: int, seed: int = 0, max_steps: int = DEFAULT_MAX_STEPS,
                    out_dir: str | os.PathLike, progress: ProgressArg = True,
                    planner: PlannerConfig | None = None, gaze: GazeConfig | None = None,
                    jobs: int | None = None) -> Path:
    """Generate ``episodes`` synthetic expert episodes of ``game``; return the written ``.pt`` path.

    Writes ``out_dir/<Game>/num_episodes_<episodes>_fs4_human.pt`` (official layout, terminal frames
    included), its ``.meta.json`` sidecar (``"source": "synthetic"``) and ``.gaze-aux.npz`` diagnostics.
    Episodes stop at ``max_steps`` agent steps (then marked truncated). ``progress``: True for a tqdm bar,
    False for none, or a callable receiving step increments. ``planner``/``gaze`` override the defaults
    (:class:`PlannerConfig`, :class:`GazeConfig`); the defaults are what the docs measure. ``jobs``: episodes
    recorded in parallel processes (None: one per available core, at most ``episodes``); the bytes written do
    not depend on it.
    """
    from gabril_bench.envs.atari_games import canonical_game

    game = canonical_game(game)
    if episodes < 1:
        raise ConfigError(f"episodes (--episodes) must be >= 1, got {episodes}")
    return _synthesize(game, episodes, _settings(seed, max_steps, planner, gaze), out_dir, progress, jobs)


def available_cores() -> int:
    """Cores this process may run on (its affinity mask, which containers and ``taskset`` narrow)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def default_jobs(episodes: int) -> int:
    """Processes for generating ``episodes`` episodes: one per available core (episodes are independent)."""
    return max(1, min(episodes, available_cores()))


def _record_one(game: str, episode: int, settings: SynthSettings, reuse: bool = True) -> EpisodeRecord:
    import ale_py

    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)  # no ALE banner per worker
    return record_episode(game, episode=episode, settings=settings, reuse=reuse)


def _record_episodes(game: str, episodes: int, settings: SynthSettings, progress: ProgressArg,
                     jobs: int | None, reuse: bool = True) -> list[EpisodeRecord]:
    """Record episodes ``0..episodes-1``, in ``jobs`` processes when more than one.

    Episodes draw their seeds from (seed, game, episode) only, so the result is the same for every ``jobs``.
    With several processes the progress callback advances per finished episode, not per step.
    """
    jobs = default_jobs(episodes) if jobs is None else int(jobs)
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1, got {jobs}")
    on_step, bar = _progress_callback(progress, episodes * settings.max_steps, game)
    try:
        if jobs == 1 or episodes == 1:
            return [record_episode(game, episode=e, settings=settings, on_step=on_step, reuse=reuse)
                    for e in range(episodes)]
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn: the caller may hold torch's thread pools, which do not survive a fork.
        with ProcessPoolExecutor(max_workers=min(jobs, episodes), mp_context=mp.get_context("spawn")) as pool:
            futs = {pool.submit(_record_one, game, e, settings, reuse): e for e in range(episodes)}
            out: dict[int, EpisodeRecord] = {}
            for fut in as_completed(futs):
                out[futs[fut]] = fut.result()
                if on_step is not None:
                    on_step(settings.max_steps)
        return [out[e] for e in range(episodes)]
    finally:
        if bar is not None:
            bar.close()


def _synthesize(game: str, episodes: int, settings: SynthSettings, out_dir: str | os.PathLike,
                progress: ProgressArg, jobs: int | None = None) -> Path:
    recs = _record_episodes(game, episodes, settings, progress, jobs)
    return write_records(game, recs, settings, out_dir)


def write_records(game: str, recs: list[EpisodeRecord], settings: SynthSettings, out_dir: str | os.PathLike
                  ) -> Path:
    """Write recorded episodes ``0..len(recs)-1`` of ``game`` (data file, sidecar, gaze diagnostics); the path."""
    from gabril_bench.data.demos import DemoSet
    from gabril_bench.data.gabril_atari import gabril_atari_path, write_gabril_atari

    episodes = len(recs)
    lengths = np.array([len(r.actions) for r in recs], dtype=np.int64)
    term = np.zeros(int(lengths.sum()), bool)
    trunc = np.zeros(int(lengths.sum()), bool)
    ends = np.cumsum(lengths) - 1
    term[ends] = [r.terminated for r in recs]
    trunc[ends] = [r.truncated for r in recs]
    demo = DemoSet(
        frames=np.concatenate([r.frames for r in recs]), actions=np.concatenate([r.actions for r in recs]),
        gaze_xy=np.concatenate([r.gaze_xy for r in recs]), gaze_valid=np.concatenate([r.gaze_valid for r in recs]),
        lengths=lengths, returns=np.array([r.ret for r in recs]), terminated=term, truncated=trunc,
        meta={"game": game},
    )
    acts = [r.actions for r in recs]
    repeats = sum(int((a[1:] == a[:-1]).sum()) for a in acts)
    pairs = sum(max(len(a) - 1, 0) for a in acts)
    seconds = sum(r.seconds for r in recs)
    cpu = sum(r.cpu_seconds for r in recs)
    meta = {
        "source": "synthetic",
        "generator": {"name": GENERATOR_NAME, "version": GENERATOR_VERSION},
        "game": game,
        "settings": settings.to_dict(),
        "settings_hash": settings_hash(settings),
        "env_seeds": [r.env_seed for r in recs],
        "episode_returns": [r.ret for r in recs],
        "episode_lengths": lengths.tolist(),
        "episode_truncated_by_cap": [bool(r.truncated) for r in recs],
        "p_repeat_action": repeats / pairs if pairs else None,
        "gaze_valid_fraction": float(demo.gaze_valid.mean()),
        "agent_steps_per_s": float(lengths.sum() / seconds) if seconds > 0 else None,
        "agent_steps_per_cpu_s": float(lengths.sum() / cpu) if cpu > 0 else None,
        "seconds": seconds,
        "protocol": {"env": f"{game}NoFrameskip-v4", "frame_skip": 4, "sticky_prob": settings.sticky_prob,
                     "frame": "84x84 grey INTER_AREA, max of raw frames 3-4", "noop_max": 0},
        "complete": True,
    }
    path = gabril_atari_path(out_dir, game, episodes)
    # The aux file first, the sidecar (written last by the writer) marks the set complete.
    _save_npz_atomic(aux_path(path), control_xy=np.concatenate([r.control_xy for r in recs]),
                     fixation=np.concatenate([r.fixation for r in recs]),
                     kind=np.concatenate([r.kind for r in recs]))
    write_gabril_atari(demo, path, final_frames=np.stack([r.final_frame for r in recs]), meta=meta)
    return path


# ------------------------------------------------------------------------------------ cache
def synthetic_cache_dir(settings: SynthSettings, data_root: str | os.PathLike | None = None) -> Path:
    """``<data_root>/synthetic/v<version>/<settings-hash>/``: a data root in the official layout."""
    from gabril_bench.data.roots import data_root as resolve_root

    return resolve_root(data_root) / "synthetic" / f"v{GENERATOR_VERSION}" / settings_hash(settings)


def is_complete(path: str | os.PathLike, settings: SynthSettings | None = None) -> bool:
    """True when ``path`` and its sidecar exist and the sidecar marks a complete synthetic set (of ``settings``)."""
    from gabril_bench.data.gabril_atari import sidecar_path

    path = Path(path)
    side = sidecar_path(path)
    if not (path.is_file() and side.is_file() and aux_path(path).is_file()):
        return False
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if not (isinstance(meta, dict) and meta.get("source") == "synthetic" and meta.get("complete") is True):
        return False
    # The sidecar is replaced after the data file; a data file newer than its sidecar was cut off mid-rewrite.
    if path.stat().st_mtime_ns > side.stat().st_mtime_ns:
        return False
    return settings is None or meta.get("settings_hash") == settings_hash(settings)


def find_cached(root: Path, game: str, episodes: int, settings: SynthSettings) -> Path | None:
    """A complete cached file of ``game`` with at least ``episodes`` episodes (the smallest such), or None.

    Episode ``e`` depends only on (seed, game, e), so the first ``episodes`` episodes of a larger file are the
    same bytes as an ``episodes``-episode file: callers take the first ``episodes``.
    """
    from gabril_bench.data.gabril_atari import gabril_atari_path

    exact = gabril_atari_path(root, game, episodes)
    if is_complete(exact, settings):
        return exact
    folder = root / game
    if not folder.is_dir():
        return None
    found: list[tuple[int, Path]] = []
    for p in folder.glob("num_episodes_*_fs4_human.pt"):
        try:
            n = int(p.name.split("_")[2])
        except (IndexError, ValueError):
            continue
        if n >= episodes and is_complete(p, settings):
            found.append((n, p))
    return min(found)[1] if found else None


def ensure_synthetic_dataset(game: str, *, episodes: int, seed: int = 0, max_steps: int = DEFAULT_MAX_STEPS,
                             data_root: str | os.PathLike | None = None, progress: ProgressArg = True,
                             planner: PlannerConfig | None = None, gaze: GazeConfig | None = None,
                             jobs: int | None = None) -> Path:
    """A cached synthetic data file holding at least ``episodes`` episodes (use the first ``episodes``).

    Looks in the cache, then in the data shipped with the package (:mod:`.bundle`), and generates the data
    only when neither has it.

    Cache: ``<data_root>/synthetic/v<generator-version>/<settings-hash>/<Game>/num_episodes_<N>_fs4_human.pt``
    (``data_root`` resolves as :func:`gabril_bench.data.roots.data_root`). Files are written atomically and the
    sidecar last, so an interrupted run is regenerated, never mistaken for a complete one. Episodes are
    generated on every core by default (``jobs``).
    """
    from gabril_bench.envs.atari_games import canonical_game

    game = canonical_game(game)
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    settings = _settings(seed, max_steps, planner, gaze)
    root = synthetic_cache_dir(settings, data_root)
    cached = find_cached(root, game, episodes, settings)
    if cached is not None:
        return cached
    from .bundle import install_bundled

    installed = install_bundled(settings_hash(settings), game, episodes, root)
    if installed is not None and is_complete(installed, settings):
        if progress:
            print(f"using the pre-generated synthetic demonstrations for {game} shipped with gabril-bench "
                  f"(cached at {installed})", flush=True)
        return installed
    if progress:
        where = "" if progress is not True else f", cached at {root}"
        print(f"generating synthetic demonstrations for {game}: {episodes} episodes of at most {max_steps} "
              f"steps, {min(default_jobs(episodes) if jobs is None else jobs, episodes)} processes{where}",
              flush=True)
    return _synthesize(game, episodes, settings, root, progress, jobs)
