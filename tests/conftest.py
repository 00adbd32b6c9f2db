import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pydrake.all  # noqa: E402,F401  (pydrake before torch in every test process)
