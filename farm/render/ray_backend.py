"""Ray backend: each actor holds one Blender session; the driver hands it one scene at a time.

``python -m farm render --backend ray [--address auto | ray://head:10001 | HOST:PORT]`` renders on
an existing cluster; without ``--address`` a local Ray instance is started (what the tests do).
It keeps the local pool's rules (:mod:`farm.render.pool`):

- **Failures**: a scene whose actor dies (its process or its whole node) is retried on another actor
  up to ``--retries`` times, then recorded as failed with the reason; a dead actor is replaced where
  it fits after every death while rendering (as the local pool restarts its worker); the idle actors of
  that node are pinged again before they get a scene; an actor that cannot start (a node without the
  release, no GPU under ``render.device=gpu``) renders nothing, says why, and is replaced at most
  ``--retries`` + 1 times per slot. Ctrl-C lets the scenes in hand finish. The run always ends with its summary, and
  scenes nobody could take are listed as failed, never dropped.
- **Resources** come from the cluster (:mod:`farm.render.ray_plan`): one actor per
  ``render.cores_per_worker`` CPUs of each node or one per GPU, ``num_cpus`` equal to the threads it
  renders with, ``num_gpus=1`` for a GPU actor (Ray pins its visible device).
- **Any mount**: each actor finds the release at its node's own path (:mod:`farm.render.mounts`) and
  proves it is the same release before it renders.

The code ships to every node as the job's ``runtime_env`` (``working_dir`` = this repository without
``out/``, ``.venv``, ``.git``, ``tests/`` and what ``.gitignore`` names); when the caller initialised Ray without it, the repository is
uploaded and each actor names it. Every node needs the pinned packages (requirements.txt, e.g. one
image).
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections import Counter, deque
from pathlib import Path

from parcel3d.core.errors import ConfigError

from ..paths import REPO_ROOT
from ..progress import bar, stop_requested
from . import mounts
from .ray_plan import describe, nodes_from_ray, plan_slots
from .worker import failed_result, print_summary, summarise

#: How long the driver waits for actors to start when none is ready (env PARCEL3D_RAY_START_TIMEOUT_S), and
#: after how long it says what it waits for.
START_TIMEOUT_S, WAIT_NOTE_S = 600.0, 30.0
_PASSED_ENV = ("PARCEL3D_VERIFY_OUTPUTS", "PARCEL3D_ENVMAP_CACHE_MIB")
_EXCLUDES = ["/out/", "/.venv/", "/.git/", "/tests/", "__pycache__/", "*.pyc"]


def _ray():
    try:
        import ray
    except ImportError:
        raise SystemExit("error: the ray backend needs Ray: pip install 'ray==2.60.0' (the 'ray' extra)") from None
    return ray


def short_reason(exc: BaseException) -> str:
    """One line of a Ray error: the Python error raised in the actor, or why the actor went away."""
    text = str(exc)
    raised = [l.strip() for l in text.splitlines() if re.match(r"^\s*[\w.]+(Error|Exception): ", l)]
    if raised:
        line = raised[-1]
        name, _, message = line.partition(": ")
        return f"{name.rsplit('.', 1)[-1]}: {message}" if not name.endswith(("ActorDiedError", "RayActorError")) \
            else message
    if "node" in text.lower() and ("dead" in text.lower() or "died" in text.lower()):
        return "its node died"
    if "is unavailable" in text:  # ActorUnavailableError: the connection to its process broke
        return "its process could no longer be reached (the process or its node went away)"
    first = next((l.strip() for l in text.splitlines() if l.strip()), type(exc).__name__)
    return first[:200]


def _actor_class(ray):
    @ray.remote(max_restarts=0, max_task_retries=0, max_concurrency=1)
    class BlenderActor:
        """One Blender session per actor process, reused for every scene it gets."""

        def __init__(self, driver_release: list, token: str):
            import farm  # noqa: F401  (puts blender_addon/ on sys.path)
            from farm.render.mounts import node_release
            from parcel3d.bl import devices
            from parcel3d.core.config import devices as device_rules

            self.out = node_release(driver_release, token)  # raises (one line) on a node without it
            pin = devices.configure()  # the device pin from this actor's environment
            if pin.kind == "gpu":  # no usable GPU under render.device=gpu: this actor renders nothing
                device_rules.resolve_pin(pin, devices.probe())
            self.node = ray.get_runtime_context().get_node_id()

        def ready(self) -> dict:
            import socket

            import farm

            return {"node": self.node, "host": socket.gethostname(), "release": str(self.out), "pid": os.getpid(),
                    "code": str(Path(farm.__file__).resolve().parent.parent)}

        def render(self, where: str, line: str) -> dict:
            from farm.render.worker import render_line

            answer = render_line(self.out, where, line)
            answer["node"] = self.node
            return answer

    return BlenderActor


class _Slots:
    """The actors of a run: starting, idle or busy; dead ones replaced while the budget lasts."""

    def __init__(self, ray, actor_class, plan, release: list, token: str, env: dict, code_env: dict,
                 replacements: int):
        self.ray, self.cls, self.plan, self.release, self.token = ray, actor_class, plan, release, token
        self.env, self.code_env = env, code_env
        self.budget = [replacements] * len(plan)  # replacements left per slot
        self.handles: dict[int, object] = {}
        self.starting: dict[object, int] = {}  # ready() ref -> actor number
        self.slot_of: dict[int, int] = {}      # actor number -> index into plan
        self.info: dict[int, dict] = {}
        self.lost: list[str] = []
        self._next = 0

    def start(self, slot_index: int, placed: bool = True) -> None:
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        slot = self.plan[slot_index]
        strategy = NodeAffinitySchedulingStrategy(slot.node, soft=False) if (placed and slot.node) else "SPREAD"
        runtime_env = {**self.code_env, "env_vars": {**self.env, **slot.env, "PARCEL3D_NO_PROGRESS": "1"}}
        handle = self.cls.options(num_cpus=slot.num_cpus, num_gpus=slot.num_gpus, scheduling_strategy=strategy,
                                  runtime_env=runtime_env).remote(self.release, self.token)
        n, self._next = self._next, self._next + 1
        self.handles[n], self.slot_of[n] = handle, slot_index
        self.starting[handle.ready.remote()] = n

    def died(self, n: int, reason: str, starting: bool = False) -> None:
        """Actor ``n`` is gone: say why once and start a replacement anywhere it fits. A death while
        rendering is always replaced (the local pool restarts a worker after every death; the scene's own
        retries bound how often); an actor that failed to start uses up its slot's budget, so a node
        without the release cannot loop."""
        handle = self.handles.pop(n, None)
        if handle is None:
            return
        self.lost.append(f"actor {n} ({self.info.get(n, {}).get('host', 'not started')}): {reason}")
        try:
            self.ray.kill(handle, no_restart=True)
        except Exception:  # already gone
            pass
        slot = self.slot_of[n]
        if starting:
            if self.budget[slot] <= 0:
                return
            self.budget[slot] -= 1
        self.start(slot, placed=False)  # its node may be the one that died

    def suspect(self, node: str | None, idle) -> None:
        """The idle actors of ``node``, where an actor was just lost: pinged again before they get a scene
        (the cluster may not have declared the node dead yet); a dead one fails its ping."""
        for m in [m for m in idle if m in self.handles and node and self.info.get(m, {}).get("node") == node]:
            idle.remove(m)
            self.starting[self.handles[m].ready.remote()] = m

    def needs(self) -> str:
        """What the starting actors ask for, for the line that says what the run waits for."""
        asks = sorted({(self.plan[self.slot_of[n]].num_cpus, self.plan[self.slot_of[n]].num_gpus)
                       for n in self.starting.values()})
        return ", ".join(f"{c} CPU" + (f" + {g} GPU" if g else "") + " each" for c, g in asks)

    def stop_all(self) -> None:
        for handle in self.handles.values():
            try:
                self.ray.kill(handle, no_restart=True)
            except Exception:
                pass
        self.handles.clear()


def named_path(path) -> str:
    """``path`` made absolute the way the user sees it: from ``$PWD`` (which keeps a linked ``/shared``)
    when that is the working folder, else from the working folder (links resolved)."""
    path = os.fspath(path)
    if os.path.isabs(path):
        return os.path.normpath(path)
    pwd = os.environ.get("PWD")
    try:
        if pwd and os.path.samefile(pwd, os.getcwd()):
            return os.path.normpath(os.path.join(pwd, path))
    except OSError:
        pass
    return os.path.abspath(path)


def _code_env() -> dict:
    return {"working_dir": str(REPO_ROOT), "excludes": list(_EXCLUDES)}


def _connect(ray, address: str | None) -> tuple[bool, dict]:
    """Initialise Ray with this repository as the job's code, unless the caller did. Returns (this run
    started it and must stop it, what each actor's runtime_env needs for the code)."""
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False, runtime_env=_code_env())
        else:  # a local instance with this machine's cores: the same defaults as the local pool
            ray.init(num_cpus=os.cpu_count() or 1, include_dashboard=False, log_to_driver=False,
                     runtime_env=_code_env())
        return True, {}
    if (ray.get_runtime_context().runtime_env or {}).get("working_dir"):
        return False, {}  # the caller's job ships its code (this repository, we trust)
    # Ray was initialised without it: a local folder can only be given at the job level, so upload it as
    # a package the actors name by URI (what ray.init does with a working_dir)
    try:
        from ray._private.runtime_env.working_dir import upload_working_dir_if_needed

        uploaded = upload_working_dir_if_needed(_code_env(), include_gitignore=True)  # as ray.init does
    except Exception as exc:
        raise ConfigError(None, "Ray was initialised without this repository as its working_dir and uploading it "
                                f"failed ({exc}); call ray.init(runtime_env={{'working_dir': ...}})") from None
    return False, {"working_dir": uploaded["working_dir"]}


def run_ray(todo: list[tuple[str, str]], release: Path, workers: int | None, address: str | None = None,
            retries: int = 2, desc: str = "render (ray)", pre_failed: list[dict] = (), device: str = "cpu",
            cores_per_worker: int = 8) -> dict:
    """Render ``todo`` [(where, spec line)] on Ray actors; returns the same summary as the local pool
    (plus ``nodes``: scenes per node, ``actors_lost``, ``retried``)."""
    results = list(pre_failed)
    start = time.perf_counter()
    if not todo:  # nothing to render: no cluster needed (as the local pool starts no worker)
        summary = summarise(results, 0.0)
        summary.update(workers=0, nodes={}, actors_lost=[], retried=0, actors=[])
        print_summary(summary)
        return summary
    ray = _ray()
    # the driver's own name of the release and its resolved path: a node's mount may match either
    driver_paths = list(dict.fromkeys([named_path(release), str(Path(release).resolve())]))
    release = Path(release).resolve()
    started_here, code_env = _connect(ray, address)
    token = None
    slots = None
    retried = 0
    try:
        token = mounts.write_token(release)
        nodes = nodes_from_ray(ray.nodes())
        plan, note = plan_slots(nodes, device, workers, cores_per_worker)
        if note:
            print(note, file=sys.stderr)
        print(describe(plan, nodes), file=sys.stderr)
        env = {k: os.environ[k] for k in _PASSED_ENV if k in os.environ}
        # an actor that fails to start may be replaced retries + 1 times per slot; one lost while rendering always
        slots = _Slots(ray, _actor_class(ray), plan, driver_paths, token, env, code_env, replacements=retries + 1)
        for k in range(len(plan)):
            slots.start(k)
        queue = deque(range(len(todo)))
        attempts = [0] * len(todo)
        idle: deque[int] = deque()
        busy: dict[object, tuple[int, int]] = {}  # render ref -> (actor number, item)
        waiting_since, said_waiting = time.monotonic(), False
        timeout = float(os.environ.get("PARCEL3D_RAY_START_TIMEOUT_S", START_TIMEOUT_S))
        # the bar must not raise at Ctrl-C: the scenes in hand finish, the summary is printed, then it stops
        with bar(len(todo), desc, unit="scene", checks_stop=False) as progress:
            while (queue and not stop_requested()) or busy:
                while idle and queue and not stop_requested():
                    n = idle.popleft()
                    if n not in slots.handles:
                        continue
                    item = queue.popleft()
                    busy[slots.handles[n].render.remote(*todo[item])] = (n, item)
                if not busy and not slots.starting:
                    break  # no actor left and none coming: the rest is reported below
                refs = list(busy) + list(slots.starting)
                done, _ = ray.wait(refs, num_returns=1, timeout=1.0)
                if not done:
                    if busy or idle:
                        waiting_since = time.monotonic()
                        continue
                    waited = time.monotonic() - waiting_since
                    if waited > timeout:
                        break  # actors that never start (no node with room): stop waiting
                    if not said_waiting and waited > WAIT_NOTE_S:
                        said_waiting = True
                        print(f"ray: waiting for {len(slots.starting)} actor(s) to start ({slots.needs()}; cluster: "
                              f"{describe_resources(ray.cluster_resources())}); giving up after {timeout:g} s "
                              "(PARCEL3D_RAY_START_TIMEOUT_S)", file=sys.stderr)
                    continue
                ref = done[0]
                if ref in slots.starting:
                    n = slots.starting.pop(ref)
                    try:
                        slots.info[n] = ray.get(ref)
                        idle.append(n)
                    except ray.exceptions.RayError as exc:
                        slots.died(n, short_reason(exc), starting=n not in slots.info)
                    continue
                n, item = busy.pop(ref)
                waiting_since = time.monotonic()
                where = todo[item][0]
                try:
                    answer = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:  # the actor lives; the call itself raised
                    answer = failed_result(where, f"ray: {short_reason(exc)}")
                    idle.append(n)
                except ray.exceptions.RayError as exc:  # the actor, its node or its result is gone
                    attempts[item] += 1
                    reason = short_reason(exc)
                    slots.suspect(slots.info.get(n, {}).get("node"), idle)
                    slots.died(n, reason)
                    if attempts[item] <= retries:
                        queue.appendleft(item)  # the next free actor takes it: never a dead one
                        retried += 1
                        continue
                    answer = failed_result(where, f"render actor died {attempts[item]} time(s) ({reason})")
                else:
                    idle.append(n)
                results.append(answer)
                progress.update(1)
        if not stop_requested():
            why = slots.lost[-1] if slots.lost else "no actor could start"
            results += [failed_result(todo[i][0], f"no Ray actor left ({why})") for i in queue]
    finally:  # a cluster that cannot serve the run (no GPU under gpu, no node) raises one line before this
        if slots is not None:
            slots.stop_all()
        if token:
            mounts.remove_token(release, token)
        if started_here:
            ray.shutdown()
    summary = summarise(results, time.perf_counter() - start)
    summary["workers"] = len(slots.plan) if slots else 0
    summary["nodes"] = dict(sorted(Counter(r["node"] for r in results if r.get("node")).items()))
    summary["actors_lost"] = slots.lost if slots else []
    summary["retried"] = retried
    summary["actors"] = list(slots.info.values()) if slots else []  # node, host, release and code path of each
    print_summary(summary)
    print_cluster(summary, slots)
    if stop_requested():
        raise KeyboardInterrupt
    return summary


def describe_resources(resources: dict) -> str:
    return f"{resources.get('CPU', 0):g} CPU, {resources.get('GPU', 0):g} GPU"


def print_cluster(summary: dict, slots) -> None:
    """Scenes per node (with where each node found the release), lost actors and retried scenes."""
    places = {}
    for info in (slots.info.values() if slots else ()):
        places.setdefault(info["node"], info["release"])
    per_node = ", ".join(f"{node[:8]} {count} scene(s) in {places.get(node, '?')}"
                         for node, count in summary["nodes"].items())
    print(f"ray: {per_node or 'no scene rendered'}; {len(summary['actors_lost'])} actor(s) lost, "
          f"{summary['retried']} scene(s) retried")
    for line in summary["actors_lost"]:
        print(f"  {line}")
