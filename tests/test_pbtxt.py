import pytest

from parcel3d.core.io import pbtxt
from parcel3d.core.errors import MetadataError
from parcel3d.core.catalog.gso import read_metadata

GSO_LIKE = r'''
model {
  file: "model.sdf"
}
name: "Vans_Cereal_Honey_Nut_Crunch_11_oz_box"
description: "Van\'s Cereal, Honey Nut Crunch - 11 oz box\nline two"
version: 1
annotations {
  key: "brand"
  value: "Van\'s"
}
annotations {
  key: "gtin"
  value: "00089947801208"
}
categories {
}
categories {
  first: "Consumer Goods"
}
'''


def test_nested_repeated_and_escapes():
    msg = pbtxt.parse(GSO_LIKE)
    assert msg.first("model").first("file") == "model.sdf"
    assert msg.first("description") == "Van's Cereal, Honey Nut Crunch - 11 oz box\nline two"
    assert msg.first("version") == 1
    anns = msg.all("annotations")
    assert [a.first("key") for a in anns] == ["brand", "gtin"]
    assert anns[0].first("value") == "Van's"
    assert len(msg.all("categories")) == 2 and msg.all("categories")[0] == {}


def test_octal_utf8_bytes_decode_to_text():
    # "Grün" in UTF-8 is 47 72 c3 bc 6e -> octal \303\274 as protobuf writes it
    assert pbtxt.parse(r'brand: "Gr\303\274n"').first("brand") == "Grün"
    assert pbtxt.parse(r'x: "\x41\101\u00e9" "cat"').first("x") == "AAécat"


def test_colon_before_block_comments_and_lists():
    msg = pbtxt.parse('# comment\na: { b: 2.5 } c: [1, 2, 3]  d: true')
    assert msg.first("a").first("b") == 2.5
    assert msg.all("c") == [1, 2, 3]
    assert msg.first("d") == "true"


@pytest.mark.parametrize("text, fragment", [
    ('name: "unterminated', "line 1: unterminated string"),
    ("a {\n b: 1\n", "unclosed block"),
    ("a: 1 }", "expected a field name"),
    ("a b", "expected ':' or '{'"),
    ('a: "bad \\q escape"', "unknown escape"),
    ("a: @", "unexpected character"),
    ("a:", "file ends where a value was expected"),
])
def test_malformed_is_one_line_error_naming_file(text, fragment, tmp_path):
    path = tmp_path / "metadata.pbtxt"
    path.write_text(text)
    with pytest.raises(MetadataError) as err:
        pbtxt.parse_file(path)
    message = str(err.value)
    assert str(path) in message and fragment in message and "\n" not in message


def test_read_metadata_fields(tmp_path):
    path = tmp_path / "metadata.pbtxt"
    path.write_text(GSO_LIKE)
    meta = read_metadata(path)
    assert meta["brand"] == "Van's" and meta["category"] == "Consumer Goods"
    assert meta["name"] == "Vans_Cereal_Honey_Nut_Crunch_11_oz_box"


def test_real_gso_metadata(shared_dir):
    cereal = read_metadata(shared_dir / "gso_sample/Vans_Cereal_Honey_Nut_Crunch_11_oz_box/metadata.pbtxt")
    assert cereal["brand"] == "Van's" and cereal["category"] == "Consumer Goods"
    assert cereal["description"].startswith("Van's Cereal")
    mug = read_metadata(shared_dir / "gso_sample/Room_Essentials_Mug_White_Yellow/metadata.pbtxt")
    assert mug["brand"] == "Room Essentials" and mug["category"] == ""  # empty categories { } block


def test_deep_nesting_is_a_one_line_error_not_a_recursion_error(tmp_path):
    path = tmp_path / "metadata.pbtxt"
    path.write_text("a { " * 200_000 + "}" * 200_000)
    with pytest.raises(MetadataError, match=r"metadata\.pbtxt: line 1: blocks nested deeper than 64"):
        read_metadata(path)


def test_metadata_over_its_size_limit_is_refused_before_parsing(tmp_path):
    from parcel3d.core.tolerances import MAX_METADATA_BYTES

    path = tmp_path / "metadata.pbtxt"
    with open(path, "wb") as fh:
        fh.truncate(MAX_METADATA_BYTES + 1)  # sparse: no disk used
    with pytest.raises(MetadataError, match=r"over the 4 MiB limit"):
        read_metadata(path)
