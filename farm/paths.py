"""Where the repository's own files are, independent of the working directory.

The farm runs from a checkout (``<repo>/farm``, the add-on in ``<repo>/blender_addon/parcel3d``) or
shipped inside the built extension (``<extension>/farm``, the add-on being ``<extension>`` itself;
``BUNDLED_IN`` is then that folder).
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
ASSETS_DIR = REPO_ROOT / "assets"
ADDON_DIR = REPO_ROOT / "blender_addon"
#: The shipped recipes (``python -m farm init --from NAME``); the paper's is the defaults themselves.
RECIPES_DIR = REPO_ROOT / "recipes"
#: The demo's recipe: named only by ``make demo`` (and the benches and tests that use the demo's sizes).
DEMO_RECIPE = RECIPES_DIR / "demo.json"
BUNDLED_IN = REPO_ROOT if (REPO_ROOT / "blender_manifest.toml").is_file() else None
