"""ICC profiles for PNG files that describe their colours with gAMA and cHRM.

A PNG without an iCCP or sRGB chunk may state its transfer curve (gAMA, the
file's 1 / display gamma) and its primaries and white (cHRM).  Linear renders
(gamma 1.0) are the common case.  The result is written with an equivalent
ICC v2 matrix/TRC profile instead, which every output format but BMP carries
and colour managers read the same way (libpng's own sRGB test is followed:
a gamma of 1/2.2 within 2 % and sRGB's chromaticities, or none, need no
profile).
"""
from __future__ import annotations

import struct

import numpy as np

#: sRGB's (Rec. 709's) chromaticities: white D65, red, green, blue as (x, y).
SRGB_CHROMATICITIES = ((0.3127, 0.3290), (0.64, 0.33), (0.30, 0.60), (0.15, 0.06))
#: The ICC profile connection space's white, D50, as XYZ (ICC.1 7.2.16).
PCS_WHITE = (0.9642, 1.0, 0.8249)
_BRADFORD = np.array([[0.8951, 0.2664, -0.1614],
                      [-0.7502, 1.7135, 0.0367],
                      [0.0389, -0.0685, 1.0296]])
_SRGB_GAMMA = 1 / 2.2


def _xyz(x: float, y: float) -> np.ndarray:
    return np.array([x / y, 1.0, (1 - x - y) / y])


def colorants(chromaticities) -> tuple[np.ndarray, np.ndarray]:
    """(white XYZ with Y = 1, 3x3 matrix whose columns are the red, green and
    blue colorants as XYZ adapted to D50 by Bradford) for ((xw, yw), (xr, yr),
    (xg, yg), (xb, yb)); raises ValueError for chromaticities that span no
    colour space."""
    (xw, yw), *primaries = chromaticities
    if yw <= 0 or any(y <= 0 for _, y in primaries):
        raise ValueError("a chromaticity y of 0 or below")
    if not all(0 <= v <= 1 for xy in chromaticities for v in xy):
        raise ValueError("a chromaticity outside 0-1")
    white = _xyz(xw, yw)
    basis = np.column_stack([_xyz(x, y) for x, y in primaries])
    if abs(np.linalg.det(basis)) < 1e-6:
        raise ValueError("the primaries lie on one line")
    strengths = np.linalg.solve(basis, white)
    if np.any(strengths <= 0):  # the white is outside the primaries' triangle
        raise ValueError("the white point lies outside the primaries")
    to_xyz = basis * strengths
    cone_scale = (_BRADFORD @ np.array(PCS_WHITE)) / (_BRADFORD @ white)
    adapt = np.linalg.inv(_BRADFORD) @ np.diag(cone_scale) @ _BRADFORD
    matrix = adapt @ to_xyz
    # s15Fixed16Number holds -32768 to 32767.99998.
    if not (np.all(np.isfinite(matrix)) and np.all(np.abs(matrix) < 32000)
            and np.all(np.abs(white) < 32000)):
        raise ValueError("colorants beyond what an ICC profile can hold")
    return white, matrix


def _s15fixed16(values) -> bytes:
    return b"".join(struct.pack(">i", int(round(v * 65536))) for v in values)


def _xyz_tag(values) -> bytes:
    return b"XYZ " + bytes(4) + _s15fixed16(values)


def _text_description(text: str) -> bytes:
    ascii_text = text.encode("ascii") + b"\0"
    # ASCII, then empty Unicode and ScriptCode descriptions (ICC.1:2001 6.5.17).
    return (b"desc" + bytes(4) + struct.pack(">I", len(ascii_text)) + ascii_text
            + bytes(8) + bytes(3) + bytes(67))


def _profile(colour_space: bytes, tags: list[tuple[bytes, bytes]]) -> bytes:
    """An ICC v2.1 display profile with `tags` ((signature, data), shared data once)."""
    table_size = 4 + 12 * len(tags)
    offset, blobs, entries = 128 + table_size, {}, []
    for signature, data in tags:
        if data not in blobs:
            blobs[data] = offset
            offset += -(-len(data) // 4) * 4  # tag data starts on 4-byte boundaries
        entries.append(signature + struct.pack(">II", blobs[data], len(data)))
    body = b"".join(data + bytes(-len(data) % 4) for data in blobs)
    size = 128 + table_size + len(body)
    header = (struct.pack(">I", size) + bytes(4) + bytes([2, 0x10, 0, 0]) + b"mntr"
              + colour_space + b"XYZ " + struct.pack(">6H", 2026, 1, 1, 0, 0, 0)
              + b"acsp" + bytes(24) + struct.pack(">I", 0) + _s15fixed16(PCS_WHITE)
              + bytes(4 + 16 + 28))
    assert len(header) == 128
    return header + struct.pack(">I", len(tags)) + b"".join(entries) + body


def _named(description: str) -> list[tuple[bytes, bytes]]:
    """The description and copyright tags every profile here starts with."""
    return [(b"desc", _text_description(description)),
            (b"cprt", b"text" + bytes(4) + b"No copyright, use freely\0")]


def _rgb_profile(description: str, white_tag: bytes, matrix: np.ndarray, curve: bytes) -> bytes:
    """A matrix/TRC RGB profile: colorant columns of `matrix`, one `curve` for all three."""
    tags = _named(description) + [(b"wtpt", white_tag)]
    tags += [(signature, _xyz_tag(matrix[:, i])) for i, signature in
             enumerate((b"rXYZ", b"gXYZ", b"bXYZ"))]
    tags += [(signature, curve) for signature in (b"rTRC", b"gTRC", b"bTRC")]
    return _profile(b"RGB ", tags)


def _tags(profile: bytes) -> dict[bytes, bytes]:
    """{signature: data} of an ICC profile's tag table; ValueError where it is cut short."""
    if len(profile) < 132:
        raise ValueError("an ICC profile shorter than its header")
    count = struct.unpack(">I", profile[128:132])[0]
    if 132 + 12 * count > len(profile):
        raise ValueError("an ICC tag table past the profile's end")
    tags = {}
    for i in range(count):
        signature, offset, size = struct.unpack(">4sII", profile[132 + 12 * i:144 + 12 * i])
        if offset + size > len(profile):
            raise ValueError("an ICC tag past the profile's end")
        tags[signature] = profile[offset:offset + size]
    return tags


def grey_as_rgb(profile: bytes) -> bytes | None:
    """An RGB profile that shows R = G = B pixels as the grey `profile` shows grey.

    A grey profile maps a value g to Y = kTRC(g) times the D50 white; an RGB
    matrix/TRC profile with kTRC as its three curves and colorants that sum to
    D50 (sRGB's) maps (g, g, g) to the same.  For RGB results of grey inputs
    (sheets, WebP).  None where the profile is not a grey one with a kTRC
    'curv' tag (LUT-based or parametric profiles).
    """
    try:
        if profile[16:20] != b"GRAY":
            return None
        tags = _tags(profile)
    except (ValueError, struct.error):
        return None
    curve, white = tags.get(b"kTRC", b""), tags.get(b"wtpt", b"")
    if curve[:4] != b"curv" or white[:4] != b"XYZ " or len(white) != 20:
        return None
    _, matrix = colorants(SRGB_CHROMATICITIES)
    return _rgb_profile("Grey profile as RGB", white, matrix, curve)


def profile_for_png(file_gamma: float, chromaticities=None, *, grey: bool) -> bytes | None:
    """The ICC profile equivalent to a PNG's gAMA (`file_gamma`, the chunk's
    value / 100000) and cHRM (`chromaticities` as in `colorants`, or None for
    sRGB's), or None where they describe sRGB or nothing usable.  A grey
    profile needs only the white of the chromaticities."""
    if not 0.01 <= file_gamma <= 100:
        return None
    chromaticities = SRGB_CHROMATICITIES if chromaticities is None else tuple(chromaticities)
    compared = slice(0, 1) if grey else slice(0, 4)
    srgb_colours = np.allclose(chromaticities[compared], SRGB_CHROMATICITIES[compared], atol=1e-3)
    if abs(file_gamma / _SRGB_GAMMA - 1) <= 0.02 and srgb_colours:
        return None
    display_gamma = min(1 / file_gamma, 255.99)
    curve = b"curv" + bytes(4) + struct.pack(">IH", 1, int(round(display_gamma * 256)))
    name = f"PNG gAMA {file_gamma:.5g}" + ("" if srgb_colours else " cHRM")
    if grey:  # a grey profile has the white and one curve (ICC.1 6.3.1.1 monochrome)
        xw, yw = chromaticities[0]
        if not (0 < yw <= 1 and 0 <= xw <= 1):
            return None
        return _profile(b"GRAY", _named(name) + [(b"wtpt", _xyz_tag(_xyz(xw, yw))),
                                                 (b"kTRC", curve)])
    try:
        white, matrix = colorants(chromaticities)
    except ValueError:
        return None
    return _rgb_profile(name, _xyz_tag(white), matrix, curve)
