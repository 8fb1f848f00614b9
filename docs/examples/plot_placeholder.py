"""
Placeholder
===========

Placeholder (INFRA): the gallery helper's examples replace this file.
"""

import slipbench

print(slipbench.__version__)
