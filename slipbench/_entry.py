"""The console-script entry point, kept free of imports so Ctrl-C during start-up is handled."""

from __future__ import annotations

import os
import sys


def run() -> None:
    """Import the CLI and run it; exit 130 without a traceback if interrupted at any point.

    OpenBLAS runs on one thread unless ``OPENBLAS_NUM_THREADS`` says otherwise: every matrix
    here is tiny (3 x 3 Riccati solves, 2 x 3 gains), and OpenBLAS's spinning worker threads
    contend for the cores with the compiled kernel's threads (a 3 x 3 DARE measured 7-24 ms
    with them on a loaded 2-core machine, 1.1 ms without).  Set before numpy is imported.

    glibc keeps numpy's large temporaries on the heap (:mod:`slipbench._alloc`: the numpy loop
    about 2x faster at large batches).  These are the process-wide settings of a command;
    the library changes none (importing it sets no variable and calls no ``mallopt``).
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    try:
        from slipbench._alloc import keep_temporaries_on_heap

        keep_temporaries_on_heap()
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
