"""Writing files so that a reader never sees half of them: atomic files, staged result sets,
and Ctrl-C held back while a set is published; and the UTC timestamp written files carry.

Every module that writes a result (the artefact, tables, figures, sweep caches) goes through
:func:`atomic_path` or :func:`staged_output`; nothing else in slipbench opens a file for writing.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path

from slipbench.errors import OutputError

__all__ = [
    "atomic_path",
    "deferred_sigint",
    "explain_os_error",
    "require_file",
    "staged_output",
    "utc_timestamp",
    "write_text",
]

#: The format of every ``created_utc`` slipbench writes (ISO 8601, seconds, ``Z``).
TIMESTAMP_FORMAT = "%Y-%m-%dT%H:%M:%SZ"


def utc_timestamp() -> str:
    """Now in UTC as :data:`TIMESTAMP_FORMAT`, e.g. ``2026-01-31T12:00:00Z``."""
    return datetime.now(timezone.utc).strftime(TIMESTAMP_FORMAT)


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


def explain_os_error(target: Path, exc: OSError) -> str:
    """``cannot write <target>: <reason>``, naming an ancestor that is a file, if any."""
    for parent in Path(target).parents:
        if parent.exists():
            if not parent.is_dir():
                return f"cannot write {target}: {parent} is a file, not a directory"
            break
    return f"cannot write {target}: {exc.strerror or exc}"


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
    target = Path(target)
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


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` atomically (temp file + replace)."""
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


@contextlib.contextmanager
def deferred_sigint() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) until the block is done, then raise KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Write a result set into a staging directory inside ``out``, then publish it whole.

    The staging directory is created at once, so an unwritable ``out`` fails before any work.
    On success every staged file replaces its namesake in ``out`` (``os.replace``, with Ctrl-C
    held back so the set is never half-published); on any error or interrupt the stage is
    removed and ``out`` is left as it was (directories this call created are removed again).

    Raises
    ------
    OutputError
        When ``out`` cannot be created or written.
    """
    out = Path(out)
    created = [d for d in (out, *out.parents) if not d.exists()]  # deepest first
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".stage-", dir=out))
    except OSError as exc:
        raise OutputError(explain_os_error(out, exc)) from exc
    published = False
    try:
        yield stage
        with deferred_sigint():
            try:
                for f in sorted(stage.iterdir()):
                    os.replace(f, out / f.name)
            except OSError as exc:
                raise OutputError(explain_os_error(out, exc)) from exc
            published = True
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if not published:
            for d in created:
                with contextlib.suppress(OSError):
                    d.rmdir()
