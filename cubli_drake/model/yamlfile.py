"""Reading a typed YAML file (a scenario, a robot spec) with errors that name the file, the
key and the value.

Drake's ``yaml_load_typed`` does the typed reading. This module adds the checks a user
needs before that: the path is a readable file, the file is not empty, and no key
appears twice in one mapping (the YAML reader would silently keep the last). When a
value does not convert, its key is found again by walking the untyped document against
the schema.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import List, Optional, Tuple, Type

import yaml
from pydrake.common.yaml import yaml_load, yaml_load_typed


def duplicate_keys(root: yaml.Node) -> List[Tuple[int, str]]:
    """(line, key) of every key that repeats a key of the same mapping, block or flow
    style, in a document's node tree (``yaml.compose``: PyYAML, which Drake's YAML
    support depends on)."""
    found: List[Tuple[int, str]] = []

    def walk(node):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key, value in node.value:
                if isinstance(key, yaml.ScalarNode):
                    if key.value in seen:
                        found.append((key.start_mark.line + 1, key.value))
                    seen.add(key.value)
                walk(value)
        elif isinstance(node, yaml.SequenceNode):
            for value in node.value:
                walk(value)

    walk(root)
    return found


def _hints(cls) -> dict:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # a forward reference the module cannot resolve: no hints
        return {}


def _not_a_number(value) -> bool:
    if not isinstance(value, str):
        return False
    try:
        float(value)
    except ValueError:
        return True
    return False


def _syntax_error(path, e: yaml.YAMLError) -> str:
    mark = getattr(e, "problem_mark", None)
    at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    problem = getattr(e, "problem", None) or str(e).splitlines()[0]
    return f"{path}: {at}not valid YAML: {problem}"


def _bad_value(schema, data, path: str = "") -> Optional[Tuple[str, object, str]]:
    """(key path, value, expected) of the first value in ``data`` (untyped) that the
    dataclass ``schema`` cannot take as a number or a bool."""
    if not (dataclasses.is_dataclass(schema) and isinstance(data, dict)):
        return None
    hints = _hints(schema)
    for key, value in data.items():
        hint = hints.get(key)
        if hint is None:
            continue
        where = f"{path}{key}"
        for option in _options(hint):
            if option is int and isinstance(value, float) and not value.is_integer():
                return where, value, "an integer"
            if option in (float, int) and _not_a_number(value):
                return where, value, "a number"
            if option is bool and isinstance(value, str) and value.lower() not in ("true", "false"):
                return where, value, "true or false"
            origin = typing.get_origin(option)
            if origin is list and isinstance(value, list):
                (item,) = typing.get_args(option) or (None,)
                for i, v in enumerate(value):
                    if item in (float, int) and _not_a_number(v):
                        return f"{where}[{i}]", v, "a number"
                    for kind in _list_item_kinds(item, v):  # a list of (tagged) dataclasses
                        inner = _bad_value(kind, v, f"{where}[{i}].")
                        if inner:
                            return inner
            if dataclasses.is_dataclass(option):
                inner = _bad_value(option, value, where + ".")
                if inner:
                    return inner
    return None


def _options(hint) -> tuple:
    return typing.get_args(hint) if typing.get_origin(hint) is typing.Union else (hint,)


def _list_item_kinds(item, value) -> list:
    """The dataclass a list entry ``value`` (untyped) is read as: the one its tag names
    among the list's item type ``item`` (a dataclass or a Union of them), or the only
    one; none if it is not a mapping."""
    kinds = [o for o in _options(item) if dataclasses.is_dataclass(o)]
    if not (kinds and isinstance(value, dict)):
        return []
    tag = str(value.get("_tag", "")).lstrip("!")
    return [o for o in kinds if o.__name__ == tag] or (kinds if len(kinds) == 1 else [])


def _unknown_key(schema, data, path: str = "") -> Optional[Tuple[str, str, List[str]]]:
    """(mapping path, key, the keys allowed there) of the first key in ``data`` (untyped)
    that no field of the dataclass ``schema`` has; a tagged field is searched in every
    dataclass it may hold."""
    if not (dataclasses.is_dataclass(schema) and isinstance(data, dict)):
        return None
    names = [f.name for f in dataclasses.fields(schema)]
    hints = _hints(schema)
    for key, value in data.items():
        if key == "_tag":  # the untyped reader's record of a !Tag
            continue
        if key not in names:
            where = path.rstrip(".") or schema.__name__
            return where, key, names
        hint = hints.get(key)
        if typing.get_origin(hint) is list and isinstance(value, list):
            (item,) = typing.get_args(hint) or (None,)
            for i, v in enumerate(value):
                for option in _list_item_kinds(item, v):
                    found = _unknown_key(option, v, f"{path}{key}[{i}].")
                    if found:
                        where, k, allowed = found
                        if where == f"{path}{key}[{i}]" and "_tag" in v:
                            where = f"{where} (!{option.__name__})"
                        return where, k, allowed
        nested = [o for o in _options(hint) if dataclasses.is_dataclass(o)]
        if nested and isinstance(value, dict):
            tag = str(value.get("_tag", "")).lstrip("!")
            tagged = [o for o in nested if o.__name__ == tag]
            # the tagged kind; an untagged field only when it can hold one kind alone
            candidates = tagged or (nested if len(nested) == 1 else [])
            for option in candidates:
                found = _unknown_key(option, value, f"{path}{key}.")
                if found:
                    where, k, allowed = found
                    if tagged and where == f"{path}{key}":
                        where = f"{where} (!{option.__name__})"
                    return where, k, allowed
    return None


def load_typed_file(path, schema: Type, error: Type[Exception], what: str, defaults=None):
    """``yaml_load_typed(schema, file)``; every failure is an ``error`` whose message names
    the file (``what``: "scenario file", "robot spec"), and where it can, the key and the
    value."""
    path = Path(path)
    if not path.exists():
        raise error(f"{what} {str(path)!r} does not exist")
    if path.is_dir():
        raise error(f"{what} {str(path)!r} is a folder, not a file")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{what} {str(path)!r} cannot be read: {getattr(e, 'strerror', None) or e}") from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        raise error(_syntax_error(path, e)) from None
    if root is None:  # only comments and blank lines
        raise error(f"{what} {str(path)!r} is empty")
    dups = duplicate_keys(root)
    if dups:
        line, key = dups[0]
        raise error(f"{path}: line {line}: key {key!r} appears twice in the same mapping "
                    "(YAML would keep only the last)")
    kwargs = {} if defaults is None else {"defaults": defaults}
    try:
        return yaml_load_typed(schema=schema, data=text, **kwargs)
    except yaml.YAMLError as e:
        raise error(_syntax_error(path, e)) from None
    except (RuntimeError, ValueError, TypeError) as e:
        try:
            data = yaml_load(data=text)
        except Exception:  # the untyped read fails too: Drake's message says why
            data = None
        found = _bad_value(schema, data)
        if found:
            key, value, expected = found
            raise error(f"{path}: {key}: {value!r} is not {expected}") from None
        unknown = _unknown_key(schema, data) if "unknown to the schema" in str(e) else None
        if unknown:
            where, key, names = unknown
            raise error(f"{path}: {key!r} is not a key of {where} "
                        f"(keys: {', '.join(names)})") from None
        raise error(f"{path}: {e}") from None
