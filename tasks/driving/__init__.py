"""Embedded driving tasks (highway-env stand-ins for the paper's Bench2Drive routes), no CARLA server needed.

Light module: specs only (no highway-env, pygame or torch imports). The task objects live in
:mod:`gabril_bench_tasks.driving.task`; the backend in :mod:`gabril_bench_tasks.driving.embedded`.

The paper's protocol is the default: ``driving-mixed-v0`` trains **one** model per method and seed on all four
seen routes (the paper's single mixed model, ``Task_to_Route['Mixed_']``) and evaluates it on route runs of both
splits, round-robin over each split's four routes (the rows' ``variant`` is the run's split). Suites ``driving``
and ``driving-mixed`` hold that one task.

Options, one training per task: ``driving-<split>-<scenario>-v0`` (one per scenario and split: trained on the
demonstrations of the **seen** route of the scenario, the unseen variant being paired with the seen route of the
same scenario type as in the paper, and evaluated on the task's own route; suites ``driving-seen`` and
``driving-unseen``) and ``driving-<split>-mixed-v0`` (the mixed model evaluated on one split).
"""

from gabril_bench.registry import SuiteSpec, TaskSpec

VERSION = "v0"
SCENARIOS = ("intersection", "merge", "highway", "roundabout")
SPLITS = ("seen", "unseen")

_SUMMARY = {
    "intersection": "unsignalised junction from the minor road behind a braking leader: stop sign, then yield",
    "merge": "on-ramp merge into slow traffic before the ramp ends",
    "highway": "multi-lane road: follow, overtake, pass broken-down cars placed per seed",
    "roundabout": "enter a roundabout yielding to circulating traffic, take the assigned exit",
    "mixed": "all four scenarios (one model trained on every seen route)",
}
_UNSEEN_NOTE = {
    "intersection": "left turn across oncoming traffic, night",
    "merge": "three-lane main road, denser faster traffic, rain",
    "highway": "four lanes, denser traffic, fog, zoomed-out view",
    "roundabout": "third exit, denser traffic, dusk",
    "mixed": "held-out layouts, densities and visual conditions",
}


def task_id(split: str, scenario: str) -> str:
    return f"driving-{split}-{scenario}-{VERSION}"


TASKS = [
    TaskSpec(
        name=task_id(split, scenario),
        version=VERSION,
        summary=f"embedded driving ({split}): {_SUMMARY[scenario]}"
        + (f" [unseen variant: {_UNSEEN_NOTE[scenario]}]" if split == "unseen" else ""),
        factory="gabril_bench_tasks.driving.task:EmbeddedDrivingTask",
        domain="driving",
        options={"scenario": scenario, "split": split, "backend": "embedded"},
        # no `requires`: highway-env is checked by availability(), not by a registered requirement checker
        tags=("driving", "embedded", split, scenario),
    )
    for split in SPLITS
    for scenario in (*SCENARIOS, "mixed")
]
PROTOCOL_TASK = f"driving-mixed-{VERSION}"
TASKS.append(TaskSpec(
    name=PROTOCOL_TASK,
    version=VERSION,
    summary="embedded driving, the paper's protocol: one model on all seen routes, evaluated on seen and unseen "
            "route runs",
    factory="gabril_bench_tasks.driving.task:EmbeddedDrivingTask",
    domain="driving",
    options={"scenario": "mixed", "split": "seen+unseen", "backend": "embedded"},
    tags=("driving", "embedded", "seen", "unseen", "mixed"),
))

# The confounded variant (causal-confusion cue): every frame shows the ego's previous control (brake light,
# throttle and steer gauges), in the demonstrations and in evaluation, like the Atari action digit. Per
# scenario and split, and the mixed protocol task; suite ``driving-confounded`` pairs each with its normal task
# for the BC-normal / BC-confounded / GABRIL-confounded comparison.
def confounded_id(split: str, scenario: str) -> str:
    return f"driving-{split}-{scenario}-confounded-{VERSION}"


CONFOUNDED_PROTOCOL_TASK = f"driving-mixed-confounded-{VERSION}"
TASKS += [
    TaskSpec(
        name=confounded_id(split, scenario),
        version=VERSION,
        summary=f"embedded driving ({split}), confounded (previous control drawn on the frame): "
                f"{_SUMMARY[scenario]}",
        factory="gabril_bench_tasks.driving.task:EmbeddedDrivingTask",
        domain="driving",
        options={"scenario": scenario, "split": split, "backend": "embedded", "confounded": True},
        tags=("driving", "embedded", split, scenario, "confounded"),
    )
    for split in SPLITS
    for scenario in (*SCENARIOS, "mixed")
]
TASKS.append(TaskSpec(
    name=CONFOUNDED_PROTOCOL_TASK,
    version=VERSION,
    summary="embedded driving, the paper's protocol on the confounded variant (previous control drawn on the "
            "frame): one model on all seen routes, evaluated on seen and unseen route runs",
    factory="gabril_bench_tasks.driving.task:EmbeddedDrivingTask",
    domain="driving",
    options={"scenario": "mixed", "split": "seen+unseen", "backend": "embedded", "confounded": True},
    tags=("driving", "embedded", "seen", "unseen", "mixed", "confounded"),
))

SUITES = [
    SuiteSpec(name="driving-seen", version=VERSION,
              summary="embedded driving, seen routes (training scenarios, new seeds from 400)",
              tasks=tuple(task_id("seen", s) for s in SCENARIOS), seeds=(0, 1, 2), budget="quick"),
    SuiteSpec(name="driving-unseen", version=VERSION,
              summary="embedded driving, unseen variants (trained on the paired seen routes)",
              tasks=tuple(task_id("unseen", s) for s in SCENARIOS), seeds=(0, 1, 2), budget="quick"),
    # Two names for one suite: `driving` is the domain's default, `driving-mixed` is named after its task (as
    # `driving-mixed-confounded` is); each summary says so, since they are otherwise identical.
    *(SuiteSpec(name=name, version=VERSION, summary=summary, tasks=(PROTOCOL_TASK,), seeds=(0, 1, 2), budget="quick")
      for name, summary in (
          ("driving", "embedded driving, the paper's protocol: one model per method and seed on all seen routes, "
                      "evaluated on seen and unseen route runs (the default driving suite; the same as driving-mixed)"),
          ("driving-mixed", "the same suite as driving (task driving-mixed-v0), named after its task like "
                            "driving-mixed-confounded"))),
    SuiteSpec(name="driving-confounded", version=VERSION,
              summary="embedded driving, causal confusion: BC on the normal seen routes vs BC and GABRIL on the "
                      "confounded ones (previous control drawn on the frame)",
              tasks=tuple(t for s in SCENARIOS for t in (task_id("seen", s), confounded_id("seen", s))),
              seeds=(0, 1, 2), budget="quick",
              pairs=("driving-seen-*-v0:bc", "*-confounded-v0:bc", "*-confounded-v0:gabril")),
    SuiteSpec(name="driving-mixed-confounded", version=VERSION,
              summary="embedded driving, the paper's protocol on the confounded variant",
              tasks=(CONFOUNDED_PROTOCOL_TASK,), seeds=(0, 1, 2), budget="quick"),
]
