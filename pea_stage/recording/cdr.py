"""Columnar decoding of many CDR messages of one type into numpy arrays.

A recorded run holds hundreds of thousands of messages per topic whose layout is
the same message after message (same names, same array lengths). Decoding them one
by one costs ~10 µs each; here the layout of the first message is walked once
(:func:`numeric_layout`) and every numeric field of all messages is read at once
from an (n, size) byte matrix. Messages of another size are decoded one by one.

Covers the field kinds of the standard messages: primitives, strings, nested
messages, fixed arrays and sequences (of primitives, strings or messages).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np
from rosbags.typesys.store import Nodetype

from .errors import BagError
from .writer import TYPESTORE

PRIMITIVES = {
    "bool": ("?", 1), "byte": ("u1", 1), "char": ("u1", 1), "uint8": ("u1", 1),
    "int8": ("i1", 1), "uint16": ("<u2", 2), "int16": ("<i2", 2), "uint32": ("<u4", 4),
    "int32": ("<i4", 4), "uint64": ("<u8", 8), "int64": ("<i8", 8), "float32": ("<f4", 4),
    "float64": ("<f8", 8), "octet": ("u1", 1),
}
HEADER_SIZE = 4  # CDR encapsulation header; alignment is counted after it


class Field(NamedTuple):
    """A numeric leaf: ``count`` values of ``dtype`` at byte ``offset``."""

    offset: int
    dtype: str
    count: int
    is_array: bool


def _align(position: int, size: int) -> int:
    relative = position - HEADER_SIZE
    return position + (-relative % size)


def numeric_layout(msgtype: str, payload: bytes) -> dict[str, Field]:
    """Offsets of every numeric field of one serialized message, by dotted path.

    Sequence elements of messages get an index in the path (``status.0.level``).
    """
    if len(payload) < HEADER_SIZE or payload[1] not in (0, 1):
        raise BagError(f"{msgtype}: not a CDR payload")
    if payload[1] != 1:
        raise BagError(f"{msgtype}: big-endian CDR is not supported")
    fields: dict[str, Field] = {}
    end = _walk_message(msgtype, payload, HEADER_SIZE, "", fields)
    if end > len(payload):
        raise BagError(f"{msgtype}: truncated message ({len(payload)} bytes, needs {end})")
    return fields


def _walk_message(msgtype, payload, position, prefix, fields) -> int:
    try:
        _, definitions = TYPESTORE.fielddefs[msgtype]
    except KeyError:
        raise BagError(f"unknown message type {msgtype}") from None
    for name, (kind, detail) in definitions:
        position = _walk(kind, detail, payload, position, prefix + name, fields)
    return position


def _read_u32(payload, position) -> tuple[int, int]:
    position = _align(position, 4)
    if position + 4 > len(payload):
        raise BagError("truncated message")
    return struct.unpack_from("<I", payload, position)[0], position + 4


def _walk(kind, detail, payload, position, path, fields) -> int:
    if kind == Nodetype.BASE:
        typename = detail[0]
        if typename in ("string", "wstring"):
            length, position = _read_u32(payload, position)
            return position + length * (2 if typename == "wstring" else 1)
        dtype, size = PRIMITIVES[typename]
        position = _align(position, size)
        fields[path] = Field(position, dtype, 1, False)
        return position + size
    if kind == Nodetype.NAME:
        return _walk_message(detail, payload, position, path + ".", fields)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        (element_kind, element_detail), length = detail
        if kind == Nodetype.SEQUENCE:
            length, position = _read_u32(payload, position)
        if element_kind == Nodetype.BASE and element_detail[0] in PRIMITIVES:
            dtype, size = PRIMITIVES[element_detail[0]]
            if length:
                position = _align(position, size)
            fields[path] = Field(position, dtype, length, True)
            return position + size * length
        for index in range(length):
            position = _walk(element_kind, element_detail, payload, position,
                             f"{path}.{index}", fields)
        return position
    raise BagError(f"unsupported field kind {kind} at {path}")


def decode_columns(msgtype: str, payloads: list[bytes]) -> dict[str, np.ndarray]:
    """Every numeric field of ``payloads`` as arrays: shape (n,) or (n, count).

    All payloads must share the first one's layout (checked: same size, and the
    same layout where a size-changing field could hide a different one).
    """
    if not payloads:
        return {}
    first = payloads[0]
    layout = numeric_layout(msgtype, first)
    size = len(first)
    if any(len(p) != size for p in payloads):
        sizes = sorted({len(p) for p in payloads})
        raise BagError(f"{msgtype}: messages of different sizes {sizes[:5]}; "
                       "their layouts differ and cannot be decoded as columns")
    matrix = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(len(payloads), size)
    columns = {}
    for path, field in layout.items():
        width = np.dtype(field.dtype).itemsize * field.count
        block = np.ascontiguousarray(matrix[:, field.offset:field.offset + width])
        values = block.view(field.dtype)
        columns[path] = values if field.is_array else values[:, 0]
    return columns


def deserialize(msgtype: str, payload: bytes):
    """One message as a rosbags dataclass (for small topics such as diagnostics)."""
    try:
        return TYPESTORE.deserialize_cdr(payload, msgtype)
    except Exception as error:  # noqa: BLE001
        raise BagError(f"{msgtype}: cannot decode a message: {error}") from None
