"""Trajectory-tracking controllers with one batched call signature, and their registry.

Every controller is a frozen callable ``controller(e, ref, slip_est) -> Command``:

``e`` : (n, 3)
    Tracking error of (6) from the *measured* pose [m, m, rad].
``ref`` : (n, 2) or (2,)
    Reference wheel speeds ``[v_r^ref, v_l^ref]`` [m/s].
``slip_est`` : (n, 2)
    Estimated slips ``[i_r, i_l]`` [-] (already clipped into the design box).

and returns the wheel-speed command (before saturation) and the virtual inputs (8)(9) that the
command realises under the estimated slip.  Each module of this package registers its
controllers in :mod:`slipbench.closedloop.controllers.registry`; :func:`make_controller` builds
one by name.
"""

from __future__ import annotations

from pydantic import BaseModel

from slipbench.closedloop.controllers import registry
from slipbench.closedloop.controllers.base import Command, Controller, ControllerContext

__all__ = ["Command", "Controller", "ControllerContext", "make_controller", "registry"]


def make_controller(name: str, params: BaseModel | None, context: ControllerContext) -> Controller:
    """The controller ``name`` with its config ``params`` (defaults when None).

    Raises
    ------
    UsageError
        For an unknown name, or a controller that needs gains when ``context.gains`` is None.
    """
    from slipbench.errors import UsageError

    entry = registry.get(name)
    if entry.needs_gains and context.gains is None:
        msg = f"controller {name!r} needs synthesised gains"
        raise UsageError(msg)
    return entry.factory(params if params is not None else entry.params(), context)
