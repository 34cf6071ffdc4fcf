"""Scene i of a release plan: the same sampling for the farm (every i) and the GUI (one i).

The planner reads only the release's asset registry, its resolved recipe and its scene
preset, so a plan is reproduced exactly from the release folder alone, on any machine. Every
asset a scene of split S uses is of split S (or shared across splits on purpose): a split
without an asset of a kind it needs is an error that says what to add, never a fallback.
"""

from __future__ import annotations

from ..errors import ConfigError
from ..names import SPLITS
from ..look.parcel import LookPools, pools_from_registry
from ..assets.registry import Registry
from ..assets.splits import quotas
from ..config.recipe import Recipe
from .sampling import damaged_assets, distractor_assets, sample_scene, target_assets


def _need(count_by_split: dict[str, int], splits_used: list[str], what: str, fix: str) -> None:
    empty = [s for s in splits_used if not count_by_split.get(s)]
    if empty:
        have = ", ".join(f"{s} {count_by_split.get(s, 0)}" for s in SPLITS)
        raise ConfigError("plan", f"no {what} in split {empty[0]!r} ({have}); {fix}")


class ScenePlanner:
    """Scene ``index`` of a release: ``scenes.per_group`` scenes per group of picked models, or
    ``scenes.count`` in all (see :meth:`_scene_groups`)."""

    def __init__(self, registry: Registry, recipe: Recipe, preset: dict):
        self.recipe, self.preset, self.registry = recipe, preset, registry
        self.seed = recipe.seed
        self.hashes = {i: a["sha256"] for i, a in registry.assets.items()}
        self.targets = target_assets(registry)
        self.damaged = damaged_assets(registry)
        self.distractors = distractor_assets(registry)
        self.groups = sorted({a.group for a in self.targets})
        if not self.groups:
            raise ConfigError("plan", "no scaled variants of picked models: nothing to put in a scene "
                                      "(the catalog has no picked model?)")
        self.split_of = {a.group: a.split for a in self.targets}
        used = sorted({self.split_of[g] for g in self.groups}, key=SPLITS.index)
        self.per_group = recipe.scenes.per_group
        self.damaged_fraction = recipe.scenes.damaged_fraction
        self.maps = {s: registry.ids("env", s) for s in SPLITS}
        self.luminance = {i: (registry.get(i).get("luminance"), registry.get(i).get("background_p95"))
                          for i in registry.ids("env")}
        self.scene_groups = self._scene_groups()
        self.pools = {s: pools_from_registry(registry, s, recipe.textures, recipe.decals) for s in used}
        self._check_splits(used)

    def _check_splits(self, used: list[str]) -> None:
        m, p = self.recipe, self.preset
        if sum(p["target"]["resting"].values()) <= 0:
            raise ConfigError(p.get("_name"), "scene preset: 'target.resting' weights must not all be 0")
        if p["occlusion"]["visibility"][0] < 1.0 - p["occlusion"]["max"]:
            raise ConfigError(p.get("_name"), "scene preset: 'occlusion.visibility' must lie above 1 - occlusion.max "
                                              f"({1.0 - p['occlusion']['max']:g}): such scenes would be re-drawn")
        shared = "set assets.shared_across_splits to share this kind"
        wanted = [s for s in SPLITS if getattr(m.catalog.splits, s) > 0]
        _need({s: sum(self.split_of[g] == s for g in self.groups) for s in SPLITS}, wanted,
              "group of picked models", "add picked models (GSO boxes) or change catalog.splits")
        if self.preset["distractors"]["max"] > 0:
            _need({s: sum(1 for d in self.distractors if d.split in (s, "shared")) for s in SPLITS}, used,
                  "distractor model", f"add non-box models to the GSO roots, set the scene preset's "
                                      f"distractors.max to 0, or {shared} ('distractors')")
        if any(self.maps.values()):
            _need({s: len(v) for s, v in self.maps.items()}, used, "environment map",
                  f"add maps to assets.hdri (at least one per split) or {shared} ('envmaps')")
        if m.textures.count > 0 and m.textures.cardboard_p > 0:
            _need({s: len(p.textures) for s, p in self.pools.items()}, used, "cardboard board",
                  f"raise textures.count (>= 3 gives every split one) or {shared} ('boards')")
        d = m.decals
        for kind, on in (("shipping", d.shipping_p > 0), ("fragile", d.fragile[1] > 0 and d.fragile_p > 0),
                         ("logo", d.logos[1] > 0)):
            if on:
                _need({s: len(p.decals.get(kind, [])) for s, p in self.pools.items()}, used, f"{kind} label",
                      f"{shared} ('labels')")
        if self.damaged_fraction > 0 and m.damage.per_model > 0:
            for g in self.groups:
                if not any(a.group == g for a in self.damaged):
                    raise ConfigError("plan", f"group {g!r} has no damaged model (every drop failed; see the damage "
                                              "summary above) but scenes.damaged_fraction is "
                                              f"{self.damaged_fraction:g}")

    def _scene_groups(self) -> list[str]:
        """The group of every scene. ``scenes.per_group`` each (group after group), or with
        ``scenes.count`` a total: split by ``catalog.splits`` (largest remainder, among the splits that
        have groups) and dealt round-robin over each split's groups, so groups differ by at most one."""
        total = self.recipe.scenes.count
        if not total:
            return [g for g in self.groups for _ in range(self.per_group)]
        fractions = self.recipe.catalog.splits.as_dict()
        have = {s for s in SPLITS if any(self.split_of[g] == s for g in self.groups)}
        counts = quotas(total, {s: fractions[s] if s in have else 0.0 for s in SPLITS})
        out = []
        for s in SPLITS:
            in_split = [g for g in self.groups if self.split_of[g] == s]
            out += [in_split[k % len(in_split)] for k in range(counts[s])] if in_split else []
        return out

    def __len__(self) -> int:
        return len(self.scene_groups)

    def scene(self, index: int) -> dict:
        if not 0 <= index < len(self):
            raise ConfigError(None, f"scene index {index} is outside the plan (0..{len(self) - 1})")
        group = self.scene_groups[index]
        split = self.split_of[group]
        return sample_scene(index=index, seed=self.seed, split=split,
                            targets=[a for a in self.targets if a.group == group],
                            distractors=self.distractors, envmaps=self.maps[split], preset=self.preset,
                            render=self.recipe.render, settings=self.recipe.scenes, hashes=self.hashes,
                            damaged=[a for a in self.damaged if a.group == group] if self.damaged_fraction > 0 else [],
                            damaged_fraction=self.damaged_fraction, pools=self.pools.get(split, LookPools()),
                            env_luminance=self.luminance)


def planner_from_release(release) -> ScenePlanner:
    """The planner of a planned release, from the release folder alone: its registry, its resolved
    recipe and its scene preset (the GUI's Sample Scene; no checkout or asset roots needed)."""
    from pathlib import Path

    from .. import layout
    from ..config.manifest import load_resolved
    from ..io.jsonfile import read_json_object

    release = Path(release)
    recipe = load_resolved(release / layout.RESOLVED_MANIFEST)
    preset = read_json_object(release / layout.SCENE_PRESET, "scene preset")
    return ScenePlanner(Registry.load(release), recipe, preset)
