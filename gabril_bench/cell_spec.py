"""``CellSpec``: a cell's ``spec.json`` (and the ``spec`` of its ``policy.pt``) as a typed, frozen value.

The document is what a store keeps of a cell: its identity (hashed into the key), its resolved budget and
optimiser, and provenance. :meth:`CellSpec.from_json` reads any spec this suite has written (older ones lack
some keys) and :meth:`CellSpec.to_json` gives back the same document: the same keys, in the same order, with
the same values, so that a spec read and written again is byte-identical and existing stores stay valid.
Keys this version does not know are kept as they are (``extra``). Nothing here imports beyond the standard
library: the runner, the training code and the report all read specs through it.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from .errors import ConfigError

#: Keys every spec holds (a policy.pt's spec is refused without them), with their JSON types.
REQUIRED = {"task": str, "method": str, "params": dict, "seed": int}


@dataclass(frozen=True, kw_only=True)
class CellSpec:
    """One cell's spec document. Fields are the JSON keys; ``missing`` names the optional keys it lacks.

    The fields are in the order the runner writes them: the identity (``Cell.identity()``: ``task`` ...
    ``optim``), then what the runner adds. Values are kept as read (JSON types: dicts, lists, str, int,
    float, bool, None); read them, never change them (:meth:`to_json` returns copies).
    """

    task: str
    task_version: str | None = None
    method: str
    method_version: str | None = None
    params: dict[str, Any]
    seed: int
    budget: str | None = None
    eval: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    #: the budget overrides (``epochs``, ``precision``, ``predictor_epochs``); absent when there are none
    train: dict[str, Any] = field(default_factory=dict)
    budget_resolved: dict[str, Any] | None = None
    optim: dict[str, Any] | None = None
    key: str | None = None
    params_hash: str | None = None
    label: str | None = None
    domain: str | None = None
    task_options: dict[str, Any] | None = None
    method_distribution: str | None = None
    method_distribution_version: str | None = None
    spec_version: int | None = None
    task_distribution: str | None = None
    data_root: str | None = None
    suite_version: str | None = None
    git_commit: str | None = None
    python: str | None = None
    #: keys this version does not know, kept for :meth:`to_json`
    extra: dict[str, Any] = field(default_factory=dict)
    #: the optional keys the document does not hold (written back absent, not as a default)
    missing: frozenset[str] = frozenset()
    #: the document's key order (empty: the order of the fields above)
    order: tuple[str, ...] = field(default=(), compare=False, repr=False)

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> CellSpec:
        """The spec of a JSON document; :class:`ConfigError` (one line) when a required key is absent or of
        the wrong type (``task``, ``method``: strings; ``params``: an object; ``seed``: an integer)."""
        if not isinstance(doc, Mapping):
            raise ConfigError(f"a cell spec is a JSON object, not a {type(doc).__name__}; rerun the grid to "
                              "rewrite it")
        name = doc.get("key") or "?"
        for key, kind in REQUIRED.items():
            value = doc.get(key)
            if not isinstance(value, kind) or isinstance(value, bool):
                raise ConfigError(f"cell spec {name}: {key!r} must be a {kind.__name__}, got {value!r}; rerun "
                                  "the grid (`gabril-bench run ... --force`) to rewrite the spec")
        known = _field_names()
        values = {k: copy.deepcopy(v) for k, v in doc.items() if k in known}
        extra = {k: copy.deepcopy(v) for k, v in doc.items() if k not in known}
        missing = frozenset(k for k in _optional_names() if k not in doc)
        return cls(**values, extra=extra, missing=missing, order=tuple(doc))

    def to_json(self) -> dict[str, Any]:
        """The document: the keys :meth:`from_json` read (or all fields, for a spec built here), in order."""
        out = {name: copy.deepcopy(getattr(self, name)) for name in _field_names() if name not in self.missing}
        out.update(copy.deepcopy(self.extra))
        if not self.order:
            return out
        place = {k: i for i, k in enumerate(self.order)}
        return dict(sorted(out.items(), key=lambda item: place.get(item[0], len(place))))


def _field_names() -> tuple[str, ...]:
    """The document keys the class models, in field order (``extra``, ``missing``, ``order`` are not keys)."""
    return tuple(f.name for f in fields(CellSpec) if f.name not in ("extra", "missing", "order"))


def _optional_names() -> tuple[str, ...]:
    return tuple(name for name in _field_names() if name not in REQUIRED)
