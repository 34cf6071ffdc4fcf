"""``farm envmaps`` re-renders a map exactly when its recipe or its EXR changed (the renderer is a stub here)."""

import os
import sys
import types

import numpy as np
import pytest

from farm.stages import envmaps as stage
from parcel3d.core.envmaps import rooms as envmap_rooms
from parcel3d.core.assets import splits


@pytest.fixture
def renders(monkeypatch):
    """Replace the Cycles renderer by a stub writing a tiny EXR; return the list of maps it rendered."""
    import OpenEXR

    done = []

    def render_envmap(name, path, size, samples, threads):
        assert threads == (os.cpu_count() or 1)  # the one process every call below asks for has every core
        done.append(name)
        with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                          {"RGB": np.full((4, 8, 3), len(done), np.float32)}) as f:
            f.write(str(path))
        return path

    monkeypatch.setitem(sys.modules, "parcel3d.bl.envmaps", types.SimpleNamespace(render_envmap=render_envmap))
    monkeypatch.setattr(envmap_rooms, "ROOMS", {k: envmap_rooms.ROOMS[k] for k in ("office", "hallway")})
    return done


def test_rerenders_exactly_when_the_recipe_or_the_exr_changes(renders, tmp_path, monkeypatch):
    run = lambda **kw: stage.run_envmaps(tmp_path, workers=1, size=(8, 4), samples=1, **kw)  # noqa: E731
    assert len(run()) == 2 and sorted(renders) == ["hallway", "office"]
    run()
    assert len(renders) == 2  # both current: nothing rendered
    (tmp_path / "office.exr").write_bytes((tmp_path / "office.exr").read_bytes()[:-1] + b"\0")  # edited file
    run()
    assert renders[2:] == ["office"]
    rooms = dict(envmap_rooms.ROOMS)
    rooms["hallway"] = {**rooms["hallway"], "lights": (9, 1.0)}  # another recipe
    monkeypatch.setattr(envmap_rooms, "ROOMS", rooms)
    run()
    assert renders[3:] == ["hallway"]
    stage.run_envmaps(tmp_path, workers=1, size=(16, 8), samples=1)  # another size: both again
    assert sorted(renders[4:]) == ["hallway", "office"]
    (tmp_path / "office.json").unlink()  # no sidecar: never "the file exists"
    stage.run_envmaps(tmp_path, workers=1, size=(16, 8), samples=1)
    assert renders[6:] == ["office"]


def test_code_changes_rerender_and_stale_maps_of_ours_are_removed(renders, tmp_path, monkeypatch):
    stage.run_envmaps(tmp_path, workers=1, size=(8, 4), samples=1)
    monkeypatch.setattr(stage, "code_version", lambda: "another builder")
    (tmp_path / "users_own_map.exr").write_bytes(b"not ours")  # no sidecar of ours: left alone
    monkeypatch.setattr(envmap_rooms, "ROOMS", {"office": envmap_rooms.ROOMS["office"]})
    made = stage.run_envmaps(tmp_path, workers=1, size=(8, 4), samples=1)
    assert made == [str(tmp_path / "office.exr")] and renders[2:] == ["office"]
    assert not (tmp_path / "hallway.exr").exists() and not (tmp_path / "hallway.json").exists()
    assert (tmp_path / "users_own_map.exr").read_bytes() == b"not ours"


def test_enough_authored_maps_for_every_split_with_the_demo_seed(demo_recipe):
    names = sorted(envmap_rooms.ROOMS)
    assert 9 <= len(names) <= 12 and {envmap_rooms.ROOMS[n]["kind"] for n in names} == set(envmap_rooms.KINDS)
    fractions = demo_recipe.catalog.splits.as_dict()
    assigned = splits.assign(names, int(demo_recipe.seed), "env", fractions)  # as the registry does
    counts = {s: list(assigned.values()).count(s) for s in fractions}
    assert all(n >= 1 for n in counts.values()), counts
