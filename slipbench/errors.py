"""The exception hierarchy of slipbench.

Every error a user can cause is a :class:`SlipbenchError`.  The CLI turns one into a
single line on stderr and the exit code held in the class attribute ``exit_code``:

====================  ====  ==========================================================
class                 exit  meaning
====================  ====  ==========================================================
``ConfigError``       2     the YAML or a ``--set`` override is malformed or invalid
``UsageError``        2     a command-line value is invalid (e.g. ``--runs 0``)
``ArtifactError``     2     a gain artefact is missing, unreadable, stale or tampered
``OutputError``       2     an output path cannot be written
``DesignRefused``     3     the design is meaningless before any solve (names the numbers)
``DesignInfeasible``  3     problem (40) is infeasible (names the constraint group)
``SolverFailed``      3     the solver crashed or returned a status other than optimal
``DesignUncertified`` 3     the solver's answer fails the independent certificate
``KernelCacheError``  2     numba's disk cache of the kernel cannot be read (names the
                            directory; a simulation runs the numpy engine instead)
``Interrupted``       130   Ctrl-C (SIGINT); nothing half-written is left behind
====================  ====  ==========================================================
"""

from __future__ import annotations

__all__ = [
    "ArtifactError",
    "ConfigError",
    "DesignError",
    "DesignInfeasible",
    "DesignRefused",
    "DesignUncertified",
    "Interrupted",
    "KernelCacheError",
    "OutputError",
    "SlipbenchError",
    "SolverFailed",
    "UsageError",
]


class SlipbenchError(Exception):
    """Base class of every error slipbench reports to a user."""

    exit_code: int = 1


class ConfigError(SlipbenchError, ValueError):
    """A configuration file or override is malformed or invalid."""

    exit_code = 2


class UsageError(SlipbenchError, ValueError):
    """A command-line option has an invalid value."""

    exit_code = 2


class ArtifactError(SlipbenchError, OSError):
    """A gain artefact is missing, unreadable, of another schema, stale or tampered with."""

    exit_code = 2


class OutputError(SlipbenchError, OSError):
    """An output file or directory cannot be written."""

    exit_code = 2


class DesignError(SlipbenchError):
    """A design could not be turned into a certified controller."""

    exit_code = 3


class DesignRefused(DesignError, ValueError):
    """The design is meaningless; refused before solving.

    ``eta_bar`` is the input headroom of (32) [m/s] when that is the reason (it is <= 0), else
    None (the message then names the key to change).
    """

    def __init__(self, message: str, eta_bar: float | None = None) -> None:
        super().__init__(message)
        self.eta_bar = eta_bar


class DesignInfeasible(DesignError, RuntimeError):
    """Problem (40) has no solution.

    ``groups`` names the constraint groups whose relaxation makes it feasible; ``hint`` says
    the same in words (empty when no diagnosis was run).
    """

    def __init__(self, message: str, groups: tuple[str, ...] = (), hint: str = "") -> None:
        super().__init__(message)
        self.groups = groups
        self.hint = hint


class SolverFailed(DesignError, RuntimeError):
    """The solver raised, or returned a status that is not ``optimal``.

    ``status`` is the last solver status; ``tried`` lists every solve (settings: status).
    """

    def __init__(
        self, message: str, status: str | None = None, tried: tuple[str, ...] = ()
    ) -> None:
        super().__init__(message)
        self.status = status
        self.tried = tried


class DesignUncertified(DesignError, RuntimeError):
    """The solver's answer fails the independent a-posteriori certificate."""


class KernelCacheError(SlipbenchError):
    """numba's disk cache of the compiled kernel is there but cannot be read (truncated,
    garbage, unreadable): ``path`` is the damaged cache directory.  A simulation catches it and
    runs the numpy reference engine (:mod:`slipbench.closedloop.engine.policy`); it reaches
    the command line only from code that needs the kernel itself."""

    exit_code = 2

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


class Interrupted(SlipbenchError):
    """The user pressed Ctrl-C (SIGINT)."""

    exit_code = 130
