"""Parcel3D farm: command line and orchestration (``python -m farm --help``).

The farm imports the add-on's pure ``core`` package (and, inside render workers only, ``bl``);
``blender_addon/`` is put on ``sys.path`` here so the same code serves the add-on, the farm
and a real ``blender -b --python`` worker without installing anything.
"""

import sys

from .paths import ADDON_DIR

if str(ADDON_DIR) not in sys.path:
    sys.path.insert(0, str(ADDON_DIR))
