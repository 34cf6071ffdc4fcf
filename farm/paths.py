"""Where the repository's own files are, independent of the working directory."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
ASSETS_DIR = REPO_ROOT / "assets"
ADDON_DIR = REPO_ROOT / "blender_addon"
DEFAULT_MANIFEST = REPO_ROOT / "manifest.json"
