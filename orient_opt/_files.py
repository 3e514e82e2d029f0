"""Output files that are never left half-written, and plan folders that are never mixed.

:func:`atomic_write` writes one file through a temporary file and a rename.

A plan folder (``plan.json``, the program, ``toolpath.csv``, ``report_data.npz``,
``report.html``) is written as a set by :func:`write_output_set`:

1. every file is written into a staging folder beside the target
   (``.<name>.orient-opt-<pid>-<random>`` in the target's parent), flushed to disk;
   ``plan.json``, written last, records the size and SHA-256 of each of its siblings;
2. files of the old folder that are not plan outputs (anything but the names in
   :data:`PLAN_FILES` and ``program.<ext>``) are hard-linked into the staging folder, so
   they stay where they were;
3. the staging folder is swapped in: ``rename`` onto a missing target, otherwise an
   atomic exchange of the two folders (Linux ``renameat2(RENAME_EXCHANGE)``); the old
   folder, now in the staging name, is removed.

So at every moment the target holds the old complete set or the new complete set.
Where the exchange is unavailable (not Linux, a filesystem without it, a target that
is a mount point) the set is replaced inside the folder instead: the old
``plan.json`` is removed first, the old plan files next, then the new files are
renamed in and ``plan.json`` last; an interruption then leaves a folder without
``plan.json``, which is no plan (and which :func:`verify_output_set` refuses).
Staging folders left by a killed run are removed by the next write to the same target.

:func:`verify_output_set` checks a folder against its ``plan.json`` (``orient-opt
report`` and re-planning read only a folder that passes).
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import secrets
import shutil
import tempfile
from pathlib import Path

from ._json import append_key, dumps_indented
from .parallel import timeline
from .errors import InconsistentOutputError, MissingFileError, OutputError

__all__ = ["atomic_write", "check_output_dir", "write_output_set", "verify_output_set",
           "verify_plan_member", "file_record", "PLAN_FILES", "MANIFEST_KEY"]

#: The names a plan set owns (besides ``program.<ext>``); they never survive into a new set.
PLAN_FILES = ("plan.json", "toolpath.csv", "report.html", "report_data.npz")
#: Extensions of the programs (``orient_opt.post.DIALECTS``).
PROGRAM_EXTENSIONS = ("ngc", "nc", "mpf", "h")
#: ``plan.json`` key holding ``{name: {"bytes": int, "sha256": hex}}`` of the set's other files.
MANIFEST_KEY = "files"
_STAGING = ".orient-opt-"


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    A crash or an error never leaves a half-written file at ``path``.
    """
    path = Path(path)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8", "newline": ""})) as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)          # mkstemp creates 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _is_plan_file(name: str) -> bool:
    return name in PLAN_FILES or (name.startswith("program.") and name[8:] in PROGRAM_EXTENSIONS)


def file_record(path: Path) -> dict:
    """``{"bytes": size, "sha256": hex digest}`` of a file."""
    h = hashlib.sha256()
    n = 0
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
            n += len(chunk)
    return {"bytes": n, "sha256": h.hexdigest()}


def check_output_dir(path, what: str = "output folder") -> Path:
    """Validate a plan folder before any work: a folder or a creatable path.

    Raises
    ------
    OutputError
        ``path`` is an existing file (or other non-folder), the working folder or one
        of its parents (it could not be swapped), or its nearest existing parent is not
        a writable folder.
    """
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {str(p)!r} exists and is not a folder; give a folder path")
    a = Path(os.path.abspath(p))
    if a.parent == a:
        raise OutputError(f"{what} {str(p)!r} is a filesystem root; give a folder below it")
    cwd = Path.cwd().resolve()
    if p.exists() and (p.resolve() == cwd or p.resolve() in cwd.parents):
        raise OutputError(f"{what} {str(p)!r} is the working folder or contains it; plans are "
                          "swapped in as whole folders: give a subfolder (e.g. out/NAME)")
    q = a
    while not q.exists():
        q = q.parent
    if not q.is_dir():
        raise OutputError(f"{what} {str(p)!r}: {str(q)!r} is a file, not a folder")
    if not os.access(q, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {str(p)!r}: no permission to write in {str(q)!r}")
    return p


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_tree(path: Path) -> None:
    for f in path.iterdir():
        if f.is_file() and not f.is_symlink():
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
    _fsync_dir(path)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2``); False where unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EXDEV, errno.EBUSY, errno.ENOTSUP, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale(target: Path) -> None:
    """Staging folders of killed runs for this target (their process is gone)."""
    prefix = f".{target.name}{_STAGING}"
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return
    for e in entries:
        if not e.name.startswith(prefix) or not e.is_dir() or e.is_symlink():
            continue
        pid = e.name[len(prefix):].split("-")[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(e, ignore_errors=True)


def _carry_foreign(old: Path, staging: Path) -> None:
    """Hard-link (or copy) the old folder's non-plan entries into the staging folder."""
    for e in old.iterdir():
        if _is_plan_file(e.name) or e.name.startswith(_STAGING):
            continue
        dst = staging / e.name
        if e.is_symlink():
            os.symlink(os.readlink(e), dst)
        elif e.is_dir():
            shutil.copytree(e, dst, symlinks=True, copy_function=_link_or_copy)
        else:
            _link_or_copy(e, dst)


def _link_or_copy(src, dst):
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
    return dst


def write_output_set(out_dir, write_files, manifest: dict, manifest_text: str | None = None) -> dict[str, Path]:
    """Write a plan folder as one set (module docstring).

    Parameters
    ----------
    out_dir : str or Path
        The plan folder (created if missing).
    write_files : callable
        ``write_files(folder: Path) -> dict[str, Path]`` writes every file but
        ``plan.json`` into ``folder`` and returns key -> path.
    manifest : dict
        The ``plan.json`` content; :data:`MANIFEST_KEY` is added with the size and
        SHA-256 of every other file of the set.
    manifest_text : str, optional
        ``dumps_indented(manifest, indent=1)`` when the caller has it (made in another
        process); the record of the files is appended to it.

    Returns
    -------
    dict
        key -> path in ``out_dir`` (``plan.json`` included).
    """
    target = check_output_dir(out_dir)
    target = Path(os.path.realpath(target) if target.is_symlink() else os.path.abspath(target))
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(target)
    staging = target.parent / f".{target.name}{_STAGING}{os.getpid()}-{secrets.token_hex(4)}"
    staging.mkdir()
    swapped = False
    try:
        written = dict(write_files(staging))
        names = sorted(p.name for p in staging.iterdir() if p.is_file())
        data = dict(manifest)
        data[MANIFEST_KEY] = {n: file_record(staging / n) for n in names}
        with timeline.span("write: plan.json text"):
            if manifest_text is None or MANIFEST_KEY in manifest:
                text = dumps_indented(data, indent=1)                         # json.dumps(data, indent=1)
            else:
                text = append_key(manifest_text, MANIFEST_KEY, data[MANIFEST_KEY], indent=1)
        atomic_write(staging / "plan.json", text)
        written["plan.json"] = staging / "plan.json"
        _fsync_tree(staging)
        if target.is_dir():
            os.chmod(staging, target.stat().st_mode & 0o7777)
            _carry_foreign(target, staging)
            _fsync_dir(staging)
            swapped = _exchange(staging, target)
            if not swapped:
                _replace_in_place(staging, target)
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(staging, 0o777 & ~umask)
            try:
                os.rename(staging, target)
                swapped = True
            except OSError:
                if not target.is_dir():
                    raise
                swapped = _exchange(staging, target)       # created meanwhile
                if not swapped:
                    _replace_in_place(staging, target)
        _fsync_dir(target.parent)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)   # the old set after a swap, else the new
    return {k: target / Path(p).name for k, p in written.items()}


def _replace_in_place(staging: Path, target: Path) -> None:
    """Fallback without a folder exchange: old plan.json out first, new plan.json in last."""
    old = target / "plan.json"
    if old.exists():
        os.unlink(old)
        _fsync_dir(target)
    for e in target.iterdir():
        if _is_plan_file(e.name) and e.is_file():
            os.unlink(e)
    for e in sorted(staging.iterdir(), key=lambda e: e.name == "plan.json"):
        if _is_plan_file(e.name):
            os.replace(e, target / e.name)
    _fsync_dir(target)


def verify_output_set(out_dir, *, complete: bool = True, unlisted_ok=()) -> dict:
    """Check a plan folder's files against the sizes and hashes its ``plan.json`` records.

    Parameters
    ----------
    out_dir : str or Path
    complete : bool
        Every file ``plan.json`` lists must be present (else only the present ones
        are checked: ``orient-opt report`` draws from what is left).
    unlisted_ok : iterable of str
        Plan-file names that may be present without being listed (``report.html``,
        which ``orient-opt report`` writes from ``plan.json`` alone).

    Returns
    -------
    dict
        The parsed ``plan.json``.

    Raises
    ------
    MissingFileError
        No ``plan.json`` in the folder.
    InconsistentOutputError
        ``plan.json`` is not a plan's or records no hashes; a file it lists differs
        (another run wrote it, or it was edited) or, with ``complete``, is missing; or
        a plan file it does not list is present (a program beside an infeasible plan).
    """
    d = Path(out_dir)
    pj = d / "plan.json"
    if not d.is_dir():
        raise MissingFileError(f"plan folder {str(d)!r} does not exist or is not a folder")
    if not pj.is_file():
        raise MissingFileError(f"{str(d)!r} holds no plan.json: not a plan folder (or its plan "
                               "was interrupted while being written); plan again")
    try:
        data = json.loads(pj.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InconsistentOutputError(f"{pj}: not a plan's JSON ({exc})") from None
    files = data.get(MANIFEST_KEY) if isinstance(data, dict) else None
    if not isinstance(files, dict):
        raise InconsistentOutputError(f"{pj} records no file hashes ('{MANIFEST_KEY}'): written by "
                                      "an older orient-opt or by hand; plan again")
    again = "the folder does not hold one complete plan: plan again"
    for name, rec in sorted(files.items()):
        f = d / name
        if Path(name).name != name or not isinstance(rec, dict):
            raise InconsistentOutputError(f"{pj}: bad file entry {name!r}")
        if not f.is_file():
            if not complete:
                continue
            raise InconsistentOutputError(f"{str(d)!r}: {name} is missing although plan.json lists it; "
                                          f"{again}")
        if file_record(f) != {"bytes": rec.get("bytes"), "sha256": rec.get("sha256")}:
            raise InconsistentOutputError(f"{str(d)!r}: {name} does not match plan.json (another run "
                                          f"or an edit changed it); {again}")
    ok = set(files) | set(unlisted_ok) | {"plan.json"}
    extra = sorted(e.name for e in d.iterdir() if _is_plan_file(e.name) and e.name not in ok)
    if extra:
        raise InconsistentOutputError(f"{str(d)!r}: {', '.join(extra)} not listed in plan.json (left "
                                      f"by another run); {again}")
    return data


def verify_plan_member(path) -> None:
    """Refuse a file of a plan folder (``orient-opt replan out/program.ngc``) whose folder
    does not hold one complete plan, as ``orient-opt report`` refuses the folder.

    A file that is not a plan output (:data:`PLAN_FILES`, ``program.<ext>``), or that
    has no ``plan.json`` beside it, is not checked.

    Raises
    ------
    InconsistentOutputError
        The folder's files disagree with its ``plan.json`` (:func:`verify_output_set`),
        or ``plan.json`` does not list this file (a program left beside an infeasible plan).
    """
    p = Path(path)
    if not _is_plan_file(p.name) or p.name == "plan.json" or not (p.parent / "plan.json").is_file():
        return
    data = verify_output_set(p.parent, complete=False, unlisted_ok=("report.html",))
    if p.name not in data[MANIFEST_KEY]:
        raise InconsistentOutputError(f"{str(p)!r} is not listed in the plan.json beside it (left by "
                                      "another run); plan again")
