"""The cost-by-stage table: what plan, render and release record, and what a bad log does (nothing)."""

from __future__ import annotations

import re

from farm import stage_times
from farm.stage_times import StageClock, recorded, table


def test_stages_are_timed_recorded_per_command_and_tabled_in_release_order(tmp_path):
    release = StageClock(tmp_path, "release")
    release.stages.append(["verify, merge, publish", 2.5])
    release.save()
    plan = StageClock(tmp_path, "plan")
    with plan.stage("catalog"):
        pass
    plan.stages.append(["damage (drops)", 30.0])
    plan.save()
    assert recorded(tmp_path, "plan")["damage (drops)"] == 30.0 and 0 <= recorded(tmp_path, "plan")["catalog"] < 1
    rows = table(tmp_path).splitlines()
    assert rows[0].startswith("cost by stage")
    commands = [r.split()[0] for r in rows[1:-1]]
    assert commands == ["plan", "plan", "plan", "release", "release"]  # plan first, as a release is made
    assert re.fullmatch(r"  plan +\(total\) +30\.0 s", rows[3])
    assert re.fullmatch(r"  all +32\.5 s", rows[-1])
    again = StageClock(tmp_path, "plan")  # a command's latest run replaces its entries, others stay
    again.stages.append(["catalog", 1.0])
    again.save()
    assert recorded(tmp_path, "plan") == {"catalog": 1.0} and recorded(tmp_path, "release")


def test_a_malformed_or_unwritable_log_never_fails_the_command(tmp_path):
    path = tmp_path / "logs" / stage_times.FILE
    path.parent.mkdir()
    for text in ("{not json", "[1, 2]", '{"plan": [["x", "slow"], 3, ["ok", 1.5]], "render": 7}'):
        path.write_text(text)
        assert recorded(tmp_path, "render") == {}
        assert table(tmp_path) in ("", "cost by stage (wall time of each command's latest run):\n"
                                       "  plan       ok                          1.5 s\n"
                                       "  plan       (total)                     1.5 s\n"
                                       "  all                                    1.5 s")
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    (blocked / "logs").write_text("a file where the logs folder goes")
    clock = StageClock(blocked, "plan")
    clock.stages.append(["catalog", 1.0])
    clock.save()  # no exception: the table is only missing
    assert table(blocked) == ""


def test_the_sample_pack_and_the_env_maps_come_first_when_timed_into_the_release(tmp_path):
    """make demo passes --times-to: the commands before plan are part of the release's cost table."""
    import subprocess
    import sys

    from farm.paths import REPO_ROOT

    plan = StageClock(tmp_path, "plan")
    plan.stages.append(["damage (drops)", 3.0])
    plan.save()
    pack = tmp_path / "pack"
    proc = subprocess.run([sys.executable, "-m", "farm", "samplepack", "--out", str(pack), "--times-to", str(tmp_path)],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (pack / "manifest.json").is_file() or any(pack.iterdir())
    rows = table(tmp_path).splitlines()
    assert [r.split()[0] for r in rows[1:-1]] == ["samplepack", "samplepack", "plan", "plan"]
    assert recorded(tmp_path, "samplepack")["build the sample pack"] > 0  # it built 24 models
    assert recorded(tmp_path, "plan") == {"damage (drops)": 3.0}  # the other commands' entries stay
