"""Options shared by several commands, and the formatting of certified figures."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

__all__ = ["DEFAULT_CONFIG", "ConfigArg", "SetOpt", "certificate_lines", "echo", "progress"]

DEFAULT_CONFIG = Path("configs/paper.yaml")
#: Seconds between two progress lines when stdout is not a terminal.
PROGRESS_EVERY_S = 10.0

ConfigArg = Annotated[
    Path,
    typer.Argument(
        help="YAML config (robot, sample_time, design, ...; see README 'Configuration').",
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


#: The command line being run (set by :func:`slipbench.cli.main`), for report.html.
COMMAND: list[str] = []
#: When True (``--json``), human-readable lines go to stderr so stdout holds one JSON object.
QUIET_STDOUT = False


def echo(text: str = "") -> None:
    typer.echo(text, err=QUIET_STDOUT)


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


def certificate_lines(cert: dict, lower_imposed: bool = False) -> list[str]:
    """Human-readable certificate lines from a certificate mapping (``certificate.to_attrs()``
    of the gains the API returns: the figures and the tolerances they were checked with)."""
    ok = {True: "ok", False: "FAIL"}

    def line(label: str, value: str, rule: str, passed: bool | None) -> str:
        mark = "info" if passed is None else ok[bool(passed)]
        return f"    {label:<28} {value:<14} {rule:<24} {mark}"

    lv = float(cert["lyapunov_vertex_max_eig"])
    li = float(cert["lyapunov_interior_max_eig"])
    rho = float(cert["spectral_radius_max"])
    im = float(cert["input_margin_min"])
    lm = float(cert["input_lower_margin_min"])
    sm = float(cert["state_margin_min"])
    pl = float(cert["performance_max_level"])
    n = int(cert["interior_samples"])
    lyap_tol, margin_tol = float(cert["lyapunov_rtol"]), float(cert["margin_rtol"])
    return [
        line(
            "Lyapunov (21), 16 vertices",
            f"{lv:.2e}",
            f"<= {lyap_tol:g} (rel.)",
            lv <= lyap_tol,
        ),
        line(
            f"Lyapunov (21), {n} interior",
            f"{li:.2e}",
            f"<= {lyap_tol:g} (rel.)",
            li <= lyap_tol,
        ),
        line("spectral radius A+BK", f"{rho:.6f}", "< 1", rho < 1),
        line("input margin [m/s]", f"{im:.4f}", ">= 0", im >= -margin_tol),
        line("state margin [box frac.]", f"{sm:.4f}", ">= 0", sm >= -margin_tol),
        line("max psi'P psi over Psi", f"{pl:.6f}", "<= 1", pl <= 1 + margin_tol),
        line("lower input margin [m/s]", f"{lm:.4f}", ">= 0", lm >= -margin_tol)
        if lower_imposed
        else line("lowest wheel speed [m/s]", f"{lm:.4f}", "not imposed by (40)", None),
    ]
