"""The console-script entry point, kept free of imports so Ctrl-C during start-up is handled."""

from __future__ import annotations

import sys


def run() -> None:
    """Import the CLI and run it; exit 130 without a traceback if interrupted at any point."""
    try:
        from slipbench.cli import main

        code = main()
    except KeyboardInterrupt:
        sys.stderr.write("slipbench: error: interrupted\n")
        code = 130
    sys.exit(code)
