"""Which engine runs a simulation: :func:`resolve`, the one place it is decided.

``simulate(..., engine=...)`` asks for ``"compiled"`` or ``"numpy"`` (None: the config's
``simulation.engine``); :func:`resolve` answers ``"numpy"`` when that is asked or when the
kernel cannot run the controller (its ``kernel_law()`` is missing or None), and otherwise
what the first-run policy
(:func:`choose`) says for the size of the whole job (runs x steps x controllers, passed by the
caller).  ``Traces.engine`` and ``metrics.json``'s ``engine`` say which engine ran.

**The first-run policy.**  Compiling :mod:`~slipbench.closedloop.engine.kernel` takes ~10 s
per kernel law and plant on a loaded 2-core machine (numba's front end and LLVM;
docs/guide/performance.md), once per machine and source version; the paper's compare runs
four kernel laws, ~40 s: more than a whole small command takes on the numpy reference
loop, which gives the same numbers (within 1e-12 relative, identical counts; tests hold the
two engines together).  So a first command does not wait for the compile when its job is
small: it runs the numpy loop, and the kernel is compiled into the cache by a detached
background process for the next command.

The environment variable ``SLIPBENCH_KERNEL`` chooses (read at every decision):

``auto`` (the default)
    The kernel when it is compiled (in this process or in numba's disk cache, checked
    without compiling: :func:`~slipbench.closedloop.engine.kernel.is_cached`).  When it is
    not: a job of fewer than :data:`SMALL_JOB` robot-steps (runs x steps x controllers) runs
    the numpy reference loop and, when the command is done (so that it has the cores
    meanwhile), one detached process at the lowest priority compiles the kernel into the
    cache (its output goes to :data:`LOG_NAME` in the cache directory; a lock there keeps to
    one compile at a time); a larger job compiles in the foreground (after waiting for a
    background compile that is running, which then makes it a cache load).  Only a command of
    the command line starts a background process (:func:`commands`, around each command); a
    program that imports the library gets the numpy loop and a note saying how to compile.
``compile``
    Always the kernel, compiled in the foreground when needed (the behaviour before the
    policy; the test suite and ``slipbench bench``'s in-process timings).
``numpy``
    Never the kernel: the numpy reference loop everywhere, nothing compiled.

Whether the kernel is cached is decided once per process (the first time it is asked), so
every simulation of one command runs on the same engine even if a background compile
finishes meanwhile.  What was decided is said once, through :func:`set_listener`'s function
(the command line prints it on stderr; by default it goes to the ``slipbench`` logger).

A kernel cache that cannot be used never stops a command (one ``warning:`` line each):

* **cannot be read** (a truncated or garbage index or data file; numba's load raised,
  :class:`~slipbench.errors.KernelCacheError`): this process runs the numpy reference loop
  for the rest of its simulations, whatever the policy; the line names the damaged directory
  (delete it and the kernel is compiled into it again).  Nothing is deleted or started.
* **cannot be written** (:func:`~slipbench.closedloop.engine.compiler.problem`, found when it
  is first asked; or the lock cannot be created): the kernel's functions have no
  disk cache in this process (numba would otherwise cache them beside the sources), so no
  background compile is started; a small job runs the numpy loop (as every run will until the
  directory can be written) and a large one, or ``compile``, compiles the kernel for this
  process only.
* **a save fails** after a compile (a full disk): the kernel runs from memory
  (:func:`not_saved`), and a later run compiles it again.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

__all__ = [
    "ENGINES",
    "ENV",
    "LOCK_NAME",
    "LOG_NAME",
    "MODES",
    "SMALL_JOB",
    "cache_dir",
    "cache_unreadable",
    "choose",
    "commands",
    "compile_in_background",
    "forced",
    "mode",
    "not_saved",
    "resolve",
    "set_listener",
    "start_wanted",
    "wait_for_background",
]

#: The engines a simulation may ask for.
ENGINES = ("compiled", "numpy")

#: The environment variable that chooses the policy, and its values.
ENV = "SLIPBENCH_KERNEL"
MODES = ("auto", "compile", "numpy")
#: Robot-steps (runs x steps x controllers) below which a job runs the numpy loop while the
#: kernel is not compiled.  Measured on a loaded 2-core machine (load ~3): the numpy loop did
#: 1000 runs x 600 steps x 7 controllers (4.2e6) in ~46 s, the kernel's compile took 77-130 s
#: (issue 23); since issue 34 it is ~10 s per kernel law and plant (~40 s for those 7
#: controllers' four laws), not re-tuned here.
SMALL_JOB = 10_000_000
#: Files in the numba cache directory: the background compile's output, and its lock.
LOG_NAME = "slipbench-kernel-compile.log"
LOCK_NAME = "slipbench-kernel-compile.lock"

_log = logging.getLogger("slipbench")
_listener: Callable[[str], None] | None = None
_cached: bool | None = None  # the kernel is compiled or cached (decided once per process)
_commands = False  # inside commands(): a background compile may be started
_wanted = False  # a small job asked for a background compile (started by start_wanted)
_said: set[str] = set()
_started: tuple[Path | None, str | None] | None = None  # (log, why not) once asked for
_unreadable: Exception | None = None  # the kernel cache could not be read: numpy from then on


def mode() -> str:
    """The policy of ``SLIPBENCH_KERNEL`` (``auto`` when unset or empty)."""
    value = os.environ.get(ENV, "").strip().lower() or "auto"
    if value not in MODES:
        from slipbench.errors import UsageError

        msg = f"{ENV}={value!r}: use one of {', '.join(MODES)}"
        raise UsageError(msg)
    return value


def set_listener(fn: Callable[[str], None] | None) -> None:
    """Hand what the policy decided (one line each) to ``fn`` (None: the ``slipbench``
    logger)."""
    global _listener
    _listener = fn


def _say(text: str) -> None:
    if text in _said:
        return
    _said.add(text)
    if _listener is None:
        _log.info(text)
    else:
        _listener(text)


def resolve(engine: str | None, default: str, law, robot_steps: int) -> str:
    """The engine that runs one simulation, ``"compiled"`` or ``"numpy"`` (see the module's
    text): decided here and nowhere else.

    Parameters
    ----------
    engine : {"compiled", "numpy"} or None
        What the caller asks for; None: ``default``.
    default : {"compiled", "numpy"}
        The config's ``simulation.engine`` (``Scenario.engine``).
    law : KernelLaw or None
        The controller's :class:`~slipbench.closedloop.engine.laws.KernelLaw`; None when the
        kernel cannot run it.
    robot_steps : int
        The size of the job the simulation belongs to (runs x steps x controllers), what
        :func:`choose` decides by.  A slip estimator (``simulation.estimator: ekf |
        interval``) does not matter here: the kernel runs the sensors and both estimators
        (:mod:`~slipbench.closedloop.engine.estimating`).

    Raises
    ------
    UsageError
        For an engine that is neither.
    """
    want = default if engine is None else engine
    if want not in ENGINES:
        from slipbench.errors import UsageError

        msg = f"engine: expected one of {', '.join(ENGINES)}; found {want!r}"
        raise UsageError(msg)
    if want == "numpy" or law is None:
        return "numpy"
    return choose(robot_steps)


@contextmanager
def commands(listener: Callable[[str], None] | None) -> Iterator[None]:
    """The policy as a command of the command line runs it: its notes to ``listener``, and
    a kernel compile a small job asked for started in a detached background process when the
    block is done (:func:`start_wanted`); outside such a block nothing is started (a process
    of its own is the command line's to start, not the library's)."""
    global _commands
    before = _listener, _commands
    set_listener(listener)
    _commands = True
    try:
        yield
    finally:
        _commands = before[1]
        try:
            start_wanted()
        finally:
            set_listener(before[0])


@contextmanager
def forced(policy: str) -> Iterator[None]:
    """Set :data:`ENV` to ``policy`` for the block (and the processes started in it)."""
    if policy not in MODES:
        msg = f"policy must be one of {', '.join(MODES)}, found {policy!r}"
        raise ValueError(msg)
    before = os.environ.get(ENV)
    os.environ[ENV] = policy
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = before


def cache_dir() -> Path:
    """numba's cache directory: ``NUMBA_CACHE_DIR``, or when it is unset or blank the default
    of :func:`~slipbench.closedloop.engine.compiler.cache_root` (never the current directory)."""
    from slipbench.closedloop.engine.compiler import cache_root

    return Path(cache_root())


def _kernel_cached() -> bool:
    global _cached
    if _cached is None:
        from slipbench.closedloop.engine import kernel

        _cached = kernel.is_cached()
    return _cached


def _cannot_write(root, why: str) -> str:
    """The start of the note that the kernel cache directory ``root`` cannot be written."""
    return f"warning: the kernel cache directory {root} cannot be written ({why})"


def _unwritable() -> str | None:
    """The note's start when this process caches nothing (the directory cannot be written)."""
    from slipbench.closedloop.engine import compiler

    problem = compiler.problem()
    if problem is None:
        return None
    return _cannot_write(compiler.CACHE_ROOT, problem)


def cache_unreadable(exc: Exception) -> str:
    """Say that the kernel cache cannot be read (``exc``, a
    :class:`~slipbench.errors.KernelCacheError` naming it) and run the numpy loop for the rest
    of this process; returns ``"numpy"``."""
    global _unreadable
    _unreadable = exc
    _say(
        f"warning: {exc}: ran the numpy reference engine instead (same numbers to 1e-12); "
        "delete that directory and the kernel is compiled into it again"
    )
    return "numpy"


def not_saved(path: str, exc: BaseException) -> None:
    """Say that the kernel just compiled could not be saved in its cache ``path`` (``exc``):
    it runs from memory in this process (what
    :class:`~slipbench.closedloop.engine.compiler.KernelCache` does with a failed save)."""
    from slipbench.closedloop.engine.compiler import why

    _say(
        f"warning: the compiled kernel cannot be saved in {path} ({why(exc)}): it runs in this "
        "process only and a later run compiles it again (free space there, or set "
        "NUMBA_CACHE_DIR to another directory)"
    )


def _hear_save_failures() -> None:
    """Let the kernel's cache guard say a failed save through this policy's notes
    (:data:`~slipbench.closedloop.engine.compiler.save_failed`; set here, when a kernel is about
    to be used, so that compiler imports nothing of this module)."""
    from slipbench.closedloop.engine import compiler

    compiler.save_failed = not_saved


def choose(robot_steps: int) -> str:
    """``"compiled"`` or ``"numpy"`` for a simulation the kernel can run, of a job of
    ``robot_steps`` (runs x steps x controllers); asks for the background compile (inside
    :func:`commands`) or says the foreground one, as :data:`ENV`'s policy says.  A kernel cache
    that cannot be read or written is said here (see the module's text).
    """
    global _cached, _started
    from slipbench.errors import KernelCacheError

    policy = mode()
    if policy != "numpy":
        _hear_save_failures()
    if policy == "numpy" or _unreadable is not None:
        return "numpy"
    try:
        if policy == "compile" or _kernel_cached():
            if policy == "compile" and _unwritable() and not _kernel_cached():
                _say(f"{_unwritable()}: the kernel is compiled for this process only")
            return "compiled"
    except KernelCacheError as exc:  # the index is there but cannot be read
        return cache_unreadable(exc)
    if int(robot_steps) < SMALL_JOB:
        if _started is None:  # once per process, started when the command is done
            log, problem = None, _unwritable()
            if problem is None and _commands:
                try:
                    log = _schedule_background()
                except OSError as exc:
                    from slipbench.closedloop.engine.compiler import why

                    problem = _cannot_write(cache_dir(), why(exc))
            _started = (log, problem)
        log, problem = _started
        if problem is not None:
            _say(
                f"{problem}: ran the numpy reference engine (same numbers to 1e-12), as every "
                "run will until it can (or set NUMBA_CACHE_DIR to a writable directory)"
            )
            return "numpy"
        if not _commands and log is None:
            where = (
                f"a job of {SMALL_JOB:,} robot-steps or more, {ENV}=compile, or a slipbench "
                "command compiles it"
            )
        elif log is not None:
            where = f"compiling the kernel in the background for the next run (log: {log})"
        else:
            where = "the kernel is being compiled in the background for the next run"
        _say(
            "kernel not compiled yet: ran the numpy reference engine (same numbers to 1e-12); "
            + where
        )
        return "numpy"
    if _unwritable():
        _say(f"{_unwritable()}: compiling the simulation kernel for this process only ...")
        _cached = True
        return "compiled"
    if wait_for_background(timeout=None, say=True):
        _cached = None  # the background compile may have filled the cache: look again
        try:
            if _kernel_cached():
                return "compiled"
        except KernelCacheError as exc:
            return cache_unreadable(exc)
    _say("compiling the simulation kernel (once, ~10 s per controller kind) ...")
    _cached = True  # compiled here now, for the rest of this process
    return "compiled"


def _lock_fd(root: Path | None = None, *, strict: bool = False) -> int | None:
    """An open descriptor of the lock file in ``root`` (default :func:`cache_dir`), locked
    (flock, exclusive), or None when another process holds the lock or (unless ``strict``:
    then the OSError is raised) the directory cannot be written."""
    import fcntl

    try:
        root = cache_dir() if root is None else Path(root)
        root.mkdir(parents=True, exist_ok=True)
        fd = os.open(root / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        if strict:
            raise
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _spawn(fd: int, log: Path) -> None:
    """Start the detached compile (``python -m slipbench.closedloop.engine.policy``), which
    inherits the locked descriptor ``fd``: the lock is held until that process exits; the lock
    file holds its process id."""
    import slipbench

    root = str(Path(slipbench.__file__).resolve().parents[1])
    paths = [root, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths), ENV: "compile"}
    with open(log, "wb") as out:
        child = subprocess.Popen(
            [sys.executable, "-m", "slipbench.closedloop.engine.policy"],
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
            pass_fds=(fd,),
            close_fds=True,
        )
    os.ftruncate(fd, 0)  # the lock file names its holder
    os.pwrite(fd, f"{child.pid}\n".encode(), 0)


def _schedule_background() -> Path | None:
    """Ask for :func:`compile_in_background` when the command is done (:func:`start_wanted`,
    so the compile does not take the cores from the command that needs it now); returns its
    log, or None when a background compile is running already.  Raises OSError when the lock
    cannot be created in the cache directory (it cannot be written)."""
    global _wanted
    fd = _lock_fd(strict=True)
    if fd is None:
        return None
    os.close(fd)
    _wanted = True
    return cache_dir() / LOG_NAME


def start_wanted() -> Path | None:
    """Start the background compile a small job asked for, if one did (once); returns its
    log file, or None when none was started (what :func:`commands` does when its block is
    done)."""
    global _wanted
    if not _wanted:
        return None
    _wanted = False
    return compile_in_background()


def compile_in_background() -> Path | None:
    """Start one detached process that compiles the kernel into numba's cache, unless one is
    running (the lock is held); returns its log file, or None when none was started."""
    fd = _lock_fd()
    if fd is None:
        return None
    log = cache_dir() / LOG_NAME
    try:
        _spawn(fd, log)
    except OSError:
        return None
    finally:
        os.close(fd)  # the child holds the lock now (it has the same open file)
    return log


def wait_for_background(
    timeout: float | None = None, *, root: Path | None = None, say: bool = False
) -> bool:
    """Wait until no background compile holds the lock in ``root`` (default
    :func:`cache_dir`), ``timeout`` seconds at most (None: no limit); returns whether one was
    running.  With ``say``, a line says the wait."""

    where = cache_dir() if root is None else Path(root)
    if not (where / LOCK_NAME).exists():  # never started here (and nothing is created)
        return False

    def free() -> bool:
        fd = _lock_fd(where)
        if fd is not None:
            os.close(fd)
        return fd is not None

    if free():
        return False
    if say:
        log = where / LOG_NAME
        _say(f"waiting for the kernel compile running in the background (log: {log}) ...")
    end = None if timeout is None else time.monotonic() + timeout
    while end is None or time.monotonic() < end:
        time.sleep(0.2)
        if free():
            break
    return True


def _reset() -> None:
    """Forget what this process decided (tests)."""
    global _cached, _started, _unreadable, _wanted
    _cached = _started = _unreadable = None
    _wanted = False
    _said.clear()


def main() -> int:
    """The background compile (at the lowest CPU priority): compile the kernel into the
    cache, or load it from there."""
    with suppress(OSError):  # the lowest priority: the command that started it goes first
        os.nice(19)
    from slipbench.closedloop.engine import kernel
    from slipbench.errors import SlipbenchError

    set_listener(lambda text: sys.stdout.write(f"slipbench: {text}\n"))  # into the log
    _hear_save_failures()
    t0 = time.perf_counter()
    sys.stdout.write(f"slipbench: compiling the simulation kernel into {cache_dir()} ...\n")
    sys.stdout.flush()
    try:
        for args in kernel.every_example():  # every law on each plant
            kernel.ready(*args)
    except SlipbenchError as exc:  # a damaged cache: said, not a traceback
        sys.stdout.write(f"slipbench: {exc}\n")
        return 1
    sys.stdout.write(f"slipbench: kernel ready in {time.perf_counter() - t0:.1f} s\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
