"""Batched route runs of an image policy on the embedded backend, scored with the Leaderboard 2.0 driving score.

Several environments are stepped together; every step makes **one** batched policy call on the stacked
observations ``(B, 2, 180, 320)`` uint8 and decodes its ``(B, 7)`` output like the official CARLA agent
(:func:`.env.decode_policy_output`). A finished slot starts the next pending route run. A CPU policy's runs
are split over forked processes, one per torch thread (:func:`run_policy`), as the Atari evaluation does.

Seeds: a task evaluation with base ``seed`` runs route runs with environment seeds ``400 + seed + r`` where r is
the run index on that route (the official "start seed for test" is 400 for both splits; the official repository
does not record the seed list, so consecutive seeds are our choice, as in ``gabril_bench_tasks.driving_common.routes``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import EVAL_START_SEED, POLICY_HZ
from .env import ACTION_DIM, EmbeddedDrivingEnv, decode_policy_output
from .scenarios import ScenarioSpec

PolicyFn = Callable[[np.ndarray], np.ndarray]


def route_runs_for(specs: Sequence[ScenarioSpec], episodes: int, seed: int = 0) -> list[tuple[ScenarioSpec, int]]:
    """(scenario, env seed) of ``episodes`` runs spread over ``specs`` (run e: route e % R, seed 400+seed+e//R)."""
    r = len(specs)
    return [(specs[e % r], EVAL_START_SEED + int(seed) + e // r) for e in range(int(episodes))]


def run_policy(policy: PolicyFn, runs: Sequence[tuple[ScenarioSpec, int]], *, max_steps: int | None = None,
               batch_size: int = 8, binary_brake: bool = True, progress: bool = False,
               confounded: bool = False, processes: int | None = None) -> list[dict[str, Any]]:
    """Drive every ``(scenario, seed)`` run with ``policy``; return one dict per run, in order.

    ``confounded``: every frame shows the policy's own previous decoded control (the confounded variant).

    Each dict holds ``route_run`` (:class:`gabril_bench_tasks.driving_common.score.RouteRun`), ``steps`` and ``wall_s``.
    ``max_steps`` caps a run below its route timeout (it then ends with ``route_timeout``).

    ``processes``: K > 1 splits the runs over this process and K - 1 forked copies of it (run k on process
    k % K, ``ceil(batch_size / K)`` runs stepped together in each, one torch thread each), the mechanism of the
    Atari split (:func:`gabril_bench.envs.eval_split.run_forked`); only for a policy that can be forked (a CPU
    policy, not inside Ray: :func:`gabril_bench.envs.eval_layout.can_fork`; otherwise ValueError). Default
    (None): K = the policy's torch threads for such a policy, else 1 (:func:`eval_processes`). A run depends
    only on its seed and the policy's answers for its own frames, so for a policy whose answer for a frame does
    not depend on the rest of the batch every run's result is the same in every layout.
    """
    runs = list(runs)
    k = eval_processes(policy, len(runs), processes)
    if k <= 1:
        return _run_in_process(policy, runs, range(len(runs)), max_steps=max_steps, batch_size=batch_size,
                               binary_brake=binary_brake, confounded=confounded,
                               report=_progress_printer(len(runs)) if progress else None)
    from gabril_bench.envs.eval_split import run_forked

    results: dict[int, dict[str, Any]] = {}
    slots = max(1, -(-int(batch_size) // k))
    report = _progress_printer(len(runs)) if progress else None

    def work(share: Sequence[int], out: Callable[[list], None]) -> None:
        _run_in_process(policy, runs, share, max_steps=max_steps, batch_size=slots, binary_brake=binary_brake,
                        confounded=confounded, report=lambda i, result: out([(i, result)]))

    def collect(finished: list) -> None:  # this process's runs as they end, a child's when its share is done
        for i, result in finished:
            results[i] = result
            if report is not None:
                report(i, result)

    run_forked([list(range(j, len(runs), k)) for j in range(k)], work, collect, what="embedded driving eval")
    return [results[i] for i in range(len(runs))]


def eval_processes(policy: PolicyFn, n_runs: int, processes: int | None = None) -> int:
    """How many processes :func:`run_policy` uses for ``n_runs`` runs (see there); ValueError when ``processes``
    > 1 asks to fork a policy that cannot be forked."""
    from gabril_bench.envs.eval_layout import auto_layout, can_fork

    if processes is None:
        return max(1, min(auto_layout(policy, n_runs).processes, n_runs))
    processes = max(1, min(int(processes), n_runs))
    if processes > 1 and not can_fork(policy):
        raise ValueError("only a CPU policy outside Ray (its `device` attribute the CPU) can be evaluated in forked "
                         "processes; use processes=1")
    return processes


def _progress_printer(n: int) -> Callable[[int, dict[str, Any]], None]:
    t_start = time.time()
    count = [0]

    def report(i: int, result: dict[str, Any]) -> None:
        count[0] += 1
        r = result["route_run"]
        steps = result["steps"]
        print(f"[embedded-driving] run {count[0]}/{n} {r.extra.get('scenario')} seed {r.seed}: DS "
              f"{r.driving_score:.1f} RC {r.route_completion:.1f} {r.status} ({steps} steps = "
              f"{steps / POLICY_HZ:.0f} s simulated; {time.time() - t_start:.0f} s elapsed)", flush=True)

    return report


def _run_in_process(policy: PolicyFn, runs: Sequence[tuple[ScenarioSpec, int]], indices: Sequence[int], *,
                    max_steps: int | None, batch_size: int, binary_brake: bool, confounded: bool,
                    report: Callable[[int, dict[str, Any]], None] | None) -> list[dict[str, Any]]:
    """Runs ``indices`` of ``runs``, up to ``batch_size`` stepped together with one batched policy call per step;
    ``report(i, result)`` as each ends. Returns the results in the order of ``indices``."""
    results: dict[int, dict[str, Any]] = {}
    slots: list[dict[str, Any]] = []
    pending = list(indices)
    envs: dict[tuple[int, str], EmbeddedDrivingEnv] = {}

    def start(slot_id: int) -> dict[str, Any] | None:
        if not pending:
            return None
        k = pending.pop(0)
        spec, env_seed = runs[k]
        env = envs.get((slot_id, spec.key))
        if env is None:
            env = envs[(slot_id, spec.key)] = EmbeddedDrivingEnv(spec, confounded=confounded)
        obs = env.reset(env_seed)
        return {"k": k, "env": env, "obs": obs, "t0": time.time(), "sid": slot_id}

    for sid in range(min(batch_size, len(pending))):
        s = start(sid)
        if s is not None:
            slots.append(s)
    while slots:
        obs = np.stack([s["obs"] for s in slots])
        raw = np.asarray(policy(obs))
        if raw.ndim != 2 or raw.shape != (len(slots), ACTION_DIM):
            raise ValueError(f"a driving policy must return ({len(slots)}, {ACTION_DIM}) actions for a batch of "
                             f"{len(slots)} observations, got shape {raw.shape}")
        controls = decode_policy_output(raw, binary_brake=binary_brake)
        keep = []
        for s, c in zip(slots, controls):
            env = s["env"]
            s["obs"], done, _ = env.step(c)
            if not done and max_steps is not None and env.steps >= max_steps:
                env.stats.timeout = True
                env._finish("Failed - Agent timed out (evaluation step cap)")
                done = True
            if done:
                results[s["k"]] = {"route_run": env.route_run(), "steps": env.steps, "wall_s": time.time() - s["t0"]}
                if report is not None:
                    report(s["k"], results[s["k"]])
                nxt = start(s["sid"])
                if nxt is not None:
                    keep.append(nxt)
            else:
                keep.append(s)
        slots = keep
    return [results[i] for i in indices]


def random_policy(seed: int = 0) -> PolicyFn:
    """Uniform random raw outputs (throttle U[0,1], steer U[-1,1], brake U[0,1] so 20 % full brake)."""
    rng = np.random.default_rng(seed)

    def policy(obs: np.ndarray) -> np.ndarray:
        b = len(obs)
        out = np.zeros((b, ACTION_DIM), dtype=np.float32)
        out[:, 0] = rng.uniform(0, 1, b)
        out[:, 1] = rng.uniform(-1, 1, b)
        out[:, 2] = rng.uniform(0, 1, b)
        return out

    return policy


def run_expert_routes(runs: Sequence[tuple[ScenarioSpec, int]], *, render: bool = False) -> list[dict[str, Any]]:
    """The expert driver on each run (reference scores)."""
    from .expert import run_expert

    out = []
    envs: dict[str, EmbeddedDrivingEnv] = {}
    for spec, env_seed in runs:
        env = envs.setdefault(spec.key, EmbeddedDrivingEnv(spec, render=render))
        t0 = time.time()
        res = run_expert(env, env_seed)
        out.append({"route_run": res["route_run"], "steps": res["steps"], "wall_s": time.time() - t0})
    return out


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Leaderboard-style aggregate plus steps/s."""
    from gabril_bench_tasks.driving_common.score import aggregate_route_runs

    agg = aggregate_route_runs([r["route_run"] for r in results])
    steps = sum(r["steps"] for r in results)
    wall = sum(r["wall_s"] for r in results)
    agg["steps"] = steps
    agg["steps_per_s"] = steps / max(wall, 1e-9)
    return agg


def to_episode_results(results: Sequence[dict[str, Any]], *, scoring: str = "official"):
    """``EpisodeResult`` per run: score = driving score (0-100) under ``scoring`` ("official": min-speed penalty
    applied, the default; "bench2drive": dropped); extra has RC, infractions, route, status, scoring ..."""
    from gabril_bench_tasks.driving_common.score import min_speed_penalty_for

    from gabril_bench.task import EpisodeResult

    penalty = min_speed_penalty_for(scoring)
    out = []
    for e, r in enumerate(results):
        run = r["route_run"]
        run.min_speed_penalty = penalty
        out.append(EpisodeResult(
            episode=e, eval_seed=int(run.seed), score=float(run.driving_score), length=int(r["steps"]),
            extra={"route_id": run.route_id, "scenario": run.extra.get("scenario"), "split": run.extra.get("split"),
                   "route_completion": float(run.route_completion),
                   "infraction_penalty": float(run.infraction_penalty),
                   "infractions": run.infraction_counts(), "infraction_details": dict(run.infractions),
                   "status": run.status, "route_length_m": float(run.route_length_m),
                   "duration_game_s": float(run.duration_game_s), "outside_lanes_m": run.outside_lanes_m,
                   "backend": "embedded", "scoring": run.scoring}))
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m gabril_bench_tasks.driving.embedded.evaluate [--split seen] [--runs 4]``: expert vs random table."""
    import argparse

    from .scenarios import scenarios

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--split", default="seen", choices=["seen", "unseen"])
    ap.add_argument("--runs", type=int, default=4, help="runs per scenario")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenarios", nargs="*", default=None)
    args = ap.parse_args(argv)
    for spec in scenarios(args.split):
        if args.scenarios and spec.name not in args.scenarios:
            continue
        runs = route_runs_for([spec], args.runs, args.seed)
        exp = summarize(run_expert_routes(runs))
        rnd = summarize(run_policy(random_policy(args.seed), runs))
        print(f"{spec.key:22s} expert DS {exp['driving_score']['mean']:6.1f} +- {exp['driving_score']['std']:5.1f} "
              f"RC {exp['route_completion']['mean']:5.1f} collisions {exp['infraction_counts']['collisions_vehicle']}"
              f"  | random DS {rnd['driving_score']['mean']:6.1f} RC {rnd['route_completion']['mean']:5.1f} "
              f"({rnd['steps_per_s']:.0f} steps/s rendered)  expert {exp['steps_per_s']:.0f} steps/s (no render)",
              flush=True)


if __name__ == "__main__":
    main()
