"""Collision checkers of the same part and tool, built once per process.

Building a :class:`~orient_opt.collision.CollisionChecker` (FCL's BVH, the distance
field, the sphere tree) is the costly part of the collision stage on a large part.
Re-planning a job (new weights, cone, tilt or tolerances: the same part, tool and
margins) asks for the same checker again; :func:`cached_checker` returns the one
already built. The key is the content of the meshes (SHA-256 of their vertex and face
arrays), the tool assembly (a frozen value) and the checker's keywords, so an equal
key is an equal checker: its answers do not depend on what it checked before (each
query places its FCL objects itself).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

__all__ = ["cached_checker", "clear_checkers", "MAX_CHECKERS"]

#: Checkers kept (least recently used first out): a two-tool job re-planned hits both.
MAX_CHECKERS = 2

_CHECKERS: OrderedDict = OrderedDict()


def _mesh_key(mesh) -> tuple:
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    return v.shape, f.shape, hashlib.sha256(v.tobytes()).hexdigest(), hashlib.sha256(f.tobytes()).hexdigest()


def _key(part_mesh, tool, fixtures, kwargs):
    """The cache key, or None when the tool is not hashable (a tool with a holder mesh)."""
    try:
        hash(tool)
        kw = tuple(sorted(kwargs.items()))
        hash(kw)
    except TypeError:
        return None
    return _mesh_key(part_mesh), tuple(_mesh_key(m) for m in fixtures), tool, kw


def cached_checker(part_mesh, tool, fixtures=(), **kwargs):
    """``CollisionChecker(part_mesh, tool, fixtures=list(fixtures), **kwargs)``, the one
    built before in this process when the meshes' content, the tool and the keywords are
    the same (at most :data:`MAX_CHECKERS` kept).

    Returns
    -------
    CollisionChecker
    """
    from .checker import CollisionChecker
    fixtures = tuple(fixtures)
    key = _key(part_mesh, tool, fixtures, kwargs)
    if key is not None and key in _CHECKERS:
        _CHECKERS.move_to_end(key)
        return _CHECKERS[key]
    checker = CollisionChecker(part_mesh, tool, fixtures=list(fixtures), **kwargs)
    if key is not None:
        _CHECKERS[key] = checker
        while len(_CHECKERS) > MAX_CHECKERS:
            _CHECKERS.popitem(last=False)
    return checker


def clear_checkers() -> None:
    """Forget every kept checker (their memory is freed once nothing else holds them)."""
    _CHECKERS.clear()
