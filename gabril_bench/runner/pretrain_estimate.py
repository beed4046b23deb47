"""Which gaze predictors and VQ-VAEs a plan's cells would train first, and how much training each is.

A method that needs a pretrained gaze predictor or VQ-VAE trains it once per data slice, and every cell of
that slice shares it (:mod:`gabril_bench.pretrain.artefacts`). So a plan counts each distinct artefact
identity once, and not at all where the store already holds it done. :func:`artefacts_to_train` says what
each would train on (samples: epochs x batches x batch size of its resolved schedule);
:func:`.estimate.estimate_plan` prices them: the BC update's per-sample cost on the same frames (fp32:
pretraining does not autocast) times the artefact's measured cost relative to it
(:data:`.cost_table.PRETRAIN_SAMPLE_FACTORS`).

Nothing here imports torch: the artefact's identity comes from :mod:`gabril_bench.pretrain.identity`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace


@dataclass(frozen=True)
class PendingArtefact:
    """One artefact a plan would train: its kind and how much training it is."""

    kind: str
    domain: str
    obs_shape: tuple[int, ...]
    samples: float  # training samples over its whole schedule
    threads: int | None  # the budget's fixed torch threads (None: the executor's)
    kernels: str | None  # the budget's CPU kernels (None: native)


@dataclass
class PretrainEstimate:
    """The artefacts a plan would train, and (once priced) their compute seconds here."""

    pending: list[PendingArtefact] = field(default_factory=list)
    seconds: float = 0.0  # filled in by the plan's estimate
    present: int = 0  # artefacts the store already holds done
    unknown: int = 0  # artefacts whose data size is unknown before loading (not counted)

    @property
    def to_train(self) -> dict[str, int]:
        """Artefacts to train, per kind."""
        counts: dict[str, int] = {}
        for artefact in self.pending:
            counts[artefact.kind] = counts.get(artefact.kind, 0) + 1
        return counts

    def note(self, duration: Callable[[float], str]) -> str | None:
        """The plan's line on its pretraining (None when it pretrains nothing)."""
        if not (self.to_train or self.present or self.unknown):
            return None
        words = {"gaze_predictor": "gaze predictor", "vqvae": "VQ-VAE"}
        parts = [f"{n} {words.get(k, k)}{'s' * (n != 1)}" for k, n in sorted(self.to_train.items())]
        text = (f"includes pretraining {' and '.join(parts)} (about {duration(self.seconds)})" if parts
                else "no pretraining to do")
        if self.present:
            text += f"; {self.present} already trained in the store"
        if self.unknown:
            text += f"; {self.unknown} not estimated (data size unknown before loading)"
        return text


def _needs(cell, asked: dict) -> tuple[str, ...]:
    """The artefact kinds ``cell``'s method setting pretrains (resolved once per setting; none where its
    parameters cannot be resolved: the run says why)."""
    from .. import registry
    from ..pretrain.identity import GAZE_PREDICTOR, VQVAE

    key = (cell.method, json.dumps(cell.params, sort_keys=True, default=str))
    if key not in asked:
        try:
            mspec = registry.methods.get(cell.method)
            needs = mspec.requirements_for(mspec.params.resolve(cell.params))
            asked[key] = tuple(k for k, wanted in ((GAZE_PREDICTOR, needs.gaze_predictor), (VQVAE, needs.vqvae))
                               if wanted)
        except Exception:
            asked[key] = ()
    return asked[key]


def _artefact_done(store_root: Path | None, kind: str, key: str) -> bool:
    if store_root is None:
        return False
    try:
        status = json.loads((store_root / "artefacts" / kind / key / "status.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(status, dict) and status.get("state") == "done"


def artefacts_to_train(cells: list, *, data_root: str | None, store_root: str | Path | None) -> PretrainEstimate:
    """The artefacts ``cells`` would train, less those the store at ``store_root`` holds done (see the module
    docstring); not yet priced."""
    from .. import registry
    from ..pretrain.identity import artefact_identity, artefact_key, fit_config, training_episodes
    from .data_request import data_request_for, training_samples

    out = PretrainEstimate()
    root = Path(store_root) if store_root else None
    asked: dict = {}
    seen: set[tuple[str, str]] = set()  # (kind, artefact key) counted
    described: set[tuple] = set()
    for cell in cells:
        kinds = _needs(cell, asked)
        if not kinds:
            continue
        tspec = registry.tasks.get(cell.task)
        budget = cell.resolved_budget
        where = (cell.task, json.dumps(cell.train, sort_keys=True, default=str), kinds)
        if where in described:  # the seeds and methods of one task share its data: described once
            continue
        described.add(where)
        try:
            task = tspec.load(budget)
            request = data_request_for(tspec, budget, data_root)
            info = task.info()
            ident = task.data_identity(request)
            hint = task.cost_hint(request)
        except Exception:  # a task that cannot describe its data here: its artefacts are not estimated
            out.unknown += len(kinds)
            continue
        episodes = request.num_episodes or ident.get("episodes") or ident.get("episodes_per_route")
        if not episodes:  # "all the episodes" of data not loaded yet: how many is unknown
            out.unknown += len(kinds)
            continue
        demo = SimpleNamespace(num_episodes=int(episodes))  # the loaded data may hold fewer
        for kind in kinds:
            key = artefact_key(artefact_identity(kind, task=task, demo=demo, info=info, budget=budget,
                                                 request=request))
            if (kind, key) in seen:
                continue
            seen.add((kind, key))
            if _artefact_done(root, kind, key):
                out.present += 1
                continue
            samples = training_samples(ident, budget, hint)
            if samples is None:
                out.unknown += 1
                continue
            share = training_episodes(kind, demo.num_episodes, float(request.gaze_fraction)) / max(1, demo.num_episodes)
            config = fit_config(kind, tspec.domain, budget)
            per_epoch = math.ceil(samples * share / config.batch_size)
            if config.max_updates_per_epoch is not None:
                per_epoch = min(per_epoch, config.max_updates_per_epoch)
            out.pending.append(PendingArtefact(kind, tspec.domain, tuple(info.obs_shape),
                                               config.epochs * per_epoch * config.batch_size, budget.threads,
                                               budget.cpu_kernels))
    return out

