"""Studies: questions about the design and the paper, each answered by running the pipeline.

A study runs :mod:`slipbench.experiments` (prepare, solve, compare, sweep) and reads what it
returns; the pipeline never imports a study.

* :mod:`~slipbench.studies.advice` -- for a design that does not certify, the config changes
  that do (``slipbench synth`` prints them);
* :mod:`~slipbench.studies.robustness` -- what the certificate still says when the slip is
  estimated (``slipbench robustness``, ``make robustness``);
* :mod:`~slipbench.studies.tuning` -- does a certified design beat the slip-compensated
  baselines: the verdict of a compared sweep (``make study``; :func:`slipbench.sweep` attaches
  it);
* ``physics`` (to come) -- the design range on a real floor, the traction and MuJoCo plants
  held against the certificate: its module goes here, beside the others.
"""
