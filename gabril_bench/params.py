"""Frozen, key-checked parameter dataclasses for methods (no torch needed).

A method's parameters subclass :class:`MethodParams`::

    @dataclass(frozen=True)
    class GabrilParams(MethodParams):
        lam: float = 10.0
        DOMAIN_DEFAULTS = {"driving": {"lam": 1e-4}}
        PRESETS = {"official-carla": {"lam": 10.0}}

``GabrilParams.resolve({"lam": 1}, domain="atari")`` applies class defaults, then domain defaults,
then a preset (``preset=`` or the ``"preset"`` key), then explicit values; unknown keys are an error
listing the valid ones. ``canonical()`` gives the JSON-able dict used in cell identities.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, get_type_hints

from .errors import ConfigError


@dataclasses.dataclass(frozen=True)
class MethodParams:
    """Base class for method parameters."""

    DOMAIN_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {}
    PRESETS: ClassVar[dict[str, dict[str, Any]]] = {}
    #: alternative spellings accepted on input (``lambda`` is a Python keyword, so fields say ``lam``)
    ALIASES: ClassVar[dict[str, str]] = {"lambda": "lam", "gaze_lambda": "lam"}

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def resolve(cls, values: dict[str, Any] | None = None, *, domain: str | None = None,
                preset: str | None = None) -> MethodParams:
        """Build parameters from defaults, domain defaults, a preset and explicit ``values``."""
        values = dict(values or {})
        fields = set(cls.field_names())
        for alias, name in cls.ALIASES.items():
            if alias in values and alias not in fields and name in fields:
                values[name] = values.pop(alias)
        preset = values.pop("preset", preset)
        merged: dict[str, Any] = {}
        if domain is not None:
            merged.update(cls.DOMAIN_DEFAULTS.get(domain, {}))
        if preset is not None:
            if preset not in cls.PRESETS:
                raise ConfigError(
                    f"{cls.__name__}: unknown preset {preset!r}; known presets: {sorted(cls.PRESETS) or 'none'}"
                )
            merged.update(cls.PRESETS[preset])
        merged.update(values)
        unknown = sorted(set(merged) - set(cls.field_names()))
        if unknown:
            raise ConfigError(
                f"{cls.__name__}: unknown parameter(s) {unknown}; valid parameters: {cls.field_names()}"
            )
        return cls(**{k: _coerce(cls, k, v) for k, v in merged.items()})

    def canonical(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def replace(self, **changes: Any) -> MethodParams:
        return type(self).resolve({**self.canonical(), **changes})


def _coerce(cls: type, name: str, value: Any) -> Any:
    """Coerce CLI strings (``lam=10``) to the field's declared type, with a clear error."""
    hints = get_type_hints(cls)
    target = hints.get(name)
    if target is None:
        return value
    try:
        if target is bool:
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise ValueError(value)
            return bool(value)
        if target in (int, float):
            if isinstance(value, bool):
                raise ValueError(value)
            out = target(value)
            if target is int and isinstance(value, float) and not value.is_integer():
                raise ValueError(value)
            return out
        if target is str:
            return str(value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{cls.__name__}.{name}: cannot use {value!r} as {getattr(target, '__name__', target)}"
        ) from None
    return value


@dataclasses.dataclass(frozen=True)
class NoParams(MethodParams):
    """For methods without parameters."""
