"""Open-loop check of trained embedded-driving cells: their outputs against the expert's labels, on the cell's own
training demonstrations and on expert runs of held-out seeds.

Usage: ``python experiments/driving/driving_openloop.py STORE [--data-root D] [--seeds 230-233] [--cells KEY,...]``

Closed-loop driving scores say *that* a policy fails; this says whether it failed to fit its demonstrations or
fit them and does not carry over to new scenes (a generalisation gap), before any compounding error. Both sides
feed the policy exactly what it saw in training and evaluation (grayscale, downscaled to the cell's frame size,
two frames stacked with the first repeated). Per cell and side it prints:

* brake recall: of the frames where the expert brakes (halted and holding still included: the demonstrations
  do not store the speed), the share where the policy's raw brake output is above the official decoder's 0.8,
  and its mean raw brake there;
* false brakes: the share of the other frames with a raw brake above 0.8;
* throttle and steer mean absolute errors.

Cells of tasks that are not registered (made by a script that registered them) are rebuilt from the
``task_options`` in their spec, on the registered task of the same scenario and split.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from gabril_bench_tasks.driving.embedded.env import BRAKE_THRESHOLD, EmbeddedDrivingEnv
from gabril_bench_tasks.driving.embedded.expert import ExpertDriver
from gabril_bench_tasks.driving.embedded.resolution import downscale

from gabril_bench import registry
from gabril_bench.runner.data_request import cell_budget, data_request_for
from gabril_bench.runner.grid import parse_seeds
from gabril_bench.runner.restore import load_policy
from gabril_bench.runner.store import ResultStore
from gabril_bench.training.data import stack_indices


def ensure_registered(spec: dict) -> None:
    """Register a cell's task from its spec's options when a script (not an entry point) had registered it."""
    if spec["task"] in registry.tasks:
        return
    options = spec.get("task_options") or {}
    base = registry.tasks.get(f"driving-{options['split']}-{options['scenario']}-v0")
    registry.tasks.register(dataclasses.replace(base, name=spec["task"], options=dict(options)))


def metrics(pred: np.ndarray, label: np.ndarray) -> dict[str, float]:
    braking = label[:, 2] > 0.5
    cruising = ~braking
    return {"frames": len(label), "braking": int(braking.sum()),
            "brake_recall": float(np.mean(pred[braking, 2] > BRAKE_THRESHOLD)) if braking.any() else float("nan"),
            "brake_mean": float(pred[braking, 2].mean()) if braking.any() else float("nan"),
            "false_brake": float(np.mean(pred[cruising, 2] > BRAKE_THRESHOLD)) if cruising.any() else float("nan"),
            "throttle_mae": float(np.abs(pred[:, 0] - label[:, 0]).mean()),
            "steer_mae": float(np.abs(pred[:, 1] - label[:, 1]).mean())}


def batched(policy, obs: np.ndarray, size: int = 256) -> np.ndarray:
    return np.concatenate([policy(obs[i:i + size]) for i in range(0, len(obs), size)])


def training_side(policy, task, spec: dict, data_root: str | None) -> dict[str, float]:
    tspec = registry.tasks.get(spec["task"])
    demo = task.load_demos(data_request_for(tspec, cell_budget(spec), data_root), progress=False)
    obs = demo.frames[stack_indices(demo.lengths, 2)]
    return metrics(batched(policy, obs), demo.actions)


def held_out_side(policy, task, seeds: list[int]) -> dict[str, float]:
    preds, labels = [], []
    for scenario in task.train_scenarios():
        for seed in seeds:
            env = EmbeddedDrivingEnv(scenario, confounded=task.confounded)
            env.reset(seed)
            expert = ExpertDriver(env)
            obs, acts = [], []
            while not env.done:
                control = expert.act()
                obs.append(env.observation())
                acts.append(control)
                env.step(control)
            obs = np.stack(obs)
            if task.downscale != 1:
                obs = downscale(obs, task.downscale)
            preds.append(batched(policy, obs))
            labels.append(np.stack(acts))
    return metrics(np.concatenate(preds), np.concatenate(labels))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store")
    parser.add_argument("--data-root", default=None,
                        help="the data root the cells trained from (default: the one in each cell's spec)")
    parser.add_argument("--seeds", default="230-233", help="held-out expert runs per training route (e.g. 230-233)")
    parser.add_argument("--cells", default=None, help="comma-separated cell keys (default: every done driving cell)")
    args = parser.parse_args()
    store = ResultStore(args.store)
    keys = args.cells.split(",") if args.cells else list(store.iter_done())
    seeds = parse_seeds(args.seeds)
    print("| cell | task | seed | side | frames | braking | brake recall | mean brake when braking | false brakes |"
          " throttle MAE | steer MAE |")
    print("|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for key in keys:
        spec = store.read_spec(key)
        if spec.get("domain") != "driving":
            continue
        ensure_registered(spec)
        task = registry.tasks.get(spec["task"]).load(cell_budget(spec))
        policy = load_policy(store.cell_dir(key) / "policy.pt", store_root=args.store)
        for side, m in (("training demos", training_side(policy, task, spec, args.data_root or spec.get("data_root"))),
                        (f"held-out seeds {args.seeds}", held_out_side(policy, task, seeds))):
            print(f"| {key} | {spec['task']} | {spec['seed']} | {side} | {m['frames']} | {m['braking']} | "
                  f"{m['brake_recall']:.2f} | {m['brake_mean']:.2f} | {m['false_brake']:.3f} | "
                  f"{m['throttle_mae']:.3f} | {m['steer_mae']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
