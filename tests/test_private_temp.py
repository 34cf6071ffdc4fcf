"""The farm's Blender sessions write their extension cache only into a temp folder of their own."""

import os
import subprocess
import sys

import pytest

from conftest import REPO

pytestmark = pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX ownership rules (no getuid here)")

PROBE = "import farm, os; print(os.environ['BLENDER_USER_EXTENSIONS'])"


def _folder(tmp_path) -> str:
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_EXTENSIONS"}
    env["TMPDIR"] = str(tmp_path)
    proc = subprocess.run([sys.executable, "-c", PROBE], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_a_planted_symlink_or_foreign_folder_is_not_written_through(tmp_path):
    uid = os.getuid()
    victim = tmp_path / "victim"
    victim.mkdir()
    (tmp_path / f"parcel3d-{uid}").symlink_to(victim)
    got = _folder(tmp_path)
    assert not got.startswith(str(tmp_path / f"parcel3d-{uid}") + os.sep)
    assert os.path.realpath(got).startswith(str(tmp_path)) and not os.path.realpath(got).startswith(str(victim))
    assert list(victim.iterdir()) == []

    (tmp_path / f"parcel3d-{uid}").unlink()
    open_folder = tmp_path / f"parcel3d-{uid}"
    open_folder.mkdir()
    open_folder.chmod(0o777)  # anyone could swap what is inside
    assert not _folder(tmp_path).startswith(str(open_folder) + os.sep)


def test_our_own_folder_is_used_and_private(tmp_path):
    got = _folder(tmp_path)
    base = tmp_path / f"parcel3d-{os.getuid()}"
    assert got == str(base / "blender-extensions")
    assert base.is_dir() and not base.is_symlink() and base.stat().st_mode & 0o777 == 0o700
