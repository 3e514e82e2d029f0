"""``json.dumps(obj, indent=n)`` text, written by the C encoder.

The standard library encodes indented JSON with its pure-Python encoder (the C one
has a single item separator); a plan's ``plan.json`` holds a few long arrays, so
:func:`dumps_indented` walks the containers in Python and hands every container
without containers inside (the long arrays) to the C encoder with that depth's
separator. Same text as ``json.dumps(obj, indent=n)`` (default ``ensure_ascii``,
``allow_nan``, no ``sort_keys``), tested against it.
"""

from __future__ import annotations

import json

__all__ = ["dumps_indented", "append_key"]

_CONTAINERS = (list, tuple, dict)
_LEAF = {}       # separator -> C-level encoder of a container without containers


def _leaf_encoder(sep: str):
    enc = _LEAF.get(sep)
    if enc is None:
        enc = _LEAF[sep] = json.JSONEncoder(separators=(sep, ": ")).encode
    return enc


def _key(k) -> str:
    """A dict key as the standard encoder turns it into a string."""
    if isinstance(k, str):
        return k
    if isinstance(k, float):
        return json.encoder.JSONEncoder().encode(k)
    if k is True:
        return "true"
    if k is False:
        return "false"
    if k is None:
        return "null"
    if isinstance(k, int):
        return int.__repr__(k)
    raise TypeError(f"keys must be str, int, float, bool or None, not {k.__class__.__name__}")


def _encode(o, level: int, indent: int, parts: list, active: set) -> None:
    if not isinstance(o, _CONTAINERS):
        parts.append(_leaf_encoder(",")(o))
        return
    if not o:
        parts.append("{}" if isinstance(o, dict) else "[]")
        return
    if id(o) in active:
        raise ValueError("Circular reference detected")
    inner = "\n" + " " * (indent * (level + 1))
    close = "\n" + " " * (indent * level)
    values = o.values() if isinstance(o, dict) else o
    # Only str keys go to the C encoder whole: keys it would turn into the same string
    # (False and "false") stay separate entries in the walk below, as in ``json.dumps``.
    str_keys = not isinstance(o, dict) or all(isinstance(k, str) for k in o)
    if str_keys and not any(isinstance(v, _CONTAINERS) for v in values):
        text = _leaf_encoder("," + inner)(o)
        parts.append(text[0] + inner + text[1:-1] + close + text[-1])
        return
    active.add(id(o))
    if isinstance(o, dict):
        parts.append("{")
        for n, (k, v) in enumerate(o.items()):
            parts.append(("," if n else "") + inner + json.encoder.encode_basestring_ascii(_key(k)) + ": ")
            _encode(v, level + 1, indent, parts, active)
        parts.append(close + "}")
    else:
        parts.append("[")
        for n, v in enumerate(o):
            parts.append(("," if n else "") + inner)
            _encode(v, level + 1, indent, parts, active)
        parts.append(close + "]")
    active.discard(id(o))


def dumps_indented(obj, indent: int = 1) -> str:
    """``json.dumps(obj, indent=indent)``, the long arrays encoded in C.

    Raises
    ------
    TypeError
        A value JSON cannot encode (as ``json.dumps``).
    ValueError
        A circular reference.
    """
    parts: list[str] = []
    _encode(obj, 0, int(indent), parts, set())
    return "".join(parts)


def append_key(text: str, key: str, value, indent: int = 1) -> str:
    """``dumps_indented({**obj, key: value}, indent)`` from ``text = dumps_indented(obj,
    indent)`` of a dict ``obj`` without ``key``: the new entry encoded alone and put
    before the closing brace, so a large dict encoded elsewhere takes a last entry
    known only later (``plan.json``'s record of its sibling files).

    Raises
    ------
    ValueError
        ``text`` is not the indented text of a JSON object.
    """
    indent = int(indent)
    if text == "{}":
        return dumps_indented({key: value}, indent)
    if not (text.startswith("{\n") and text.endswith("\n}")):
        raise ValueError(f"text must be an object encoded with indent={indent}; received {text[:20]!r}...")
    parts: list[str] = []
    _encode(value, 1, indent, parts, set())
    return (text[:-2] + ",\n" + " " * indent + json.encoder.encode_basestring_ascii(_key(key)) + ": "
            + "".join(parts) + "\n}")
