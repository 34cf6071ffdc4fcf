"""A small, strict parser for protobuf text format, as used by GSO ``metadata.pbtxt``.

Handles nested blocks (``name { ... }`` and ``name: { ... }``), repeated fields, empty blocks,
``#`` comments, adjacent-string concatenation and the C-style escapes protobuf writes
(``\\'``, ``\\n``, octal ``\\303\\251`` UTF-8 bytes, ``\\xHH``). Values come back as
:class:`Message` objects: ordered ``field -> [values]`` maps.
"""

from __future__ import annotations

import os
import re
from typing import Any

from ..errors import MetadataError

_SIMPLE_ESCAPES = {
    "n": b"\n", "t": b"\t", "r": b"\r", "a": b"\a", "b": b"\b", "f": b"\f", "v": b"\v",
    "\\": b"\\", "'": b"'", '"': b'"', "?": b"?",
}
_TOKEN = re.compile(
    r"""
    (?P<ws>[ \t\r\n]+) |
    (?P<comment>\#[^\n]*) |
    (?P<string>"(?:[^"\\\n]|\\.)*"|'(?:[^'\\\n]|\\.)*') |
    (?P<badstring>["'][^\n]*) |
    (?P<number>[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?[fF]?|-?inf(?:inity)?|nan) |
    (?P<ident>[A-Za-z_][A-Za-z0-9_.]*) |
    (?P<punct>[{}<>:\[\],;])
    """,
    re.VERBOSE,
)


class Message(dict):
    """Ordered ``field -> list of values``; values are str, int, float or Message."""

    def first(self, field: str, default: Any = None) -> Any:
        values = self.get(field)
        return values[0] if values else default

    def all(self, field: str) -> list:
        return list(self.get(field, []))


def unescape(body: str, *, path: str | None = None, line: int = 0) -> str:
    """Decode the inside of a protobuf string literal (escapes are UTF-8 bytes)."""
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        ch = body[i]
        if ch != "\\":
            out += ch.encode("utf-8")
            i += 1
            continue
        if i + 1 >= n:
            raise MetadataError(path, f"line {line}: dangling backslash in string")
        esc = body[i + 1]
        if esc in _SIMPLE_ESCAPES:
            out += _SIMPLE_ESCAPES[esc]
            i += 2
        elif esc in "01234567":
            j = i + 1
            while j < n and j < i + 4 and body[j] in "01234567":
                j += 1
            out.append(int(body[i + 1:j], 8) & 0xFF)
            i = j
        elif esc in "xX":
            j = i + 2
            while j < n and j < i + 4 and body[j] in "0123456789abcdefABCDEF":
                j += 1
            if j == i + 2:
                raise MetadataError(path, f"line {line}: \\x escape without hex digits")
            out.append(int(body[i + 2:j], 16))
            i = j
        elif esc in "uU":
            width = 4 if esc == "u" else 8
            digits = body[i + 2:i + 2 + width]
            if len(digits) != width or not all(c in "0123456789abcdefABCDEF" for c in digits):
                raise MetadataError(path, f"line {line}: bad \\{esc} escape")
            out += chr(int(digits, 16)).encode("utf-8")
            i += 2 + width
        else:
            raise MetadataError(path, f"line {line}: unknown escape \\{esc}")
    return out.decode("utf-8", errors="replace")


def _tokenize(text: str, path: str | None):
    pos, line = 0, 1
    tokens = []
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            raise MetadataError(path, f"line {line}: unexpected character {text[pos]!r}")
        kind = m.lastgroup
        value = m.group()
        if kind == "badstring":
            raise MetadataError(path, f"line {line}: unterminated string")
        if kind not in ("ws", "comment"):
            tokens.append((kind, value, line))
        line += value.count("\n")
        pos = m.end()
    return tokens


def _scalar(kind: str, value: str):
    if kind == "number":
        v = value.rstrip("fF") if not value.lower().startswith(("inf", "-inf", "nan")) else value
        try:
            return int(v)
        except ValueError:
            return float(v)
    return value  # identifiers: true / false / enum names


#: Nesting depth of blocks (GSO metadata nests 2-3 levels; far below Python's recursion limit).
MAX_DEPTH = 64


def parse(text: str, path: os.PathLike | str | None = None) -> Message:
    """Parse protobuf text format.

    Raises
    ------
    MetadataError
        One line naming ``path``, the line number and the problem.
    """
    spath = None if path is None else os.fspath(path)
    tokens = _tokenize(text, spath)
    pos = 0
    depth = 0

    def peek():
        return tokens[pos] if pos < len(tokens) else (None, None, tokens[-1][2] if tokens else 1)

    def take():
        nonlocal pos
        tok = peek()
        pos += 1
        return tok

    def parse_value(line: int):
        kind, value, tline = peek()
        if kind == "string":
            parts = []
            while peek()[0] == "string":
                _, lit, sline = take()
                parts.append(unescape(lit[1:-1], path=spath, line=sline))
            return "".join(parts)
        if kind in ("number", "ident"):
            take()
            return _scalar(kind, value)
        if kind == "punct" and value in "{<":
            take()
            nonlocal depth
            depth += 1
            if depth > MAX_DEPTH:
                raise MetadataError(spath, f"line {tline}: blocks nested deeper than {MAX_DEPTH}")
            try:
                return parse_fields(closer="}" if value == "{" else ">")
            finally:
                depth -= 1
        if kind is None:
            raise MetadataError(spath, f"line {line}: file ends where a value was expected")
        raise MetadataError(spath, f"line {tline}: expected a value, found {value!r}")

    def parse_fields(closer: str | None) -> Message:
        msg = Message()
        while True:
            kind, value, line = peek()
            if kind is None:
                if closer:
                    raise MetadataError(spath, f"line {line}: unclosed block (missing {closer!r})")
                return msg
            if kind == "punct" and value == closer:
                take()
                return msg
            if kind == "punct" and value in ",;":
                take()
                continue
            if kind != "ident":
                raise MetadataError(spath, f"line {line}: expected a field name, found {value!r}")
            take()
            name = value
            nkind, nvalue, nline = peek()
            if nkind == "punct" and nvalue == ":":
                take()
                if peek()[0] == "punct" and peek()[1] == "[":
                    take()
                    while not (peek()[0] == "punct" and peek()[1] == "]"):
                        if peek()[0] is None:
                            raise MetadataError(spath, f"line {nline}: unclosed list")
                        msg.setdefault(name, []).append(parse_value(nline))
                        if peek()[0] == "punct" and peek()[1] == ",":
                            take()
                    take()
                    continue
                msg.setdefault(name, []).append(parse_value(nline))
            elif nkind == "punct" and nvalue in "{<":
                msg.setdefault(name, []).append(parse_value(nline))
            else:
                shown = "end of file" if nkind is None else repr(nvalue)
                raise MetadataError(spath, f"line {nline}: expected ':' or '{{' after {name!r}, found {shown}")

    return parse_fields(closer=None)


def parse_file(path: os.PathLike | str) -> Message:
    from ..errors import Parcel3DError
    from ..tolerances import MAX_METADATA_BYTES
    from .safeio import read_bytes

    try:
        raw = read_bytes(path, max_bytes=MAX_METADATA_BYTES, what="metadata")
    except Parcel3DError as exc:
        raise MetadataError(exc.path, exc.problem) from None
    return parse(raw.decode("utf-8", errors="replace"), path)
