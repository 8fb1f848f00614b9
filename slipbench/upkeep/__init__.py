"""The project's own upkeep tools: they check slipbench itself, not a robot's design.

* :mod:`~slipbench.upkeep.bench` -- ``slipbench bench``: wall-clock timings of this machine
  against the performance guide's targets (``make bench``);
* :mod:`~slipbench.upkeep.regression` -- ``slipbench regress``: the stored cases of
  ``tests/regression`` re-run and compared with what is the same on every CPU.

They run the pipeline (:mod:`slipbench.experiments`) and may run a study
(:mod:`slipbench.studies`); nothing below imports them.
"""
