"""``KEY=VALUE`` overrides of an estimator's settings dataclass (``localize --param``).

A key names a field of the dataclass (``fix_var_factor``), a field of a nested one by
its dotted path (``beacon.xy_std_m``, ``health.window_n``), or a nested field by its
own name when that name is unique (``window_n``). The value is parsed by the field's
annotated type (bool, int, float, str, or None for an optional field). An unknown key
is a one-line error with the closest names.
"""

from __future__ import annotations

import difflib
import types
import typing
from dataclasses import fields, is_dataclass, replace

__all__ = ["leaf_fields", "override", "parse_assignment"]


def leaf_fields(params, prefix: str = "") -> dict[str, type]:
    """Dotted name -> annotated type of every leaf field of ``params`` (nested dataclasses
    expanded; an optional dataclass field that is None counts as a leaf)."""
    hints = typing.get_type_hints(type(params))
    out: dict[str, type] = {}
    for f in fields(params):
        value = getattr(params, f.name)
        if is_dataclass(value):
            out.update(leaf_fields(value, f"{prefix}{f.name}."))
        else:
            out[f"{prefix}{f.name}"] = hints[f.name]
    return out


def parse_assignment(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"--param {text!r}: expected KEY=VALUE")
    return key.strip(), value.strip()


def _convert(key: str, value: str, kind):
    args = typing.get_args(kind)
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        if value.lower() == "none" and type(None) in args:
            return None
        kinds = [a for a in args if a is not type(None)]
        kind = kinds[0] if len(kinds) == 1 else str
    if kind is bool:
        if value.lower() in ("true", "1", "yes"):
            return True
        if value.lower() in ("false", "0", "no"):
            return False
        raise ValueError(f"--param {key}: expected true or false, found {value!r}")
    if kind in (int, float, str):
        try:
            return kind(value)
        except ValueError:
            raise ValueError(f"--param {key}: expected {kind.__name__}, found {value!r}") from None
    raise ValueError(f"--param {key}: a {kind} cannot be set from the command line")


def _resolve(key: str, names: dict[str, type]) -> str:
    if key in names:
        return key
    tail = [n for n in names if n.rsplit(".", 1)[-1] == key]
    if len(tail) == 1:
        return tail[0]
    if len(tail) > 1:
        raise ValueError(f"--param {key}: ambiguous, say which: {', '.join(tail)}")
    close = difflib.get_close_matches(key, [*names, *(n.rsplit(".", 1)[-1] for n in names)])
    hint = f"; did you mean {' or '.join(dict.fromkeys(close))}?" if close else ""
    raise ValueError(f"--param {key}: no such parameter{hint}")


def _set(params, path: list[str], value):
    if len(path) == 1:
        return replace(params, **{path[0]: value})
    inner = getattr(params, path[0])
    return replace(params, **{path[0]: _set(inner, path[1:], value)})


def override(params, assignments: list[str]):
    """A copy of the dataclass ``params`` with each ``KEY=VALUE`` of ``assignments`` applied."""
    if not is_dataclass(params):
        raise ValueError("--param: this method has no settings to override")
    for text in assignments:
        key, raw = parse_assignment(text)
        names = leaf_fields(params)
        name = _resolve(key, names)
        params = _set(params, name.split("."), _convert(key, raw, names[name]))
    return params
