"""``python -m farm init DIR``: a commented recipe to edit, from a template (paper, demo, quick).

Every key is written with its template value, and beside it ``"$key"``: its help, type and range and
the paper's default (the loader skips ``$`` keys). Asset roots are left empty on purpose: a recipe
names no machine path until its user writes one (or passes ``plan --gso / --hdri``).
"""

from __future__ import annotations

import json
from pathlib import Path

from parcel3d.core.config.manifest import load_recipe
from parcel3d.core.config.recipe import Recipe, declared
from parcel3d.core.errors import ConfigError
from parcel3d.core.io.atomic import write_text_atomic

from ..paths import RECIPES_DIR

TEMPLATES = ("paper", "demo", "quick", "damage_mix")
RECIPE_FILE = "recipe.json"


def template_recipe(template: str) -> Recipe:
    """The recipe of a template: the paper's defaults, or a shipped ``recipes/NAME.json``."""
    if template not in TEMPLATES:
        raise ConfigError("--from", f"unknown template {template!r} (known: {', '.join(TEMPLATES)})")
    return Recipe() if template == "paper" else load_recipe(RECIPES_DIR / f"{template}.json")


def commented(recipe: Recipe, template: str) -> dict:
    """The recipe as a JSON object with a ``$key`` comment before every key."""
    paper = Recipe()
    doc: dict = {"$comment": f"Parcel3D release recipe (from the {template!r} template). Edit any value; a key "
                             "left out takes the paper's default. '$' keys are comments. python -m farm keys "
                             "lists every key; plan --gso DIR --hdri DIR sets the asset roots."}
    for key, field in declared().items():
        parts = key.split(".")
        node = doc
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        value = recipe.get(key)
        if key in ("assets.gso", "assets.hdri"):
            value = []
        note = f"{field.metadata['help']} ({field.metadata['check'].describe()}"
        if paper.get(key) != value:
            note += f"; paper: {json.dumps(paper.get(key))}"
        node["$" + parts[-1]] = note + ")"
        node[parts[-1]] = value
    return doc


def write_recipe(folder: Path, template: str = "quick", name: str | None = None, force: bool = False) -> Path:
    """Write ``folder/recipe.json``; refuses to overwrite one unless ``force``."""
    folder = Path(folder)
    path = folder / RECIPE_FILE
    if path.exists() and not force:
        raise ConfigError(path, "exists already (pass --force to overwrite it)")
    recipe = template_recipe(template)
    source = "--name" if name else f"{folder} (the release name is the folder's name; pass --name)"
    recipe = recipe.with_values({"name": name or folder.resolve().name}, source)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(folder, "is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(folder, f"cannot create the folder: {exc.strerror or exc}") from None
    text = json.dumps(commented(recipe, template), indent=2) + "\n"
    write_text_atomic(path, text)
    load_recipe(path)  # what we wrote loads back as the same recipe
    return path
