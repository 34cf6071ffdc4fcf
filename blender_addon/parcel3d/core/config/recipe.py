"""The release recipe as one frozen object: every default, type and range of the pipeline, in one place.

A :class:`Recipe` is what ``manifest.json`` (plus ``--set`` overrides, or the add-on's panels) makes
of the paper's defaults below; the farm's stages and the GUI's operators both receive it, so the
same recipe gives the same bytes from either. Each key is declared once, with :func:`setting`:
its default, its value type (:mod:`.values`, which also bounds it) and one line of help. The
manifest loader (:mod:`.manifest`) validates files and overrides against these declarations and
returns a Recipe; ``recipe.to_dict()`` is the plain JSON form a release stores and stage keys hash.

Read a value as ``recipe.render.width``; change one as ``recipe.with_values({"render.width": 640})``
(validated like ``--set``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from .values import PROB, Bool, Int, Num, Range, Str, StrList, Weights

#: Asset kinds that ``assets.shared_across_splits`` may name.
SHAREABLE = ("envmaps", "boards", "labels", "distractors")
#: Render devices (``render.device``): see core/config/devices.py.
DEVICES = ("cpu", "gpu", "auto")


def setting(default, check, help: str):
    """A recipe key: its default, its value type (with bounds) and one line of help."""
    if isinstance(default, list):
        default = tuple(default)
    elif isinstance(default, dict):  # Weights: sorted (name, weight) pairs, hashable like the rest
        default = tuple(sorted(default.items()))
    return field(default=default, metadata={"check": check, "help": help})


def section(cls):
    """A nested section of the recipe (its defaults come from the section's own settings)."""
    return field(default_factory=cls, metadata={"section": True})


# --- catalog ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CuboidSettings:
    """Cuboid similarity and the class thresholds (paper, Sec. 3.1)."""

    samples: int = setting(10_000, Int(100, 1_000_000), "surface samples per mesh and per cuboid")
    longest_edge: float = setting(10.0, Num(0.0, 1000.0, lo_open=True),
                                  "meshes are scaled so the cuboid's longest edge is this (Mesh R-CNN gt-10)")
    picked_chamfer_max: float = setting(0.1, Num(0.0, 100.0), "picked: Chamfer-L2 at most this ...")
    picked_nc_min: float = setting(0.9, PROB, "... and normal consistency at least this")
    removed_chamfer_max: float = setting(0.5, Num(0.0, 100.0), "removed (near-boxes): Chamfer-L2 at most this ...")
    removed_nc_min: float = setting(0.8, PROB, "... and normal consistency at least this; else distractor")


@dataclass(frozen=True)
class SplitFractions:
    """Train / validation / test fractions over every asset kind (they add up to 1)."""

    train: float = setting(0.7, PROB, "fraction of assets in the train split")
    validation: float = setting(0.15, PROB, "fraction of assets in the validation split")
    test: float = setting(0.15, PROB, "fraction of assets in the test split")

    def as_dict(self) -> dict[str, float]:
        """``{"train": ..., "validation": ..., "test": ...}``."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class CatalogSettings:
    cuboid: CuboidSettings = section(CuboidSettings)
    splits: SplitFractions = section(SplitFractions)


# --- assets, variants, damage ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class AssetSettings:
    gso: tuple = setting([], StrList("path"), "GSO roots: folders of model folders and/or zips")
    hdri: tuple = setting([], StrList("path"), "environment map files (.hdr, .exr) or folders of them")
    shared_across_splits: tuple = setting([], StrList(choices=SHAREABLE),
                                          "asset kinds every split may use (default: none; all kinds are split)")


@dataclass(frozen=True)
class VariantSettings:
    """Anisotropically scaled variants of every picked model."""

    per_model: int = setting(10, Int(1, 1000), "scaled variants per picked model")
    scale_low: float = setting(0.5, Num(0.0, 100.0, lo_open=True), "per-axis factor ~ triangular(low, ...")
    scale_mode: float = setting(1.0, Num(0.0, 100.0, lo_open=True), "... mode, ...")
    scale_high: float = setting(2.0, Num(0.0, 100.0, lo_open=True), "... high)")


#: Largest bulge the damage gate may allow: the validator accepts a damaged mesh up to this far
#: outside its original box (``core.tolerances.DAMAGED_INSIDE_TOL``).
MAX_BULGE_LIMIT = 1.3


@dataclass(frozen=True)
class DamageSettings:
    """Drops of scaled variants (presets/damage/) and the gates a kept frame must pass."""

    preset: str = setting("paper", Str("preset"), "damage preset (presets/damage/NAME.json or user:NAME)")
    per_model: int = setting(2, Int(0, 1000), "damaged models per picked model")
    volume_min: float = setting(0.75, Num(0.0, 1.0, lo_open=True), "keep a frame with volume ratio >= this ...")
    volume_max: float = setting(0.9, Num(0.0, 1.0, lo_open=True), "... and <= this")
    max_retries: int = setting(4, Int(0, 50), "re-drops (derived seeds) after a drop fails the gates")
    max_bulge: float = setting(MAX_BULGE_LIMIT, Num(1.0, MAX_BULGE_LIMIT),
                               "reject a drop whose mesh bulges past this multiple of its original box")
    sim_fps: int = setting(24, Int(1, 1000), "simulation frames per second (the drop's time step)")
    mechanisms: tuple = setting({}, Weights(), "damage presets (drops, crushes, impacts) and the share of damaged "
                                "models each makes, e.g. {\"paper\": 0.5, \"crush_stack\": 0.25, "
                                "\"impact_rod\": 0.25}; {}: damage.preset alone")
    sim_size_m: float = setting(0.35, Num(0.0, 5.0), "simulate every drop with the box's longest edge at this "
                                "size, scaled back after (0: at its true size)")

    @property
    def window(self) -> tuple[float, float]:
        """The volume window ``(volume_min, volume_max)``."""
        return (self.volume_min, self.volume_max)


# --- look -------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TextureSettings:
    """The baked cardboard boards and how often a target wears one."""

    count: int = setting(230, Int(0, 100_000), "cardboard boards to bake")
    size: int = setting(1024, Int(16, 8192), "board size in pixels")
    samples: int = setting(4, Int(1, 4096), "bake samples per texel")
    cardboard_p: float = setting(0.6, PROB, "probability that cardboard replaces a target's own texture")
    composite_size: int = setting(1024, Int(16, 8192), "size of a target's painted texture without an original")
    presets: tuple = setting(["brown_corrugated", "white_mailer", "grey_recycled"], StrList("preset"),
                             "cardboard presets the boards are drawn from")


@dataclass(frozen=True)
class DecalSettings:
    """Decals per target: 0-3 logos; one shipping label with p = 0.6; 0-2 fragile labels with p = 0.4."""

    logos: tuple = setting([0, 3], Range(Int(0, 20)), "logos per target: [low, high]")
    shipping_p: float = setting(0.6, PROB, "probability of one shipping label")
    fragile: tuple = setting([0, 2], Range(Int(0, 20)), "fragile labels per target: [low, high] ...")
    fragile_p: float = setting(0.4, PROB, "... with this probability")
    max_face_fraction: float = setting(0.85, Num(0.05, 1.0),
                                       "a decal spans at most this fraction of its face's shorter side")


# --- scenes, render, plan, release -----------------------------------------------------------------------------

@dataclass(frozen=True)
class SceneSettings:
    per_group: int = setting(200, Int(1, 1_000_000), "scenes per group of similar picked models (when scenes.count is 0)")
    count: int = setting(0, Int(0, 10_000_000), "total scenes, split by catalog.splits and spread evenly over each "
                                                "split's groups (0: scenes.per_group per group)")
    damaged_fraction: float = setting(0.5, PROB, "probability that a scene's target is a damaged model")
    preset: str = setting("paper", Str("preset"), "scene preset (presets/scenes/NAME.json or user:NAME)")
    place_tries: int = setting(50, Int(1, 10_000), "placement tries of a distractor before it is left out")
    occluder_tries: int = setting(60, Int(1, 10_000), "tries to place a distractor in front of the target")
    footprint_gap_m: float = setting(0.01, Num(0.0, 1.0), "least gap between footprints on the ground (m)")


@dataclass(frozen=True)
class RenderSettings:
    """Cycles settings of every scene (recorded in each spec) and of the render run."""

    width: int = setting(1080, Int(16, 16384), "image width (px)")
    height: int = setting(720, Int(16, 16384), "image height (px)")
    samples: int = setting(128, Int(1, 65536), "Cycles samples per pixel (at most, with adaptive sampling)")
    adaptive_threshold: float = setting(0.0, Num(0.0, 1.0), "Cycles adaptive sampling noise threshold (0: off)")
    denoise: bool = setting(False, Bool(), "OpenImageDenoise on the render")
    threads: int = setting(0, Int(0, 1024), "Cycles threads per worker (0: the worker's share of the cores)")
    device: str = setting("cpu", Str("text", DEVICES),
                          "render device (cpu by default, so a release is reproducible on any node)")
    voxel_res: int = setting(32, Int(8, 256), "binvox occupancy grid of each GT mesh: cells per side")
    damage_mask: bool = setting(True, Bool(), "write damage_mask.png per scene: the target's pixels whose surface "
                                              "lies more than 3 mm from its cuboid (1) or shows a water stain, a "
                                              "scuff or a torn label (2); none on an intact box")
    envmap_cache_mib: float = setting(1024.0, Num(0.0, 1_000_000.0),
                                      "decoded env maps a worker keeps between scenes (MiB; 0: none)")
    cores_per_worker: int = setting(8, Int(1, 1024),
                                    "render workers by default: one per this many cores (Cycles uses the threads)")


@dataclass(frozen=True)
class PlanSettings:
    max_failed_fraction: float = setting(0.0, PROB,
                                         "a stage (variants, damage) may fail for at most this fraction of items")


@dataclass(frozen=True)
class ReleaseSettings:
    max_clipped_fraction: float = setting(0.05, PROB,
                                          "release refuses an image with more clipped (white) pixels than this")


@dataclass(frozen=True)
class Recipe:
    """A release recipe: the paper's defaults, changed by a manifest file, ``--set`` or the panels."""

    name: str = setting("parcel3d", Str("component"), "release name (datasheet, info)")
    seed: int = setting(0, Int(0, 2**32 - 1), "release seed: every scene's seed derives from (seed, index)")
    assets: AssetSettings = section(AssetSettings)
    catalog: CatalogSettings = section(CatalogSettings)
    variants: VariantSettings = section(VariantSettings)
    scenes: SceneSettings = section(SceneSettings)
    damage: DamageSettings = section(DamageSettings)
    textures: TextureSettings = section(TextureSettings)
    decals: DecalSettings = section(DecalSettings)
    render: RenderSettings = section(RenderSettings)
    plan: PlanSettings = section(PlanSettings)
    release: ReleaseSettings = section(ReleaseSettings)
    #: Where the recipe came from (a manifest file, a resolved manifest, or None for the defaults);
    #: not part of the recipe's value (``to_dict``, equality).
    source: str | None = field(default=None, compare=False, metadata={"private": True})

    # --- views -----------------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The recipe as plain JSON values (lists, not tuples), in declaration order; no ``source``."""
        return _to_dict(self)

    def get(self, dotted: str) -> Any:
        """A value by its dotted key, e.g. ``recipe.get("render.width")``."""
        node = self
        for part in dotted.split("."):
            node = getattr(node, part)
        return _plain(node, declared().get(dotted))

    def with_values(self, values: dict[str, Any], source: str = "the panels") -> "Recipe":
        """A copy with ``{dotted key: value}`` changed, each value checked as ``--set`` checks it."""
        from .manifest import recipe_from_dict

        doc = self.to_dict()
        for key, value in values.items():
            parts = key.split(".")
            node = doc
            for p in parts[:-1]:
                node = node[p]
            node[parts[-1]] = _plain(value, declared().get(key))
        return recipe_from_dict(doc, source)

    def with_seed(self, seed: int) -> "Recipe":
        return self.with_values({"seed": int(seed)}) if int(seed) != self.seed else self


def _plain(value, f=None):
    """A stored value as plain JSON: Weights pairs as an object, other tuples as lists."""
    if f is not None and isinstance(f.metadata.get("check"), Weights) and isinstance(value, tuple):
        return dict(value)  # anything else is left for Weights.check to accept or refuse
    return list(value) if isinstance(value, tuple) else value


def _to_dict(obj) -> dict:
    out = {}
    for f in dataclasses.fields(obj):
        if f.metadata.get("private"):
            continue
        value = getattr(obj, f.name)
        out[f.name] = _to_dict(value) if dataclasses.is_dataclass(value) else _plain(value, f)
    return out


def declared(cls=Recipe, prefix: str = "") -> dict[str, dataclasses.Field]:
    """Every key of the recipe: ``{dotted key: its field}`` (sections flattened)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.metadata.get("private"):
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        if f.metadata.get("section"):
            out.update(declared(f.default_factory, key))
        else:
            out[key] = f
    return out


def build(cls, doc: dict, source: str | None = None):
    """A section (or the Recipe) from a complete, already checked dict."""
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.metadata.get("private"):
            continue
        value = doc[f.name]
        if f.metadata.get("section"):
            value = build(f.default_factory, value)
        elif isinstance(value, list):
            value = tuple(value)
        elif isinstance(value, dict):
            value = tuple(sorted(value.items()))
        kwargs[f.name] = value
    if cls is Recipe:
        kwargs["source"] = source
    return cls(**kwargs)
