"""``python -m slipbench``: the same as the ``slipbench`` console script."""

from slipbench.cli import run

run()
