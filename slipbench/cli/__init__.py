"""The ``slipbench`` command line (typer).  One module per command; this one wires them.

Every :class:`~slipbench.errors.SlipbenchError` becomes one line on stderr and its exit code;
a usage error exits 2, Ctrl-C and SIGTERM exit 130 (SIGTERM is handled as Ctrl-C, so nothing
half-written is left behind either); with ``--json`` a failure also prints one JSON object
``{"status": "error", "reason": ..., "exit_code": ...}`` on stdout; nothing prints a
traceback unless ``SLIPBENCH_DEBUG=1`` is set.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import threading
from typing import Annotated

import typer

from slipbench.errors import Interrupted, SlipbenchError
from slipbench.io import json_text

app = typer.Typer(
    name="slipbench",
    help="Design, certify and compare slip-aware trajectory-tracking controllers "
    "(LMI-based adaptive control of a differential-drive robot under slip). "
    "Shell completion: slipbench --install-completion (bash, zsh, fish, PowerShell).",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def _version(value: bool) -> None:
    if value:
        from slipbench import __version__

        typer.echo(f"slipbench {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Design, certify and compare slip-aware trajectory-tracking controllers."""


def _interruptible(fn):
    """Turn Ctrl-C inside a command into :class:`Interrupted` (typer would swallow it)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except KeyboardInterrupt:
            msg = "interrupted"
            raise Interrupted(msg) from None

    return wrapper


def _register() -> None:
    from slipbench.cli import (
        bench,
        compare,
        export,
        init,
        margins,
        physics,
        regress,
        robustness,
        score,
        sweep,
        synth,
    )

    for name, fn in (
        ("init", init.init),
        ("synth", synth.synth),
        ("export", export.export),
        ("sim", compare.sim),
        ("compare", compare.compare),
        ("score", score.score),
        ("regress", regress.regress),
        ("bench", bench.bench),
        ("sweep", sweep.sweep),
        ("robustness", robustness.robustness),
        ("margins", margins.margins),
        ("physics", physics.physics),
    ):
        app.command(name)(_interruptible(fn))


_register()


def _error(text: str) -> str:
    """Write the one error line on stderr; returns ``text``."""
    sys.stderr.write(f"slipbench: error: {text}\n")
    sys.stderr.flush()
    return text


def _note(text: str) -> None:
    """One line of :mod:`~slipbench.closedloop.engine.policy` on stderr."""
    sys.stderr.write(f"slipbench: {text}\n")
    sys.stderr.flush()


#: The process that installed :func:`_terminate` (a forked worker inherits the handler).
_HANDLER_PID = [0]


def _terminate(signum, frame) -> None:
    """SIGTERM: stop as Ctrl-C does (the stage removed, outputs left as they were).  A process
    forked from the command (a figure worker the pool terminates) dies of the signal as by
    default instead: a KeyboardInterrupt there printed its traceback beside the one line."""
    if os.getpid() != _HANDLER_PID[0]:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)
        return
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv``; return the exit code (``slipbench._entry.run`` exits with it)."""
    args = list(sys.argv[1:] if argv is None else argv)
    on_main = threading.current_thread() is threading.main_thread()
    _HANDLER_PID[0] = os.getpid()
    previous = signal.signal(signal.SIGTERM, _terminate) if on_main else None
    try:
        code = _run(argv, args)
    finally:
        if on_main:
            signal.signal(signal.SIGTERM, previous)
    return code


def _json_error(args: list[str], reason: str, code: int) -> None:
    """With ``--json``, a failure is one JSON object on stdout too (scripts read stdout)."""
    if "--json" in args and code != 0:
        sys.stdout.write(json_text({"status": "error", "reason": reason, "exit_code": code}) + "\n")
        sys.stdout.flush()


def _run(argv: list[str] | None, args: list[str]) -> int:
    code, reason = _dispatch(argv, args)
    if reason is not None:
        _json_error(args, reason, code)
    return code


def _dispatch(argv: list[str] | None, args: list[str]) -> tuple[int, str | None]:
    """The exit code and, for a failure reported here, its one line (None otherwise)."""
    debug = os.environ.get("SLIPBENCH_DEBUG") == "1"
    from slipbench.cli import common

    common.COMMAND[:] = args
    common.QUIET_STDOUT = False
    import slipbench.api as api  # imported by every command's module already

    # the engine policy's notes ("kernel not compiled yet: ...") on stderr, and its background
    # compile started when the command is done
    with api.engine_notes(_note):
        return _command(argv, debug)


def _command(argv: list[str] | None, debug: bool) -> tuple[int, str | None]:
    """Run the command of ``argv``: its exit code and, for a failure, its one line."""
    try:
        rv = app(args=argv, prog_name="slipbench", standalone_mode=False)
    except SlipbenchError as exc:
        if debug:
            raise
        return exc.exit_code, _error(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    except KeyboardInterrupt:
        return 130, _error("interrupted")
    except typer.Abort as exc:
        if isinstance(exc.__cause__, EOFError):  # click's wrapper of an EOFError a command
            return _internal(exc.__cause__, debug)  # raised: a bug or bad data, not the user
        return 130, _error("aborted")
    except typer.Exit as exc:
        return exc.exit_code, None
    except typer.TyperException as exc:  # usage errors: bad option, missing argument, ...
        text = exc.format_message()
        if type(exc).__name__ == "NoArgsIsHelpError":
            typer.echo(text)
            return 0, None
        ctx = getattr(exc, "ctx", None)
        where = f"slipbench {ctx.info_name}" if ctx is not None and ctx.parent else "slipbench"
        line = f"{text.splitlines()[0] if text else type(exc).__name__} (see `{where} --help`)"
        return exc.exit_code, _error(line)
    except Exception as exc:  # last resort: one line, never a traceback
        return _internal(exc, debug)
    return (rv if isinstance(rv, int) else 0), None


def _internal(exc: BaseException, debug: bool) -> tuple[int, str]:
    """Exit 1 with the one ``internal error`` line of ``exc`` (raised again when ``debug``)."""
    if debug:
        raise exc
    return 1, _error(
        f"internal error: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        " (set SLIPBENCH_DEBUG=1 for the traceback)"
    )
