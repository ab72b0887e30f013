"""A site's obstacle cells as a bitmap: compact to store and to send, fast for any number of cells.

The grid is a boolean array ``blocked[y, x]`` (``height`` rows of ``width``
cells). Its *bitmap* is the row-major sequence of the ``width × height`` cells,
eight to a byte, the first cell in the highest bit (``numpy.packbits``): cell
``(x, y)`` is bit ``7 - i % 8`` of byte ``i // 8`` with ``i = y · width + x``; the
unused bits of the last byte are 0. A 2048 × 2048 site takes 512 KiB whatever
its obstacles; the API sends it base64-encoded (:func:`to_base64`).

:func:`from_map_text` reads MovingAI ``.map`` text like
:func:`app.engine.mapf.formats.parse_movingai_map` (the same header and cell
characters) but row by row with numpy instead of cell by cell.
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

from .arrays import BoolArray
from .mapf.formats import PASSABLE, FormatError, parse_movingai_map

Cell = tuple[int, int]


class GridError(ValueError):
    """A bitmap or cell list that does not fit the grid; the message says why."""


def empty(width: int, height: int) -> BoolArray:
    return np.zeros((height, width), dtype=bool)


def nbytes(width: int, height: int) -> int:
    """Bytes of the bitmap of a ``width × height`` grid."""
    return (width * height + 7) // 8


def from_cells(width: int, height: int, cells: Iterable[Sequence[int]]) -> BoolArray:
    """The grid with ``cells`` blocked (each inside the grid: the caller has checked them)."""
    grid = empty(width, height)
    xy = np.asarray(list(cells), dtype=np.int64).reshape(-1, 2)
    if len(xy):
        grid[xy[:, 1], xy[:, 0]] = True
    return grid


def cells(grid: BoolArray) -> list[list[int]]:
    """The blocked cells ``[x, y]``, row by row (y, then x, ascending)."""
    ys, xs = np.nonzero(grid)
    out: list[list[int]] = np.column_stack((xs, ys)).tolist()
    return out


def to_bytes(grid: BoolArray) -> bytes:
    return np.packbits(grid.reshape(-1)).tobytes()


def from_bytes(width: int, height: int, data: bytes) -> BoolArray:
    """The grid of a bitmap; :class:`GridError` if its length or padding is wrong."""
    need = nbytes(width, height)
    if len(data) != need:
        raise GridError(f"a {width}×{height} grid's bitmap has {need} bytes, not {len(data)}")
    bits = np.unpackbits(np.frombuffer(data, dtype=np.uint8))
    if bits[width * height:].any():
        raise GridError("the bits after the last cell must be 0")
    return bits[: width * height].astype(bool).reshape(height, width)


def to_base64(grid: BoolArray) -> str:
    return base64.b64encode(to_bytes(grid)).decode("ascii")


def from_base64(width: int, height: int, text: str) -> BoolArray:
    try:
        data = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise GridError("not base64 (RFC 4648, with padding)") from None
    return from_bytes(width, height, data)


def from_map_text(text: str) -> tuple[int, int, BoolArray]:
    """``(width, height, grid)`` of MovingAI map text; :class:`FormatError` as the engine's parser."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    start = next((k for k, line in enumerate(lines) if line.strip().lower() == "map"), None)
    header = {}
    for line in lines[: start or 0]:
        key, _, value = line.strip().partition(" ")
        header[key.lower()] = value.strip()
    if start is None or not {"width", "height"} <= set(header) or not all(
            header[k].isdigit() and int(header[k]) >= 1 for k in ("width", "height")):
        width, height, blocked = parse_movingai_map(text)  # the engine's parser says what is wrong
        return width, height, from_cells(width, height, blocked)
    width, height = int(header["width"]), int(header["height"])
    rows = lines[start + 1: start + 1 + height]
    if len(rows) < height or any(len(row) < width for row in rows):
        short = next((k for k, row in enumerate(rows) if len(row) < width), len(rows))
        raise FormatError(f"map: row {short} is missing or shorter than width {width}")
    chars = np.frombuffer("".join(row[:width] for row in rows).encode("utf-32-le"), dtype=np.uint32)
    passable = np.isin(chars, np.array([ord(c) for c in PASSABLE], dtype=np.uint32))
    return width, height, (~passable).reshape(height, width)


def to_map_text(grid: BoolArray) -> str:
    """MovingAI map text of the grid (``@`` blocked, ``.`` free)."""
    height, width = grid.shape
    chars = np.where(grid, ord("@"), ord(".")).astype(np.uint8)
    rows: npt.NDArray[np.uint8] = np.concatenate([chars, np.full((height, 1), ord("\n"), dtype=np.uint8)], axis=1)
    return f"type octile\nheight {height}\nwidth {width}\nmap\n" + rows.tobytes().decode("ascii").rstrip("\n")
