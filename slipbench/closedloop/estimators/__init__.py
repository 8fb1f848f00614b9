"""Slip estimators: what the controllers get instead of the true slip.

Each estimator is a module with a frozen parameter dataclass, an ``initial_state`` and a pure
``step(params, state, measurements) -> (state, estimate, half_width)``, batched over runs
(leading axis) with a state of fixed size (arrays only), so that it ports to the compiled
kernel and to C99 as it is:

- :mod:`.oracle`: today's rule, the true slip plus clipped Gaussian noise, then the design-box
  clip (:func:`.oracle.estimate`, the closed loop's arithmetic bit for bit);
- :mod:`.ekf`: a Kalman filter on the two slips from the encoders, the gyro and the speed
  source (:mod:`slipbench.closedloop.sensors`), whose half-width is a multiple of its standard
  deviation;
- :mod:`.interval`: a set-membership estimator whose interval contains the true slip whenever
  the sensor errors and the slip's rate of change are within their bounds: its half-width is
  the delta(k) of the robust design's certificate.

:mod:`.history` holds the past measurements the latency of the speed source asks for.
"""

from __future__ import annotations

__all__ = ["NAMES"]

#: The estimators, as ``simulation.estimator`` names them (the first is the default).
NAMES = ("oracle", "ekf", "interval")
