"""``python -m slipbench``: the same as the ``slipbench`` console script."""

from slipbench._entry import run

run()
