"""Parcel3D farm: command line and orchestration (``python -m farm --help``).

The farm imports the add-on's pure ``core`` package (and, inside render workers only, ``bl``);
``blender_addon/`` is put on ``sys.path`` here so the same code serves the add-on, the farm
and a real ``blender -b --python`` worker without installing anything.
"""

import os
import sys

# Single-threaded BLAS, set before numpy loads: multi-threaded reductions sum in a different order
# in a parent and its forked workers, which flips near-ties (e.g. the OBB of a ball) and would make
# results depend on the worker count. The farm parallelises over processes instead.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from .paths import ADDON_DIR  # noqa: E402

if str(ADDON_DIR) not in sys.path:
    sys.path.insert(0, str(ADDON_DIR))
