"""The asset registry of a release (``assets/registry.json``), as Kubric's asset manifests.

Every asset a scene can use has an id, a split and a content hash:

=============================  ===============================================================
``model:<name>``               a catalogued model (distractors carry their linked-in files)
``variant:<name>/<NN>``        a scaled variant of a picked model
``damaged:<name>/<kkkk>``      a damaged variant
``board:<NNNN>``               a baked cardboard board
``label:<kind>/<NNN>``         decal artwork (kind: shipping, fragile, logo)
``env:<name>``                 an environment map
=============================  ===============================================================

An asset's ``sha256`` covers its files' content and the metadata scenes are sampled from, so a
spec that records the hashes of the assets it uses goes stale exactly when one of them changes.
File paths are relative to the release; :meth:`Registry.path` refuses any that leads outside it,
:meth:`Registry.verify` re-hashes every file and record (what ``release`` checks before it publishes).
"""

from __future__ import annotations

import os
from pathlib import Path

from .. import layout
from . import splits
from ..errors import ConfigError
from ..errors import Parcel3DError
from ..io.hashing import content_key, sha256_file
from ..io.jsonfile import read_json_object
from ..names import SPLITS, check_relative, inside
from .roots import cached_sha256

REGISTRY_VERSION = 1
_LOADED: dict = {}
_INDEX: dict = {}  # file -> owners of the last registry asked (see Registry.file_splits)
KINDS = ("model", "variant", "damaged", "board", "label", "env")
LABEL_KINDS = {"shipping": "shipping", "fragile": "fragile", "logos": "logo"}  # folder -> kind


def _asset(kind: str, split: str, files: dict[str, tuple[str, str]], **meta) -> dict:
    """files: role -> (release-relative path, sha256)."""
    record = {"kind": kind, "split": split, "files": {r: p for r, (p, _) in sorted(files.items())},
              "file_sha256": {r: h for r, (_, h) in sorted(files.items())}, **meta}
    record["sha256"] = record_sha256(record)
    return record


def record_sha256(record: dict) -> str:
    """An asset's ``sha256`` computed again from its record: its files' hashes and its metadata
    (not its split, not the stored ``sha256``). A record edited by hand no longer matches it."""
    return content_key({k: v for k, v in record.items() if k not in ("split", "sha256")})


def build(*, catalog: dict, variants: dict, damaged: list[dict], models: dict, boards: list[dict],
          labels: dict | None, envmaps: list[dict], seed: int, fractions: dict, shared: list[str]) -> dict:
    """The registry document from the stages' records (see farm/stages/plan.py)."""
    assets: dict[str, dict] = {}
    entries = {m["name"]: m for m in catalog["models"]}
    shared_split = lambda kind, split: splits.SHARED if kind in shared else split
    for m in catalog["models"]:
        if m["class"] == "picked":
            assets[f"model:{m['name']}"] = _asset("model", m["split"], {}, model_class="picked", group=m["group"],
                                                  model=m["name"])
        elif m["class"] == "distractor" and m["name"] in models:
            rec = models[m["name"]]
            folder = f"{layout.MODELS}/{m['name']}"
            files = {role: (f"{folder}/{name}", rec["outputs"][name]) for role, name in rec["files"].items()}
            assets[f"model:{m['name']}"] = _asset(
                "model", shared_split("distractors", m["split"]), files, model_class="distractor", model=m["name"],
                box_to_file=m["obb"]["transform"], extents=m["obb"]["extents"])
    for name, rec in sorted(variants.items()):
        m = entries[name]
        folder = f"{layout.SCALED}/{name}"
        texture = rec.get("texture")
        for v in rec["variants"]:
            files = {"mesh": (f"{folder}/{v['file']}", rec["outputs"][v["file"]])}
            if texture:
                files["texture"] = (f"{folder}/{texture}", rec["outputs"][texture])
            assets[variant_id(name, v["index"])] = _asset(
                "variant", m["split"], files, model=name, group=m["group"], index=v["index"], factors=v["factors"],
                extents=v["extents_m"], box_to_file=rec["obb"]["transform"])
    for rec in damaged:
        m = entries[rec["model"]]
        folder = f"{layout.DAMAGED}/{rec['model']}/{rec['k']:04d}"
        files = {"mesh": (f"{folder}/model.obj", rec["outputs"]["model.obj"])}
        texture = next((n for n in rec["outputs"] if n.startswith("texture.")), None)
        if texture:
            files["texture"] = (f"{folder}/{texture}", rec["outputs"][texture])
        assets[f"damaged:{rec['model']}/{rec['k']:04d}"] = _asset(
            "damaged", m["split"], files, model=rec["model"], group=m["group"], index=rec["variant"],
            rest=variant_id(rec["model"], rec["variant"]), extents=rec["extents_m"],
            box_to_file=rec["obb"]["transform"],
            damage={"volume_ratio": rec["volume_ratio"], "impact_direction_box": rec["impact"]["direction"],
                    "impact_face": rec["impact"]["face"], "preset": rec["preset"],
                    "types": list(rec.get("damage_types", ["drop"])), "punctures": list(rec.get("punctures", [])),
                    "hits": len(rec.get("hits") or [None]) if rec.get("mechanism") != "surface" else 0,
                    "surface": list(rec.get("surface", []))})
    board_split = splits.assign([f"{b['index']:04d}" for b in boards], seed, "board", fractions)
    for b in boards:
        n = f"{b['index']:04d}"
        assets[f"board:{n}"] = _asset("board", shared_split("boards", board_split[n]),
                                      {"image": (f"{layout.TEXTURES}/{b['file']}", b["outputs"][b["file"]])},
                                      tile_m=b["params"]["tile_m"], preset=b["params"]["preset"])
    if labels:
        for folder, kind in LABEL_KINDS.items():
            items = [i for i in labels["items"] if i["file"].startswith(folder + "/")]
            ids = [Path(i["file"]).stem for i in items]
            label_split = splits.assign(ids, seed, f"label:{kind}", fractions)
            for item, n in zip(items, ids):
                assets[f"label:{kind}/{n}"] = _asset(
                    "label", shared_split("labels", label_split[n]),
                    {"image": (f"{layout.LABELS}/{item['file']}", labels["outputs"][item["file"]])},
                    label_kind=kind, aspect=item["size"][0] / item["size"][1])
    env_split = splits.assign([e["name"] for e in envmaps], seed, "env", fractions)
    for e in envmaps:
        assets[f"env:{e['name']}"] = _asset("env", shared_split("envmaps", env_split[e["name"]]),
                                            {"image": (f"{layout.ENVMAPS}/{e['file']}", e["sha256"])},
                                            size=e["size"], luminance=e.get("luminance"),
                                            background_p95=e.get("background_p95"))
    return {"version": REGISTRY_VERSION, "assets": dict(sorted(assets.items()))}


def variant_id(model: str, index: int) -> str:
    return f"variant:{model}/{index:02d}"


class Registry:
    """The assets of the release at ``root``."""

    def __init__(self, root: os.PathLike | str, doc: dict, source=None):
        if doc.get("version") != REGISTRY_VERSION or not isinstance(doc.get("assets"), dict):
            raise ConfigError(source, f"not an asset registry of version {REGISTRY_VERSION} (re-run plan)")
        self.root = Path(root)
        self.assets: dict[str, dict] = doc["assets"]
        self.source = source

    @classmethod
    def load(cls, root: os.PathLike | str) -> "Registry":
        """The registry of the release at ``root`` (cached while the file is unchanged: a worker
        renders many scenes of one release)."""
        path = Path(root) / layout.REGISTRY
        try:
            st = path.stat()
        except OSError:
            raise ConfigError(path, "missing: this folder is not a planned release (run 'python -m farm plan')") \
                from None
        key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
        if _LOADED.get("key") != key:
            _LOADED.update(key=key, doc=read_json_object(path, "asset registry"))
        return cls(root, _LOADED["doc"], path)

    def __contains__(self, asset_id: str) -> bool:
        return asset_id in self.assets

    def get(self, asset_id: str, source=None) -> dict:
        try:
            return self.assets[asset_id]
        except (KeyError, TypeError):
            raise ConfigError(source or self.source, f"unknown asset {asset_id!r} (not in {layout.REGISTRY})") from None

    def path(self, asset_id: str, role: str, source=None) -> Path:
        """An asset's file, inside the release (links included)."""
        record = self.get(asset_id, source)
        if role not in record["files"]:
            raise ConfigError(source or self.source, f"asset {asset_id!r} has no {role} file")
        return inside(self.root, record["files"][role], f"{asset_id} {role}", source or self.source)

    def verified_path(self, asset_id: str, role: str, source=None) -> Path:
        """:meth:`path`, after checking the file still has the content the registry recorded."""
        path = self.path(asset_id, role, source)
        if not path.is_file():
            raise ConfigError(path, f"file of asset {asset_id!r} is missing (re-run plan)")
        if cached_sha256(path) != self.assets[asset_id]["file_sha256"][role]:
            raise ConfigError(path, f"file of asset {asset_id!r} changed since planning (re-run plan)")
        return path

    def well_formed(self, asset_id: str, source=None) -> dict:
        """The record of ``asset_id`` if its ``files`` and ``file_sha256`` name the same roles."""
        record = self.get(asset_id, source)
        files, hashes = (record.get("files"), record.get("file_sha256")) if isinstance(record, dict) else (None, None)
        if not isinstance(files, dict) or not isinstance(hashes, dict) or set(files) != set(hashes) \
                or not all(isinstance(v, str) for v in [*files.values(), *hashes.values()]):
            raise ConfigError(source or self.source, f"asset {asset_id!r} is not a valid record (files and "
                                                     "file_sha256 must name the same roles; re-run plan)")
        if not isinstance(record.get("split"), str) or not isinstance(record.get("kind"), str):
            raise ConfigError(source or self.source, f"asset {asset_id!r} is not a valid record (its split and kind "
                                                     "must be names; re-run plan)")
        return record

    def check_record(self, asset_id: str, source=None) -> dict:
        """The record of ``asset_id``, after checking it is well formed and its ``sha256`` is the
        one its files' hashes and metadata give (a hand-edited record, e.g. one pointed at the
        files of an asset of another split, is refused)."""
        record = self.well_formed(asset_id, source)
        if record.get("sha256") != record_sha256(record):
            raise ConfigError(source or self.source, f"asset {asset_id!r}: its sha256 does not match its record "
                                                     "(files or metadata edited since planning; re-run plan)")
        return record

    def file_splits(self, rel: str) -> dict[str, str]:
        """asset id -> split of every asset listing the release file ``rel``."""
        index = _INDEX.get("index") if _INDEX.get("doc") is self.assets else None
        if index is None:
            index = {}
            for i, a in self.assets.items():
                files = a.get("files") if isinstance(a, dict) else None
                for p in files.values() if isinstance(files, dict) else ():
                    if isinstance(p, str):  # malformed records are reported by well_formed
                        index.setdefault(p, {})[i] = a.get("split")
            _INDEX.update(doc=self.assets, index=index)
        return index.get(rel, {})

    def verify(self) -> tuple[dict[str, str], list[str]]:
        """Every asset's files, re-hashed: (release-relative path -> sha256 of the files that match
        their records, one line per problem). A problem is a file that is missing, not a regular
        file, outside the release (links included) or not the content its record lists; a record
        whose ``sha256`` is not the one its files and metadata give; or one file (the same path or,
        through links, the same file) listed by assets of two different splits: a split leak."""
        digests: dict[str, str] = {}
        bad: dict[str, str] = {}       # path -> its problem (reported once, whichever assets list it)
        problems: list[str] = []
        owners: dict[tuple, list[tuple[str, str, Path]]] = {}  # (device, inode) -> who lists it
        identity: dict[str, tuple] = {}
        for asset_id in sorted(self.assets):
            try:
                record = self.well_formed(asset_id)
            except ConfigError as exc:
                problems.append(str(exc))
                continue
            before = len(problems)
            for role, rel in sorted(record["files"].items()):
                try:
                    path = self.path(asset_id, role)
                except ConfigError as exc:
                    problems.append(self._escape(rel, asset_id, role) or str(exc))
                    continue
                if rel in bad:  # reported with the first asset listing it
                    before = -1
                    continue
                if rel not in digests and rel not in bad:
                    try:
                        if not os.path.lexists(path):
                            raise Parcel3DError(path, f"file of asset {asset_id!r} ({role}) is missing")
                        real = path.resolve()  # hash what it resolves to: inside() checked that one
                        digest = sha256_file(real)
                        st = os.stat(real)
                    except Parcel3DError as exc:
                        bad[rel] = str(exc)
                    except OSError as exc:
                        bad[rel] = f"{path}: cannot read file of asset {asset_id!r}: {exc.strerror or exc}"
                    else:
                        if digest == record["file_sha256"][role]:
                            digests[rel] = digest
                            owners.setdefault((st.st_dev, st.st_ino), [])
                            identity[rel] = (st.st_dev, st.st_ino)
                        else:
                            bad[rel] = f"{path}: file of asset {asset_id!r} ({role}) is not the content " \
                                       f"{layout.REGISTRY} lists (changed since planning; re-run plan)"
                    if rel in bad:
                        problems.append(bad[rel])
                if rel in digests:
                    if digests[rel] != record["file_sha256"][role]:  # two records disagree about one file
                        problems.append(f"{path}: file of asset {asset_id!r} ({role}) is not the content "
                                        f"{layout.REGISTRY} lists for it (changed since planning; re-run plan)")
                        continue
                    owners[identity[rel]].append((asset_id, record.get("split"), path))
            if len(problems) == before:  # its files are fine: is its record the one they give?
                try:
                    self.check_record(asset_id)
                except ConfigError as exc:
                    problems.append(str(exc))
        for users in owners.values():
            first: dict[str, str] = {}  # split -> the first asset of that split listing the file
            for asset_id, split, _ in users:
                if split != splits.SHARED:
                    first.setdefault(split, asset_id)
            if len(first) > 1:
                (sa, a), (sb, b) = sorted(first.items(), key=lambda kv: SPLITS.index(kv[0])
                                          if kv[0] in SPLITS else len(SPLITS))[:2]
                problems.append(f"{users[0][2]}: a split leak: listed by asset {a!r} ({sa}) and by asset {b!r} "
                                f"({sb}) (re-run plan)")
        return digests, problems

    def _escape(self, rel, asset_id: str, role: str) -> str | None:
        """The problem of a well-formed path that a link leads out of the release, naming the file."""
        try:
            check_relative(rel, "file")
        except ConfigError:
            return None  # '..', absolute: the registry's own line says so
        path = self.root.joinpath(*Path(rel).parts)
        return f"{path}: file of asset {asset_id!r} ({role}) is a link leading outside the release (to " \
               f"{path.resolve()}); assets must be files inside it"

    def ids(self, kind: str, split: str | None = None) -> list[str]:
        return [i for i, a in self.assets.items() if a["kind"] == kind
                and (split is None or splits.uses(a["split"], split))]

    def counts(self, kind: str, where=lambda a: True) -> dict[str, int]:
        """Assets of ``kind`` per split (shared ones count for every split)."""
        return {s: sum(1 for a in self.assets.values() if a["kind"] == kind and where(a) and splits.uses(a["split"], s))
                for s in SPLITS}
