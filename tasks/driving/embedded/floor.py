"""The trivial-policy floor of the embedded driving backend: what policies that ignore the observation score.

A scenario can only tell methods apart if driving it well needs the frames. This module drives every
scenario with the expert and with *blind* policies (their controls depend only on the step index and their own
random generator, never on the observation), all on the evaluation seeds (400, 401, ...), and scores them with
the task's driving score. ``experiments/driving/driving_floor.py`` prints the table kept in ``docs/driving.md``,
and ``tests/driving/test_embedded_floor.py`` checks the floor (blind <= :data:`FLOOR_MAX`, expert >=
:data:`EXPERT_MIN`) at a few runs.

Blind policies are simulated without rendering (frames do not change the dynamics), so the table is cheap.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import EVAL_START_SEED
from .env import ACTION_DIM, EmbeddedDrivingEnv, decode_policy_output
from .scenarios import ScenarioSpec

#: The most a blind policy may score (mean driving score over the runs of a scenario).
FLOOR_MAX = 30.0
#: The least the expert must score on every scenario.
EXPERT_MIN = 90.0
#: (policy name, scenario key) cells measured above the floor that the redesign has not fixed yet (docs/driving.md).
#: The default floor test skips them; the committed table shows them. Empty: the table holds at 8 runs on all
#: eight scenarios (docs/driving.md, "The trivial-policy floor").
KNOWN_VIOLATIONS: frozenset[tuple[str, str]] = frozenset()
#: Seed offset of the demonstration whose actions the open-loop replay plays back (another seed's run).
REPLAY_SEED_OFFSET = 1000

#: A blind controller: (step index, generator) -> raw 7-vector (decoded like a policy output).
BlindFn = Callable[[int, np.random.Generator], np.ndarray]


def _ctl(throttle: float = 0.0, steer: float = 0.0, brake: float = 0.0) -> np.ndarray:
    a = np.zeros(ACTION_DIM, dtype=np.float32)
    a[0], a[1], a[2] = throttle, steer, brake
    return a


def constant(throttle: float, steer: float = 0.0) -> BlindFn:
    """Constant throttle and steer, no brake."""
    return lambda t, rng: _ctl(throttle, steer)


def uniform_random() -> BlindFn:
    """Uniform raw outputs: throttle U[0,1], steer U[-1,1], brake U[0,1] (full brake 20 % of the steps)."""
    return lambda t, rng: _ctl(rng.uniform(0, 1), rng.uniform(-1, 1), rng.uniform(0, 1))


def always_brake() -> BlindFn:
    return lambda t, rng: _ctl(0.0, 0.0, 1.0)


def pulses(throttle: float = 0.7, on_steps: int = 10, off_steps: int = 10) -> BlindFn:
    """Throttle for ``on_steps``, then full brake for ``off_steps``, repeated (stop-and-go without looking)."""
    period = on_steps + off_steps
    return lambda t, rng: _ctl(throttle) if t % period < on_steps else _ctl(0.0, 0.0, 1.0)


def go_stop_go(throttle: float = 0.5, stop_at: int = 40, stop_for: int = 40) -> BlindFn:
    """Throttle, a full-brake halt at a fixed time (a blind 'stop at the line'), then throttle again."""
    return lambda t, rng: _ctl(0.0, 0.0, 1.0) if stop_at <= t < stop_at + stop_for else _ctl(throttle)


def wait_then_go(wait_steps: int = 50, throttle: float = 1.0) -> BlindFn:
    """Full brake for ``wait_steps`` (a blind 'let the traffic pass'), then a constant throttle."""
    return lambda t, rng: _ctl(0.0, 0.0, 1.0) if t < wait_steps else _ctl(throttle)


def random_constant_steer(throttle: float = 0.5, max_steer: float = 0.05) -> BlindFn:
    """A constant throttle and a constant small steer drawn once per run (the first call's draw is kept)."""
    state: dict[str, float] = {}

    def fn(t: int, rng: np.random.Generator) -> np.ndarray:
        if t == 0 or "s" not in state:
            state["s"] = float(rng.uniform(-max_steer, max_steer))
        return _ctl(throttle, state["s"])

    return fn


@dataclass(frozen=True)
class FloorPolicy:
    """A named policy of the floor table: ``kind`` is ``expert``, ``replay`` (open-loop expert actions of
    seed + :data:`REPLAY_SEED_OFFSET`), ``route-steer`` (the expert's steering with a constant throttle: blind
    only longitudinally, shown for reference), ``expert-decoded`` (the expert with its brake replaced by what a
    perfect MSE fit of its pulse-width-modulated brake labels predicts, decoded by the official 0.8 threshold:
    whether the labels are learnable through that decoder, for reference) or ``blind`` (``make()`` gives a fresh
    :data:`BlindFn`)."""

    name: str
    kind: str
    make: Callable[[], BlindFn] | None = None
    throttle: float = 0.0

    @property
    def blind(self) -> bool:
        """Whether the policy ignores the observation and the state entirely (the floor applies)."""
        return self.kind in ("blind", "replay")


def default_policies() -> list[FloorPolicy]:
    """The policies of the committed floor table."""
    return [
        FloorPolicy("expert", "expert"),
        FloorPolicy("throttle 0.15 (creep)", "blind", lambda: constant(0.15)),
        FloorPolicy("throttle 0.3", "blind", lambda: constant(0.3)),
        FloorPolicy("throttle 0.6", "blind", lambda: constant(0.6)),
        FloorPolicy("throttle 1.0", "blind", lambda: constant(1.0)),
        FloorPolicy("uniform random", "blind", uniform_random),
        FloorPolicy("always brake", "blind", always_brake),
        FloorPolicy("expert replay (other seed)", "replay"),
        FloorPolicy("throttle pulses 1 s on / 1 s brake", "blind", lambda: pulses(0.7, 10, 10)),
        FloorPolicy("go 4 s, brake 4 s, go", "blind", lambda: go_stop_go(0.5, 40, 40)),
        FloorPolicy("wait 5 s, then full throttle", "blind", lambda: wait_then_go(50, 1.0)),
        FloorPolicy("throttle 0.5, random constant steer", "blind", lambda: random_constant_steer(0.5, 0.05)),
        FloorPolicy("route steer, throttle 0.4 (reference)", "route-steer", throttle=0.4),
        FloorPolicy("expert, brake as an MSE fit decodes it (reference)", "expert-decoded"),
    ]


def sweep_policies() -> list[FloorPolicy]:
    """A wider sweep of blind policies around the table's (``experiments/driving/driving_floor.py --sweep``): creeps from
    0.05 to 0.4, throttle pulses of other duty cycles and strengths, blind halts at other times and lengths, waits
    followed by other throttles, slight constant steers. It found what the table's rows missed: on the first
    seen intersection a creep at throttle 0.1 scored 43.1 and a 5 s wait followed by throttle 0.4 38.3 (8 runs)."""
    out = [FloorPolicy(f"throttle {x:g}", "blind", (lambda x=x: constant(x))) for x in (0.05, 0.1, 0.2, 0.25, 0.4)]
    for thr, on, off in ((0.7, 5, 5), (0.7, 5, 15), (0.7, 10, 20), (0.7, 20, 10), (0.7, 15, 15), (0.4, 10, 10),
                         (1.0, 10, 10), (0.3, 20, 20), (0.5, 30, 10), (1.0, 5, 10)):
        out.append(FloorPolicy(f"pulses {thr:g} for {on / 10:g} s, brake {off / 10:g} s", "blind",
                               (lambda a=(thr, on, off): pulses(*a))))
    for at, dur in ((20, 40), (60, 40), (30, 60), (80, 30)):
        out.append(FloorPolicy(f"go {at / 10:g} s, brake {dur / 10:g} s, go", "blind",
                               (lambda a=(at, dur): go_stop_go(0.5, *a))))
    for wait, thr in ((30, 1.0), (80, 1.0), (50, 0.4), (100, 0.6)):
        out.append(FloorPolicy(f"wait {wait / 10:g} s, then throttle {thr:g}", "blind",
                               (lambda a=(wait, thr): wait_then_go(*a))))
    for steer in (-0.02, -0.01, 0.01, 0.02):
        out.append(FloorPolicy(f"throttle 0.3, steer {steer:+g}", "blind", (lambda st=steer: constant(0.3, st))))
    return out


def expert_controls(spec: ScenarioSpec, seed: int) -> np.ndarray:
    """The expert's controls ``(T, 7)`` on ``spec`` with environment seed ``seed`` (no rendering)."""
    from .expert import ExpertDriver

    env = EmbeddedDrivingEnv(spec, render=False)
    env.reset(seed)
    expert = ExpertDriver(env)
    out = []
    while not env.done:
        c = expert.act()
        out.append(c)
        env.step(c)
    return np.stack(out)


def run_floor_policy(policy: FloorPolicy, spec: ScenarioSpec, seed: int) -> dict[str, Any]:
    """One route run of ``policy`` on ``spec`` with environment seed ``seed``: the RouteRun, steps, wall time."""
    from .expert import ExpertDriver

    t0 = time.perf_counter()
    env = EmbeddedDrivingEnv(spec, render=False)
    env.reset(seed)
    rng = np.random.default_rng(np.random.SeedSequence([seed, spec.route_id, 99]))
    if policy.kind == "replay":
        tape = expert_controls(spec, seed + REPLAY_SEED_OFFSET)
    expert = ExpertDriver(env) if policy.kind in ("expert", "expert-decoded", "route-steer") else None
    fn = policy.make() if policy.make is not None else None
    while not env.done:
        t = env.steps
        if policy.kind == "expert":
            control = expert.act()
        elif policy.kind == "expert-decoded":  # an ideal MSE fit of the expert, through the official decoder
            control = expert.act()
            control[2] = expert.expected_brake
            control = decode_policy_output(control)
        elif policy.kind == "route-steer":
            control = _ctl(policy.throttle, float(expert.act()[1]))
        elif policy.kind == "replay":
            control = tape[t] if t < len(tape) else _ctl(0.0, 0.0, 1.0)
        else:
            control = decode_policy_output(fn(t, rng))
        env.step(control)
    return {"route_run": env.route_run(), "steps": env.steps, "wall_s": time.perf_counter() - t0}


def floor_table(specs: Sequence[ScenarioSpec], policies: Sequence[FloorPolicy], runs: int,
                start_seed: int = EVAL_START_SEED, progress: bool = False,
                jobs: int = 1) -> dict[str, dict[str, list[float]]]:
    """policy name -> scenario key -> driving scores of ``runs`` runs (seeds ``start_seed`` + r).

    ``jobs`` > 1 splits the route runs over this process and ``jobs - 1`` forked copies (runs are deterministic
    per seed, so the table is the same; progress then comes per process share, not per cell)."""
    cells = [(p, s, r) for p in range(len(policies)) for s in range(len(specs)) for r in range(runs)]
    scores: dict[tuple[int, int, int], float] = {}

    def report(p: int, s: int) -> None:
        vals = [scores[(p, s, r)] for r in range(runs)]
        print(f"[floor] {policies[p].name:40s} {specs[s].key:20s} DS {np.mean(vals):6.1f} "
              f"({', '.join(f'{v:.0f}' for v in vals)})", flush=True)

    def work(share: Sequence[int], out: Callable[[list], None]) -> None:
        done = []
        for i in share:
            p, s, r = cells[i]
            res = run_floor_policy(policies[p], specs[s], start_seed + r)
            done.append((i, float(res["route_run"].driving_score)))
            if jobs <= 1:  # in this process: record now, for the per-cell progress line
                scores[cells[i]] = done[-1][1]
                if progress and r == runs - 1:
                    report(p, s)
        out(done)

    def collect(done: list) -> None:
        for i, score in done:
            scores[cells[i]] = score

    if jobs <= 1:
        work(range(len(cells)), lambda _done: None)  # work() recorded every score already
    else:
        from gabril_bench.envs.eval_split import run_forked

        # interleaved shares: neighbouring runs of a cell cost about the same, so the shares balance
        run_forked([range(k, len(cells), jobs) for k in range(jobs)], work, collect, what="floor")
        if progress:
            for p in range(len(policies)):
                for s in range(len(specs)):
                    report(p, s)
    out: dict[str, dict[str, list[float]]] = {}
    for p, pol in enumerate(policies):
        for s, spec in enumerate(specs):
            out.setdefault(pol.name, {})[spec.key] = [scores[(p, s, r)] for r in range(runs)]
    return out


def floor_violations(table: dict[str, dict[str, list[float]]], policies: Sequence[FloorPolicy],
                     skip: frozenset[tuple[str, str]] | set = frozenset()) -> list[str]:
    """Cells that break the floor: a blind policy's mean above :data:`FLOOR_MAX`, or the expert's below
    :data:`EXPERT_MIN` (reference rows are not checked; ``(policy, scenario)`` pairs in ``skip`` neither).
    Empty when the floor holds."""
    out = []
    for pol in policies:
        for key, scores in table.get(pol.name, {}).items():
            if (pol.name, key) in skip:
                continue
            m = float(np.mean(scores))
            if pol.kind == "expert" and m < EXPERT_MIN:
                out.append(f"expert scores {m:.1f} < {EXPERT_MIN:g} on {key}")
            elif pol.blind and m > FLOOR_MAX:
                out.append(f"blind policy {pol.name!r} scores {m:.1f} > {FLOOR_MAX:g} on {key}")
    return out
