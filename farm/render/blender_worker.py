"""Entry script for a real Blender:

    blender -b --factory-startup --python-exit-code 1 --python farm/render/blender_worker.py -- --out OUT [...]

Puts the repository (and, when present, the project's .venv site-packages for trimesh, scipy,
OpenEXR, which Blender does not bundle) on ``sys.path``, then runs the same worker as
``python -m farm worker``. Shipped in the extension, REPO is the extension folder and the
wheels' folders come from ``PARCEL3D_SITE`` (see farm/__init__.py).
"""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
for site in sorted((REPO / ".venv" / "lib").glob("python3.*/site-packages")):
    if site.parent.name == f"python{sys.version_info.major}.{sys.version_info.minor}":
        sys.path.append(str(site))  # after Blender's own modules, so its bundled numpy wins

from farm.render.worker import main  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
code = main(argv)
if code:
    sys.exit(code)
