import hashlib
from pathlib import Path

from farm.tools.samplepack import build_sample_pack, load_products, pbtxt_string
from parcel3d.core.io import pbtxt


def digest_tree(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_sample_pack_is_byte_deterministic(sample_pack, tmp_path):
    again = build_sample_pack(tmp_path / "again", quiet=True)
    assert digest_tree(again) == digest_tree(sample_pack)
    assert len(load_products()) == 24


def test_rebuild_is_skipped_when_up_to_date(sample_pack):
    marker = sample_pack / ".sample_pack.json"
    before = marker.stat().st_mtime_ns
    build_sample_pack(sample_pack, quiet=True)
    assert marker.stat().st_mtime_ns == before


def test_pbtxt_writer_roundtrips_through_parser():
    text = "Dr. Grün's tea\n\"quoted\" \\ back"
    assert pbtxt.parse(f"x: {pbtxt_string(text)}").first("x") == text
    assert "\\303\\274" in pbtxt_string("ü")
