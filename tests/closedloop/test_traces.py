"""The closed loop's records and rules: the divergence rule, the column tables, the layers."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
from numpy.testing import assert_array_equal

from slipbench.closedloop import traces as T

PACKAGE = Path(T.__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    """The slipbench modules ``path`` imports (at the top or inside functions)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n.startswith("slipbench")}


def test_traces_is_a_leaf():
    assert _imports(PACKAGE / "closedloop" / "traces.py") <= {"slipbench.io"}


def test_the_closed_loop_imports_nothing_from_report_experiments_or_config():
    higher = ("slipbench.report", "slipbench.experiments", "slipbench.config", "slipbench.api")
    for path in (PACKAGE / "closedloop").rglob("*.py"):
        bad = {n for n in _imports(path) if n.startswith(higher)}
        assert not bad, f"{path.name} imports {bad}"


def test_the_divergence_rule_stops_beyond_the_limit_and_on_non_finite_errors():
    e = np.array(
        [
            [3.0, 4.0, 0.0],  # |e| = 5: on the limit, goes on
            [3.0, 4.0, 1e-3],  # just beyond
            [np.nan, 0.0, 0.0],
            [0.0, np.inf, 0.0],
            [0.0, 0.0, 0.0],
        ]
    )
    assert_array_equal(T.within_limit(e[:, 0], e[:, 1], e[:, 2], 5.0), [1, 0, 0, 0, 1])
    assert T.within_limit(3.0, 4.0, 0.0, 5.0) is True


def test_divergence_sample_is_the_first_sample_beyond_or_n_plus_1():
    e = np.zeros((6, 2, 3))
    e[2, 0, 0] = 9.0
    e[4, 0, 1] = np.nan
    e[5, 1, 2] = np.nan  # the last sample counts
    assert_array_equal(T.divergence_sample(e, 1.0), [2, 5])
    assert int(T.divergence_sample(np.zeros((4, 3)), 1.0)) == 4


def test_the_column_tables_agree():
    assert T.N_SUMS == len(T.SUM_COLUMNS) == len(set(T.SUM_COLUMNS))
    for triple in ("sq_e", "max_abs_e", "last_e"):
        at = T.sum_index(f"{triple}_x")
        assert T.SUM_COLUMNS[at : at + 3] == tuple(f"{triple}_{c}" for c in ("x", "y", "theta"))
    # a trace.csv is a log: its first columns are the required ones, and it has the optional
    assert tuple(T.TRACE_COLUMNS[: len(T.LOG_COLUMNS)]) == T.LOG_COLUMNS
    for pair in T.LOG_PAIRS.values():
        assert set(pair) <= set(T.TRACE_COLUMNS)


def test_metric_spec_of_gives_the_types_the_kernel_is_compiled_for():
    spec = T.MetricSpec.of(np.eye(3).tolist(), (1, 1, 1), 2, 0.1, 5)
    assert spec.P.dtype == float
    assert spec.P.flags.c_contiguous
    assert spec.error_max.dtype == float
    assert all(type(v) is float for v in spec[2:])
