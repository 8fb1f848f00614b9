"""Options shared by several commands, and the formatting of certified figures."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

__all__ = [
    "DEFAULT_CONFIG",
    "ConfigArg",
    "SeedOpt",
    "SetOpt",
    "certificate_lines",
    "controller_list",
    "echo",
    "echo_files",
    "progress",
    "warn",
]

DEFAULT_CONFIG = Path("configs/paper.yaml")
#: Seconds between two progress lines when stdout is not a terminal.
PROGRESS_EVERY_S = 10.0

ConfigArg = Annotated[
    Path,
    typer.Argument(
        help="YAML config (robot, sample_time, design, ...; see docs/reference/configuration.md).",
        show_default=True,
    ),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Override a config value before validation: dotted.key=value, value parsed as "
        "YAML (e.g. --set design.R=[5,5] --set design.slip.1=0.25). Repeatable.",
        metavar="KEY=VALUE",
    ),
]


def _seed(value: int | None) -> int | None:
    """``--seed``: the one seed check (``slipbench.api.check_seed``), before the config is read."""
    if value is None:
        return None
    import slipbench.api as api

    return api.check_seed(value, "--seed")


def seed_option(text: str = "Root seed (default: simulation.seed).") -> typer.models.OptionInfo:
    """The ``--seed`` option of every command that simulates: an integer in [0, 2^64)."""
    return typer.Option("--seed", callback=_seed, help=f"{text} An integer in [0, 2^64).")


SeedOpt = Annotated[int | None, seed_option()]

#: The command line being run (set by :func:`slipbench.cli.main`), for report.html.
COMMAND: list[str] = []
#: When True (``--json``), human-readable lines go to stderr so stdout holds one JSON object.
QUIET_STDOUT = False


def controller_list(controllers: str | None) -> list[str] | None:
    """The names of a ``--controllers a,b,c`` option (None when it was not given)."""
    if controllers is None:
        return None
    names = [n.strip() for n in controllers.split(",") if n.strip()]
    if not names:
        import slipbench.api as api
        from slipbench.errors import UsageError

        known = ", ".join(api.controller_names())
        msg = f"--controllers {controllers!r}: name at least one of {known}"
        raise UsageError(msg)
    return names


def echo(text: str = "") -> None:
    typer.echo(text, err=QUIET_STDOUT)


def warn(*lines: str) -> None:
    """Each of ``lines`` on stderr as ``slipbench: warning: LINE``."""
    for line in lines:
        typer.echo(f"slipbench: warning: {line}", err=True)


def echo_files(out_dir: Path, written: Sequence[Path], html: bool) -> None:
    """The ``plots:`` line of the figures among ``written`` (none: no line) and, with
    ``html``, the ``report:`` line, each file named inside ``out_dir``."""
    figures = [p for p in written if p.suffix == ".png"]
    if figures:
        echo(f"plots:  {', '.join(str(out_dir / f.name) for f in figures)}")
    if html:
        echo(f"report: {out_dir / 'report.html'} (one file; open it in a browser)")


def command_line() -> str:
    """``slipbench <args>`` as typed (shell-quoted)."""
    import shlex

    return " ".join(["slipbench", *(shlex.quote(a) for a in COMMAND)])


HtmlOpt = Annotated[
    bool, typer.Option("--no-html", help="Do not write report.html (one self-contained file).")
]
JsonOpt = Annotated[
    bool,
    typer.Option(
        "--json", help="Print the summary as one JSON object on stdout (tables on stderr)."
    ),
]


@contextmanager
def progress(total: int, label: str) -> Iterator[Callable[..., None]]:
    """Yield ``step(description=None, detail="")``, which advances the progress by one.

    When stdout is a terminal: a rich bar (label, bar, done/total, detail, ETA).  Otherwise (a
    log, CI): a line on stderr at most every ``PROGRESS_EVERY_S`` seconds with done/total and
    the ETA, so a long run shows it is alive without flooding the log.
    """
    if not sys.stdout.isatty():
        import time

        start = last = time.monotonic()
        done = 0

        def line(description: str | None = None, detail: str = "") -> None:
            nonlocal done, last
            done += 1
            now = time.monotonic()
            if now - last >= PROGRESS_EVERY_S and done < total:
                last = now
                eta = (now - start) / done * (total - done)
                what = description or label
                sys.stderr.write(
                    f"slipbench: {what}: {done}/{total} ({100 * done / total:.0f} %), "
                    f"ETA {eta:.0f} s{' ' + detail if detail else ''}\n"
                )
                sys.stderr.flush()

        yield line
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("{task.description:<18}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[detail]}"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, transient=True) as bar:
        task = bar.add_task(label, total=total, detail="")

        def step(description: str | None = None, detail: str = "") -> None:
            fields = {"description": description} if description else {}
            bar.update(task, advance=1, detail=detail, **fields)

        yield step


def certificate_lines(cert, extra=()) -> list[str]:
    """Human-readable lines of a :class:`~slipbench.design.certificate.Certificate`: one per
    row of its ``checks()`` (label, figure, rule, and the verdict the certificate reached),
    then the ``extra`` rows (e.g. the information rows of the slip-estimate error figures)."""
    ok = {True: "ok", False: "FAIL"}
    lines = []
    for row in (*cert.checks(), *extra):
        mark = "info" if row.passed is None else ok[bool(row.passed)]
        lines.append(f"    {row.label:<28} {row.value:<14} {row.rule:<24} {mark}")
    return lines
