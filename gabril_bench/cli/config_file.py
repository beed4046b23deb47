"""``gabril-bench run --config FILE``: read a YAML experiment file and check it against the schema of ``run``.

The file is a mapping of keys, each the name of a ``run`` flag with ``_`` for ``-`` (``eval_episodes`` for
``--eval-episodes``); :data:`SCHEMA` lists them with their types and ranges, and docs/config.md documents
each. Flags given on the command line win over the file.

Every problem is one :class:`~gabril_bench.errors.ConfigError` line naming the file, the line (from the
YAML node marks) and the key: ``cfg.yaml line 3: key 'seeds': must be non-negative integers ..., got -1``.
Loading is safe (no tag constructs a Python object; such tags are refused by name), and unreadable bytes,
malformed YAML, a top-level list, duplicate and unknown keys are each one line too.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError

#: A config file larger than this is refused unread: an experiment file is a few hundred bytes.
MAX_CONFIG_BYTES = 1 << 20

#: Per-invocation switches of ``run`` that a file does not set (a stored ``yes: true`` would silently skip
#: the confirmation of every later run).
COMMAND_LINE_ONLY = ("dry_run", "force", "retry_failed", "require_available", "emit_commands", "no_report",
                     "quiet", "verbose", "yes", "config")

_YAML_TAG = "tag:yaml.org,2002:"


class _Bad(Exception):
    """A value that breaks its key's rule; the message is the problem (the caller adds file, line, key)."""


@dataclass(frozen=True)
class Key:
    """One config key: its kind (for the docs), its check, and which part of ``run`` it belongs to."""

    kind: str
    check: Callable[[Any], Any]
    group: str  # "grid" or "executor"


def _got(value: Any) -> str:
    """How a wrong value is named in an error line (short, and by type for containers)."""
    if isinstance(value, bool):
        return f"got {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"got {value}"
    if isinstance(value, str):
        return f"got {value[:40] + '...' if len(value) > 40 else value!r}"
    if value is None:
        return "got nothing (null)"
    return f"got a {'list' if isinstance(value, list) else 'mapping' if isinstance(value, dict) else type(value).__name__}"


def _text(value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _Bad(f"must be a non-empty string, {_got(value)}")
    return value


def _text_or_list(value: Any) -> str:
    """A comma list as one string or as a YAML list of strings -> one comma-separated string."""
    if isinstance(value, list):
        if not value or not all(isinstance(v, str) and v.strip() for v in value):
            raise _Bad(f"must be a string or a list of non-empty strings, {_got(value)}")
        return ",".join(value)
    if not isinstance(value, str) or not value.strip():
        raise _Bad(f"must be a string or a list of non-empty strings, {_got(value)}")
    return value


def _int_at_least(low: int) -> Callable[[Any], int]:
    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise _Bad(f"must be an integer >= {low}, {_got(value)}")
        return value

    return check


def _positive_number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise _Bad(f"must be a finite number > 0, {_got(value)}")
    return float(value)


def _flag(value: Any) -> bool:
    if not isinstance(value, bool):
        raise _Bad(f"must be true or false, {_got(value)}")
    return value


def _choice(*choices: str) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        if value not in choices:
            raise _Bad(f"must be one of {', '.join(choices)}, {_got(value)}")
        return value

    return check


def _budget(value: Any) -> str:
    from ..training.budgets import BUDGETS

    return _choice(*BUDGETS)(value)


def _seeds(value: Any) -> list[int]:
    """Seeds as on the command line (``0-7``, ``0,3,5``), an integer, or a list of integers; all >= 0."""
    from ..runner.grid import parse_seeds

    rule = "must be non-negative integers (e.g. 0-7, 0,3,5, 2 or [0, 3, 5])"
    if isinstance(value, bool) or value is None or isinstance(value, (float, dict)):
        raise _Bad(f"{rule}, {_got(value)}")
    if isinstance(value, int) and value < 0 or isinstance(value, list) and any(
            isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in value):
        bad = value if isinstance(value, int) else next(
            s for s in value if isinstance(s, bool) or not isinstance(s, int) or s < 0)
        raise _Bad(f"{rule}, {_got(bad)}")
    try:
        return parse_seeds(value)
    except ConfigError as exc:
        raise _Bad(str(exc)) from None


def _tasks(value: Any) -> str:
    from ..runner.grid import parse_task_expr

    text = _text_or_list(value)
    try:
        parse_task_expr(text)
    except ConfigError as exc:
        raise _Bad(str(exc)) from None
    return text


def _methods(value: Any) -> str:
    """A method expression; every parameter value is checked here so that its error names this file."""
    from .. import registry
    from ..runner.grid import parse_method_expr

    text = _text_or_list(value)
    try:
        for name, params in parse_method_expr(text):
            registry.methods.get(name).params.resolve(params)
    except ConfigError as exc:
        raise _Bad(str(exc)) from None
    return text


def _strings(value: Any) -> list[str]:
    """One string or a list of strings (a repeatable flag)."""
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items or not all(isinstance(v, str) and v.strip() for v in items):
        raise _Bad(f"must be a string or a list of non-empty strings, {_got(value)}")
    return items


def _slurm_extra(value: Any) -> list[str]:
    """``{account: abc, qos: low}`` or ``["account=abc", "qos=low"]`` -> ``KEY=VALUE`` strings."""
    if isinstance(value, dict):
        out = []
        for k, v in value.items():
            if not isinstance(k, str) or isinstance(v, (list, dict)) or v is None:
                raise _Bad(f"must map names to single values (e.g. {{account: abc}}); {k!r} {_got(v)}")
            out.append(f"{k}={str(v).lower() if isinstance(v, bool) else v}")
        return out
    items = _strings(value)
    for item in items:
        if "=" not in item:
            raise _Bad(f"each entry must be KEY=VALUE, got {item!r}")
    return items


#: Every key a config file may hold, in the order docs/config.md lists them.
SCHEMA: dict[str, Key] = {
    "tasks": Key("string or list of strings", _tasks, "grid"),
    "methods": Key("string or list of strings", _methods, "grid"),
    "seeds": Key("seed expression, integer or list of integers", _seeds, "grid"),
    "budget": Key("string", _budget, "grid"),
    "epochs": Key("integer >= 1", _int_at_least(1), "grid"),
    "predictor_epochs": Key("integer >= 1", _int_at_least(1), "grid"),
    "precision": Key("fp32 or bf16", _choice("fp32", "bf16"), "grid"),
    "lr_schedule": Key("scaled or first-epochs", _choice("scaled", "first-epochs"), "grid"),
    "cpu_kernels": Key("native or avx2", _choice("native", "avx2"), "grid"),
    "eval_episodes": Key("integer >= 1", _int_at_least(1), "grid"),
    "eval_max_steps": Key("integer >= 1", _int_at_least(1), "grid"),
    "eval_every": Key("integer >= 1", _int_at_least(1), "grid"),
    "data_root": Key("string", _text, "grid"),
    "store": Key("string", _text, "grid"),
    "executor": Key("inprocess, pool, ray or slurm", _choice("inprocess", "pool", "ray", "slurm"), "executor"),
    "jobs": Key("integer >= 1", _int_at_least(1), "executor"),
    "address": Key("string", _text, "executor"),
    "resources": Key("string or list of strings", _strings, "executor"),
    "device": Key("string", _text, "executor"),
    "slurm_cluster": Key("auto, slurm, local or debug", _choice("auto", "slurm", "local", "debug"), "executor"),
    "slurm_partition": Key("string", _text, "executor"),
    "slurm_time": Key("integer >= 1", _int_at_least(1), "executor"),
    "slurm_cpus": Key("integer >= 1", _int_at_least(1), "executor"),
    "slurm_gpus": Key("integer >= 0", _int_at_least(0), "executor"),
    "slurm_mem_gb": Key("number > 0", _positive_number, "executor"),
    "slurm_array_parallelism": Key("integer >= 1", _int_at_least(1), "executor"),
    "slurm_folder": Key("string", _text, "executor"),
    "slurm_wait": Key("true or false", _flag, "executor"),
    "slurm_extra": Key("mapping or list of KEY=VALUE strings", _slurm_extra, "executor"),
}


def _fail(path: str, line: int | None, key: str | None, problem: str) -> ConfigError:
    where = f"{path} line {line}" if line else path
    return ConfigError(f"{where}: key {key!r}: {problem}" if key else f"{where}: {problem}")


def _read_text(path: str) -> str:
    p = Path(path)
    try:
        if p.is_dir():
            raise _fail(path, None, None, "is a folder; pass a YAML experiment file (docs/config.md)")
        with open(p, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise _fail(path, None, None, "no such file; pass the path of a YAML experiment file (docs/config.md)"
                    ) from None
    except OSError as exc:
        raise _fail(path, None, None, f"cannot be read ({exc.strerror or exc})") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise _fail(path, None, None, f"is larger than {MAX_CONFIG_BYTES >> 20} MiB; an experiment file is a few "
                                      "lines of YAML")
    try:
        return raw.decode("utf-8-sig")  # a leading byte-order mark is harmless
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise _fail(path, line, None, f"is not UTF-8 text (byte 0x{raw[exc.start]:02x}); save it as UTF-8"
                    ) from None


def _foreign_tag(node: Any) -> Any:
    """The first node (depth first) whose tag is not a plain YAML one (``!!python/...``, ``!local``), or None."""
    import yaml

    seen: set[int] = set()
    stack = [node]
    while stack:
        n = stack.pop()
        if id(n) in seen:  # aliases share nodes
            continue
        seen.add(id(n))
        tag = n.tag or ""
        if not tag.startswith(_YAML_TAG) or tag[len(_YAML_TAG):].startswith("python/"):
            return n
        if isinstance(n, yaml.SequenceNode):
            stack.extend(reversed(n.value))
        elif isinstance(n, yaml.MappingNode):
            for k, v in reversed(n.value):
                stack.extend((v, k))
    return None


def _show_tag(tag: str) -> str:
    return "!!" + tag[len(_YAML_TAG):] if tag.startswith(_YAML_TAG) else tag


def _line(node: Any) -> int:
    return node.start_mark.line + 1


def load_run_config(path: str) -> dict[str, Any]:
    """The keys of the YAML experiment file ``path``, checked against :data:`SCHEMA` and normalised.

    ``tasks`` and ``methods`` come back as comma-separated expressions, ``seeds`` as a sorted list of
    ints, ``slurm_extra`` and ``resources`` as lists of strings; an empty file is ``{}``.

    Raises:
        ConfigError: one line naming the file, the line and the key of the first problem.
    """
    import yaml

    text = _read_text(path)
    try:  # the reader checks the characters as it is built
        loader = yaml.SafeLoader(text)
    except yaml.YAMLError as exc:
        raise _fail(path, text[:getattr(exc, "position", 0)].count("\n") + 1, None,
                    f"is not valid YAML ({getattr(exc, 'reason', 'unreadable characters')}); fix the file") from None
    try:
        try:
            root = loader.get_single_node()
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            problem = " ".join(str(exc.problem or exc.context or "malformed YAML").split())
            raise _fail(path, mark.line + 1 if mark else None, None,
                        f"is not valid YAML ({problem}); fix the file, see docs/config.md") from None
        except yaml.YAMLError as exc:  # a reader error: a control character the YAML reader refuses
            raise _fail(path, text[:getattr(exc, "position", 0)].count("\n") + 1, None,
                        f"is not valid YAML ({getattr(exc, 'reason', 'unreadable characters')}); fix the file"
                        ) from None
        if root is None or isinstance(root, yaml.ScalarNode) and root.tag == _YAML_TAG + "null":
            return {}
        if not isinstance(root, yaml.MappingNode):
            kind = "a list" if isinstance(root, yaml.SequenceNode) else "a single value"
            raise _fail(path, _line(root), None, f"the top level is {kind}; write a mapping of keys "
                                                 "(tasks: ..., methods: ..., seeds: ...), see docs/config.md")
        return _check_mapping(path, root, loader)
    finally:
        loader.dispose()


def _check_mapping(path: str, root: Any, loader: Any) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    first_line: dict[str, int] = {}
    for key_node, value_node in root.value:
        line = _line(key_node)
        if not isinstance(key_node, yaml.ScalarNode) or key_node.tag != _YAML_TAG + "str":
            if key_node.tag == _YAML_TAG + "merge":
                raise _fail(path, line, None, "merge keys (<<) are not supported; write each key out")
            raise _fail(path, line, None, "every key must be a plain name such as tasks or seeds")
        key = key_node.value
        if key not in SCHEMA:
            raise _fail(path, line, key, _unknown_key_hint(key))
        if key in first_line:
            raise _fail(path, line, key, f"given twice (first on line {first_line[key]}); keep one")
        first_line[key] = line
        tagged = _foreign_tag(value_node)
        if tagged is not None:
            raise _fail(path, _line(tagged), key, f"the tag {_show_tag(tagged.tag)} is not allowed (nothing in this "
                                                  "file may build a Python object); write plain YAML values")
        try:
            value = loader.construct_object(value_node, deep=True)
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or value_node.start_mark
            raise _fail(path, mark.line + 1, key, f"cannot be read ({' '.join(str(exc.problem).split())})") from None
        try:
            out[key] = SCHEMA[key].check(value)
        except _Bad as exc:
            raise _fail(path, _line(value_node), key, str(exc)) from None
    return out


def _unknown_key_hint(key: str) -> str:
    flag_style = key.replace("-", "_").lstrip("_")
    if flag_style in SCHEMA:
        return f"unknown key; write {flag_style} (config keys use _ where flags use -)"
    if flag_style in COMMAND_LINE_ONLY:
        return f"is a per-run switch; give --{flag_style.replace('_', '-')} on the command line instead"
    close = difflib.get_close_matches(key, list(SCHEMA), n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    return f"unknown key; {hint}the keys are listed in docs/config.md"
