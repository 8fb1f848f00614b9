"""Writing files so that a reader never sees half of them: atomic files, staged result sets,
and Ctrl-C and SIGTERM held back while a set is published; and the UTC timestamp of files.

Every module that writes a result (the artefact, tables, figures, sweep caches) goes through
:func:`atomic_path` or :func:`staged_output` (a directory written by another library, as a
rosbag2, through :func:`staged_directory`); nothing else in slipbench opens a file for writing.
Every JSON text slipbench writes or prints comes from :func:`json_text` (a non-finite number is
``null``), except the hashed payloads whose bytes are part of stored hashes (the config hash, the
artefact's attribute hash and its ``solver_options`` attribute).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from slipbench.errors import OutputError

__all__ = [
    "atomic_path",
    "check_output_file",
    "check_place",
    "csv_cell",
    "deferred_sigint",
    "explain_os_error",
    "json_text",
    "remove_stale_stages",
    "rename_noreplace",
    "require_file",
    "staged_directory",
    "staged_output",
    "stdout_to_stderr",
    "utc_timestamp",
    "write_text",
]

#: The format of every ``created_utc`` slipbench writes (ISO 8601, seconds, ``Z``).
TIMESTAMP_FORMAT = "%Y-%m-%dT%H:%M:%SZ"


#: The longest user text an error line quotes.
QUOTE_LIMIT = 200


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)``, cut to at most ``limit`` characters (error lines quote user text)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def utc_timestamp() -> str:
    """Now in UTC as :data:`TIMESTAMP_FORMAT`, e.g. ``2026-01-31T12:00:00Z``."""
    return datetime.now(timezone.utc).strftime(TIMESTAMP_FORMAT)


def _finite_or_none(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, +-inf, numpy floats included) replaced by
    None, at any depth of dicts, lists and tuples (tuples become lists, as JSON has them)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_or_none(v) for v in obj]
    return obj


def json_text(obj: Any, **options: Any) -> str:
    """``obj`` as JSON text, the one way slipbench writes JSON: a non-finite number is
    ``null`` (never ``NaN``/``Infinity``, which are not JSON), at any depth.

    ``options`` are those of :func:`json.dumps` (``indent``, ``sort_keys``, ``separators``,
    ``default``); ``allow_nan`` is always False, so a value that escapes the mapping (say a
    non-finite number produced by ``default``) raises ``ValueError`` rather than writing invalid
    JSON.

    Examples
    --------
    >>> json_text({"a": float("inf"), "b": [float("nan"), 1.0]})
    '{"a": null, "b": [null, 1.0]}'
    """
    return json.dumps(_finite_or_none(obj), allow_nan=False, **options)


def csv_cell(v: Any, number: Callable[[float], str] = repr) -> str:
    """One CSV cell, the one way slipbench's tables write one: None is empty, a bool is
    ``true``/``false``, a float is ``number(v)`` (default :func:`repr`, the shortest round-trip
    form, so equal floats give equal bytes), a list, tuple or dict is :func:`json_text`, anything
    else ``str(v)``.

    Examples
    --------
    >>> [csv_cell(v) for v in (None, True, 0.1, [1, 2], "x")]
    ['', 'true', '0.1', '[1, 2]', 'x']
    """
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return number(v)
    if isinstance(v, list | tuple | dict):
        return json_text(v)
    return str(v)


def require_file(path: Path, error: type[Exception], *, missing: str, kind: str) -> Path:
    """``path`` if it is an existing regular file; else ``error`` naming it (``missing`` when it
    does not exist, "is a directory, expected <kind>" when it is one, "not a regular file" for a
    device, a FIFO or a socket, which could block or never end)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        msg = f"{path}: {missing}"
        raise error(msg) from None
    except OSError as exc:
        msg = f"{path}: cannot read: {exc.strerror or exc}"
        raise error(msg) from None
    if stat.S_ISDIR(mode):
        msg = f"{path}: is a directory, expected {kind}"
        raise error(msg)
    if not stat.S_ISREG(mode):
        msg = f"{path}: not a regular file (a device, FIFO or socket), expected {kind}"
        raise error(msg)
    return path


def explain_os_error(target: Path, exc: OSError, *, directory: bool = False) -> str:
    """``cannot write <target>: <reason>``, naming an ancestor that is a file, if any; with
    ``directory`` (``target`` is a directory to write into) also ``target`` itself."""
    target = Path(target)
    if directory and (target.is_file() or (target.exists() and not target.is_dir())):
        return f"cannot write into {target}: {target} is a file, not a directory"
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                return f"cannot write {target}: {parent} is a file, not a directory"
            break
    return f"cannot write {target}: {exc.strerror or exc}"


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def check_output_file(target: Path) -> Path:
    """Refuse, before any work is done, an output file that cannot be written as one: a path
    that exists and is not a regular file (a device, a FIFO, a directory -- whatever
    ``--force`` says: replacing it would destroy it), or one whose nearest existing ancestor
    is a file or a directory this process cannot write into.

    Raises
    ------
    OutputError
        Naming the path and what it is.
    """
    target = Path(target)
    try:
        st = target.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(explain_os_error(target, exc)) from exc
    if st is not None and not stat.S_ISREG(st.st_mode):
        msg = f"cannot write {target}: it exists and is {_kind(st.st_mode)}, not a regular file "
        msg += "(name another path)"
        raise OutputError(msg)
    return check_place(target)


def check_place(target: Path) -> Path:
    """Refuse ``target`` (a file or directory to create) when its nearest existing ancestor is
    a file, or a directory this process cannot write into.

    Raises
    ------
    OutputError
        Naming the path and the ancestor.
    """
    target = Path(target)
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                msg = f"cannot write {target}: {parent} is a file, not a directory"
                raise OutputError(msg)
            if not os.access(parent, os.W_OK | os.X_OK):
                msg = f"cannot write {target}: {parent} is not writable"
                raise OutputError(msg)
            break
    return target


@contextlib.contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success it replaces ``target`` atomically.

    On any exception (KeyboardInterrupt included) the temporary file is removed and ``target``
    is left as it was.

    Raises
    ------
    OutputError
        When the directory cannot be created or written.
    """
    target = check_output_file(Path(target))
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OutputError(explain_os_error(target, exc)) from exc
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file normal permissions
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputError(explain_os_error(target, exc)) from exc
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text(path: Path, text: str | Iterable[str]) -> Path:
    """Write ``text`` atomically (temp file + replace); an iterable of strings is written
    piece by piece (a large table is never one string in memory)."""
    with atomic_path(Path(path)) as tmp:
        if isinstance(text, str):
            tmp.write_text(text, encoding="utf-8")
        else:
            with tmp.open("w", encoding="utf-8") as f:  # as Path.write_text opens it
                for piece in text:
                    f.write(piece)
    return Path(path)


#: The signals held back while a result set is published, and turned into KeyboardInterrupt
#: by the CLI: Ctrl-C (SIGINT) and SIGTERM (``kill``), so both leave nothing half-written.
HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: The file in a published output directory that lists what the run wrote (one name a line).
MANIFEST = ".slipbench-output"
_STAGE_PREFIX = ".stage-"


@contextlib.contextmanager
def deferred_sigint() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) and SIGTERM until the block is done, then raise KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {
        s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in HELD_SIGNALS
    }
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if caught:
        raise KeyboardInterrupt


def _flush_all() -> None:
    """Flush Python's stdout and stderr and C's stdio buffers (SCS prints with printf)."""
    import sys

    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            stream.flush()
    with contextlib.suppress(OSError, AttributeError, TypeError):
        import ctypes

        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def stdout_to_stderr(active: bool = True) -> Iterator[None]:
    """While the block runs (when ``active``), file descriptor 1 is a copy of 2: what a
    solver prints on stdout -- Clarabel from Rust, SCS from C, CVXOPT and cvxpy from Python
    with ``verbose`` -- goes to stderr, so that with ``--json`` stdout carries only the JSON
    object.  Stdout is restored after (buffers flushed first, so nothing printed inside
    reaches it later).  A closed stdout or stderr leaves everything as it is."""
    if not active:
        yield
        return
    _flush_all()
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    try:
        os.dup2(2, 1)
    except OSError:
        os.close(saved)
        yield
        return
    try:
        yield
    finally:
        _flush_all()
        os.dup2(saved, 1)
        os.close(saved)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_stages(out: Path) -> list[Path]:
    """Remove the ``.stage-<pid>-*`` directories in ``out`` that this user owns and whose
    process no longer exists (left by a run killed with SIGKILL or a power cut); returns them."""
    removed = []
    with contextlib.suppress(OSError):
        for d in Path(out).iterdir():
            parts = d.name[len(_STAGE_PREFIX) :].split("-", 1)
            if not d.name.startswith(_STAGE_PREFIX) or not parts[0].isdigit():
                continue
            with contextlib.suppress(OSError):
                st = d.lstat()
                if d.is_dir() and st.st_uid == os.getuid() and not _pid_alive(int(parts[0])):
                    shutil.rmtree(d)
                    removed.append(d)
    return removed


def _manifest(out: Path) -> list[str]:
    """The names the previous run published in ``out`` (empty when there is no manifest)."""
    try:
        text = (out / MANIFEST).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return []
    return [n for n in text.splitlines() if n and "/" not in n and n not in (".", "..")]


def _publish(stage: Path, out: Path) -> None:
    """Move every file of ``stage`` into ``out`` and remove what the previous run wrote there
    and this one does not; all or nothing: on a failure every moved file is put back.

    Raises
    ------
    OutputError
        Naming the file that could not be replaced (``out`` is then as it was).
    """
    names = sorted(f.name for f in stage.iterdir())
    old = [n for n in _manifest(out) if n not in names and not (out / n).is_dir()]
    for name in names:
        target = out / name
        if target.is_dir() and not target.is_symlink():
            msg = f"cannot replace {target}: it is a directory (nothing in {out} was changed)"
            raise OutputError(msg)
    backup = stage / (_STAGE_PREFIX + "old")
    backup.mkdir()
    saved: list[str] = []  # moved from out into backup
    placed: list[str] = []  # moved from stage into out
    current = out
    try:
        for name in sorted({*names, *old}):
            current = out / name
            if current.exists() or current.is_symlink():
                os.replace(current, backup / name)
                saved.append(name)
        for name in names:
            current = out / name
            os.replace(stage / name, current)
            placed.append(name)
    except OSError as exc:
        for name in placed:
            with contextlib.suppress(OSError):
                os.replace(out / name, stage / name)
        for name in saved:
            with contextlib.suppress(OSError):
                os.replace(backup / name, out / name)
        msg = f"cannot replace {current}: {exc.strerror or exc} (nothing in {out} was changed)"
        raise OutputError(msg) from exc


def _new_stage(place: Path, named: Path, *, directory: bool = False) -> tuple[Path, list[Path]]:
    """Create ``place`` (and its missing parents) and a fresh stage ``.stage-<pid>-*`` in it,
    after removing the stale stages of dead processes; returns the stage and the directories
    this created (deepest first).  An error names ``named``."""
    created = [d for d in (place, *place.parents) if not d.exists()]  # deepest first
    try:
        place.mkdir(parents=True, exist_ok=True)
        remove_stale_stages(place)
        stage = Path(tempfile.mkdtemp(prefix=f"{_STAGE_PREFIX}{os.getpid()}-", dir=place))
    except OSError as exc:
        raise OutputError(explain_os_error(named, exc, directory=directory)) from exc
    return stage, created


def _drop_stage(stage: Path, created: list[Path]) -> None:
    """Remove ``stage`` and then the (empty) directories in ``created``, deepest first."""
    shutil.rmtree(stage, ignore_errors=True)
    for d in created:
        with contextlib.suppress(OSError):
            d.rmdir()


@contextlib.contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Write a result set into a staging directory inside ``out``, then publish it whole.

    The staging directory (``.stage-<pid>-*``) is created at once, so an unwritable ``out``
    fails before any work; stale stages of dead processes are removed first.  On success the
    staged files replace their namesakes in ``out`` and the files the previous run listed in
    its manifest (:data:`MANIFEST`) but this one does not write are removed, all or nothing
    (every file is put back when one cannot be replaced), with Ctrl-C and SIGTERM held back;
    other files in ``out`` (another command's subdirectory, the user's own) are left alone.
    On any error or interrupt the stage is removed and ``out`` is left as it was
    (directories this call created are removed again).

    Raises
    ------
    OutputError
        When ``out`` cannot be created or written, or a file in it cannot be replaced (named).
    """
    out = Path(out)
    stage, created = _new_stage(out, out, directory=True)
    published = False
    try:
        yield stage
        with deferred_sigint():
            names = sorted(f.name for f in stage.iterdir() if f.name != MANIFEST)
            try:
                (stage / MANIFEST).write_text("".join(n + "\n" for n in names), encoding="utf-8")
            except OSError as exc:
                raise OutputError(explain_os_error(out, exc)) from exc
            _publish(stage, out)
            published = True
    finally:
        _drop_stage(stage, [] if published else created)


def _renameat2():
    """libc's ``renameat2`` (Linux, glibc >= 2.28), or None."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):  # pragma: no cover - not Linux/glibc
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_AT_FDCWD, _RENAME_NOREPLACE = -100, 1


def rename_noreplace(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst`` unless ``dst`` exists, in one atomic step: no other process can
    have ``dst`` replaced by it, however the two interleave.

    ``renameat2(RENAME_NOREPLACE)`` where the system and the file system have it; elsewhere a
    claim: ``mkdir(dst)`` (which fails for every publisher but one), then the rename of the
    directory ``src`` over that empty claim.

    Raises
    ------
    FileExistsError
        When ``dst`` exists (or appeared meanwhile).
    OSError
        When the rename fails otherwise.
    """
    import ctypes
    import errno

    fn = _renameat2()
    if fn is not None:
        if fn(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
            return
        code = ctypes.get_errno()
        if code not in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
            raise OSError(code, os.strerror(code), str(dst))
    os.mkdir(dst)  # the claim: FileExistsError when another run holds it
    try:
        os.rename(src, dst)  # replaces the empty claim only
    except OSError:
        with contextlib.suppress(OSError):
            os.rmdir(dst)
        raise


@contextlib.contextmanager
def staged_directory(target: Path, *, replace: bool = False) -> Iterator[Path]:
    """Yield a path ``<stage>/<target.name>`` for a writer that creates a whole directory (a
    rosbag2, written by :mod:`rosbags`), then move it to ``target`` in one rename.

    The stage (``.stage-<pid>-*`` beside ``target``, removed by a later call if its process
    died) is created at once, so an unwritable place fails before any work.  The yielded path
    does not exist: the writer creates it (a directory of the same name as ``target``, so the
    files a writer names after its directory keep their names).  On success it is renamed to
    ``target``; an existing ``target`` is refused, unless ``replace``, when it is swapped out
    and removed after the new one is in place (Ctrl-C and SIGTERM held back meanwhile); without
    ``replace`` the rename never replaces (:func:`rename_noreplace`), so a ``target`` another run
    published meanwhile is refused and kept.  On any error or interrupt the stage is removed,
    ``target`` is left as it was, and directories this call created are removed again.

    Raises
    ------
    OutputError
        When ``target`` exists (without ``replace``), is a file, or its place cannot be written.
    """
    target = Path(target)
    if (target.exists() or target.is_symlink()) and not replace:
        msg = f"{target}: exists already (give --force to replace it)"
        raise OutputError(msg)
    if target.is_symlink() or (target.exists() and not target.is_dir()):
        msg = f"cannot replace {target}: it is not a directory"
        raise OutputError(msg)
    stage, created = _new_stage(target.parent, target)
    published = False
    try:
        yield stage / target.name
        with deferred_sigint():
            old = stage / (_STAGE_PREFIX + "old")
            try:
                if not replace:
                    rename_noreplace(stage / target.name, target)
                else:
                    if target.exists():
                        os.replace(target, old)
                    try:
                        os.replace(stage / target.name, target)
                    except OSError:
                        if old.exists():
                            os.replace(old, target)
                        raise
            except FileExistsError:
                msg = (
                    f"{target}: appeared while this run wrote it (another run?); it was left as "
                    "it is (give --force to replace it)"
                )
                raise OutputError(msg) from None
            except OSError as exc:
                msg = f"cannot replace {target}: {exc.strerror or exc} (it was left as it was)"
                raise OutputError(msg) from exc
            published = True
    finally:
        _drop_stage(stage, [] if published else created)
