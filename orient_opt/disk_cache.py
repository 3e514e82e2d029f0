"""An on-disk, content-addressed cache of slow, deterministic set-up results.

Reading a STEP part costs seconds (OpenCascade's reader, the boolean fuse of its solids,
the tessellation), and so does the collision checker's distance field of a large part;
both give the same arrays every time for the same input and settings.  They are stored
here and read back by the next run in any process: :mod:`orient_opt.io.step` (the fused
part mesh; the B-spline faces' NURBS data and trim loops: a re-planned STEP job skips
OpenCascade entirely) and :mod:`orient_opt.collision.field` (the distance field).

Entries
-------
One ``.npz`` file per entry (``numpy.savez``, no pickles), named
``<kind>-<key>.npz``.  ``key`` is the SHA-256 of a JSON record of everything that
changes the result (built by the caller with :func:`make_key`): for a STEP read the
SHA-256 of the file's bytes, the reader's settings (tolerances, fuse, face selection),
a digest of the reader's source code and the versions of the packages that compute
the arrays (cadquery-ocp, which pins OpenCascade; trimesh; manifold3d); always
:data:`FORMAT`.  A file holds its own key, kind and format, the dtype and shape of
every array and a SHA-256 of their bytes; an entry that cannot be read or does not
match in any of them is ignored (and rewritten), and the callers check the arrays'
meaning again, so a truncated, corrupt or foreign file can cost time but never give a
wrong result.  Writes go to a temporary file in the same folder and are moved into
place with :func:`os.replace`, so a reader (another process of a batch, a killed run)
sees a whole entry or none.

Where, how much, how to turn it off
-----------------------------------
The folder is ``$ORIENT_OPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/orient_opt``, else
``~/.cache/orient_opt``.  ``ORIENT_OPT_CACHE=0`` (``orient-opt plan --no-cache``)
neither reads nor writes it.  After each write the least recently used entries are
deleted until the folder's entries take at most ``$ORIENT_OPT_CACHE_MAX_MB``
(default :data:`DEFAULT_MAX_MB`) MiB; deleting the folder clears the cache.  A
folder that cannot be written only costs the time (the result is computed as without
a cache).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import time
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["FORMAT", "DEFAULT_MAX_MB", "enabled", "cache_dir", "max_bytes", "file_sha256",
           "package_versions", "make_key", "load", "store"]

#: format of the entries; a change of what an entry holds or how it is read bumps it
FORMAT = 1
#: default bound of the folder's entries, MiB
DEFAULT_MAX_MB = 1024
ENV_SWITCH = "ORIENT_OPT_CACHE"
ENV_DIR = "ORIENT_OPT_CACHE_DIR"
ENV_MAX_MB = "ORIENT_OPT_CACHE_MAX_MB"
#: a temporary file older than this (s) is a killed writer's and is removed when trimming
_STALE_TMP_S = 3600.0
_META = "__meta__"
#: the names of entries (and only these are ever deleted from the folder)
_ENTRY_NAME = re.compile(r"^[a-z][a-z-]*-[0-9a-f]{64}\.npz$")
_TMP_NAME = re.compile(r"^\.[a-z][a-z-]*-\w+\.tmp$")


def enabled(env=None) -> bool:
    """Whether the cache is used: ``$ORIENT_OPT_CACHE`` unset, empty or ``1`` (``0``: off).

    Raises
    ------
    InputError
        Any other value (the message names the variable).
    """
    raw = (os.environ if env is None else env).get(ENV_SWITCH, "").strip()
    if raw in ("", "1"):
        return True
    if raw == "0":
        return False
    raise InputError(f"{ENV_SWITCH} must be 0 (no on-disk cache) or 1; received {raw!r}")


def cache_dir(env=None) -> Path:
    """``$ORIENT_OPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/orient_opt``, else ``~/.cache/orient_opt``."""
    env = os.environ if env is None else env
    if env.get(ENV_DIR, "").strip():
        return Path(env[ENV_DIR]).expanduser()
    if env.get("XDG_CACHE_HOME", "").strip():
        return Path(env["XDG_CACHE_HOME"]).expanduser() / "orient_opt"
    return Path.home() / ".cache" / "orient_opt"


def max_bytes(env=None) -> int:
    """The folder's bound in bytes (``$ORIENT_OPT_CACHE_MAX_MB`` MiB, default :data:`DEFAULT_MAX_MB`).

    Raises
    ------
    InputError
        A value that is not a number >= 0.
    """
    raw = (os.environ if env is None else env).get(ENV_MAX_MB, "").strip()
    if raw == "":
        return DEFAULT_MAX_MB * 2 ** 20
    try:
        mb = float(raw)
    except ValueError:
        mb = float("nan")
    if not (mb >= 0 and np.isfinite(mb)):
        raise InputError(f"{ENV_MAX_MB} must be a number of MiB >= 0; received {raw!r}")
    return int(mb * 2 ** 20)


_DIGESTS: dict = {}


def file_sha256(path) -> str:
    """SHA-256 of a file's bytes (hex); remembered per (resolved path, size, mtime)."""
    p = Path(path)
    st = p.stat()
    memo = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if memo not in _DIGESTS:
        h = hashlib.sha256()
        with open(p, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        if len(_DIGESTS) >= 64:
            _DIGESTS.pop(next(iter(_DIGESTS)))
        _DIGESTS[memo] = h.hexdigest()
    return _DIGESTS[memo]


def package_versions(*names: str) -> dict:
    """Installed versions of distributions (``None`` when one is not installed)."""
    from importlib import metadata
    out = {}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = None
    return out


def make_key(kind: str, settings: dict) -> str:
    """SHA-256 (hex) of ``kind``, :data:`FORMAT` and ``settings`` (JSON, keys sorted)."""
    text = json.dumps({"kind": kind, "format": FORMAT, "settings": settings}, sort_keys=True,
                      allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _entry(root: Path, kind: str, key: str) -> Path:
    return root / f"{kind}-{key}.npz"


def _digest(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(json.dumps([name, a.dtype.str, list(a.shape)]).encode())
        h.update(memoryview(a).cast("B"))
    return h.hexdigest()


def load(kind: str, key: str) -> tuple[dict, dict] | None:
    """The entry ``(info, arrays)`` stored under ``kind`` and ``key``, or ``None``.

    ``None`` also when the cache is off, the entry is missing, unreadable, or does not
    match (key, kind, format, the arrays' names, dtypes, shapes and bytes).  A hit marks
    the entry as recently used.
    """
    if not enabled():
        return None
    path = _entry(cache_dir(), kind, key)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z[_META]).decode())
            if (meta.get("format") != FORMAT or meta.get("kind") != kind or meta.get("key") != key
                    or not isinstance(meta.get("arrays"), dict)):
                return None
            if set(z.files) != set(meta["arrays"]) | {_META}:
                return None
            arrays = {}
            for name, (dtype, shape) in meta["arrays"].items():
                a = z[name]
                if a.dtype.str != dtype or list(a.shape) != shape:
                    return None
                arrays[name] = a
        if _digest(arrays) != meta.get("digest"):
            return None
    except Exception:  # noqa: BLE001 - any unreadable entry is a miss, never an error
        return None
    try:
        os.utime(path)
    except OSError:
        pass
    return meta.get("info", {}), arrays


def store(kind: str, key: str, info: dict, arrays: dict) -> bool:
    """Write an entry atomically (temporary file + :func:`os.replace`), then trim the folder.

    ``info`` is JSON data stored beside the arrays.  Returns False (and leaves no file)
    when the cache is off or the folder cannot be written.
    """
    if not enabled():
        return False
    root = cache_dir()
    arrays = {n: np.ascontiguousarray(a) for n, a in arrays.items()}
    meta = {"format": FORMAT, "kind": kind, "key": key, "info": info, "digest": _digest(arrays),
            "arrays": {n: [a.dtype.str, list(a.shape)] for n, a in arrays.items()}}
    blob = np.frombuffer(json.dumps(meta, allow_nan=False).encode(), dtype=np.uint8)
    tmp = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{kind}-", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **{_META: blob}, **arrays)
        final = _entry(root, kind, key)
        os.replace(tmp, final)
        tmp = None
        trim(root, keep=final)
        return True
    except OSError:
        return False
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def trim(root: Path, keep: Path | None = None) -> None:
    """Delete the least recently used entries (by modification time) until the entries of
    ``root`` take at most :func:`max_bytes`; ``keep`` stays.  Killed writers' temporary
    files older than an hour go too."""
    bound = max_bytes()
    entries, now = [], time.time()
    for p in root.iterdir():
        try:
            st = p.stat()
        except OSError:
            continue
        if _TMP_NAME.match(p.name):
            if now - st.st_mtime > _STALE_TMP_S:
                _unlink(p)
        elif _ENTRY_NAME.match(p.name):
            entries.append((st.st_mtime, p.name, p, st.st_size))
    total = sum(e[3] for e in entries)
    for _, _, p, size in sorted(entries):
        if total <= bound:
            break
        if keep is not None and p == keep:
            continue
        if _unlink(p):
            total -= size


def _unlink(p: Path) -> bool:
    try:
        p.unlink()
        return True
    except OSError:
        return False
