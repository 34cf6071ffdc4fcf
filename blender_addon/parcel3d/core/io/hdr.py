"""Radiance ``.hdr`` (RGBE) images: a pure-Python/numpy reader.

Format (Greg Ward's Radiance "picture" file): a text header starting with ``#?`` (``#?RADIANCE``,
``#?RGBE``, ...), ``KEY=value`` lines (``FORMAT=32-bit_rle_rgbe`` is the only pixel format read here;
``EXPOSURE=`` is recorded but, as Blender, stb_image and most tools do, not applied), a blank line,
then the resolution string, normally ``-Y <height> +X <width>`` (top row first, left to right; the
other seven orientations are read too). Each scanline is either

- *new-style run-length encoded*: bytes ``2 2 hi lo`` with ``hi << 8 | lo == width`` (8 <= width <
  32768), then the four components (R, G, B, E) one after the other, each as runs: a count byte
  ``c > 128`` repeats the next byte ``c - 128`` times, ``1 <= c <= 128`` is followed by ``c`` literal bytes;
- *flat*: ``width`` RGBE quadruplets, where the old-style run marker ``1 1 1 n`` repeats the previous
  pixel ``n << (8 * k)`` times (k = number of markers in a row before this one).

Files whose scanlines are all new-style RLE (what Blender, Radiance and Poly Haven write) are
decoded by walking every scanline's tokens in lockstep with numpy (an 8192x4096 map in ~5-8 s on
one core); anything else, and every broken file, goes through a plain scanline-by-scanline decoder
whose errors name the scanline.

A pixel decodes as ``m * 2 ** (E - 136)`` per component (0 when E == 0), exactly as Blender (through
OpenImageIO) and stb_image decode it, so what we measure is what Cycles renders with. (Radiance's own
``colr_color`` adds half a step, ``(m + 0.5) * ...``: at most 0.4% brighter.)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import Parcel3DError

RGBE_FORMAT = "32-bit_rle_rgbe"
MIN_RLE_WIDTH, MAX_RLE_WIDTH = 8, 32767
MAX_HEADER_BYTES = 64 * 1024
MAX_PIXELS = 1 << 28  # 16k x 16k: beyond that a resolution line is surely garbage
FAST_CHUNK_BYTES = 1 << 24  # bytes expanded per step by the vectorised path (bounds its index arrays)
#: 2 ** (E - 136) per exponent byte E (E == 0: black), so a component is m * _SCALE[E].
_SCALE = np.array([0.0] + [np.ldexp(1.0, e - 136) for e in range(1, 256)], np.float32)


@dataclass(frozen=True)
class HdrHeader:
    """What the header says: size, orientation (``'-Y', '+X'`` is standard), exposure, byte offset of the data."""

    width: int
    height: int
    axes: tuple[str, str]
    exposure: float
    data_offset: int


def read_header(data: bytes, path: os.PathLike | str = "hdr") -> HdrHeader:
    """Parse a Radiance header; raise a one-line :class:`Parcel3DError` naming ``path`` when it is malformed."""
    if not data.startswith(b"#?"):
        raise Parcel3DError(path, "not a Radiance HDR file (no '#?' magic line)")
    pos, fmt, exposure = 0, None, 1.0
    while True:
        end = data.find(b"\n", pos, MAX_HEADER_BYTES)
        if end < 0:
            raise Parcel3DError(path, "Radiance header is truncated (no blank line before the resolution)")
        line = data[pos:end].decode("latin-1").strip()
        pos = end + 1
        if not line:
            break
        if line.startswith("FORMAT="):
            fmt = line[7:].strip()
        elif line.startswith("EXPOSURE="):
            try:
                exposure *= float(line[9:])
            except ValueError:
                raise Parcel3DError(path, f"Radiance header has a malformed EXPOSURE line {line!r}") from None
    if fmt is not None and fmt != RGBE_FORMAT:
        raise Parcel3DError(path, f"unsupported Radiance pixel format {fmt!r} (only {RGBE_FORMAT} is read)")
    end = data.find(b"\n", pos, pos + 256)
    if end < 0:
        raise Parcel3DError(path, "Radiance file is truncated before its resolution line")
    parts = data[pos:end].decode("latin-1").split()
    ok = len(parts) == 4 and {parts[0][1:], parts[2][1:]} == {"X", "Y"} and \
        all(p[0] in "+-" for p in parts[::2]) and all(p.isdigit() for p in parts[1::2])
    if not ok:
        raise Parcel3DError(path, f"Radiance resolution line {data[pos:end][:40]!r} is not like '-Y 1024 +X 2048'")
    sizes = {parts[0][1]: int(parts[1]), parts[2][1]: int(parts[3])}
    width, height = sizes["X"], sizes["Y"]
    if width < 1 or height < 1 or width * height > MAX_PIXELS:
        raise Parcel3DError(path, f"Radiance resolution {width}x{height} is out of range")
    return HdrHeader(width, height, (parts[0], parts[2]), exposure, end + 1)


#: memoryviews of 128 copies of each byte value: runs are sliced from them without allocating
_RUN_BYTES = [memoryview(bytes([v]) * 128) for v in range(256)]


def _rle_scanline(data: memoryview, pos: int, length: int, out: bytearray, base: int) -> int:
    """Decode one new-style RLE scanline of ``length`` pixels into four planes (R, G, B, E) at
    ``out[base + plane * length]``; return the position after it. IndexError/ValueError on bad data."""
    end = len(data)
    for plane in range(4):
        x = base + plane * length
        stop = x + length
        while x < stop:
            c = data[pos]
            if c > 128:  # a run: the next byte, c - 128 times
                c -= 128
                if x + c > stop:
                    raise ValueError("a run overflows the scanline")
                out[x:x + c] = _RUN_BYTES[data[pos + 1]][:c]
                pos += 2
            elif c:  # c literal bytes
                pos += 1
                if pos + c > end:
                    raise IndexError("data ends inside a literal run")
                if x + c > stop:
                    raise ValueError("a literal run overflows the scanline")
                out[x:x + c] = data[pos:pos + c]
                pos += c
            else:
                raise ValueError("a zero-length literal run")
            x += c
    return pos


def _walk(src: np.ndarray, starts: np.ndarray, length: int):
    """Walk the run-length tokens of many RLE scanlines in lockstep (one numpy step per token index).

    Parameters
    ----------
    src : (N,) uint8, the whole file
    starts : (S,) int64, byte positions of the scanlines' first tokens (after their 4-byte markers)
    length : pixels per scanline

    Returns
    -------
    ends : (S,) int64, the position after each scanline
    ok : (S,) bool, the scanline decoded to exactly 4 * length bytes, no token crossing a plane
    tokens : (scanline (T,) int32, x (T,) int32, position (T,) int64, count byte (T,) uint8) of every token
    """
    size, limit = len(src), 4 * length
    pos = starts.astype(np.int64)
    x = np.zeros(len(starts), np.int64)
    ok = np.ones(len(starts), bool)
    active = np.arange(len(starts), dtype=np.int32)
    parts = []
    while len(active):
        p = pos[active]
        c = src[np.minimum(p, size - 1)]
        run = c > 128
        n = np.where(run, c.astype(np.int64) - 128, c)
        xi = x[active]
        bad = (p >= size) | (n == 0) | (xi // length != (xi + np.maximum(n, 1) - 1) // length)
        parts.append((active, xi.astype(np.int32), p, c))
        x[active] = xi + n
        pos[active] = p + np.where(run, 2, n + 1)
        ok[active[bad]] = False
        active = active[~bad & (xi + n < limit)]
    ok &= (x == limit) & (pos <= size)
    return pos, ok, tuple(np.concatenate(col) for col in zip(*parts))


def _spans(dst: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Every index of the spans ``[dst, dst + n)``, concatenated."""
    return np.repeat(dst - (np.cumsum(n) - n), n) + np.arange(int(n.sum()), dtype=np.int64)


def _decode_rle_fast(data: bytes, offset: int, count: int, length: int) -> np.ndarray | None:
    """(count, length, 4) uint8 of a file whose scanlines are all new-style RLE, or None.

    Scanline starts are found by their 4-byte marker and confirmed by chaining: scanline i + 1 must
    start where scanline i ends (a marker inside literal data is a candidate off the chain, ignored).
    Anything unexpected (a flat scanline, a truncated or corrupt file) returns None, and the
    sequential decoder, which names the faulty scanline, takes over.
    """
    src = np.frombuffer(data, np.uint8)
    body = src[offset:]
    if len(body) < 4:
        return None
    hits = np.flatnonzero((body[:-3] == 2) & (body[1:-2] == 2) & (body[2:-1] == length >> 8)
                          & (body[3:] == length & 255)) + offset
    if len(hits) < count or hits[0] != offset:
        return None
    ends, ok, (line, x, p, c) = _walk(src, hits + 4, length)
    index = {int(h): k for k, h in enumerate(hits)}
    row_of = np.full(len(hits), -1, np.int64)
    at = offset
    for row in range(count):
        k = index.get(at)
        if k is None or not ok[k]:
            return None
        row_of[k] = row
        at = int(ends[k])
    rows = row_of[line]
    keep = rows >= 0
    rows, x, p, c = rows[keep], x[keep], p[keep], c[keep]
    run = c > 128
    n = np.where(run, c.astype(np.int64) - 128, c)
    dst = rows * (4 * length) + x
    planes = np.empty(count * 4 * length, np.uint8)
    bounds = np.searchsorted(np.cumsum(n), np.arange(FAST_CHUNK_BYTES, int(n.sum()) + FAST_CHUNK_BYTES,
                                                     FAST_CHUNK_BYTES))
    lo = 0
    for hi in np.unique(np.minimum(bounds + 1, len(n))):
        r, d, nn, pp = run[lo:hi], dst[lo:hi], n[lo:hi], p[lo:hi]
        planes[_spans(d[r], nn[r])] = np.repeat(src[pp[r] + 1], nn[r])
        planes[_spans(d[~r], nn[~r])] = src[_spans(pp[~r] + 1, nn[~r])]
        lo = hi
    return planes.reshape(count, 4, length).transpose(0, 2, 1)


def _flat_scanline(data: bytes, pos: int, length: int) -> tuple[np.ndarray, int]:
    """(length, 4) uint8 of a flat (or old-style RLE) scanline and the position after it."""
    chunk = np.frombuffer(data, np.uint8, count=4 * length, offset=pos).reshape(length, 4) \
        if pos + 4 * length <= len(data) else None
    if chunk is not None and not ((chunk[:, 0] == 1) & (chunk[:, 1] == 1) & (chunk[:, 2] == 1)).any():
        return chunk, pos + 4 * length
    pixels, shift = [], 0  # old-style runs: slow, and very rare in the wild
    while len(pixels) < length:
        quad = data[pos:pos + 4]
        if len(quad) < 4:
            raise IndexError("data ends inside a scanline")
        pos += 4
        if quad[0] == 1 and quad[1] == 1 and quad[2] == 1:
            if not pixels:
                raise ValueError("old-style run with no pixel to repeat")
            count = quad[3] << shift
            if len(pixels) + count > length:
                raise ValueError("old-style run overflows the scanline")
            pixels += [pixels[-1]] * count
            shift += 8
        else:
            pixels.append(bytes(quad))
            shift = 0
    return np.frombuffer(b"".join(pixels), np.uint8).reshape(length, 4), pos


def _decode_sequential(data: bytes, pos: int, count: int, length: int, path) -> np.ndarray:
    """(count, length, 4) uint8, one scanline after the other (any mix of RLE and flat scanlines)."""
    rows = np.empty((count, length, 4), np.uint8)
    view = memoryview(data)
    planes = bytearray(4 * length * count)
    rle_rows = np.zeros(count, bool)
    try:
        for i in range(count):
            marker = data[pos:pos + 4]
            if MIN_RLE_WIDTH <= length <= MAX_RLE_WIDTH and len(marker) == 4 and marker[0] == 2 and marker[1] == 2 \
                    and marker[2] < 128:
                if (marker[2] << 8 | marker[3]) != length:
                    raise ValueError(f"run-length scanline says width {marker[2] << 8 | marker[3]}, the header {length}")
                pos = _rle_scanline(view, pos + 4, length, planes, 4 * length * i)
                rle_rows[i] = True
            else:
                rows[i], pos = _flat_scanline(data, pos, length)
    except IndexError:
        raise Parcel3DError(path, f"Radiance HDR is truncated at scanline {i + 1} of {count}") from None
    except ValueError as exc:
        raise Parcel3DError(path, f"Radiance HDR data is corrupt at scanline {i + 1} of {count}: {exc}") from None
    if rle_rows.any():
        rows[rle_rows] = np.frombuffer(planes, np.uint8).reshape(count, 4, length).transpose(0, 2, 1)[rle_rows]
    return rows


def decode_rgbe(data: bytes, path: os.PathLike | str = "hdr") -> tuple[np.ndarray, HdrHeader]:
    """(height, width, 4) uint8 RGBE pixels, top row first, and the header."""
    head = read_header(data, path)
    first, second = head.axes
    count = head.height if first[1] == "Y" else head.width   # scanlines ...
    length = head.width if first[1] == "Y" else head.height  # ... of this many pixels
    rows = None
    if MIN_RLE_WIDTH <= length <= MAX_RLE_WIDTH:
        rows = _decode_rle_fast(data, head.data_offset, count, length)
    if rows is None:
        rows = _decode_sequential(data, head.data_offset, count, length, path)
    # to [row top->bottom, column left->right]
    img = rows if first[1] == "Y" else rows.transpose(1, 0, 2)
    y_axis, x_axis = (first, second) if first[1] == "Y" else (second, first)
    if y_axis[0] == "+":
        img = img[::-1]
    if x_axis[0] == "-":
        img = img[:, ::-1]
    return np.ascontiguousarray(img), head


def rgbe_to_float(rgbe: np.ndarray) -> np.ndarray:
    """(..., 4) uint8 RGBE -> (..., 3) float32 linear RGB."""
    out = rgbe[..., :3].astype(np.float32)
    out *= _SCALE[rgbe[..., 3]][..., None]
    return out


def read_hdr(path: os.PathLike | str) -> np.ndarray:
    """A Radiance ``.hdr`` as (height, width, 3) float32 linear RGB, top row first.

    Truncated or corrupt files raise a one-line :class:`Parcel3DError` naming the file.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise Parcel3DError(path, f"cannot read: {exc.strerror or exc}") from None
    rgbe, _ = decode_rgbe(data, path)
    return rgbe_to_float(rgbe)
