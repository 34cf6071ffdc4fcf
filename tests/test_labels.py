"""Decal artwork: barcodes decode with an independent reader; check digits follow the standards."""

import hashlib

import numpy as np
import pytest
from PIL import Image

from parcel3d.core.look import code128
from parcel3d.core.look.labels import fragile_label, logo, shipping_label, write_label_set

zxingcpp = pytest.importorskip("zxingcpp", reason="zxing-cpp (barcode reader) is not installed")


def test_code128_tables_and_check_character():
    assert len(set(code128.PATTERNS)) == 107
    assert all(sum(map(int, p)) == 11 for p in code128.PATTERNS[:-1]) and sum(map(int, code128.PATTERNS[-1])) == 13
    # the reader below rejects symbols with a wrong check character, so decoding proves it; by hand:
    # "PJJ123C" = Start B 104 + 48*1 + 42*2 + 42*3 + 17*4 + 18*5 + 19*6 + 35*7 = 879 -> 879 mod 103 = 55
    assert code128.symbol_values("PJJ123C")[-1] == 55
    assert code128.gs1_check_digit("37610425002123456") == 9  # GS1 general specifications' SSCC example


@pytest.mark.parametrize("seed", range(5))
def test_shipping_label_barcodes_decode_to_what_the_label_says(seed):
    img, info = shipping_label(seed)
    found = zxingcpp.read_barcodes(np.asarray(img.convert("L")))
    texts = {r.text for r in found}
    assert info["tracking"] in texts
    assert f"(00){info['sscc']}" in texts
    assert int(info["sscc"][-1]) == code128.gs1_check_digit(info["sscc"][:-1])
    assert int(info["tracking"][-1]) == code128.gs1_check_digit(info["tracking"][2:-1])


def test_label_set_is_complete_deterministic_and_rgba(tmp_path):
    a = write_label_set(tmp_path / "a", seed=7)
    b = write_label_set(tmp_path / "b", seed=7)
    assert [i["kind"] for i in a["items"]].count("shipping") >= 30
    assert [i["kind"] for i in a["items"]].count("fragile") >= 16
    assert [i["kind"] for i in a["items"]].count("logo") >= 50
    digest = lambda root: [hashlib.sha256((root / i["file"]).read_bytes()).hexdigest() for i in a["items"]]
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    assert b["items"] == a["items"]  # same records, not only the same pixels
    assert Image.open(tmp_path / "a" / a["items"][0]["file"]).mode == "RGBA"
    words = {i["word"] for i in a["items"] if i["kind"] == "fragile"}
    assert len(words) >= 4  # several languages
    logo_img, _ = logo(3)
    assert np.asarray(logo_img)[..., 3].min() == 0  # transparent background
    fragile_img, info = fragile_label(1)
    assert info["icon"] in ("glass", "umbrella", "this_side_up")
