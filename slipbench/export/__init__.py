"""Deploy a certified law: C99 (``c``), ROS 2 parameters (``ros2``) and JSON (``json``).

All three are written from one :class:`~slipbench.export.lawdata.LawData` (the numbers of the
law and their provenance), and all three implement :class:`slipbench.design.law.Law`, the law
that ``gains.law()`` evaluates; the C export ships test vectors computed by that Python law.
Modules, from the bottom: :mod:`.lawdata` (the numbers, their JSON form), :mod:`.c` (C99 and the
C naming rules) and :mod:`.ros2`, then :mod:`.formats` (which format is which, and the options'
check).
"""

from slipbench.export.c import check_prefix
from slipbench.export.formats import FORMATS, check_options, export_law
from slipbench.export.lawdata import LawData, load_law, write_json

__all__ = [
    "FORMATS",
    "LawData",
    "check_options",
    "check_prefix",
    "export_law",
    "load_law",
    "write_json",
]
