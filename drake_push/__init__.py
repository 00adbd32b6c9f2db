"""drake-push: sensor substitution for non-prehensile mobile pushing, simulated in Drake.

Import pydrake before torch in any process that uses both; importing this package does that.
"""

import pydrake.all  # noqa: F401  (must precede torch)

__version__ = "0.1.0"
