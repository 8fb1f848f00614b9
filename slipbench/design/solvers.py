"""The conic solvers problem (40) can be handed to, and the settings each accepts.

Settings are checked by name and type before any solve, so a typo in
``design.solver_options`` is a config error naming the key, not a solver crash.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SCS_OPTIONS", "SOLVERS", "check_options", "solver_settings"]

SOLVERS = ("clarabel", "scs")

#: SCS 3 settings (name -> type), from its documentation.
SCS_OPTIONS: dict[str, type] = {
    "max_iters": int,
    "eps_abs": float,
    "eps_rel": float,
    "eps_infeas": float,
    "alpha": float,
    "scale": float,
    "adaptive_scale": bool,
    "normalize": bool,
    "rho_x": float,
    "acceleration_lookback": int,
    "acceleration_interval": int,
    "time_limit_secs": float,
    "verbose": bool,
}


def solver_settings(solver: str) -> dict[str, type]:
    """Name -> type of every setting ``solver`` accepts."""
    if solver == "scs":
        return dict(SCS_OPTIONS)
    import clarabel

    defaults = clarabel.DefaultSettings()
    return {
        k: type(getattr(defaults, k))
        for k in dir(defaults)
        if not k.startswith("_")
        and not callable(getattr(defaults, k))
        and isinstance(getattr(defaults, k), bool | int | float | str)
    }


def check_options(solver: str, options: dict[str, Any]) -> dict[str, Any]:
    """``options`` with ints promoted where the setting is a float.

    Raises
    ------
    ValueError
        ``"@<key>: <what is wrong>"`` for the first unknown setting (with the closest known
        names) or the first value of the wrong type; the leading ``@`` tells the config's
        error formatter to name ``<key>`` under ``design.solver_options``.
    """
    import difflib

    known = solver_settings(solver)
    out = {}
    for key, value in options.items():
        want = known.get(key)
        if want is None:
            close = difflib.get_close_matches(key, known, n=3) or sorted(known)[:6]
            msg = f"@{key}: unknown {solver} setting (did you mean {', '.join(close)}?)"
            raise ValueError(msg)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is not bool and isinstance(value, bool)):
            article = "an" if want is int else "a"
            msg = f"@{key}: expected {article} {want.__name__} for {solver}; found {value!r}"
            raise ValueError(msg)
        out[key] = value
    return out
