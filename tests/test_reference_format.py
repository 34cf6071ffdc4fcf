"""Our merged Omni3D JSON against the real Parcel3D release sample, key for key."""

import json

import pytest

pytestmark = pytest.mark.blender

# Our format replaces the reference's constants by measurements, which changes these JSON types:
MEASURED = {
    "visibility": (bool, float),        # a fraction instead of True
    "truncation": (int, float),         # a fraction instead of 0
    "depth_error": (int, float),        # metres instead of 0
    "segmentation": (list, dict),       # COCO RLE instead of polygons
    "bbox": (list, list), "bbox2D_tight": (list, list),
}


def _json_type(v):
    if isinstance(v, bool):
        return bool
    if isinstance(v, int):
        return int
    return type(v)


def test_keys_and_types_cover_the_reference(shared_dir, release):
    release, _ = release
    ours = json.loads(next(release.glob("Parcel3D_*.json")).read_text())
    ref = json.loads((shared_dir / "reference/parcel3d/parcel3d_train_10.json").read_text())
    assert set(ref) <= set(ours)
    assert set(ref["info"]) <= set(ours["info"]) and ours["info"]["units"] == "metres"
    assert {json.dumps(c, sort_keys=True) for c in ours["categories"]} == \
        {json.dumps(c, sort_keys=True) for c in ref["categories"]}
    for section in ("images", "annotations"):
        ref_rec, our_rec = ref[section][0], ours[section][0]
        missing = set(ref_rec) - set(our_rec)
        assert not missing, f"{section} lacks {sorted(missing)}"
        for key, value in ref_rec.items():
            want = _json_type(value)
            got = _json_type(our_rec[key])
            if key in MEASURED:
                assert (want, got) == MEASURED[key] or want == got, key
            elif want in (int, float) and got in (int, float):
                continue  # JSON numbers
            else:
                assert got == want, f"{section}.{key}: reference {want.__name__}, ours {got.__name__}"
    ann = ours["annotations"][0]
    assert 0 <= ann["visibility"] <= 1 and 0 <= ann["truncation"] <= 1 and ann["depth_error"] < 0.01
    assert set(ann["segmentation"]) == {"size", "counts"}
