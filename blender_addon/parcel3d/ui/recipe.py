"""The recipe the GUI works with: the manifest a release was planned with, or the chosen one.

One settings object for the panels and the farm: seeds, damage windows, variant counts and
cuboid parameters come from here, never from defaults hard-coded in the operators.
"""

from __future__ import annotations

from pathlib import Path


def gui_manifest(context) -> tuple[dict, str]:
    """(manifest, where it came from): the output folder's ``specs/manifest.json`` (a planned
    release), else the Farm panel's manifest file, else the checkout's ``manifest.json``, else the
    paper's defaults."""
    import copy

    from ..core import layout
    from ..core.jsonfile import read_json_object
    from ..core.manifest import DEFAULTS, SCHEMA, load_manifest, merge_checked
    from .ops_farm import manifest_file
    from .preferences import output_folder

    resolved = Path(output_folder(context)) / layout.RESOLVED_MANIFEST
    if resolved.is_file():
        recipe = copy.deepcopy(DEFAULTS)
        merge_checked(recipe, read_json_object(resolved, "resolved manifest"), str(resolved), SCHEMA)
        return recipe, str(resolved)
    chosen = manifest_file(context)
    if chosen:
        return load_manifest(chosen), chosen
    return copy.deepcopy(DEFAULTS), "the paper's defaults"


def gui_seed(context) -> int:
    """The seed the panels use: the manifest's, unless the artist set one of their own."""
    settings = context.scene.parcel3d
    return int(settings.seed) if settings.use_own_seed else int(gui_manifest(context)[0]["seed"])


def gui_recipe(context) -> dict:
    """The manifest with the panels' own seed (if the artist set one)."""
    manifest, _ = gui_manifest(context)
    return {**manifest, "seed": gui_seed(context)}
