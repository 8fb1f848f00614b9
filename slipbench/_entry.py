"""The console-script entry point, kept free of imports so Ctrl-C during start-up is handled."""

from __future__ import annotations

import os
import sys


def run() -> None:
    """Import the CLI and run it; exit 130 without a traceback if interrupted at any point."""
    try:
        from slipbench.cli import main

        code = main()
    except KeyboardInterrupt:
        sys.stderr.write("slipbench: error: interrupted\n")
        code = 130
    if code == 130:
        # A KeyboardInterrupt that passed through an exec()'d string (scipy runs one while it is
        # imported) is flagged by CPython as unhandled even when it was handled, and the
        # interpreter would then kill itself with SIGINT at exit (status -2). Everything that
        # must be cleaned up has been (finally blocks ran); leave with the documented code.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(code)
