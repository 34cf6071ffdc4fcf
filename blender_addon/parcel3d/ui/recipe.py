"""The recipe the GUI works with: the one a release was planned with, or the chosen manifest.

One settings object for the panels and the farm: seeds, damage windows, variant counts and
cuboid parameters come from this :class:`~parcel3d.core.config.recipe.Recipe`, never from
defaults hard-coded in the operators.
"""

from __future__ import annotations

from pathlib import Path


def gui_recipe_and_origin(context):
    """(recipe, where it came from): the output folder's resolved manifest (a planned release),
    else the Farm panel's manifest file, else the paper's defaults."""
    from ..core import layout
    from ..core.config.manifest import load_recipe, load_resolved
    from ..core.config.recipe import Recipe
    from .ops_farm import manifest_file
    from .preferences import output_folder

    resolved = Path(output_folder(context)) / layout.RESOLVED_MANIFEST
    if resolved.is_file():
        return load_resolved(resolved), str(resolved)
    chosen = manifest_file(context)
    if chosen:
        return load_recipe(chosen), chosen
    return Recipe(), "the paper's defaults"


def gui_seed(context) -> int:
    """The seed the panels use: the recipe's, unless the artist set one of their own."""
    settings = context.scene.parcel3d
    return int(settings.seed) if settings.use_own_seed else gui_recipe_and_origin(context)[0].seed


def gui_recipe(context):
    """The recipe with the panels' own seed (if the artist set one)."""
    recipe, _ = gui_recipe_and_origin(context)
    return recipe.with_seed(gui_seed(context))
