"""Code 128 and GS1-128 barcodes (ISO/IEC 15417): symbol values, check character, module widths."""

from __future__ import annotations

# Bar/space widths of the 107 symbols (values 0-102, Start A/B/C = 103/104/105, Stop = 106).
PATTERNS = (
    "212222 222122 222221 121223 121322 131222 122213 122312 132212 221213 221312 231212 112232 122132 "
    "122231 113222 123122 123221 223211 221132 221231 213212 223112 312131 311222 321122 321221 312212 "
    "322112 322211 212123 212321 232121 111323 131123 131321 112313 132113 132311 211313 231113 231311 "
    "112133 112331 132131 113123 113321 133121 313121 211331 231131 213113 213311 213131 311123 311321 "
    "331121 312113 312311 332111 314111 221411 431111 111224 111422 121124 121421 141122 141221 112214 "
    "112412 122114 122411 142112 142211 241211 221114 413111 241112 134111 111242 121142 121241 114212 "
    "124112 124211 411212 421112 421211 212141 214121 412121 111143 111341 131141 114113 114311 411113 "
    "411311 113141 114131 311141 411131 211412 211214 211232 2331112"
).split()
START_B, START_C, FNC1, STOP = 104, 105, 102, 106


def symbol_values(data: str, gs1: bool = False) -> list[int]:
    """Symbol values from start to check character (without stop).

    All-digit data of even length uses code set C (two digits per symbol); anything else code set
    B (ASCII 32-127). ``gs1`` puts FNC1 after the start (GS1-128).
    """
    if data.isdigit() and len(data) % 2 == 0:
        values = [START_C] + ([FNC1] if gs1 else []) + [int(data[i:i + 2]) for i in range(0, len(data), 2)]
    else:
        if gs1:
            raise ValueError("GS1-128 here needs an even number of digits")
        bad = [c for c in data if not 32 <= ord(c) <= 127]
        if bad:
            raise ValueError(f"code set B cannot encode {bad[0]!r}")
        values = [START_B] + [ord(c) - 32 for c in data]
    check = (values[0] + sum(i * v for i, v in enumerate(values[1:], 1))) % 103
    return values + [check]


def modules(data: str, gs1: bool = False, quiet: int = 10) -> list[int]:
    """Alternating bar/space widths in modules, starting and ending with a quiet zone (space)."""
    widths = [quiet]
    for v in symbol_values(data, gs1) + [STOP]:
        widths += [int(c) for c in PATTERNS[v]]
    return widths + [quiet]


def gs1_check_digit(digits: str) -> int:
    """GS1 mod-10 check digit (weights 3, 1 from the right) of the digits before it."""
    total = sum(int(d) * (3 if i % 2 == 0 else 1) for i, d in enumerate(reversed(digits)))
    return (10 - total % 10) % 10
