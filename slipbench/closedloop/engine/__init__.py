"""The compiled engine of the closed loop, and the choice between it and the numpy loop.

* :mod:`~slipbench.closedloop.engine.kernel` -- the numba kernel: every run of a scenario under
  one controller, run-parallel and vectorised;
* :mod:`~slipbench.closedloop.engine.laws` -- a controller as the kernel sees it
  (:class:`~slipbench.closedloop.engine.laws.KernelLaw`);
* :mod:`~slipbench.closedloop.engine.maths` -- sin, cos and log from + - * / and bit operations;
* :mod:`~slipbench.closedloop.engine.noise` -- the counter-based normals both engines use;
* :mod:`~slipbench.closedloop.engine.estimating` -- the sensors and the slip estimators in the
  kernel, and the estimators' maths both engines use;
* :mod:`~slipbench.closedloop.engine.compiler` -- how the kernel is compiled and cached;
* :mod:`~slipbench.closedloop.engine.policy` -- which engine runs a simulation.

Importing this package imports nothing else (numba is imported by the kernel's modules only).
"""
