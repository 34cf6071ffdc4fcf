import os
import stat
import zipfile

import pytest

from parcel3d.core.errors import ArchiveError
from parcel3d.core.io.safezip import ZipLimits, extract_zip


def make_zip(path, entries, mode=None):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries:
            info = zipfile.ZipInfo(name)
            info.compress_type = zipfile.ZIP_DEFLATED
            if mode is not None:
                info.external_attr = mode << 16
            zf.writestr(info, data)
    return path


def test_good_zip_extracts(tmp_path):
    z = make_zip(tmp_path / "m.zip", [("meshes/model.obj", "v 0 0 0\n"), ("metadata.pbtxt", 'name: "m"')])
    out = extract_zip(z, tmp_path / "out")
    assert (out / "meshes/model.obj").read_text() == "v 0 0 0\n"


@pytest.mark.parametrize("name", ["../evil.txt", "meshes/../../evil.txt", "/etc/evil", "C:/evil.txt", "..\\evil.txt"])
def test_path_escape_rejected_and_nothing_written(tmp_path, name):
    z = make_zip(tmp_path / "bad.zip", [("ok.txt", "fine"), (name, "evil")])
    with pytest.raises(ArchiveError) as err:
        extract_zip(z, tmp_path / "out" / "target")
    assert str(z) in str(err.value)
    assert not (tmp_path / "out" / "target").exists()
    assert not (tmp_path / "evil.txt").exists() and not (tmp_path / "out" / "evil.txt").exists()
    leftovers = list((tmp_path / "out").glob(".*")) if (tmp_path / "out").exists() else []
    assert leftovers == []


def test_symlink_entry_rejected(tmp_path):
    z = make_zip(tmp_path / "link.zip", [("meshes/model.obj", "/etc/passwd")], mode=stat.S_IFLNK | 0o777)
    with pytest.raises(ArchiveError, match="symbolic link"):
        extract_zip(z, tmp_path / "out")


def test_size_and_ratio_limits(tmp_path):
    z = make_zip(tmp_path / "bomb.zip", [("big.bin", b"\0" * 2_000_000)])
    with pytest.raises(ArchiveError, match="compression ratio"):
        extract_zip(z, tmp_path / "a")
    with pytest.raises(ArchiveError, match="over the limit"):
        extract_zip(z, tmp_path / "b", ZipLimits(max_entry_bytes=1000, max_ratio=1e9))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_not_a_zip(tmp_path):
    bad = tmp_path / "junk.zip"
    bad.write_bytes(b"this is not a zip")
    with pytest.raises(ArchiveError, match="not a readable zip") as err:
        extract_zip(bad, tmp_path / "out")
    assert str(bad) in str(err.value)
    assert os.listdir(tmp_path) == ["junk.zip"]


def test_deep_entries_and_a_file_in_the_way_are_one_line_errors_naming_the_zip(tmp_path):
    deep = make_zip(tmp_path / "deep.zip", [("a/" * 2000 + "model.obj", "v 0 0 0\n")])
    with pytest.raises(ArchiveError, match=r"nested 2001 folders deep \(at most 32\)") as err:
        extract_zip(deep, tmp_path / "out" / "deep")
    assert str(err.value).startswith(str(deep)) and "\n" not in str(err.value)
    clash = make_zip(tmp_path / "clash.zip", [("meshes", "a file"), ("meshes/model.obj", "v 0 0 0\n")])
    with pytest.raises(ArchiveError, match=r"entry 'meshes/model.obj' cannot be extracted: .* \(meshes\)") as err:
        extract_zip(clash, tmp_path / "out" / "clash")
    assert str(err.value).startswith(str(clash))
    assert not list((tmp_path / "out").iterdir())  # nothing half-extracted
