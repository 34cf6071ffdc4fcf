"""The Ray backend on a real two-node cluster on this machine: a head node and a second node with its own
temp dir, its own mount of the release (a symlinked path mapped by PARCEL3D_MOUNTS) and one declared GPU.

- a GPU render (``render.device=auto``) puts its one actor on the GPU node, which renders on the CPU
  (no real GPU here) the same pixels as a local run;
- with the second node killed mid-scene, every scene still ends rendered (the killed node's scene is
  retried on the head) and the merged JSON and pixels equal a local run.

Skips, saying why, only where Ray is not installed or a node cannot start.
"""

import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO
from render_fixtures import outputs, planned_copy, render

pytestmark = pytest.mark.blender
pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
pytest.importorskip("ray", reason="the optional 'ray' extra is not installed")

RAY = Path(sys.executable).with_name("ray")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _alive_nodes(address: str, env: dict) -> list[dict]:
    code = ("import json, ray; ray.init(address=%r, log_to_driver=False); "
            "print(json.dumps([{'id': n['NodeID'], 'gpus': n['Resources'].get('GPU', 0)} "
            "for n in ray.nodes() if n['Alive']]))" % address)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    lines = [l for l in proc.stdout.splitlines() if l.startswith("[")]
    return json.loads(lines[-1]) if proc.returncode == 0 and lines else []


class Cluster:
    """``ray start --head`` and a second ``ray start --address``, each in its own session (killable as one)."""

    def __init__(self, base: Path, releases: Path):
        self.port = _free_port()
        self.address = f"127.0.0.1:{self.port}"
        # a token of this test's own (Ray 2.60 turns token authentication on when ~/.ray/auth_token exists);
        # quick health checks, so a killed node is declared dead within seconds, not 30 s (but a 3 s
        # timeout: make test renders on the other cores meanwhile, and a slow answer is not a death)
        self.env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32),
                    "RAY_USAGE_STATS_ENABLED": "0", "RAY_health_check_period_ms": "1000",
                    "RAY_health_check_timeout_ms": "3000", "RAY_health_check_failure_threshold": "3"}
        # the second node sees the releases through its own path
        self.mount = base / "node2-mount"
        self.mount.symlink_to(releases.resolve(), target_is_directory=True)
        self.logs = base
        self.head = self._start("head", ["--head", f"--port={self.port}", "--node-ip-address=127.0.0.1", "--num-cpus=1",
                                         "--num-gpus=0", "--include-dashboard=false", "--disable-usage-stats"],
                                Path(f"/tmp/p3r-{self.port}-h"), {})
        self.node = None
        if not self._wait(1):
            self.stop()
            pytest.skip(f"the Ray head node did not start (see {self.logs / 'head.log'})")
        self._node2_args = [f"--address={self.address}", "--node-ip-address=127.0.0.1", "--num-cpus=1", "--num-gpus=1"]
        self._node2_env = {"PARCEL3D_MOUNTS": f"{releases.resolve()}={self.mount}"}
        self.node = self._start("node2", self._node2_args, Path(f"/tmp/p3r-{self.port}-n"), self._node2_env)
        if not self._wait(2):
            self.stop()
            pytest.skip(f"the second Ray node did not join (see {self.logs / 'node2.log'})")
        self.nodes = _alive_nodes(self.address, self.env)
        self.gpu_node = next(n["id"] for n in self.nodes if n["gpus"])

    def _start(self, name: str, args: list[str], temp: Path, extra: dict) -> subprocess.Popen:
        shutil.rmtree(temp, ignore_errors=True)  # a short path: Ray's socket paths must stay under 108 bytes
        log = open(self.logs / f"{name}.log", "wb")
        return subprocess.Popen([str(RAY), "start", "--block", f"--temp-dir={temp}", *args], cwd=REPO,
                                env={**self.env, **extra}, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)

    def _wait(self, count: int, timeout: float = 90) -> bool:
        end = time.time() + timeout
        while time.time() < end:
            if len(_alive_nodes(self.address, self.env)) >= count:
                return True
            time.sleep(1)
        return False

    def _session(self, proc: subprocess.Popen) -> list[int]:
        """Every live process of a node: its session (Ray puts workers in process groups of their own);
        killed ones left as zombies (nothing reaps orphans in some containers) are gone."""
        pids = []
        for entry in Path("/proc").glob("[0-9]*"):
            try:
                state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if os.getsid(int(entry.name)) == proc.pid and state != "Z":
                    pids.append(int(entry.name))
            except (OSError, ValueError, IndexError):
                continue
        return pids

    def actor_rendering_on_node2(self) -> bool:
        """Whether a process of the second node is inside a render call right now (Ray titles it so)."""
        for pid in self._session(self.node):
            try:
                if Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::BlenderActor.render"):
                    return True
            except OSError:
                continue
        return False

    def _signal_node2(self, sig) -> None:
        for pid in self._session(self.node):
            try:
                os.kill(pid, sig)
            except OSError:
                pass

    def kill_node2_mid_scene(self) -> bool:
        """Freeze the second node (SIGSTOP), and if its actor is inside a render call, SIGKILL every one of
        its processes (raylet, agents, actor); else let it go on. Whether it was killed."""
        self._signal_node2(signal.SIGSTOP)
        if not self.actor_rendering_on_node2():
            self._signal_node2(signal.SIGCONT)
            return False
        self._signal_node2(signal.SIGKILL)
        self.node.wait()
        end = time.time() + 10
        while self._session(self.node) and time.time() < end:
            time.sleep(0.1)
        assert not self._session(self.node), "a process of the killed node lives on"
        return True

    def ensure_node2(self) -> None:
        """The second node up (a test that killed it may have run first): a GPU node other than the dead one."""
        if self.node.poll() is None:
            return
        dead = self.gpu_node
        self.node = self._start("node2", self._node2_args, Path(f"/tmp/p3r-{self.port}-n"), self._node2_env)
        end = time.time() + 90
        while time.time() < end:
            fresh = [n for n in _alive_nodes(self.address, self.env) if n["gpus"] and n["id"] != dead]
            if fresh:
                self.gpu_node = fresh[0]["id"]
                self.nodes = _alive_nodes(self.address, self.env)
                return
            time.sleep(1)
        pytest.skip(f"the second Ray node did not come back (see {self.logs / 'node2.log'})")

    def stop(self) -> None:
        for proc in (self.node, self.head):
            if proc is None:
                continue
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                    proc.wait(timeout=5)
                except (OSError, subprocess.TimeoutExpired):
                    pass
            for pid in self._session(proc):  # what SIGTERM left, in whatever process group
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            proc.wait()
        for temp in Path("/tmp").glob(f"p3r-{self.port}-*"):
            shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    base = tmp_path_factory.mktemp("ray_cluster")
    releases = base / "releases"
    releases.mkdir()
    c = Cluster(base, releases)
    yield c
    c.stop()


def _render_on(cluster, out, spec_file, *extra, **kw):
    return render(out, spec_file, "--backend", "ray", "--address", cluster.address, *extra, env=cluster.env, **kw)


def _start_render(cluster, planned, spec_file, name: str):
    """(release, running ``farm render --backend ray`` process) on a fresh copy of the planned release."""
    cluster.ensure_node2()
    out = planned_copy(planned, cluster.mount.resolve() / name / "rel", spec_file)
    proc = subprocess.Popen([sys.executable, "-m", "farm", "render", "--out", str(out), "--specs", str(spec_file),
                             "--backend", "ray", "--address", cluster.address], cwd=REPO, env=cluster.env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return out, proc


def _counts(stdout: str) -> tuple[int, int, int]:
    m = re.search(r"render: (\d+) rendered, (\d+) already done, (\d+) failed", stdout)
    assert m, stdout
    return int(m[1]), int(m[2]), int(m[3])


def test_gpu_render_goes_to_the_gpu_node_and_falls_back_to_the_cpu(cluster, reference, spec_file, planned):
    cluster.ensure_node2()
    out = planned_copy(planned, cluster.mount.resolve() / "gpu" / "rel", spec_file)
    proc = _render_on(cluster, out, spec_file, "--set", "render.device=auto")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ray: 1 actor(s) on 1 of 2 node(s) (auto + 1 GPU" in proc.stderr  # one actor per declared GPU
    assert _counts(proc.stdout) == (6, 0, 0)
    # every scene on the GPU node, which found the release through its own mount
    node_line = next(l for l in proc.stdout.splitlines() if l.startswith("ray: "))
    assert node_line.startswith(f"ray: {cluster.gpu_node[:8]} 6 scene(s) in {cluster.mount / 'gpu' / 'rel'};"), node_line
    assert outputs(out) == reference  # the CPU fallback renders the local run's pixels


def test_a_driver_that_initialised_ray_itself_still_ships_the_code(cluster, reference, spec_file, planned, tmp_path):
    """A library user's own ``ray.init`` (no runtime_env): the actors still run this checkout's code, uploaded."""
    cluster.ensure_node2()
    out = planned_copy(planned, cluster.mount.resolve() / "own" / "rel", spec_file)
    script = tmp_path / "driver.py"
    script.write_text(f"""
import json, sys
from pathlib import Path
import ray
from farm.render.ray_backend import run_ray
from farm.render.worker import shard_todo
ray.init(address={cluster.address!r}, log_to_driver=False)
todo, refused = shard_todo(Path({str(spec_file)!r}), 0, 1)
summary = run_ray(todo, Path({str(out)!r}), workers=1)
print("SUMMARY " + json.dumps({{"rendered": summary["rendered"], "failed": summary["failed"],
                                "actors": summary["actors"]}}))
""")
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=cluster.env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads(next(l for l in proc.stdout.splitlines() if l.startswith("SUMMARY "))[8:])
    assert summary["rendered"] == 6 and summary["failed"] == [], summary
    # the actor imported the uploaded copy from its node's Ray temp dir, not this checkout
    code = [Path(a["code"]) for a in summary["actors"]]
    assert code and all(str(c).startswith("/tmp/p3r-") and c != REPO.resolve() for c in code), code
    assert outputs(out) == reference


def test_ctrl_c_lets_the_scenes_in_hand_finish_and_prints_the_summary(cluster, reference, spec_file, planned):
    out, proc = _start_render(cluster, planned, spec_file, "ctrl_c")
    done = lambda: len(list((out / "scenes").glob("*/*/_complete.json")))
    end = time.time() + 300
    while done() < 1 and time.time() < end and proc.poll() is None:
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before Ctrl-C"
    os.kill(proc.pid, signal.SIGINT)  # the driver only: the actors live on the cluster
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stdout + stderr
    rendered, skipped, failed = _counts(stdout)  # the summary is printed
    stopped_at = done()
    assert failed == 0 and rendered == stopped_at and 1 <= stopped_at < 6, stdout  # what was in hand finished
    assert not list((out / "scenes").glob("*/.*"))
    again = _render_on(cluster, out, spec_file)
    assert again.returncode == 0 and f"{stopped_at} already done" in again.stdout, again.stdout + again.stderr
    assert outputs(out) == reference


def test_killed_node_mid_run_every_scene_ends_rendered_and_equals_a_local_run(cluster, reference, spec_file, planned):
    out, proc = _start_render(cluster, planned, spec_file, "kill")
    # kill the second node inside a render call once a scene is done, while at least half are still to do
    done = lambda: len(list((out / "scenes").glob("*/*/_complete.json")))
    end, killed = time.time() + 300, False
    while time.time() < end and proc.poll() is None and not killed:
        if 1 <= done() <= 3 and cluster.actor_rendering_on_node2():
            killed = cluster.kill_node2_mid_scene()
        time.sleep(0.01)
    assert killed, "the run ended before the second node was killed"
    stdout, stderr = proc.communicate(timeout=600)
    print(stderr[-2000:], stdout)  # the figures, with -s
    assert proc.returncode == 0, stdout + stderr
    assert "ray: 2 actor(s) on 2 of 2 node(s) (cpu; 1 thread(s) each)" in stderr
    rendered, skipped, failed = _counts(stdout)
    # the killed actor may have finished its scene before its answer came back: the retry then finds it done
    assert failed == 0 and rendered + skipped == 6 and skipped <= 1, stdout
    summary = next(l for l in stdout.splitlines() if l.startswith("ray: "))
    # the killed actor is lost; a replacement Ray placed on the dying node before it was declared dead may be too
    lost = re.search(r"; (\d+) actor\(s\) lost, 1 scene\(s\) retried$", summary)
    assert lost and int(lost[1]) >= 1, stdout
    per_node = dict((m[0], int(m[1])) for m in re.findall(r"(\w{8}) (\d+) scene\(s\)", summary))
    head = next(n["id"][:8] for n in cluster.nodes if not n["gpus"])
    assert per_node.get(head, 0) >= 1 and sum(per_node.values()) == 6, summary  # the retried scene went to the head
    assert outputs(out) == reference
    assert not list((out / "scenes").glob("*/.*"))  # nothing half-written left behind
    assert not list((out / "logs").glob(".ray-run-*"))  # the run token is removed
