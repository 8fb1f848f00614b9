"""The ``slipbench`` command line (typer).  One module per command; this one wires them.

Every :class:`~slipbench.errors.SlipbenchError` becomes one line on stderr and its exit code;
a usage error exits 2, Ctrl-C exits 130; nothing prints a traceback unless
``SLIPBENCH_DEBUG=1`` is set.
"""

from __future__ import annotations

import functools
import os
import sys
from typing import Annotated

import typer

from slipbench.errors import Interrupted, SlipbenchError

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
    from slipbench.cli import bench, compare, export, init, regress, score, sweep, synth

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
    ):
        app.command(name)(_interruptible(fn))


_register()


def _error(text: str) -> None:
    sys.stderr.write(f"slipbench: error: {text}\n")
    sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv``; return the exit code (``slipbench._entry.run`` exits with it)."""
    debug = os.environ.get("SLIPBENCH_DEBUG") == "1"
    from slipbench.cli import common

    common.COMMAND[:] = list(sys.argv[1:] if argv is None else argv)
    common.QUIET_STDOUT = False
    try:
        rv = app(args=argv, prog_name="slipbench", standalone_mode=False)
    except SlipbenchError as exc:
        if debug:
            raise
        _error(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        return exc.exit_code
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    except typer.Abort:
        _error("aborted")
        return 130
    except typer.Exit as exc:
        return exc.exit_code
    except typer.TyperException as exc:  # usage errors: bad option, missing argument, ...
        text = exc.format_message()
        if type(exc).__name__ == "NoArgsIsHelpError":
            typer.echo(text)
            return 0
        ctx = getattr(exc, "ctx", None)
        where = f"slipbench {ctx.info_name}" if ctx is not None and ctx.parent else "slipbench"
        _error(f"{text.splitlines()[0] if text else type(exc).__name__} (see `{where} --help`)")
        return exc.exit_code
    except Exception as exc:  # last resort: one line, never a traceback
        if debug:
            raise
        _error(
            f"internal error: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            " (set SLIPBENCH_DEBUG=1 for the traceback)"
        )
        return 1
    return rv if isinstance(rv, int) else 0
