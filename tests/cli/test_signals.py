"""SIGTERM in the command and in the processes it forks."""

import multiprocessing
import os
import signal
import time

from slipbench import cli


def test_a_forked_worker_dies_of_sigterm_quietly(capfd):
    # a figure worker forked by a command inherits its SIGTERM handler; the pool terminates
    # it with SIGTERM: it must die of the signal, not raise KeyboardInterrupt (a traceback
    # beside the command's one line)
    cli._HANDLER_PID[0] = os.getpid()
    old = signal.signal(signal.SIGTERM, cli._terminate)
    try:
        child = multiprocessing.get_context("fork").Process(target=time.sleep, args=(30,))
        child.start()
        time.sleep(0.3)
        child.terminate()
        child.join(10)
    finally:
        signal.signal(signal.SIGTERM, old)
    assert child.exitcode == -signal.SIGTERM
    assert "KeyboardInterrupt" not in capfd.readouterr().err
