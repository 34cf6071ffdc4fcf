"""The release format is documented once (core/release/schema.py), docs/format.md is generated from it, and
a real merged release holds exactly the documented keys; validate checks every record against it."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from parcel3d.core import layout
from parcel3d.core.release import format_doc, omni3d, schema, schema_check

REPO = Path(__file__).resolve().parent.parent
DOC = REPO / "docs" / "format.md"
REGENERATE = "PYTHONPATH=blender_addon .venv/bin/python -m parcel3d.core.release.format_doc > docs/format.md"


# --- without Blender ------------------------------------------------------------------------------

def test_format_md_is_the_generated_text():
    assert DOC.read_text(encoding="utf-8") == format_doc.markdown(), \
        f"docs/format.md differs from format_doc.markdown(): regenerate it with `{REGENERATE}` (from the repository root)"


def test_format_md_links_to_files_and_headings_that_exist():
    text = format_doc.markdown()
    anchors, seen = set(), {}
    for title in re.findall(r"^#+ (.+)$", text, flags=re.M):  # GitHub's heading ids
        slug = re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")
        anchors.add(slug if slug not in seen else f"{slug}-{seen[slug]}")
        seen[slug] = seen.get(slug, 0) + 1
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert links
    for link in links:
        path, _, anchor = link.partition("#")
        if path:
            assert (DOC.parent / path).is_file(), f"docs/format.md links to {link}, which the project does not ship"
        else:
            assert anchor in anchors, f"docs/format.md links to #{anchor}, which is no heading of it"
    assert "DESIGN.md" not in text and "../shared" not in text
    nav = (REPO / "docs" / "annotations.md").read_text(encoding="utf-8").splitlines()[2]
    pages = lambda line: set(re.findall(r"\]\(([^)]+)\)", line)) - {"format.md"}  # noqa: E731
    assert pages(format_doc.NAV) == pages(nav) and "[Format](format.md)" in format_doc.NAV, "the nav line of the other docs"


def test_the_schema_names_every_key_the_records_are_built_with():
    """The nested records are the spec's (core/scenes/spec.py) and the record builders' (omni3d.py), key for key."""
    from parcel3d.core.scenes import spec

    keys = {kind: {k.name for k in r.keys} for kind, r in schema.RECORDS.items()}
    assert keys["damage"] == set(spec.DAMAGE) and keys["decal"] == set(spec.DECAL)
    assert keys["cardboard"] == set(spec.CARDBOARD) and keys["texture"] == set(spec.TEXTURE_COMPOSED) | {"cardboard"}
    required = {kind: {k.name for k in r.keys if k.required} for kind, r in schema.RECORDS.items()}
    assert required["texture"] == set(spec.TEXTURE_PLAIN)
    assert keys["info"] == set(omni3d.info_record("train", "0")) == required["info"]
    assert all(set(c) == keys["category"] for c in omni3d.CATEGORIES)
    K = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    mask = np.zeros((120, 160), bool)
    mask[50:70, 60:100] = True
    ann = omni3d.annotation_record(ann_id=1, image_id=1, category="normal box", K=K, width=160, height=120,
                                   R_cam=np.eye(3), center_cam=[0, 0, 2.0], dimensions=[0.3, 0.2, 0.4],
                                   visible_mask=mask, unoccluded_pixels=900, depth_error=0.001, lidar_pts=800,
                                   model_path="m", voxel_path="v")
    assert set(ann) <= keys["annotation"] and set(ann["segmentation"]) == keys["rle"]
    image = omni3d.image_record(1, "x/rgb.png", 160, 120, K)
    assert set(image) | {"depth_file", "mask_file", "mask_instances"} == keys["image"] == required["image"]
    assert {f.path for f in schema.SCENE_FILES} >= {layout.RGB, layout.DEPTH, layout.MASK, layout.ANNOTATIONS,
                                                   layout.COMPLETE}
    for r in schema.RECORDS.values():
        for k in r.keys:
            assert set(k.type_list) <= set(schema.JSON_TYPES), (r.kind, k.name)
            assert not k.items or k.items in schema.RECORDS or k.items in schema.JSON_TYPES, (r.kind, k.name)


def test_the_schema_check_names_the_record_and_the_key():
    rle = {"size": [2, 2], "counts": "04"}
    assert schema_check.check_record(rle, "rle", "f.json annotation 7") == []
    assert schema_check.check_record({**rle, "extra": 1}, "rle", "f.json annotation 7") == \
        ["f.json annotation 7: unknown key 'extra'"]
    assert schema_check.check_record({"size": [2, "2"], "counts": 4}, "rle", "w") == \
        ["w: size[1] has the wrong type (string; expected integer)",
         "w: counts has the wrong type (integer; expected string)"]
    assert schema_check.check_record({"size": [2]}, "rle", "w") == ["w: size has length 1, not 2", "w: counts is missing"]
    assert schema_check.check_record({"kind": "cardboard", "compose": True, "cardboard": {"asset": "b", "tile_m": True}},
                               "texture", "w") == ["w: cardboard.tile_m has the wrong type (boolean; expected number)"]
    assert schema_check.check_record({"kind": "cpu"}, "render_device", "w") == []
    assert schema_check.check_record({"kind": "x", "compose": False}, "texture", "w") == []
    assert schema_check.check_record({"kind": "x", "compose": False, "size": [1, 2.5]}, "texture", "w") == \
        ["w: size[1] has the wrong type (number; expected integer)"]
    assert schema_check.check_record([], "render_device", "w") == ["w: render_device is array, not an object"]
    assert schema_check.check_record({"kind": "x", "compose": False, "cardboard": 3}, "texture", "w") == \
        ["w: cardboard has the wrong type (integer; expected object)"]
    assert schema_check.malformed({"size": [2, 2]}, "rle") and not schema_check.malformed({**rle, "x": 0}, "rle")


# --- on the rendered tiny release -----------------------------------------------------------------

def _datasets(out: Path) -> list[tuple[Path, dict]]:
    paths = sorted(out.glob(layout.DATASET_GLOB))
    assert paths
    return [(p, json.loads(p.read_text())) for p in paths]


def _walk(obj, kind: str, path: str, seen: dict) -> list[str]:
    """Problems of ``obj`` against the documentation of ``kind``, walking every level independently of
    schema_check.check_record; ``seen`` collects the documented keys met, by record kind."""
    record = schema.RECORDS[kind]
    out = [f"{path}.{k.name}: required, absent" for k in record.keys if k.required and k.name not in obj]
    for name, value in obj.items():
        key = record.key(name)
        if key is None:
            out.append(f"{path}.{name}: not documented in schema.RECORDS[{kind!r}]")
            continue
        seen.setdefault(kind, set()).add(name)
        leaves = [value]
        while leaves and isinstance(leaves[0], list):
            leaves = [v for x in leaves for v in x]
        for v in leaves:
            if key.items in schema.RECORDS and isinstance(v, dict):
                out += _walk(v, key.items, f"{path}.{name}", seen)
    return out


@pytest.mark.blender
def test_every_key_merge_wrote_is_documented_and_every_required_key_is_there(release, crowded):
    seen: dict = {}
    for out in (release[0], crowded[0]):
        for path, data in _datasets(out):
            assert _walk(data, "dataset", path.name, seen) == []
            assert schema_check.check_dataset(data, path.name) == []
    # what the tiny releases exercise (no damaged box, no GPU: those records are checked above where present)
    assert {"dataset", "info", "image", "mask_instance", "category", "annotation", "rle", "texture",
            "decal"} <= set(seen), sorted(seen)
    assert seen["image"] >= {"depth_file", "mask_file", "mask_instances"}


@pytest.mark.blender
def test_the_scene_annotations_json_is_left_as_rendered(release):
    out, _ = release
    for _, data in _datasets(out):
        for image in data["images"]:
            rec = json.loads((out / Path(image["file_path"]).parent / layout.ANNOTATIONS).read_text())
            assert set(rec) == {"image", "annotations", "spec"}
            assert {**rec["image"], "depth_file": image["depth_file"], "mask_file": image["mask_file"],
                    "mask_instances": image["mask_instances"]} == image
            assert not {"depth_file", "mask_file", "mask_instances"} & set(rec["image"])


@pytest.fixture(scope="module")
def crowded(planned, specs, tmp_path_factory):
    """The planned scenes with distractors (the ``release`` fixture has none), rendered and merged."""
    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    from conftest import copy_release, write_plan

    from farm.release.commands import run_merge
    from farm.render.worker import run_worker

    chosen = [s for s in specs if s["distractors"]][:2]
    assert chosen, "the planned release has no scene with distractors"
    out = copy_release(planned, tmp_path_factory.mktemp("crowded") / "rel")
    write_plan(out, chosen)
    summary = run_worker(out / layout.SCENES_JSONL, out)
    assert summary["failed"] == [] and summary["rendered"] == len(chosen)
    run_merge(out)
    return out, len(chosen)


def _check_loader_keys(out: Path) -> tuple[int, int, int]:
    """depth_file, mask_file and mask_instances against the scene files, read independently: OpenEXR for
    the depth, PIL for the mask, the scene's own spec for who is who. Returns (images, distractors listed,
    distractors with pixels in the mask)."""
    import OpenEXR

    checked, distractors, seen = 0, 0, 0
    for _, data in _datasets(out):
        anns = {a["image_id"]: a for a in data["annotations"]}
        for image in data["images"]:
            folder = out / Path(image["file_path"]).parent
            assert (out / image["depth_file"]).resolve() == (folder / layout.DEPTH).resolve()
            assert (out / image["mask_file"]).resolve() == (folder / layout.MASK).resolve()
            assert (out / image["depth_file"]).is_file() and (out / image["mask_file"]).is_file()
            with OpenEXR.File(str(out / image["depth_file"])) as f:
                assert list(f.channels()) == ["Z"]
                assert np.array(f.channels()["Z"].pixels).shape == (image["height"], image["width"])
            with Image.open(out / image["mask_file"]) as im:
                assert im.mode in ("L", "I;16") and im.size == (image["width"], image["height"])
                ids = np.asarray(im)
            present = set(np.unique(ids).tolist()) - {0}
            listed = {m["instance_id"]: m for m in image["mask_instances"]}
            # every pixel value is listed; a listed distractor may have no pixel (hidden, or outside the frame)
            assert present <= set(listed) and 1 in listed, (image["file_path"], present, set(listed))
            seen += len(present - {1})
            spec = json.loads((folder / layout.ANNOTATIONS).read_text())["spec"]
            assert listed[1] == {"instance_id": 1, "kind": "target", "asset": spec["target"]["asset"],
                                 "model": spec["target"]["model"], "annotation_id": anns[image["id"]]["id"]}
            removed = {r["removed_instance"] for r in anns[image["id"]]["occlusion_resamples"]}
            assert {i for i, m in listed.items() if m["kind"] == "distractor"} == \
                {d["instance_id"] for d in spec["distractors"]} - removed
            for d in spec["distractors"]:
                if d["instance_id"] in listed:
                    assert listed[d["instance_id"]] == {"instance_id": d["instance_id"], "kind": "distractor",
                                                        "asset": d["asset"], "model": d["model"],
                                                        "annotation_id": None}
                    distractors += 1
            assert np.array_equal(ids == 1, omni3d.rle.decode(anns[image["id"]]["segmentation"]))
            checked += 1
    return checked, distractors, seen


@pytest.mark.blender
def test_depth_file_mask_file_and_mask_instances_match_the_scene_files(release):
    assert _check_loader_keys(release[0]) == (3, 0, 0)


@pytest.mark.blender
def test_mask_instances_name_the_distractors_of_a_crowded_scene(crowded):
    from parcel3d.core.release.validate import validate_release

    out, n = crowded
    images, distractors, seen = _check_loader_keys(out)
    assert images == n and distractors >= seen >= 1
    assert validate_release(out)[1] == []


@pytest.mark.blender
def test_the_documented_reading_code_runs(release):
    out, _ = release
    path, data = _datasets(out)[0]
    split = data["info"]["split"]
    code = format_doc.READING.replace('"path/to/release", "train"', f"{str(out)!r}, {split!r}")
    assert code != format_doc.READING
    ns: dict = {}
    exec(compile(code + format_doc.READING_RLE, "docs/format.md", "exec"), ns)  # noqa: S102 (our own doc's code)
    image = data["images"][0]
    assert ns["depth"].shape == ns["ids"].shape == (image["height"], image["width"]) and ns["depth"].dtype == np.float32
    assert ns["target"].any() and np.isfinite(ns["depth"][ns["target"]]).all()
    assert np.array_equal(ns["visible"], ns["target"])


@pytest.fixture
def copy(release, tmp_path):
    dst = tmp_path / "release"
    shutil.copytree(release[0], dst)
    return dst


@pytest.mark.blender
def test_validate_names_unknown_keys_wrong_types_and_missing_keys(copy):
    from parcel3d.core.release.validate import validate_release

    path, data = _datasets(copy)[0]
    ann, image = data["annotations"][0], data["images"][0]
    ann["colour"] = "brown"                          # unknown
    ann["visibility"] = "0.9"                        # wrong type
    ann["texture"]["compose"] = 1                    # wrong type, nested
    image["mask_instances"][0]["kind"] = ["target"]  # wrong type in an array item
    del data["images"][-1]["depth_file"]             # missing
    data["info"]["units"] = None                     # wrong type
    path.write_text(json.dumps(data))
    checked, problems = validate_release(copy)
    n = path.name
    assert checked == 3
    assert sorted(problems) == sorted([
        f"{n} annotation {ann['id']}: unknown key 'colour'",
        f"{n} annotation {ann['id']}: visibility has the wrong type (string; expected number)",
        f"{n} annotation {ann['id']}: texture.compose has the wrong type (integer; expected boolean)",
        f"{n} image {image['id']}: mask_instances[0].kind has the wrong type (array; expected string)",
        f"{n} image {data['images'][-1]['id']}: depth_file is missing",
        f"{n} info: units has the wrong type (null; expected string)",
    ]), problems


@pytest.mark.blender
def test_validate_checks_the_mask_paths_and_ids(crowded, tmp_path):
    from parcel3d.core.release.validate import validate_release

    copy = tmp_path / "release"
    shutil.copytree(crowded[0], copy)
    path, data = _datasets(copy)[0]
    pixels = {im["id"]: set(np.unique(np.asarray(Image.open(copy / im["mask_file"]))).tolist()) - {0, 1}
              for im in data["images"]}
    image = next(im for im in data["images"] if pixels[im["id"]])
    gone = sorted(pixels[image["id"]])  # the distractors with pixels, unlisted below
    image["depth_file"] = image["mask_file"]
    image["mask_instances"] = [m for m in image["mask_instances"] if m["kind"] == "target"]
    image["mask_instances"][0]["annotation_id"] = 999
    path.write_text(json.dumps(data))
    problems = validate_release(copy)[1]
    n = f"{path.name} image {image['id']}"
    folder = image["mask_file"][:-len(layout.MASK)]
    assert problems == [f"{n}: depth_file {image['mask_file']!r} is not {folder}{layout.DEPTH}",
                        f"{n}: mask_instances: annotation_id 999 is not an annotation of this image",
                        f"{image['mask_file']}: holds instance ids {gone} that {n} mask_instances does not list"]
