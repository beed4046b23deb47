"""Named settings of the synthetic Atari expert that change how long it holds a key.

The confounder's shortcut is worth what the expert's action persistence gives it: the digit shows the previous
action, so copying it is right on P(a_t = a_t-1) of the steps. The default expert holds its keys for 2-6 agent
steps per macro and replans at most every 4 steps (P(repeat) 0.82-0.88). A preset shortens the held macros
and nothing else of the planner, so the data differ in persistence, not in how the expert searches or
scores. Each preset's persistence and the expert's returns are measured in docs/synthetic-data.md.

Light module (plain data): the task registry reads the names without importing the generator.
"""

from __future__ import annotations

from typing import Any

from gabril_bench.errors import ConfigError

#: Preset name -> overrides of :class:`~gabril_bench_tasks.atari.synthetic.expert.PlannerConfig`.
#: ``hold3``: macros of 1-3 steps. ``hold2``: macros of 1-2 steps, replanning at least every 2 steps and no
#: tie-break in favour of the held key.
EXPERT_PRESETS: dict[str, dict[str, Any]] = {
    "hold3": {"macro_min": 1, "macro_max": 3},
    "hold2": {"macro_min": 1, "macro_max": 2, "commit_max": 2, "persist_bonus": 0.0},
}


def expert_overrides(name: str) -> dict[str, Any]:
    """The planner overrides of preset ``name``; a ConfigError naming the known presets otherwise."""
    try:
        return dict(EXPERT_PRESETS[name])
    except KeyError:
        raise ConfigError(f"unknown synthetic expert preset {name!r}; known: {', '.join(sorted(EXPERT_PRESETS))} "
                          "(task option 'expert', tasks/atari/expert_presets.py)") from None
