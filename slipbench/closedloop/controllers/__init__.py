"""Trajectory-tracking controllers with one batched call signature.

Every controller is a frozen callable ``controller(e, ref, slip_est) -> Command``:

``e`` : (n, 3)
    Tracking error of (6) from the *measured* pose [m, m, rad].
``ref`` : (n, 2) or (2,)
    Reference wheel speeds ``[v_r^ref, v_l^ref]`` [m/s].
``slip_est`` : (n, 2)
    Estimated slips ``[i_r, i_l]`` [-] (already clipped into the design box).

and returns the wheel-speed command (before saturation) and the virtual inputs (8)(9) that the
command realises under the estimated slip.  Names are fixed: ``canudas``, ``canudas_nonlinear``,
``slip_compensated``, ``adaptive``, ``adaptive_lp``.
"""

from __future__ import annotations

from slipbench.closedloop.controllers.adaptive import Adaptive, AdaptiveLP
from slipbench.closedloop.controllers.base import Command, Controller
from slipbench.closedloop.controllers.canudas import Canudas
from slipbench.closedloop.controllers.slip_compensated import SlipCompensated

__all__ = ["Adaptive", "AdaptiveLP", "Canudas", "Command", "Controller", "SlipCompensated"]
