"""Deploy a certified law: C99 (``c``), ROS 2 parameters (``ros2``) and JSON (``json``).

All three are written from one :class:`~slipbench.export.lawdata.LawData` (the numbers of the
law and their provenance), and all three implement :class:`slipbench.design.law.Law`, the law
that ``gains.law()`` evaluates; the C export ships test vectors computed by that Python law.
"""

from slipbench.export.lawdata import FORMATS, LawData, check_prefix, export_law, load_law

__all__ = ["FORMATS", "LawData", "check_prefix", "export_law", "load_law"]
