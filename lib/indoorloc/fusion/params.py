"""``KEY=VALUE`` overrides of an estimator's settings dataclass (``localize --param``).

A key names a field of the dataclass (``fix_var_factor``), a field of a nested one by
its dotted path (``beacon.xy_std_m``, ``health.window_n``), or a nested field by its
own name, or the end of its path, when that is unique (``window_n``,
``gyro_scale.std``). The value is parsed by the field's
annotated type (bool, int, float, str, or None for an optional field). An unknown key
is a one-line error with the closest names.

A value set here wins over the log's stated noise for the same field: :func:`override`
marks each field it sets (:func:`given`), and :func:`indoorloc.fusion.noise.resolve`
puts the marked values back after applying what the log states (:func:`keep_given`).
"""

from __future__ import annotations

import difflib
import types
import typing
from dataclasses import fields, is_dataclass, replace

__all__ = ["fixed", "given", "keep_given", "leaf_fields", "override", "parse_assignment"]

_GIVEN = "_given_by_param"
"""Attribute of a settings object holding the dotted names :func:`override` set."""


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
    tail = [n for n in names if n.endswith("." + key)]  # a unique trailing path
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


def _get(params, name: str):
    for part in name.split("."):
        params = getattr(params, part)
    return params


def given(params) -> frozenset[str]:
    """The dotted names of the fields of ``params`` that :func:`override` set."""
    return getattr(params, _GIVEN, frozenset())


def _mark(params, names: frozenset[str]) -> None:
    """Record ``names`` on ``params`` and, relative to each, on its nested settings.

    Only objects that :func:`override` created carry names: the module's presets are
    never marked."""
    object.__setattr__(params, _GIVEN, frozenset(names))  # frozen: bypass on purpose
    for f in fields(params):
        inner = {n.split(".", 1)[1] for n in names if n.startswith(f.name + ".")}
        if inner:
            _mark(getattr(params, f.name), frozenset(inner))


def keep_given(source, params):
    """``params`` with the fields that :func:`override` set on ``source`` put back.

    For a step that rebuilds settings (the log's stated noise, a variant's own
    values): what a person gave on the command line wins over it."""
    names = given(source)
    if not names or params is source:
        return params
    for name in sorted(names):
        params = _set(params, name.split("."), _get(source, name))
    _mark(params, names)
    return params


def fixed(params, **changes):
    """``params`` with ``changes`` applied and marked as given, so that a log's stated
    noise does not replace them (:func:`keep_given`): for a setting that a
    configuration fixes (a noise term that a state block carries instead); one the
    person set (:func:`given`) is left as it is."""
    keep = given(params)
    changes = {k: v for k, v in changes.items() if k not in keep}
    out = replace(params, **changes)
    _mark(out, frozenset(keep | set(changes)))
    return out


def override(params, assignments: list[str]):
    """A copy of the dataclass ``params`` with each ``KEY=VALUE`` of ``assignments`` applied.

    The fields set are marked (:func:`given`), so that they win over a log's stated
    noise (:func:`keep_given`)."""
    if not is_dataclass(params):
        raise ValueError("--param: this method has no settings to override")
    names = set(given(params))
    for text in assignments:
        key, raw = parse_assignment(text)
        leaves = leaf_fields(params)
        name = _resolve(key, leaves)
        params = _set(params, name.split("."), _convert(key, raw, leaves[name]))
        names.add(name)
    _mark(params, frozenset(names))
    return params
