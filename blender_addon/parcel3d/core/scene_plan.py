"""Scene i of a release plan: the same sampling for the farm (every i) and the GUI (one i)."""

from __future__ import annotations

from pathlib import Path
from . import grouping
from .errors import ConfigError
from .parcel_look import LookPools
from .presets import load_preset
from .scene_sampling import damaged_assets, distractor_assets, sample_scene, target_assets

ENV_SUFFIXES = (".hdr", ".exr")


def env_maps(paths: list[str]) -> list[str]:
    """Environment map files from manifest entries (files or folders), sorted."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(str(f) for f in p.iterdir() if f.suffix.lower() in ENV_SUFFIXES)
        elif p.is_file():
            out.append(str(p))
        else:
            raise ConfigError(p, "environment map path does not exist")
    return out


class ScenePlanner:
    """Scene ``index`` of a release: group ``index // scenes.per_group`` of the picked models."""

    def __init__(self, catalog: dict, variants_dir: Path, manifest: dict, damaged_dir: Path | None = None,
                 pools: LookPools | None = None):
        self.manifest, self.pools = manifest, pools
        self.preset = load_preset("scenes", manifest["scenes"]["preset"])
        self.seed = int(manifest["seed"])
        self.targets = target_assets(catalog, variants_dir)
        self.damaged = damaged_assets(catalog, damaged_dir, variants_dir) if damaged_dir else []
        self.distractors = distractor_assets(catalog)
        self.maps = maps = env_maps(manifest["assets"]["hdri"])
        fractions = manifest["catalog"]["splits"]
        self.maps_by_split = {s: [m for m in maps if grouping.split_for(self.seed, "env:" + Path(m).name, fractions) == s]
                              for s in grouping.SPLITS}
        self.groups = sorted({a.group for a in self.targets})
        self.per_group = int(manifest["scenes"]["per_group"])

    def __len__(self) -> int:
        return len(self.groups) * self.per_group

    def scene(self, index: int) -> dict:
        if not 0 <= index < len(self):
            raise ConfigError(None, f"scene index {index} is outside the plan (0..{len(self) - 1})")
        group = self.groups[index // self.per_group]
        pool = [a for a in self.targets if a.group == group]
        split = pool[0].split
        return sample_scene(index=index, seed=self.seed, split=split, targets=pool, distractors=self.distractors,
                            envmaps=self.maps_by_split[split] or self.maps, preset=self.preset,
                            render=self.manifest["render"], damaged=[a for a in self.damaged if a.group == group],
                            damaged_fraction=float(self.manifest["scenes"]["damaged_fraction"]), pools=self.pools)

