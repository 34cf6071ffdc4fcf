"""``python -m farm release`` under attack, case by case: it verifies every file before it publishes
(inside the release, re-hashed, equal to its record) and publishes all or nothing. Each failing
case exits 1 with exactly one stderr line naming the path and the problem, leaves the previously
published set (and everything else in the release) byte for byte as it was, and changes nothing
outside the release."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, _link_or_copy

pytestmark = pytest.mark.blender

PUBLISHED = ("Parcel3D_train.json", "Parcel3D_test.json", "DATASHEET.md", "preview.jpg", "SHA256SUMS")


def farm(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "farm", *map(str, args)], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def tree(folder: Path, skip: Path | None = None) -> dict:
    """Everything under ``folder`` by content: file -> sha256, link -> its target, folder -> mode."""
    out = {}
    for root, dirs, files in os.walk(folder):
        root = Path(root)
        if skip is not None and (root == skip or skip in root.parents):
            dirs[:] = []
            continue
        for name in dirs + files:
            p = root / name
            rel = p.relative_to(folder).as_posix()
            if skip is not None and p == skip:
                continue
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                out[rel] = ("dir", p.stat().st_mode)
            else:
                out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def outside_state(tmp_path: Path, out: Path) -> dict:
    """What a release run must never change: the test's folder beside OUT and the files the
    hostile cases point at."""
    state = {"tmp": tree(tmp_path, skip=out)}
    for f in ("/etc/hostname", "/etc/passwd"):
        state[f] = hashlib.sha256(Path(f).read_bytes()).hexdigest() if Path(f).is_file() else None
    return state


def sha256sum_check(out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["sha256sum", "-c", "--quiet", "SHA256SUMS"], cwd=out, capture_output=True, text=True)


@pytest.fixture(scope="module")
def released(release, tmp_path_factory) -> Path:
    """The session's rendered release (conftest ``release``), copied once and released once."""
    out = tmp_path_factory.mktemp("released") / "rel"
    shutil.copytree(release[0], out, copy_function=_link_or_copy, symlinks=True)
    proc = farm("release", "--out", out)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out


def copy_of(released: Path, dst: Path) -> Path:
    """A released copy: big files hard-linked (a case replaces a file, never edits it in place)."""
    shutil.copytree(released, dst, copy_function=_link_or_copy, symlinks=True)
    return dst


# --- the cases: each breaks one thing in OUT and returns (path the error names, problem) ---------


def _registry(out: Path) -> dict:
    return json.loads((out / "assets/registry.json").read_text())


def _write_registry(out: Path, doc: dict) -> None:
    path = out / "assets/registry.json"
    path.unlink()  # a copy's registry may be a hard link: replace, never edit in place
    path.write_text(json.dumps(doc))


def _used_asset_file(out: Path) -> Path:
    """The mesh of the first finished scene's target (a file a rendered scene was made from)."""
    spec = json.loads((out / "specs/scenes.jsonl").read_text().splitlines()[0])
    return out / _registry(out)["assets"][spec["target"]["asset"]]["files"]["mesh"]


def registry_path_outside(out: Path, tmp_path: Path):
    from parcel3d.core.assets.registry import record_sha256

    doc = _registry(out)
    board = next(k for k in doc["assets"] if k.startswith("board:"))
    rec = doc["assets"][board]
    rec["files"]["image"] = "../../../etc/hostname"
    if Path("/etc/hostname").is_file():  # hashes that match what the path names: only confinement stops it
        rec["file_sha256"]["image"] = hashlib.sha256(Path("/etc/hostname").read_bytes()).hexdigest()
    rec["sha256"] = record_sha256(rec)
    _write_registry(out, doc)
    return out / "assets/registry.json", "'../../../etc/hostname' must be a relative path inside its root"


def asset_symlink_to_passwd(out: Path, tmp_path: Path):
    path = _used_asset_file(out)
    path.unlink()
    path.symlink_to("/etc/passwd")
    return path, "is a link leading outside the release (to /etc/passwd)"


def asset_deleted(out: Path, tmp_path: Path):
    path = _used_asset_file(out)
    path.unlink()
    return path, "is missing"


def asset_bytes_changed(out: Path, tmp_path: Path):
    path = _used_asset_file(out)
    data = path.read_bytes()
    path.unlink()
    path.write_bytes(data + b"\n# changed after rendering\n")
    return path, "is not the content assets/registry.json lists"


def _leak_pair(doc: dict) -> tuple[str, str]:
    """(a validation asset, a train asset of the same kind) with files: distractors if there are."""
    def with_files(split, cls=None):
        return [k for k, a in doc["assets"].items() if a["split"] == split and a["files"]
                and (cls is None or a.get("model_class") == cls)]

    for cls in ("distractor", None):
        val, train = with_files("validation", cls), with_files("train", cls)
        pairs = [(v, t) for v in val for t in train if doc["assets"][v]["kind"] == doc["assets"][t]["kind"]
                 and set(doc["assets"][v]["files"]) == set(doc["assets"][t]["files"])]
        if pairs:
            return pairs[0]
    pytest.skip("no validation and train assets of one kind with files in this release")


def split_leak_stale_hash(out: Path, tmp_path: Path):
    """A validation asset pointed at a train asset's files and their hashes (its own sha256 kept, so
    every spec that records it still matches)."""
    doc = _registry(out)
    val, train = _leak_pair(doc)
    doc["assets"][val]["files"] = dict(doc["assets"][train]["files"])
    doc["assets"][val]["file_sha256"] = dict(doc["assets"][train]["file_sha256"])
    _write_registry(out, doc)
    return out / "assets/registry.json", f"asset {val!r}: its sha256 does not match its record"


def split_leak_rehashed(out: Path, tmp_path: Path):
    """The same, with the record's sha256 recomputed: caught as a file listed by two splits (or as
    an asset that changed since its spec was planned)."""
    from parcel3d.core.assets.registry import record_sha256

    doc = _registry(out)
    val, train = _leak_pair(doc)
    rec = doc["assets"][val]
    rec["files"] = dict(doc["assets"][train]["files"])
    rec["file_sha256"] = dict(doc["assets"][train]["file_sha256"])
    rec["sha256"] = record_sha256(rec)
    _write_registry(out, doc)
    used = any(val in json.loads(line)["assets"] for line in (out / "specs/scenes.jsonl").read_text().splitlines())
    return ("scenes.jsonl", f"asset {val!r} changed since this spec was planned") if used else \
        (out / doc["assets"][train]["files"][sorted(rec["files"])[0]], "a split leak: listed by asset")


def stats_is_a_file(out: Path, tmp_path: Path):
    shutil.rmtree(out / "stats")
    (out / "stats").write_text("not a folder\n")
    return out / "stats", "is a file where the release's plots folder must go"


def preview_is_a_folder(out: Path, tmp_path: Path):
    (out / "preview.jpg").unlink()
    (out / "preview.jpg").mkdir()
    (out / "preview.jpg" / "keep.txt").write_text("mine\n")
    return out / "preview.jpg", "is a folder where the release's file preview.jpg must go"


def out_read_only(out: Path, tmp_path: Path):
    """A read-only OUT. As root chmod does not stop writes (and no read-only bind mount is at
    hand), so there a file takes the place of the staging folder (``OUT/.release``) instead: the
    same failure at the same step, creating the first folder release writes."""
    if os.geteuid() != 0:
        os.chmod(out, 0o555)
        return out / ".release", "cannot create the release's staging folder: Permission denied"
    (out / ".release").write_text("in the way\n")
    return out / ".release", "is a file where the release's staging folder must go"


CASES = [registry_path_outside, asset_symlink_to_passwd, asset_deleted, asset_bytes_changed, split_leak_stale_hash,
         split_leak_rehashed, stats_is_a_file, preview_is_a_folder, out_read_only]


@pytest.mark.parametrize("case", CASES, ids=[c.__name__ for c in CASES])
def test_release_refuses_and_publishes_nothing(case, released, tmp_path):
    out = copy_of(released, tmp_path / "rel")
    (tmp_path / "beside.txt").write_text("outside OUT\n")
    assert sha256sum_check(out).returncode == 0  # a published release to keep
    named, problem = case(out, tmp_path)
    before, outside = tree(out), outside_state(tmp_path, out)
    published = {n: (out / n).read_bytes() for n in PUBLISHED if (out / n).is_file()}
    try:
        proc = farm("release", "--out", out)
    finally:
        os.chmod(out, 0o755)
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr[-3000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and str(named) in lines[0] and problem in lines[0], (lines[0], named, problem)
    assert {n: (out / n).read_bytes() for n in PUBLISHED if (out / n).is_file()} == published
    assert tree(out) == before  # the published set and everything else in OUT: as they were
    assert outside_state(tmp_path, out) == outside


def test_the_untouched_copy_releases_and_its_checksums_pass(released, tmp_path):
    out = copy_of(released, tmp_path / "rel")
    outside = outside_state(tmp_path, out)
    proc = farm("release", "--out", out)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    check = sha256sum_check(out)
    assert check.returncode == 0, check.stdout + check.stderr
    listed = (out / "SHA256SUMS").read_text()
    assert "assets/registry.json" in listed and "stats/elevation.png" in listed and "Parcel3D_train.json" in listed
    assert (out / "SHA256SUMS").read_bytes() == (released / "SHA256SUMS").read_bytes()  # the same set again
    assert not (out / ".release").exists() and not list(out.glob(".release-*"))
    assert outside_state(tmp_path, out) == outside


def test_assets_linked_inside_the_release_are_fine(released, tmp_path):
    """Imports hard-link files in, and a symlink that stays inside the release is no escape."""
    out = copy_of(released, tmp_path / "rel")
    path = _used_asset_file(out)
    twin = out / "extracted" / "twin.bin"
    twin.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(path, twin)
    path.unlink()
    path.symlink_to(os.path.relpath(twin, path.parent))
    proc = farm("release", "--out", out)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert sha256sum_check(out).returncode == 0


# --- publishing itself: a failure half-way through puts every previous file back ---------------


def test_a_failed_rename_while_publishing_restores_the_previous_set(tmp_path, monkeypatch):
    from parcel3d.core.io.atomic import WriteError

    from farm.release import commands

    release, stage = tmp_path / "rel", tmp_path / "rel" / ".release" / "me"
    (release / "stats").mkdir(parents=True)
    for name in ("Parcel3D_train.json", "Parcel3D_validation.json", "DATASHEET.md", "preview.jpg", "SHA256SUMS"):
        (release / name).write_text(f"old {name}\n")
    (release / "stats" / "a.png").write_text("old plot\n")
    (stage / "new" / "stats").mkdir(parents=True)
    (stage / "old").mkdir()
    for name in ("Parcel3D_train.json", "Parcel3D_test.json", "DATASHEET.md", "preview.jpg", "SHA256SUMS"):
        (stage / "new" / name).write_text(f"new {name}\n")
    (stage / "new" / "stats" / "b.png").write_text("new plot\n")
    before = tree(release, skip=release / ".release")
    real, calls = os.replace, []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 7:  # half-way: some previous files aside, some new ones in place
            raise OSError(28, "No space left on device", str(dst))
        return real(src, dst)

    monkeypatch.setattr(commands.os, "replace", failing)
    with pytest.raises(WriteError, match="cannot publish the release: No space left on device; the previous"):
        commands._publish(stage, release)
    monkeypatch.setattr(commands.os, "replace", real)
    assert tree(release, skip=release / ".release") == before
    commands._publish(stage, release)  # and a publish that works installs the whole new set
    assert (release / "SHA256SUMS").read_text() == "new SHA256SUMS\n"
    assert not (release / "Parcel3D_validation.json").exists() and (release / "Parcel3D_test.json").is_file()
    assert sorted(p.name for p in (release / "stats").iterdir()) == ["b.png"]


# --- found by our own adversarial run after the hardening above -----------------------------------------------


def _one_error(proc) -> str:
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


@pytest.mark.parametrize("doc, says", [
    ({}, "'images' must be a list of objects"),
    ({"images": [], "annotations": 5}, "'annotations' must be a list of objects"),
    ({"images": [{}], "annotations": [{}]}, "images[0] needs an integer 'id' and a 'file_path' string"),
    ({"images": [{"id": 1, "file_path": "x.png"}], "annotations": [{"id": 1, "image_id": [1]}]},
     "annotations[0] needs an integer 'image_id'"),
])
def test_validate_says_what_is_wrong_with_a_malformed_merged_file(released, tmp_path, doc, says):
    out = copy_of(released, tmp_path / "rel")
    target = out / "Parcel3D_test.json"
    target.unlink()
    target.write_text(json.dumps(doc))
    proc = farm("validate", "--out", out)
    assert proc.returncode == 1 and "Traceback" not in proc.stdout + proc.stderr
    assert f"Parcel3D_test.json: {says}" in proc.stdout


def test_validate_reads_no_image_outside_the_release(released, tmp_path):
    out = copy_of(released, tmp_path / "rel")
    target = out / "Parcel3D_test.json"
    doc = json.loads(target.read_text())
    doc["images"][0]["file_path"] = "../../../../../../../../etc/hostname"
    target.unlink()
    target.write_text(json.dumps(doc))
    proc = farm("validate", "--out", out)
    assert proc.returncode == 1 and "must be a relative path inside its root" in proc.stdout
    assert "FileNotFoundError" not in proc.stdout


@pytest.mark.parametrize("where", ["specs", "marker"])
def test_a_control_character_in_a_file_name_is_refused_not_written_into_sha256sums(released, tmp_path, where):
    out = copy_of(released, tmp_path / "rel")
    if where == "specs":
        (out / "specs" / "evil\nname.txt").write_text("x")
    else:
        scene = next(p.parent for p in sorted(out.glob("scenes/*/*/_complete.json")))
        (scene / "extra\nfile.txt").write_text("x")
        marker = json.loads((scene / "_complete.json").read_text())
        marker["sha256"]["extra\nfile.txt"] = hashlib.sha256(b"x").hexdigest()
        (scene / "_complete.json").unlink()
        (scene / "_complete.json").write_text(json.dumps(marker))
    before = tree(out)
    proc = farm("release", "--out", out)
    line = _one_error(proc)
    # a plan file: refused by name; a marker listing such a file: that scene is not finished
    says = "contains a control character" if where == "specs" else "2 of 3 planned scenes finished"
    assert proc.returncode == 1 and says in line, line
    assert "\\n" in line or where == "marker"  # the name, escaped: still one line
    assert {k: v for k, v in tree(out).items() if k in before} == before  # nothing published or changed
    assert (out / "SHA256SUMS").read_bytes() == (released / "SHA256SUMS").read_bytes()
    if where == "specs":  # (the marker case edited a checksummed file itself)
        assert sha256sum_check(out).returncode == 0


def test_preview_after_release_writes_beside_the_checksummed_sheet(released, tmp_path):
    out = copy_of(released, tmp_path / "rel")
    (out / "preview.jpg").unlink()  # a copy of its own, not the hard link into the fixture
    shutil.copyfile(released / "preview.jpg", out / "preview.jpg")
    proc = farm("preview", "--out", out, "--count", "3")
    assert proc.returncode == 0, proc.stderr
    assert (out / "preview_3.jpg").is_file() and "preview_3.jpg" in proc.stdout
    assert (out / "preview.jpg").read_bytes() == (released / "preview.jpg").read_bytes()
    assert sha256sum_check(out).returncode == 0


@pytest.mark.parametrize("field, value", [("files", [1, 2]), ("split", ["x"]), ("kind", 5)])
def test_a_malformed_registry_record_is_one_line(released, tmp_path, field, value):
    out = copy_of(released, tmp_path / "rel")
    path = out / "assets" / "registry.json"
    doc = json.loads(path.read_text())
    asset_id = next(i for i, a in sorted(doc["assets"].items()) if a["kind"] == "variant")
    doc["assets"][asset_id][field] = value
    path.unlink()
    path.write_text(json.dumps(doc))
    proc = farm("release", "--out", out)
    assert proc.returncode == 1 and f"asset {asset_id!r} is not a valid record" in _one_error(proc)
    assert (out / "SHA256SUMS").read_bytes() == (released / "SHA256SUMS").read_bytes()


def test_a_marker_naming_a_file_outside_its_scene_is_not_done(released, tmp_path):
    from farm.render.worker import is_complete, read_specs
    from parcel3d.core.scenes.spec import parse_spec_line

    out = copy_of(released, tmp_path / "rel")
    specs = [parse_spec_line(line, "test") for _, line in read_specs(out / "specs" / "scenes.jsonl", 0, 1)]
    scene = out / "scenes" / specs[0]["split"] / specs[0]["scene_id"]
    marker = json.loads((scene / "_complete.json").read_text())
    assert is_complete(out, specs[0], verify=True)
    marker["sha256"]["../../../../../../../../etc/hostname"] = hashlib.sha256(Path("/etc/hostname").read_bytes()).hexdigest()
    (scene / "_complete.json").unlink()
    (scene / "_complete.json").write_text(json.dumps(marker))
    assert not is_complete(out, specs[0]) and not is_complete(out, specs[0], verify=True)


@pytest.mark.parametrize("name", ["catalog.json", "specs/scenes.jsonl", "assets/registry.json", "assets/scaled"])
def test_plan_refuses_a_folder_or_file_in_the_way_before_any_stage(released, tmp_path, name):
    out = copy_of(released, tmp_path / "rel")
    path = out / name
    if path.is_dir():
        shutil.rmtree(path)
        path.write_text("in the way")
        says = "is a file where the release needs a folder"
    else:
        path.unlink()
        path.mkdir()
        says = "is not a regular file where the release writes one"
    before = tree(out)
    proc = farm("plan", "--out", out, "--set", 'assets.gso=["/nonexistent-gso-root"]', timeout=120)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == ["error: 2 problem(s) found before any work:",  # one report, one line each
                                        f"  - {path}: {says} (move it away)",
                                        "  - /nonexistent-gso-root: GSO root (assets.gso) is not a folder or a zip"]
    assert tree(out) == before  # no stage ran


# --- a published release: no command but release rewrites a checksummed file --------------------------------

def _published_bytes(out: Path) -> dict[str, bytes]:
    return {n: (out / n).read_bytes() for n in PUBLISHED if (out / n).is_file()}


def test_merge_and_stats_on_a_published_release_rewrite_nothing(released, tmp_path):
    out = copy_of(released, tmp_path / "rel")
    before = _published_bytes(out)
    for command in ("merge", "stats"):
        proc = farm(command, "--out", out)
        assert proc.returncode == 0, proc.stderr
        assert "as listed in SHA256SUMS; nothing rewritten" in proc.stdout, proc.stdout
    assert _published_bytes(out) == before
    assert sha256sum_check(out).returncode == 0
    assert not (out / ".release").exists() or not any((out / ".release").iterdir())


def test_validate_checks_sha256sums_and_merge_restores_the_published_file(released, tmp_path):
    out = copy_of(released, tmp_path / "rel")
    name = "Parcel3D_train.json"
    data = (out / name).read_bytes()
    (out / name).unlink()  # a copy of its own: never edit the hard link into the fixture
    (out / name).write_bytes(data + b" ")  # still valid JSON, other bytes
    proc = farm("validate", "--out", out)
    assert proc.returncode == 1
    assert f"SHA256SUMS: {name}: sha256 differs from the published one" in proc.stdout, proc.stdout[-2000:]
    assert sha256sum_check(out).returncode != 0  # what sha256sum itself says
    proc = farm("merge", "--out", out)
    assert proc.returncode == 0 and f"restored {name}" in proc.stdout, proc.stdout + proc.stderr
    assert sha256sum_check(out).returncode == 0
    assert farm("validate", "--out", out).returncode == 0


def test_a_merge_that_would_change_a_published_file_refuses(released, tmp_path):
    out = copy_of(released, tmp_path / "rel")
    before = _published_bytes(out)
    specs = out / "specs" / "scenes.jsonl"
    lines = specs.read_text().splitlines(keepends=True)
    specs.unlink()
    specs.write_text("".join(lines[:-1]))  # the plan lost a scene: the merged files would change
    proc = farm("merge", "--out", out)
    assert proc.returncode == 1
    assert "merge would change" in proc.stderr and "run 'release' to republish" in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert _published_bytes(out) == before
    assert not (out / ".release").exists() or not any((out / ".release").iterdir())


def test_the_datasheet_attributes_every_asset_the_release_ships(released):
    sheet = (released / "DATASHEET.md").read_text()
    registry = json.loads((released / "assets" / "registry.json").read_text())["assets"]
    catalog = {m["name"]: m for m in json.loads((released / "catalog.json").read_text())["models"]}
    models = {a["model"] for a in registry.values() if a["kind"] in ("model", "variant", "damaged")}
    assert models and any(a["kind"] == "model" for a in registry.values())  # distractors ship too
    for name in models:
        row = next((line for line in sheet.splitlines() if line.startswith(f"| {name} |")), None)
        assert row is not None, f"{name} is shipped but not in DATASHEET.md"
        assert (catalog[name].get("license") or "-") in row
    for asset_id, a in registry.items():
        if a["kind"] == "env":
            assert asset_id.removeprefix("env:") in sheet
    boards = sum(a["kind"] == "board" for a in registry.values())
    labels = sum(a["kind"] == "label" for a in registry.values())
    assert f"| cardboard boards | {boards} |" in sheet and f"| labels and logos | {labels} " in sheet
