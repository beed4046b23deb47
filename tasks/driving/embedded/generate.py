"""Synthetic driving demonstrations (expert + synthetic gaze) in the official GABRIL CARLA layout.

``<data_root>/synthetic-driving/v<GENERATOR_VERSION>/<hash>/route_<id>/seed_<s>/{observations.pt, actions.pt,
gaze.pt, stats.json}`` plus ``metadata.json`` (``"source": "synthetic"``). ``<hash>`` covers everything that
changes the data: the generator version, the split's scenario definitions, the generation seed and the demo
length cap. Within one cache folder, episode ``i`` of a route always comes out the same (its environment seed is
``200 + i + 1000 * seed``, as the official demonstrations use seeds 200..219), so asking for more episodes later
only adds folders. Each episode is written to a temporary folder and renamed into place (atomic: a reader never
sees half an episode; a crash leaves only a ``.tmp-*`` folder, ignored and cleaned up next time).

Expert runs that collide or time out are **rejected** and retried with the environment seed ``+ 50000 * k``
(k = 1, 2, 3); the folder name is the seed actually used, and ``metadata.json`` maps episode index -> seed.
Frames are stored RGB ``(T, 180, 320, 3)``; the reader grayscales them (channel mean), as for the real data.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import DEMO_START_SEED, FRAME_H, FRAME_W, GENERATOR_VERSION, POLICY_HZ
from .demo_noise import NoisyExecution, noise_preset
from .scenarios import BY_ROUTE_ID, SCENARIO_NAMES, ScenarioSpec, scenarios

CACHE_DIR = "synthetic-driving"
RETRY_SEED_STRIDE = 50000
MAX_RETRIES = 3


def _select(split: str, routes: Sequence[int | str] | None) -> list[ScenarioSpec]:
    specs = list(scenarios(split))
    if routes is None:
        return specs
    out = []
    for r in routes:
        if isinstance(r, str) and r in SCENARIO_NAMES:
            out.append(next(s for s in specs if s.name == r))
            continue
        rid = int(r)
        if rid not in BY_ROUTE_ID or BY_ROUTE_ID[rid].split != split:
            known = ", ".join(f"{s.route_id} ({s.name})" for s in specs)
            raise ValueError(f"route {r!r} is not a {split} route of the embedded backend; {split} routes: {known}")
        out.append(BY_ROUTE_ID[rid])
    return out


def cache_key(split: str, seed: int, max_demo_steps: int | None, confounded: bool = False,
              demo_noise: str = "none", expert_brake: str = "pwm") -> dict[str, Any]:
    """Everything that determines the generated data (hashed into the cache folder name). ``confounded``: the
    frames show the previous control (:func:`.env.draw_control_indicator`), a data set of its own.
    ``demo_noise``: a :data:`.demo_noise.NOISE_PRESETS` name; its parameters enter the key unless it is "none"
    (so data made before the option existed keep their folders). ``expert_brake``: the expert's
    ``brake_encoding`` (:data:`.expert.BRAKE_ENCODINGS`), in the key unless it is the default "pwm"."""
    key = {"generator": "gabril_bench.driving.embedded", "version": GENERATOR_VERSION, "split": split,
           "seed": int(seed), "max_demo_steps": max_demo_steps, "policy_hz": POLICY_HZ,
           "confounded": bool(confounded),
           "frame": [FRAME_H, FRAME_W], "scenarios": {s.key: s.fingerprint() for s in scenarios(split)}}
    noise = noise_preset(demo_noise)
    if noise is not None:
        key["demo_noise"] = {"preset": demo_noise, **noise.key()}
    if expert_brake != "pwm":
        from .expert import BRAKE_OFF_NEED, BRAKE_ON_NEED

        key["expert_brake"] = {"encoding": expert_brake, "on": BRAKE_ON_NEED, "off": BRAKE_OFF_NEED}
    return key


def cache_dir(split: str, *, seed: int = 0, max_demo_steps: int | None = None,
              out_dir: str | os.PathLike | None = None, confounded: bool = False,
              demo_noise: str = "none", expert_brake: str = "pwm") -> Path:
    """The dataset folder ``<root>/synthetic-driving/v<ver>/<hash>`` (root: ``out_dir`` or the data root)."""
    from gabril_bench.data.roots import data_root

    key = cache_key(split, seed, max_demo_steps, confounded, demo_noise, expert_brake)
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return data_root(out_dir) / CACHE_DIR / f"v{GENERATOR_VERSION}" / digest


def episode_seed(index: int, seed: int, attempt: int = 0) -> int:
    return DEMO_START_SEED + int(index) + 1000 * int(seed) + RETRY_SEED_STRIDE * int(attempt)


def existing_episodes(root: Path) -> dict[int, dict[int, dict[str, Any]]]:
    """route id -> episode index -> {seed, stats} for the complete episode folders under ``root``."""
    out: dict[int, dict[int, dict[str, Any]]] = {}
    if not root.is_dir():
        return out
    for rdir in root.glob("route_*"):
        try:
            rid = int(rdir.name.split("_", 1)[1])
        except ValueError:
            continue
        for sdir in rdir.glob("seed_*"):
            stats_file = sdir / "stats.json"
            if not stats_file.is_file():
                continue
            try:
                stats = json.loads(stats_file.read_text())
                idx = int(stats["embedded"]["episode_index"])
                seed = int(sdir.name.split("_", 1)[1])
            except (ValueError, KeyError, TypeError, json.JSONDecodeError):
                continue
            out.setdefault(rid, {})[idx] = {"seed": seed, "stats": stats}
    return out


def _clean_tmp(root: Path) -> None:
    for rdir in root.glob("route_*"):
        for tmp in rdir.glob(".tmp-*"):
            shutil.rmtree(tmp, ignore_errors=True)


def generate_episode(spec: ScenarioSpec, env_seed: int, *, max_demo_steps: int | None = None,
                     confounded: bool = False, demo_noise: str = "none",
                     expert_brake: str = "pwm") -> dict[str, Any]:
    """One expert route run with synthetic gaze: frames (RGB), controls, CARLA gaze list, timestamps, stats.

    With ``confounded`` frame t shows control t-1 (zeros at t = 0), drawn by the same environment code that
    draws the agent's previous control in evaluation. With ``demo_noise`` other than "none" the car executes
    a perturbed control (:class:`.demo_noise.NoisyExecution`) while ``actions`` record the expert's; the
    confounded indicator shows the executed one, as in evaluation it shows what the car did."""
    from .env import EmbeddedDrivingEnv
    from .expert import ExpertDriver
    from .gaze_model import SyntheticDrivingGaze, to_carla_gaze

    env = EmbeddedDrivingEnv(spec, confounded=confounded)
    env.reset(env_seed)
    expert = ExpertDriver(env, brake_encoding=expert_brake)
    gaze = SyntheticDrivingGaze(np.random.default_rng(np.random.SeedSequence([env_seed, spec.route_id, 7])))
    noise = noise_preset(demo_noise)
    # its own generator: the scene, the traffic and the gaze of an episode seed do not depend on the noise
    execute = (NoisyExecution(noise, np.random.default_rng(np.random.SeedSequence([env_seed, spec.route_id, 11])))
               if noise is not None else None)
    frames, controls, samples = [], [], []
    while not env.done and (max_demo_steps is None or env.steps < max_demo_steps):
        control = expert.act()
        frames.append(env.last_rgb.copy())
        controls.append(control)
        samples.append(gaze.step(expert.targets, env.renderer))
        env.step(control if execute is None else execute(control))
    run = env.route_run()
    stats = env.stats_json()
    return {"frames": np.stack(frames), "actions": np.stack(controls).astype(np.float32),
            "gaze": to_carla_gaze(samples), "timestamps": [t / POLICY_HZ for t in range(len(frames))],
            "stats": stats, "route_run": run, "truncated": not env.done}


def _acceptable(ep: dict[str, Any]) -> bool:
    run = ep["route_run"]
    inf = run.infractions
    if inf.get("collisions_vehicle") or inf.get("collisions_layout"):
        return False
    return ep["truncated"] or run.status == "Completed"


def synthesize_driving(split: str = "seen", *, episodes_per_route: int = 20, seed: int = 0,
                       out_dir: str | os.PathLike | None = None, progress: bool = True,
                       routes: Sequence[int | str] | None = None, max_demo_steps: int | None = None,
                       confounded: bool = False, demo_noise: str = "none", expert_brake: str = "pwm") -> Path:
    """Generate (or reuse) expert demonstrations for the routes of ``split``; return the dataset folder.

    Args:
        split: ``"seen"`` (the training routes) or ``"unseen"``.
        episodes_per_route: demonstrations per route (episode indices 0..n-1).
        seed: generation seed (environment seeds ``200 + i + 1000 * seed``).
        out_dir: root under which ``synthetic-driving/v<ver>/<hash>/`` lives (default: the data root).
        progress: print one line per episode.
        routes: route ids or scenario names to generate (default: all routes of the split).
        max_demo_steps: cut demonstrations after this many steps (short smoke-budget demos); None = whole route.
        confounded: frames show the previous control (the confounded variant; its own cache folder). The expert
            does not read the frames, so its controls and gaze are those of the normal data set.
        demo_noise: ``"none"`` (the expert drives its own controls) or ``"dart"`` (execution noise, see
            :mod:`.demo_noise`; labels stay the expert's). Its own cache folder.
        expert_brake: the expert's brake encoding, ``"pwm"`` or ``"hysteresis"`` (:class:`.expert.ExpertDriver`).
            Its own cache folder.

    Returns:
        The folder holding ``route_<id>/seed_<s>/`` (pass it to ``read_gabril_carla``) and ``metadata.json``.
    """
    from gabril_bench.data.gabril_carla import write_gabril_carla_episode
    from gabril_bench.data.safe_load import atomic_write_text

    if episodes_per_route < 0:
        raise ValueError(f"episodes_per_route must be >= 0, got {episodes_per_route}")
    specs = _select(split, routes)
    root = cache_dir(split, seed=seed, max_demo_steps=max_demo_steps, out_dir=out_dir, confounded=confounded,
                     demo_noise=demo_noise, expert_brake=expert_brake)
    root.mkdir(parents=True, exist_ok=True)
    _clean_tmp(root)
    have = existing_episodes(root)
    for spec in specs:
        rdir = root / f"route_{spec.route_id}"
        rdir.mkdir(exist_ok=True)
        for i in range(episodes_per_route):
            if i in have.get(spec.route_id, {}):
                continue
            ep = None
            for attempt in range(MAX_RETRIES + 1):
                env_seed = episode_seed(i, seed, attempt)
                ep = generate_episode(spec, env_seed, max_demo_steps=max_demo_steps, confounded=confounded,
                                      demo_noise=demo_noise, expert_brake=expert_brake)
                if _acceptable(ep):
                    break
                if progress:
                    print(f"[synthetic-driving] {spec.key} episode {i}: expert run with seed {env_seed} rejected "
                          f"({ep['route_run'].status}); retrying", flush=True)
            ep["stats"]["embedded"].update(episode_index=i, attempt=attempt, accepted=_acceptable(ep),
                                           source="synthetic", truncated=ep["truncated"])
            tmp = rdir / f".tmp-{env_seed}-{os.getpid()}"
            shutil.rmtree(tmp, ignore_errors=True)
            write_gabril_carla_episode(tmp, ep["frames"], ep["actions"], ep["gaze"], ep["timestamps"],
                                       stats=ep["stats"])
            final = rdir / f"seed_{env_seed}"
            try:
                os.replace(tmp, final)
            except OSError:  # another process wrote the same episode first
                shutil.rmtree(tmp, ignore_errors=True)
            have.setdefault(spec.route_id, {})[i] = {"seed": env_seed, "stats": ep["stats"]}
            if progress:
                r = ep["route_run"]
                print(f"[synthetic-driving] {spec.key} episode {i + 1}/{episodes_per_route} seed {env_seed}: "
                      f"{len(ep['actions'])} steps, DS {r.driving_score:.1f}, RC {r.route_completion:.1f}, "
                      f"{r.status}", flush=True)
        _write_metadata(root, split, seed, max_demo_steps, atomic_write_text, confounded, demo_noise, expert_brake)
    _write_metadata(root, split, seed, max_demo_steps, atomic_write_text, confounded, demo_noise, expert_brake)
    return root


def _write_metadata(root: Path, split: str, seed: int, max_demo_steps: int | None, write,
                    confounded: bool = False, demo_noise: str = "none", expert_brake: str = "pwm") -> None:
    have = existing_episodes(root)
    routes = {}
    for rid in sorted(have):
        eps = have[rid]
        routes[str(rid)] = {
            "scenario": BY_ROUTE_ID[rid].name, "split": BY_ROUTE_ID[rid].split,
            "episodes": [{"index": i, "seed": eps[i]["seed"],
                          "driving_score": eps[i]["stats"].get("score_composed"),
                          "accepted": eps[i]["stats"]["embedded"].get("accepted", True)}
                         for i in sorted(eps)],
        }
    meta = {"source": "synthetic", "format": "gabril-carla", "domain": "driving",
            "generator": "gabril_bench.driving.embedded", "generator_version": GENERATOR_VERSION,
            "key": cache_key(split, seed, max_demo_steps, confounded, demo_noise, expert_brake),
            "frame_rate": POLICY_HZ, "routes": routes, "confounded": bool(confounded), "demo_noise": demo_noise,
            "expert_brake": expert_brake}
    write(json.dumps(meta, indent=1, sort_keys=True) + "\n", root / "metadata.json")


def episode_seeds(root: Path, route_id: int, n: int) -> list[int]:
    """Environment seeds of episodes 0..n-1 of a route in a generated dataset (DataNotFoundError if missing)."""
    from gabril_bench.errors import DataNotFoundError

    eps = existing_episodes(root).get(int(route_id), {})
    missing = [i for i in range(n) if i not in eps]
    if missing:
        raise DataNotFoundError(f"{root}: route {route_id} lacks synthetic episodes {missing[:5]}...; run "
                                f"synthesize_driving(..., episodes_per_route={n}) (or delete the folder)")
    return [eps[i]["seed"] for i in range(n)]


def load_synthetic_driving(root: Path, route_ids: Sequence[int], episodes_per_route: int, *,
                           grayscale: bool = True, held_gaze: str = "valid"):
    """Read episodes 0..n-1 of each route (route-major) as a DemoSet marked synthetic.

    ``held_gaze`` as in :func:`gabril_bench.data.gabril_carla.read_gabril_carla` ("valid": the official rule).
    """
    from gabril_bench.data.gabril_carla import read_gabril_carla

    parts = []
    for rid in route_ids:
        seeds = episode_seeds(root, rid, episodes_per_route)
        parts.append(read_gabril_carla(root, routes=[rid], seeds=seeds, grayscale=grayscale, held_gaze=held_gaze))
    demo = parts[0] if len(parts) == 1 else _concat(parts)
    demo.meta.update(source="synthetic", frame_rate=POLICY_HZ, generator="gabril_bench.driving.embedded",
                     generator_version=GENERATOR_VERSION, path=str(root), routes=[int(r) for r in route_ids])
    return demo


def _concat(parts):
    from gabril_bench.data.demos import DemoSet

    cat = {k: np.concatenate([getattr(p, k) for p in parts]) for k in ("frames", "actions", "gaze_xy", "gaze_valid")}
    meta = dict(parts[0].meta)
    meta["episodes"] = [e for p in parts for e in p.meta.get("episodes", [])]
    return DemoSet(**cat, lengths=np.concatenate([p.lengths for p in parts]),
                   returns=np.concatenate([p.returns for p in parts]),
                   terminated=np.concatenate([p.terminated for p in parts]),
                   truncated=np.concatenate([p.truncated for p in parts]), meta=meta)
