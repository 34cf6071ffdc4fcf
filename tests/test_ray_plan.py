"""The Ray backend's pure parts: which actors a cluster gets, where a node finds the release, error lines."""

import pytest

from farm.render import mounts
from farm.render.ray_backend import short_reason
from farm.render.ray_plan import Node, nodes_from_ray, plan_slots
from parcel3d.core.errors import ConfigError, Parcel3DError


def _nodes(*spec):
    return [Node(f"n{k}", cpus, gpus) for k, (cpus, gpus) in enumerate(spec)]


def test_cpu_actors_follow_each_nodes_cores():
    slots, note = plan_slots(_nodes((16, 0), (4, 0), (1, 0)), "cpu", None, cores_per_worker=8)
    assert note == ""
    by_node = {}
    for s in slots:
        by_node.setdefault(s.node, []).append(s)
    # two actors of 8 threads on the 16-core node, one of 4 and one of 1 on the small ones
    assert [len(by_node[n]) for n in ("n0", "n1", "n2")] == [2, 1, 1]
    assert [s.threads for s in slots] == [8, 8, 4, 1]
    assert all(s.num_cpus == s.threads and s.num_gpus == 0 for s in slots)  # Ray reserves what Blender uses
    assert all(s.env["PARCEL3D_DEVICE"] == "cpu" for s in slots)
    # the cluster's node CPUs are never oversubscribed
    for n in _nodes((16, 0), (4, 0), (1, 0)):
        assert sum(s.num_cpus for s in by_node[n.id]) <= n.cpus


def test_explicit_workers_split_the_cluster_and_are_placed_by_ray():
    slots, _ = plan_slots(_nodes((8, 0), (8, 0)), "cpu", 4, cores_per_worker=8)
    assert len(slots) == 4 and {s.node for s in slots} == {None} and {s.threads for s in slots} == {4}
    # one worker on a cluster of small nodes: as many threads as the largest node has, so it can be placed
    one, _ = plan_slots(_nodes((1, 0), (2, 0), (1, 0)), "cpu", 1, cores_per_worker=8)
    assert [s.num_cpus for s in one] == [2]
    # three on two 8-core nodes: 5 threads each would leave the third unplaced; 4 lets all three fit
    three, _ = plan_slots(_nodes((8, 0), (8, 0)), "cpu", 3, cores_per_worker=8)
    assert {s.num_cpus for s in three} == {4}
    # more actors than CPUs: said, not left to wait in silence
    _, note = plan_slots(_nodes((2, 0)), "cpu", 3, cores_per_worker=8)
    assert "--workers 3 asks for more actors than the cluster's 2 CPUs" in note


def test_gpu_actors_one_per_gpu_with_the_nodes_cpus_split():
    slots, note = plan_slots(_nodes((16, 2), (8, 0), (6, 1)), "gpu", None, cores_per_worker=8)
    assert note == "" and len(slots) == 3
    assert [(s.node, s.num_gpus, s.threads) for s in slots] == [("n0", 1, 8), ("n0", 1, 8), ("n2", 1, 6)]
    assert {s.env["PARCEL3D_DEVICE"] for s in slots} == {"gpu"}
    # --workers picks GPUs round-robin over the nodes
    two, _ = plan_slots(_nodes((16, 2), (8, 0), (6, 1)), "auto", 2, cores_per_worker=8)
    assert [s.node for s in two] == ["n0", "n2"] and {s.env["PARCEL3D_DEVICE"] for s in two} == {"auto"}
    with pytest.raises(ConfigError, match="3 GPU"):
        plan_slots(_nodes((16, 2), (6, 1)), "gpu", 4, cores_per_worker=8)


def test_no_gpu_in_the_cluster_gpu_is_an_error_auto_falls_back():
    with pytest.raises(ConfigError) as err:
        plan_slots(_nodes((8, 0)), "gpu", None, cores_per_worker=8)
    assert "declares no GPU" in str(err.value) and "render.device=auto" in str(err.value)
    assert "\n" not in str(err.value)
    slots, note = plan_slots(_nodes((8, 0)), "auto", None, cores_per_worker=8)
    assert note.startswith("render.device = auto: the Ray cluster declares no GPU")
    assert [s.env["PARCEL3D_DEVICE"] for s in slots] == ["cpu"]


def test_bad_requests_are_one_line_errors():
    with pytest.raises(ConfigError, match="render.device"):
        plan_slots(_nodes((8, 0)), "tpu", None, cores_per_worker=8)
    with pytest.raises(ConfigError, match="no alive node"):
        plan_slots([], "cpu", None, cores_per_worker=8)
    with pytest.raises(ConfigError, match="--workers"):
        plan_slots(_nodes((8, 0)), "cpu", 0, cores_per_worker=8)


def test_dead_nodes_are_left_out():
    raw = [{"NodeID": "b", "Alive": True, "Resources": {"CPU": 2.0, "GPU": 1.0}},
           {"NodeID": "a", "Alive": False, "Resources": {"CPU": 64.0}},
           {"NodeID": "c", "Alive": True, "Resources": {}}]
    assert nodes_from_ray(raw) == [Node("b", 2.0, 1.0), Node("c", 0.0, 0.0)]


def test_mounts_map_the_longest_prefix_on_whole_components(tmp_path):
    env = {mounts.ENV_MOUNTS: "/data=/mnt/a" + mounts.os.pathsep + "/data/releases=/scratch/r"}
    assert mounts.node_path("/data/releases/rel1", env) == mounts.Path("/scratch/r/rel1")
    assert mounts.node_path("/data/other", env) == mounts.Path("/mnt/a/other")
    assert mounts.node_path("/database/x", env) == mounts.Path("/database/x")  # not a path prefix
    assert mounts.node_path("/elsewhere", {}) == mounts.Path("/elsewhere")
    with pytest.raises(Parcel3DError, match="FROM=TO"):
        mounts.node_path("/data/x", {mounts.ENV_MOUNTS: "/data"})
    with pytest.raises(Parcel3DError, match="absolute"):
        mounts.node_path("/data/x", {mounts.ENV_MOUNTS: "data=/mnt"})


def test_a_node_must_find_this_runs_token(tmp_path):
    release, elsewhere = tmp_path / "release", tmp_path / "stale_copy"
    (elsewhere / "logs").mkdir(parents=True)
    token = mounts.write_token(release)
    assert mounts.node_release(str(release), token, {}) == release
    view = tmp_path / "node_view"
    view.symlink_to(release, target_is_directory=True)
    env = {mounts.ENV_MOUNTS: f"{release}={view}"}
    assert mounts.node_release(str(release), token, env) == view
    # a node whose mount leads to another folder renders nothing there: one line naming its path
    with pytest.raises(Parcel3DError) as err:
        mounts.node_release(str(release), token, {mounts.ENV_MOUNTS: f"{release}={elsewhere}"})
    assert str(elsewhere) in str(err.value) and "not the release this run renders" in str(err.value)
    assert "\n" not in str(err.value)
    # the driver named the release through a link (/shared -> the real folder) that this node lacks: the
    # node's mount of the resolved path matches
    node_root = tmp_path / "node_root"
    node_root.symlink_to(tmp_path, target_is_directory=True)
    env = {mounts.ENV_MOUNTS: f"{tmp_path}={node_root}"}
    assert mounts.node_release(["/nonexistent-shared/release", str(release)], token, env) == node_root / "release"
    mounts.remove_token(release, token)
    with pytest.raises(Parcel3DError):
        mounts.node_release(str(release), token, {})


def test_the_release_path_keeps_the_name_the_user_gave(tmp_path, monkeypatch):
    from farm.render.ray_backend import named_path

    real = tmp_path / "net" / "fs1"
    real.mkdir(parents=True)
    link = tmp_path / "shared"
    link.symlink_to(real, target_is_directory=True)
    monkeypatch.chdir(link)
    monkeypatch.setenv("PWD", str(link))
    assert named_path("rel") == str(link / "rel")  # not the resolved /net/fs1/rel a mount would not match
    monkeypatch.setenv("PWD", str(tmp_path))  # a stale $PWD is not trusted
    assert named_path("rel") == str(real.resolve() / "rel")


def test_short_reason_keeps_the_error_raised_in_the_actor():
    text = ("The actor died because of an error raised in its creation task, ray::BlenderActor.__init__()\n"
            "Traceback (most recent call last):\n  File \"x.py\", line 3, in __init__\n"
            "parcel3d.core.errors.Parcel3DError: /mnt/r: not the release this run renders")
    assert short_reason(RuntimeError(text)) == "Parcel3DError: /mnt/r: not the release this run renders"
    assert short_reason(RuntimeError("The actor died unexpectedly: the node was marked dead")) == "its node died"
    unavailable = "The actor abc is unavailable: The actor is temporarily unavailable: RpcError: Socket closed"
    assert "could no longer be reached" in short_reason(RuntimeError(unavailable))
