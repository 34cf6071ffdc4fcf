"""Where the repository's own files are, independent of the working directory.

The farm runs from a checkout (``<repo>/farm``, the add-on in ``<repo>/blender_addon/parcel3d``) or
shipped inside the built extension (``<extension>/farm``, the add-on being ``<extension>`` itself;
``BUNDLED_IN`` is then that folder).
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
ASSETS_DIR = REPO_ROOT / "assets"
ADDON_DIR = REPO_ROOT / "blender_addon"
DEFAULT_MANIFEST = REPO_ROOT / "manifest.json"
BUNDLED_IN = REPO_ROOT if (REPO_ROOT / "blender_manifest.toml").is_file() else None
