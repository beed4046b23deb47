"""``gabril-bench show method NAME [--json]``: everything about one registered method, without torch.

Parameters (name, type, default, per-domain defaults), presets, aliases, requirements, family, the
factory, and the distribution (and its installed version) that registered it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from importlib import metadata
from typing import Any, get_type_hints

from .. import registry

__all__ = ["register", "method_info", "format_method"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("show", help="show one registered method: parameters, presets, requirements",
                       description="Show a method plugin: its parameters with types and defaults, per-domain "
                                   "defaults, presets, requirements, and the distribution that provides it.")
    p.add_argument("kind", choices=["method"], help="what to show")
    p.add_argument("name", help="registered name (see `gabril-bench list methods`)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    info = method_info(registry.methods.get(args.name))
    print(json.dumps(info, indent=2, default=str) if args.json else format_method(info))
    return 0


def _type_name(t: Any) -> str:
    if t is None:
        return "?"
    return t.__name__ if isinstance(t, type) else str(t).replace("typing.", "")


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


def method_info(spec: registry.MethodSpec) -> dict[str, Any]:
    """A JSON-able description of ``spec`` (what ``show method`` prints)."""
    params = spec.params
    try:
        hints = get_type_hints(params)
    except Exception:  # an unresolvable annotation must not hide the rest
        hints = {}
    fields = [{"name": f.name, "type": _type_name(hints.get(f.name, f.type if isinstance(f.type, type) else None)),
               "default": _default(f)} for f in dataclasses.fields(params)]
    domain_defaults = dict(getattr(params, "DOMAIN_DEFAULTS", {}))
    for f in fields:
        f["domains"] = {d: v[f["name"]] for d, v in domain_defaults.items() if f["name"] in v}
    names = {f["name"] for f in fields}
    aliases = {a: n for a, n in getattr(params, "ALIASES", {}).items() if n in names and a not in names}
    try:
        dist_version = metadata.version(spec.distribution) if spec.distribution else None
    except metadata.PackageNotFoundError:
        dist_version = None
    req = spec.requirements
    return {
        "name": spec.name, "display_name": spec.label, "version": spec.version, "summary": spec.summary,
        "family": spec.family, "factory": spec.factory, "params_class": f"{params.__module__}.{params.__qualname__}",
        "distribution": spec.distribution, "distribution_version": dist_version,
        "requirements": {**dataclasses.asdict(req), "domains": list(req.domains), "summary": req.describe()},
        "parameters": fields, "domain_defaults": domain_defaults,
        "presets": dict(getattr(params, "PRESETS", {})), "aliases": aliases,
    }


def format_method(info: dict[str, Any]) -> str:
    """Text of ``show method``."""
    dist = info["distribution"] or "?"
    if info["distribution_version"]:
        dist += f" {info['distribution_version']}"
    req = info["requirements"]
    lines = [
        f"{info['name']} ({info['display_name']}), version {info['version']}: {info['summary']}",
        f"  distribution:  {dist}",
        f"  family:        {info['family']}",
        f"  factory:       {info['factory']}",
        f"  requirements:  {req['summary']}; domains: {', '.join(req['domains'])}",
        f"  parameters:    {info['params_class']}",
    ]
    if not info["parameters"]:
        lines.append("    (none)")
    else:
        domains = sorted({d for f in info["parameters"] for d in f["domains"]})
        header = ["name", "type", "default", *[f"{d} default" for d in domains]]
        rows = [[f["name"], f["type"], _fmt(f["default"]),
                 *[_fmt(f["domains"][d]) if d in f["domains"] else "-" for d in domains]] for f in info["parameters"]]
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        for r in [header, *rows]:
            lines.append("    " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    lines.append("  presets:" + ("       (none)" if not info["presets"] else ""))
    for name, values in info["presets"].items():
        lines.append(f"    {name}: " + ", ".join(f"{k}={_fmt(v)}" for k, v in values.items()))
    if info["aliases"]:
        lines.append("  aliases:       " + ", ".join(f"{a} -> {n}" for a, n in info["aliases"].items()))
    if info["parameters"]:
        example = info["parameters"][0]
        lines.append(f"  use:           --methods '{info['name']}[{example['name']}={_fmt(example['default'])}]'"
                     + (f" or '{info['name']}[preset={next(iter(info['presets']))}]'" if info["presets"] else ""))
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return json.dumps(v) if isinstance(v, (list, dict)) else str(v)
