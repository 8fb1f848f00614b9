"""``python -m slipbench``: the same as the ``slipbench`` console script."""

from slipbench._entry import run

if __name__ == "__main__":  # worker processes of a local Dask cluster import this module too
    run()
