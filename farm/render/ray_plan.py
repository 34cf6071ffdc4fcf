"""Which Ray actors a render starts: resources from the cluster, the same device rules as the local pool.

Pure logic over the cluster's alive nodes (``ray.nodes()``), so it is tested without a cluster:

- ``render.device = cpu`` (or ``auto`` on a cluster that declares no GPU): one actor per
  ``render.cores_per_worker`` CPUs of each node (at least one on a node with a CPU), pinned to that
  node; each reserves ``num_cpus`` equal to the threads it renders with (the node's CPUs split
  evenly), so Ray never puts more Blender threads on a node than it has CPUs.
- ``gpu`` / ``auto`` on a cluster with GPUs: one actor per GPU (``num_gpus=1``, Ray sets its visible
  device, so the actor renders on exactly one) with the node's CPUs split between its GPU actors.
  An actor whose Blender finds no GPU falls back to the CPU under ``auto`` and fails under ``gpu``,
  as a local worker does.
- ``--workers W`` asks for W CPU actors placed by Ray wherever they fit (SPREAD), each with as many
  threads as lets all W fit on the nodes; with GPUs, the first W GPUs taken round-robin over the nodes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from parcel3d.core.config import devices
from parcel3d.core.errors import ConfigError


@dataclass(frozen=True)
class Node:
    """An alive Ray node: its id and the CPUs and GPUs it declares."""

    id: str
    cpus: float
    gpus: float
    address: str = ""


@dataclass(frozen=True)
class ActorSlot:
    """One actor to start: where (a node id, or None for anywhere), what it reserves, its environment."""

    node: str | None
    num_cpus: int
    num_gpus: int
    env: dict = field(default_factory=dict)

    @property
    def threads(self) -> int:
        return int(self.env["PARCEL3D_THREADS"])


def nodes_from_ray(raw: list[dict]) -> list[Node]:
    """The alive nodes of ``ray.nodes()`` (dead ones are listed too, with ``Alive`` false)."""
    out = []
    for n in raw:
        if not n.get("Alive"):
            continue
        res = n.get("Resources") or {}
        out.append(Node(str(n["NodeID"]), float(res.get("CPU", 0.0)), float(res.get("GPU", 0.0)),
                        str(n.get("NodeManagerAddress", ""))))
    return sorted(out, key=lambda n: n.id)


def _env(threads: int, device: str) -> dict:
    # a GPU actor's device index is 0: Ray makes its one GPU the only visible one (CUDA/HIP_VISIBLE_DEVICES)
    return {"PARCEL3D_THREADS": str(threads), devices.ENV_DEVICE: device}


def plan_slots(nodes: list[Node], device: str, workers: int | None, cores_per_worker: int) -> tuple[list[ActorSlot], str]:
    """(the actors to start, a one-line note or '') for ``render.device`` on these nodes.

    Raises :class:`ConfigError` (one line) for a cluster that cannot serve the request: no node with a
    CPU, ``gpu`` on a cluster without GPUs, more workers than GPUs.
    """
    devices.check_kind(device)
    if workers is not None and workers < 1:
        raise ConfigError(None, f"--workers must be >= 1, got {workers}")
    usable = [n for n in nodes if n.cpus >= 1 or n.gpus >= 1]
    if not usable:
        raise ConfigError(None, "the Ray cluster has no alive node with a CPU or a GPU")
    gpus = sum(int(n.gpus) for n in usable)
    note = ""
    if device != "cpu" and gpus:
        return _gpu_slots(usable, device, workers, gpus), note
    if device == "gpu":
        raise devices.DeviceError(None, f"{devices.KEY} = gpu: the Ray cluster declares no GPU (ray start --num-gpus); "
                                        f"use {devices.KEY}=auto to fall back to the CPU")
    if device == "auto":
        note = f"{devices.KEY} = auto: the Ray cluster declares no GPU; rendering on the CPU"
    cpu_nodes = [n for n in usable if n.cpus >= 1]
    if not cpu_nodes:
        raise ConfigError(None, "the Ray cluster has no alive node with a CPU")
    if workers is not None:  # the most threads each at which all W actors fit on the nodes
        threads = max(1, int(sum(n.cpus for n in cpu_nodes)) // workers)
        while threads > 1 and sum(int(n.cpus) // threads for n in cpu_nodes) < workers:
            threads -= 1
        total = int(sum(n.cpus for n in cpu_nodes))
        if workers > total:
            note = (note + "; " if note else "") + (f"--workers {workers} asks for more actors than the cluster's "
                                                    f"{total} CPUs: {workers - total} of them cannot start")
        return [ActorSlot(None, threads, 0, _env(threads, "cpu")) for _ in range(workers)], note
    slots = []
    for n in cpu_nodes:
        count = max(1, int(n.cpus) // max(1, int(cores_per_worker)))
        threads = max(1, int(n.cpus) // count)
        slots += [ActorSlot(n.id, threads, 0, _env(threads, "cpu")) for _ in range(count)]
    return slots, note


def _gpu_slots(nodes: list[Node], device: str, workers: int | None, gpus: int) -> list[ActorSlot]:
    if workers is not None and workers > gpus:
        raise ConfigError(None, f"--workers {workers}: the Ray cluster has {gpus} GPU(s) and a GPU render starts "
                                "one actor per GPU; ask for at most that many")
    slots = []
    for n in nodes:
        count = int(n.gpus)
        if not count:
            continue
        threads = max(1, int(n.cpus) // count)
        cpus = min(threads, int(n.cpus))  # a GPU node declaring no CPU reserves none
        slots += [ActorSlot(n.id, cpus, 1, _env(threads, device)) for _ in range(count)]
    if workers is not None:  # round-robin over the nodes, so W actors use W nodes where they can
        by_node: dict[str, list[ActorSlot]] = {}
        for s in slots:
            by_node.setdefault(s.node, []).append(s)
        order = []
        while any(by_node.values()):
            for queue in by_node.values():
                if queue:
                    order.append(queue.pop(0))
        slots = order[:workers]
    return slots


def describe(slots: list[ActorSlot], nodes: list[Node]) -> str:
    """``ray: 3 actors on 2 nodes (cpu, 4 threads each)``: the line a run starts with."""
    kinds = sorted({s.env[devices.ENV_DEVICE] + (" + 1 GPU" if s.num_gpus else "") for s in slots})
    threads = sorted({s.threads for s in slots})
    placed = {s.node for s in slots if s.node}
    where = f"{len(placed)} of {len(nodes)} node(s)" if placed else f"{len(nodes)} node(s), placed by Ray"
    t = "/".join(map(str, threads))
    return f"ray: {len(slots)} actor(s) on {where} ({', '.join(kinds)}; {t} thread(s) each)"
