"""What ``plan`` checks before any work: everything that needs no catalog, bake or render.

The release folder, every preset the recipe names, the asset roots, and the split coverage of the
asset kinds whose splits are known from names and counts alone (environment maps by file name,
boards by index): a recipe that cannot give every split what it needs stops here, in one report
of every problem, instead of after minutes of baking. The planner checks the same coverage again
on the real registry (groups of models and distractors are known only after the catalog).
"""

from __future__ import annotations

from pathlib import Path

from parcel3d.core.assets.splits import quotas
from parcel3d.core.config.recipe import Recipe
from parcel3d.core.errors import ConfigError, Parcel3DError
from parcel3d.core.names import SPLITS


class PlanProblems(ConfigError):
    """Every problem the checks before work found: one line each."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__(None, f"{len(self.problems)} problem(s) found before any work")

    def __reduce__(self):
        return (type(self), (self.problems,))

    def __str__(self) -> str:
        if len(self.problems) == 1:  # one problem: its own line, as every other error
            return self.problems[0]
        return f"{self.one_line()}:\n" + "\n".join(f"  - {p}" for p in self.problems)


def _coverage(kind: str, n: int, fractions: dict, wanted: list[str], fix: str, noun: str = "asset") -> list[str]:
    """A problem when a pool of ``n`` assets leaves a wanted split without one (the split rule of
    core/assets/splits.py: quotas by the fractions, largest remainder)."""
    counts = quotas(n, fractions)
    empty = [s for s in wanted if not counts[s]]
    if not empty:
        return []
    have = ", ".join(f"{s} {counts[s]}" for s in SPLITS)
    return [f"{kind}: {n} {noun}{'' if n == 1 else 's'} leave split {empty[0]!r} without one ({have}); {fix}"]


def asset_problems(recipe: Recipe) -> list[str]:
    """The asset roots and the splits of environment maps and boards."""
    from .catalog import check_roots
    from .imports import envmap_files

    out = []
    a = recipe.assets
    for roots in ([list(a.gso)] if not a.gso else [[r] for r in a.gso]):
        try:
            check_roots(roots)  # the catalog's own check, for every root
        except Parcel3DError as exc:
            out.append(exc.one_line())
    fractions = recipe.catalog.splits.as_dict()
    wanted = [s for s in SPLITS if fractions[s] > 0]
    shared = set(a.shared_across_splits)
    if a.hdri:
        try:
            names = [f.stem for f in envmap_files(list(a.hdri))]
        except Parcel3DError as exc:
            out.append(exc.one_line())
        else:
            if not names:
                out.append(f"assets.hdri: no .hdr or .exr file in {', '.join(a.hdri)}")
            elif "envmaps" not in shared:
                out += _coverage("assets.hdri", len(names), fractions, wanted,
                                 f"add maps (at least {len(wanted)}, one per split) or "
                                 "--set 'assets.shared_across_splits=[\"envmaps\"]'", "map")
    t = recipe.textures
    if t.count > 0 and t.cardboard_p > 0 and "boards" not in shared:
        out += _coverage("textures.count", t.count, fractions, wanted,
                         f"raise textures.count (>= {len(wanted)} gives every split one) or "
                         "--set 'assets.shared_across_splits=[\"boards\"]'", "board")
    return out


def preflight(recipe: Recipe, out: Path) -> dict:
    """Every check that needs no work; raises :class:`PlanProblems` listing all that failed.
    Returns the scene preset."""
    from .plan import check_presets, check_release_folder

    from ..locks import live_holders

    if Path(out).is_dir():
        renders = live_holders(out, "render-shard-")
        if renders:  # replanning would rewrite what they read: nothing else matters until they finish
            name, holder = renders[0]
            raise ConfigError(out, f"{len(renders)} render(s) running here ({name}: pid {holder.get('pid')} on "
                                   f"{holder.get('host')}); plan after they finish")
    problems, preset = [], None
    fresh = not Path(out).exists()
    try:
        check_release_folder(out)
    except Parcel3DError as exc:
        problems.append(exc.one_line())
    try:
        preset = check_presets(recipe)
    except Parcel3DError as exc:
        problems.append(exc.one_line())
    problems += asset_problems(recipe)
    count = recipe.scenes.count
    fractions = recipe.catalog.splits.as_dict()
    empty = [s for s, n in quotas(count, fractions).items() if fractions[s] > 0 and not n] if count else []
    if empty:  # allowed (a first look), but said: the release will have no such split
        print(f"plan: note: scenes.count {count} gives split(s) {', '.join(empty)} no scene")
    if problems:
        if fresh and Path(out).is_dir() and not any(Path(out).iterdir()):
            Path(out).rmdir()  # made only to probe it: a refused plan leaves nothing behind
        raise PlanProblems(problems)
    return preset
