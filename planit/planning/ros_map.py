"""A cost grid as a ROS ``map_server`` map (binary PGM + YAML), and back.

ROS 2's ``nav2_map_server`` (``map_io``) reads a map as follows, with
``negate: 0``: a pixel's grey level ``g`` (0..255) gives ``occ = 1 - g / 255``;
in ``mode: scale``, ``occ > occupied_thresh`` is occupied (100),
``occ < free_thresh`` is free (0), and anything between is
``rint((occ - free_thresh) / (occupied_thresh - free_thresh) · 100)``.

We choose the thresholds so that this gives back an integer *level* exactly:

* an inside cell of cost ``c`` gets level ``L = round(99 · min(c / scale, 1))``
  (0..99) and grey ``g = 255 - L`` (156..255);
* ``free_thresh = 0.25 / 255`` and ``occupied_thresh = 100.25 / 255``, so
  ``occ = L / 255`` reads as occupancy ``rint(L - 0.25) = L`` (and 0 for L = 0);
* cells outside the room, and a one-cell wall drawn around the grid, get grey 0:
  ``occ = 1``, lethal (100).

``scale`` (the largest cost, in the model's units) is written to the YAML as
``planit_cost_scale``, a key ``map_server`` ignores, so ``c ≈ L / 99 · scale``
inverts it to within half a level. The image's first row is the *highest* y
(``map_server`` flips it), and the YAML's ``origin`` is the lower-left corner
of the lower-left pixel, the wall included.
"""

from __future__ import annotations

import io
import re
import zipfile
from dataclasses import dataclass

import numpy as np

from planit.world.geometry import BoolArray, FloatArray

#: Highest level an inside cell gets: map_server's occupancies 0..99 (100 is lethal).
MAX_LEVEL = 99
#: Thresholds that make map_server's scale mode read the level back exactly (docstring).
FREE_THRESH = 0.25 / 255
OCCUPIED_THRESH = 100.25 / 255
LETHAL_GREY = 0
#: Filename-safe map names: what an environment id may be (planit.world.spec.Identifier).
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


@dataclass(frozen=True)
class RosMap:
    """A ``map_server`` map: its image and its YAML."""

    name: str
    pgm: bytes
    yaml: str

    def zip(self) -> bytes:
        """``NAME.pgm`` and ``NAME.yaml`` in one zip archive."""
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(f"{self.name}.pgm", self.pgm)
            archive.writestr(f"{self.name}.yaml", self.yaml)
        return buffer.getvalue()


@dataclass(frozen=True)
class RosCostGrid:
    """A map read back: grid in the planit convention (row 0 = lowest y)."""

    origin: FloatArray  # (2,) lower-left corner of cell [0, 0], metres
    resolution: float  # metres per cell
    cost: FloatArray  # (H, W) the cost, from the level and the scale; NaN where lethal
    lethal: BoolArray  # (H, W) walls and outside the room
    level: np.ndarray  # (H, W) int, map_server's occupancy 0..100


def cost_levels(cost: FloatArray, scale: float) -> np.ndarray:
    """Occupancy levels 0..99 of costs (any shape) against ``scale`` (> 0)."""
    if not scale > 0:
        raise ValueError(f"scale must be positive, got {scale}")
    ratio = np.clip(np.nan_to_num(np.asarray(cost, dtype=float) / scale), 0.0, 1.0)
    levels: np.ndarray = np.rint(ratio * MAX_LEVEL).astype(np.int64)
    return levels


def to_ros_map(
    name: str,
    cost: FloatArray,
    inside: BoolArray,
    origin: FloatArray,
    resolution: float,
    scale: float,
) -> RosMap:
    """The map of ``cost`` (H, W, row 0 = lowest y); cells not ``inside`` and a wall are lethal.

    ``scale`` is the cost drawn as level 99 (the grid's maximum, usually).
    """
    if not _NAME.match(name):
        raise ValueError(f"map name {name!r} is not a safe file name")
    h, w = cost.shape
    grey = np.full((h + 2, w + 2), LETHAL_GREY, dtype=np.uint8)
    levels = cost_levels(cost, scale)
    grey[1:-1, 1:-1] = np.where(inside, 255 - levels, LETHAL_GREY).astype(np.uint8)
    image = grey[::-1]  # first image row = highest y
    pgm = f"P5\n# planit cost map {name}\n{w + 2} {h + 2}\n255\n".encode() + image.tobytes()
    x0, y0 = float(origin[0]) - resolution, float(origin[1]) - resolution
    yaml = (
        f"image: {name}.pgm\n"
        "mode: scale\n"
        f"resolution: {float(resolution)!r}\n"
        f"origin: [{x0!r}, {y0!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH!r}\n"
        f"free_thresh: {FREE_THRESH!r}\n"
        "# Beyond map_server (it ignores these): cost = (255 - grey) / 99 * planit_cost_scale\n"
        "# for grey >= 156; grey 0 is a wall or outside the room.\n"
        f"planit_cost_scale: {float(scale)!r}\n"
        f"planit_max_level: {MAX_LEVEL}\n"
    )
    return RosMap(name, pgm, yaml)


def read_pgm(data: bytes) -> np.ndarray:
    """The grey levels (H, W) uint8 of a binary (P5) 8-bit PGM, first row first."""
    fields: list[bytes] = []
    pos = 0
    while len(fields) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while end < len(data) and not data[end : end + 1].isspace():
            end += 1
        if end == pos:
            raise ValueError("truncated PGM header")
        fields.append(data[pos:end])
        pos = end
    magic, width, height, maxval = fields[0], int(fields[1]), int(fields[2]), int(fields[3])
    if magic != b"P5" or maxval != 255:
        raise ValueError(f"expected an 8-bit binary PGM (P5, 255), got {magic!r}, {maxval}")
    pixels = data[pos + 1 : pos + 1 + width * height]  # one whitespace byte ends the header
    if len(pixels) != width * height:
        raise ValueError("PGM pixel data is shorter than its header says")
    return np.frombuffer(pixels, dtype=np.uint8).reshape(height, width)


def read_map_yaml(text: str) -> dict[str, str | float | list[float]]:
    """The flat ``key: value`` YAML of a map (numbers, strings, ``[a, b, c]`` lists)."""
    out: dict[str, str | float | list[float]] = {}
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, sep, value = line.partition(":")
        if not sep:
            raise ValueError(f"not a key: value line: {raw!r}")
        value = value.strip()
        if value.startswith("[") and value.endswith("]"):
            out[key.strip()] = [float(v) for v in value[1:-1].split(",")]
        else:
            try:
                out[key.strip()] = float(value)
            except ValueError:
                out[key.strip()] = value
    return out


def read_ros_map(pgm: bytes, yaml: str) -> RosCostGrid:
    """Read a map written by :func:`to_ros_map` the way map_server does, and invert the scale."""
    meta = read_map_yaml(yaml)
    grey = read_pgm(pgm)[::-1].astype(float)  # back to row 0 = lowest y
    free, occupied = _number(meta, "free_thresh"), _number(meta, "occupied_thresh")
    occ = 1.0 - grey / 255.0
    level = np.where(
        occ > occupied,
        100,
        np.where(occ < free, 0, np.rint((occ - free) / (occupied - free) * 100.0)),
    ).astype(np.int64)
    lethal = level >= 100
    scale = _number(meta, "planit_cost_scale")
    cost = np.where(lethal, np.nan, level / MAX_LEVEL * scale)
    origin = meta.get("origin")
    if not isinstance(origin, list) or len(origin) != 3:
        raise ValueError(f"origin must be [x, y, yaw], got {origin!r}")
    return RosCostGrid(np.array(origin[:2]), _number(meta, "resolution"), cost, lethal, level)


def _number(meta: dict[str, str | float | list[float]], key: str) -> float:
    value = meta.get(key)
    if not isinstance(value, float):
        raise ValueError(f"{key} must be a number, got {value!r}")
    return value
