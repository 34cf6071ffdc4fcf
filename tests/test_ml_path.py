"""The ML user's path: own data and a scene count in one command, checks before work, recipes to
start from, and the loader (plain Python and PyTorch) against an independent read of the files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from parcel3d.core.config.manifest import load_recipe
from parcel3d.core.config.recipe import Recipe, declared
from parcel3d.core.errors import ConfigError, Parcel3DError


def farm(*args, cwd=REPO, timeout=300):
    return subprocess.run([sys.executable, "-m", "farm", *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def _tiny_exr(path: Path) -> Path:
    import OpenEXR

    px = np.ones((4, 8), np.float32)
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"R": px, "G": px, "B": px}) as f:
        f.write(str(path))
    return path


# --- checks before work ---------------------------------------------------------------------------------------

def test_plan_reports_every_problem_before_any_work(tmp_path):
    maps = tmp_path / "maps"
    maps.mkdir()
    _tiny_exr(maps / "a.exr"), _tiny_exr(maps / "b.exr")  # two maps cannot cover three splits
    out = tmp_path / "rel"
    proc = farm("plan", "--gso", "no_such_gso", "--hdri", maps, "--set", "textures.count=2",
                "--set", "scenes.preset=user:nope", "--out", out, cwd=tmp_path)
    assert proc.returncode == 1
    assert "no --manifest: the paper's defaults" in proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert lines[0] == "error: 4 problem(s) found before any work:", proc.stderr
    problems = "\n".join(lines[1:])
    assert f"{tmp_path / 'no_such_gso'}: GSO root (assets.gso) is not a folder or a zip" in problems  # --gso: from the cwd
    assert "assets.hdri: 2 maps leave split 'validation' without one" in problems
    assert "textures.count: 2 boards leave split 'validation' without one" in problems
    assert "scenes preset 'user:nope'" in problems
    assert not out.exists()  # no stage ran, nothing was left behind


def test_envmap_coverage_checked_early_agrees_with_the_registry_split():
    """The early check predicts the registry's own split of env maps (by name), not a rule of its own."""
    from parcel3d.core.assets.splits import assign

    from farm.stages.preflight import _coverage

    fractions = Recipe().catalog.splits.as_dict()
    for n in range(1, 8):
        names = [f"map_{k}" for k in range(n)]
        got = set(assign(names, 0, "env", fractions).values())
        early = _coverage("assets.hdri", n, fractions, list(fractions), "fix")
        assert bool(early) == (got != set(fractions)), (n, got, early)


# --- recipes --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("template", ["paper", "demo", "quick"])
def test_init_writes_a_commented_recipe_that_loads_back(template, tmp_path):
    from farm.tools.init_recipe import template_recipe

    proc = farm("init", tmp_path / "mine", "--from", template)
    assert proc.returncode == 0, proc.stderr
    path = tmp_path / "mine" / "recipe.json"
    doc = json.loads(path.read_text())
    for key in declared():  # every key, each with its comment
        *parents, leaf = key.split(".")
        node = doc
        for p in parents:
            node = node[p]
        assert leaf in node and isinstance(node["$" + leaf], str), key
    loaded = load_recipe(path).to_dict()
    want = template_recipe(template).to_dict()
    want["name"], want["assets"]["gso"], want["assets"]["hdri"] = "mine", [], []
    assert loaded == want
    if template == "paper":
        assert {**loaded, "name": "parcel3d"} == Recipe().to_dict()
    again = farm("init", tmp_path / "mine", "--from", template)
    assert again.returncode == 1 and "exists already (pass --force" in again.stderr


def test_demo_recipe_is_not_a_default():
    """The demo's recipe is named by make demo, never taken silently."""
    from farm.cli.parser import build_parser

    assert build_parser().parse_args(["plan", "--out", "x"]).manifest is None
    assert "--manifest $(MANIFEST)" in (REPO / "Makefile").read_text()
    assert "MANIFEST ?= recipes/demo.json" in (REPO / "Makefile").read_text()


def test_dollar_keys_are_comments_anywhere(tmp_path):
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"render": {"$width": "a note", "width": 320}, "$seed": "x"}))
    assert load_recipe(path).render.width == 320
    path.write_text(json.dumps({"render": {"widht": 320}}))
    with pytest.raises(ConfigError, match="unknown key 'render.widht'"):
        load_recipe(path)


# --- scenes.count ---------------------------------------------------------------------------------------------

def _largest_remainder(n: int, weights: dict[str, float]) -> dict[str, int]:
    total = sum(weights.values())
    exact = {k: n * w / total for k, w in weights.items()}
    out = {k: int(np.floor(v)) for k, v in exact.items()}
    order = sorted(weights, key=lambda k: -(exact[k] - out[k]))
    for k in order[:n - sum(out.values())]:
        out[k] += 1
    return out


@pytest.mark.blender
@pytest.mark.parametrize("count", [10, 23])
def test_scene_count_is_a_total_split_by_fractions_and_balanced(planned, demo_recipe, count):
    from conftest import planner

    recipe = demo_recipe.with_values({"scenes.count": count, "scenes.damaged_fraction": 0.0})
    p = planner(planned, recipe)
    assert len(p) == count
    specs = [p.scene(i) for i in range(count)]
    fractions = recipe.catalog.splits.as_dict()
    have = {p.split_of[g] for g in p.groups}
    want = _largest_remainder(count, {s: fractions[s] for s in fractions if s in have})
    assert {s: sum(x["split"] == s for x in specs) for s in want} == want
    groups = p.scene_groups
    for split in have:
        per_group = [groups.count(g) for g in p.groups if p.split_of[g] == split]
        assert max(per_group) - min(per_group) <= 1, (split, per_group)
    for spec, group in zip(specs, groups):
        assert spec["split"] == p.split_of[group]
    assert p.scene(3) == specs[3]  # scene i depends on (seed, i) only


# --- the loader -----------------------------------------------------------------------------------------------

def _exr_z(path: Path) -> np.ndarray:
    """The depth channel, read with OpenEXR directly (not through the project's reader)."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        return np.array(f.parts[0].channels["Z"].pixels, np.float32)


@pytest.mark.blender
def test_loader_arrays_equal_an_independent_read_of_the_files(release):
    from PIL import Image

    from parcel3d.dataset import Release

    out, chosen = release
    by_index = {s["index"] + 1: s for s in chosen}
    r = Release(out)
    seen = 0
    for split in r.splits:
        data = json.loads((out / f"Parcel3D_{split}.json").read_text())
        view = r.split(split)
        assert len(view) == len(data["images"])
        for sample, im in zip(view, sorted(data["images"], key=lambda i: i["id"])):
            seen += 1
            folder = out / Path(im["file_path"]).parent
            assert np.array_equal(sample.image(), np.asarray(Image.open(out / im["file_path"]).convert("RGB")))
            ids = np.asarray(Image.open(folder / "mask.png")).astype(np.int64)
            assert np.array_equal(sample.instance_ids(), ids)
            z = _exr_z(folder / "depth.exr")
            got = sample.depth()
            assert np.array_equal(np.isinf(got), np.isinf(z)) and np.array_equal(got[np.isfinite(z)], z[np.isfinite(z)])
            assert np.array_equal(sample.K, np.asarray(im["K"], float).reshape(3, 3))
            spec = by_index[im["id"]]
            (obj,) = sample.objects
            visible = ids == spec["target"]["instance_id"]
            assert np.array_equal(obj.mask(), visible)
            ys, xs = np.nonzero(visible)
            assert np.allclose(obj.box_xyxy, [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
            assert obj.label == obj.category_id + 1 == {"normal box": 1, "damaged box": 2}[spec["category"]]
            vertices, faces = obj.mesh()  # camera frame: projects inside the projected 3D box
            uv = vertices @ sample.K.T
            uv = uv[:, :2] / uv[:, 2:]
            x0, y0, x1, y1 = obj.record["bbox2D_proj"]
            assert uv[:, 0].min() >= x0 - 0.5 and uv[:, 0].max() <= x1 + 0.5
            assert uv[:, 1].min() >= y0 - 0.5 and uv[:, 1].max() <= y1 + 0.5
    assert seen == len(chosen)


@pytest.mark.blender
def test_loader_refuses_paths_outside_the_release(release, tmp_path):
    import shutil

    from conftest import _link_or_copy

    from parcel3d.dataset import Release

    out = tmp_path / "rel"
    shutil.copytree(release[0], out, copy_function=_link_or_copy, symlinks=True)
    name = sorted(out.glob("Parcel3D_*.json"))[0]
    doc = json.loads(name.read_text())
    doc["images"][0]["file_path"] = "../outside.png"
    doc["images"][0]["depth_file"] = "/etc/passwd"
    name.unlink()
    name.write_text(json.dumps(doc))
    split = name.stem.removeprefix("Parcel3D_")
    sample = Release(out).split(split)[0]
    with pytest.raises(ConfigError, match="must be a relative path inside its root"):
        sample.image()
    with pytest.raises(ConfigError, match="must be a relative path inside its root"):
        sample.depth()
    missing = next(s for s in ("train", "validation", "test") if s not in Release(out).splits)
    with pytest.raises(Parcel3DError, match=f"no split '{missing}'"):
        Release(out).split(missing)
    (tmp_path / "empty").mkdir()
    with pytest.raises(Parcel3DError, match="no Parcel3D_"):
        Release(tmp_path / "empty")


@pytest.mark.blender
def test_torch_dataset_in_torchvision_convention(release):
    torch = pytest.importorskip("torch", reason="the optional extra torch (make test installs it)")
    from PIL import Image

    from parcel3d.dataset.torch_dataset import ParcelDataset, collate

    out, _ = release
    split = json.loads((out / "Parcel3D_train.json").read_text())
    ds = ParcelDataset(out, "train", depth=True)
    assert len(ds) == len(split["images"])
    image, target = ds[0]
    record = sorted(split["images"], key=lambda i: i["id"])[0]
    ann = next(a for a in split["annotations"] if a["image_id"] == record["id"])
    rgb = np.asarray(Image.open(out / record["file_path"]).convert("RGB"), np.float32) / 255.0
    assert image.shape == (3, record["height"], record["width"]) and image.dtype == torch.float32
    assert np.allclose(image.numpy().transpose(1, 2, 0), rgb)
    assert target["boxes"].tolist() == [ann["bbox2D_tight"]] and target["labels"].tolist() == [ann["category_id"] + 1]
    assert int(target["masks"].sum()) == ann["area"] and target["boxes3d"].shape == (1, 8, 3)
    assert target["depth"].shape == (record["height"], record["width"])
    images, targets = next(iter(torch.utils.data.DataLoader(ds, batch_size=2, collate_fn=collate)))
    assert len(images) == len(targets) == min(2, len(ds))
