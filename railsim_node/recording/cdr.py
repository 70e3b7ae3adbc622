"""The exact CDR bytes a subscriber receives, from `rclpy.serialization.serialize_message`.

`serialize_message` (rmw_fastrtps `rmw_serialize`) returns a buffer of the *estimated* size with
alignment padding left uninitialised; the bytes on the wire (what a subscriber and rosbag2 get)
are the content with zero padding, padded with zeros to a multiple of 4 bytes (RTPS payloads are
4-byte aligned; measured with a raw subscription). `wire_bytes(type_name, data)` walks the
CDR layout (XCDR1, little endian, alignment relative to the byte after the 4-byte encapsulation
header) from the .msg definition, cuts the buffer to the content (+ the 4-byte tail) and zeroes the padding, so our
recordings are byte-identical to a live subscription and deterministic.

Fixed-layout nested types without internal padding (Point, Vector3, Quaternion, Time, ...) are
handled as one block, so long sequences of them cost one slice."""

from __future__ import annotations

import functools
import re
import struct

from ..errors import RailsimError
from . import schemas

_SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
          "int32": 4, "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8}
_U32 = struct.Struct("<I").unpack_from
HEADER = 4
_CONSTANT = re.compile(r"\S+\s+\w+\s*=")


class CdrError(RailsimError, ValueError):
    """Bytes that do not match the message layout."""


def _parse_fields(pkg: str, text: str):
    """[(base type, array: None | int N | -1 for a sequence)] of the non-constant fields."""
    out = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if _CONSTANT.match(line):
            continue  # constant NAME=value
        ftype = line.split()[0]
        arr = None
        if ftype.endswith("]"):
            ftype, _, spec = ftype[:-1].partition("[")
            arr = -1 if spec == "" or spec.startswith("<=") else int(spec)
        ftype = ftype.split("<=")[0]  # bounded string
        if ftype in _SIZES or ftype in ("string", "wstring"):
            base = ftype
        elif ftype == "Header":
            base = "std_msgs/msg/Header"
        elif "/" in ftype:
            p, n = schemas.split_type(ftype)
            base = f"{p}/msg/{n}"
        else:
            base = f"{pkg}/msg/{ftype}"
        out.append((base, arr))
    return out


class _Plan:
    """Compiled layout of one type: ops walked by `walk`; `dense` = fixed size, no padding."""

    def __init__(self, type_name: str):
        pkg, name = schemas.split_type(type_name)
        self.ops = []
        self.align = 1
        fixed = True
        offset = 0  # layout when started at an address aligned to self.align (for dense check)
        padded = False
        for base, arr in _parse_fields(pkg, schemas.message_text(pkg, name)):
            if base == "wstring":
                raise CdrError(f"{type_name}: wstring fields are not supported")
            if base in _SIZES:
                size = _SIZES[base]
                self.ops.append(("prim", size, arr))
                a = size
                if arr == -1:
                    fixed = False
                else:
                    if offset % a:
                        padded = True
                        offset += a - offset % a
                    offset += size * (1 if arr is None else arr)
                self.align = max(self.align, a if arr != -1 else 4)
            elif base == "string":
                self.ops.append(("string", 0, arr))
                fixed = False
                self.align = max(self.align, 4)
            else:
                sub = plan(base)
                self.ops.append(("nested", sub, arr))
                self.align = max(self.align, sub.align if arr != -1 else max(4, sub.align))
                if arr == -1 or not sub.dense:
                    fixed = False
                else:
                    if offset % sub.align:
                        padded = True
                        offset += sub.align - offset % sub.align
                    offset += sub.size * (1 if arr is None else arr)
        self.size = offset
        self.dense = fixed and not padded and (offset % self.align == 0) and offset > 0


@functools.lru_cache(maxsize=None)
def plan(type_name: str) -> _Plan:
    return _Plan(type_name)


def _dynamic_reads(p: _Plan) -> float:
    """How many length fields a value of p holds (inf: unbounded)."""
    n = 0.0
    for kind, arg, arr in p.ops:
        if kind == "prim":
            n += 1 if arr == -1 else 0
        elif kind == "string":
            n += float("inf") if arr == -1 else (1 if arr is None else arr)
        elif arr == -1:
            n += 1 if arg.dense else float("inf")
        else:
            n += _dynamic_reads(arg) * (1 if arr is None else arr)
    return n


def _align(pos: int, a: int, pads: list) -> int:
    r = pos % a
    if r:
        pads.append((pos, pos + a - r))
        return pos + a - r
    return pos


def _walk(p: _Plan, buf, pos: int, pads: list, _u32=_U32) -> int:
    """Walk one value of plan p at payload offset pos; append padding ranges; return new pos."""
    for kind, arg, arr in p.ops:
        if kind == "prim":
            a = arg
            if arr is None or arr > 0:
                pos = _align(pos, a, pads)
                pos += a * (1 if arr is None else arr)
            else:  # sequence
                pos = _align(pos, 4, pads)
                n = _u32(buf, HEADER + pos)[0]
                pos += 4
                if n:
                    pos = _align(pos, a, pads)
                    pos += a * n
        elif kind == "string":
            count = 1 if arr is None else arr
            if arr == -1:
                pos = _align(pos, 4, pads)
                count = _u32(buf, HEADER + pos)[0]
                pos += 4
            for _ in range(count):
                pos = _align(pos, 4, pads)
                pos += 4 + _u32(buf, HEADER + pos)[0]
        else:  # nested
            sub = arg
            if arr == -1:
                pos = _align(pos, 4, pads)
                count = _u32(buf, HEADER + pos)[0]
                pos += 4
            else:
                count = 1 if arr is None else arr
            if count == 0:
                continue
            if sub.dense:
                pos = _align(pos, sub.align, pads)
                pos += sub.size * count
            else:
                for _ in range(count):
                    pos = _walk(sub, buf, pos, pads, _u32)
    return pos


class _OneKey:
    """For types with at most one length field (most stamped types: the frame_id): the layout
    depends only on that value, so it is walked once per value and cached."""

    def __init__(self, p: _Plan):
        reads: list[int] = []

        def probe(buf, off):
            reads.append(off)
            return (0,)
        _walk(p, bytes(1 << 16), 0, [], probe)
        self.offset = reads[0] if reads else None
        self.cache: dict[int, tuple[int, list]] = {}


@functools.lru_cache(maxsize=None)
def _one_key(type_name: str) -> _OneKey | None:
    p = plan(type_name)
    return _OneKey(p) if _dynamic_reads(p) <= 1 else None


def _layout(type_name: str, data) -> tuple[int, list]:
    ok = _one_key(type_name)
    if ok is not None:
        key = _U32(data, ok.offset)[0] if ok.offset is not None else 0
        hit = ok.cache.get(key)
        if hit is not None:
            return hit
    pads: list = []
    end = HEADER + _walk(plan(type_name), data, 0, pads)
    if ok is not None and len(ok.cache) < 256:
        ok.cache[key] = (end, pads)
    return end, pads


def wire_bytes(type_name: str, data) -> bytes:
    """`data` (from serialize_message) cut to its content, padding zeroed."""
    try:
        end, pads = _layout(type_name, data)
    except struct.error:
        raise CdrError(f"{type_name}: serialized data shorter than its layout") from None
    if end > len(data):
        raise CdrError(f"{type_name}: serialized data shorter than its layout ({len(data)} < {end} bytes)")
    padded = (end + 3) & ~3  # the RTPS payload is padded to 4 bytes; subscribers receive the padding
    if not pads and padded == len(data) and not any(memoryview(data)[end:padded]):
        return bytes(data)
    out = bytearray(padded)
    out[:end] = memoryview(data)[:end]
    for s, e in pads:
        out[HEADER + s:HEADER + e] = bytes(e - s)
    return bytes(out)


def serializer(type_name: str):
    """A function msg -> exact wire bytes for messages of `type_name`."""
    from rclpy.serialization import serialize_message
    plan(type_name)  # compile now (and fail now for unsupported types)

    def serialize(msg) -> bytes:
        return wire_bytes(type_name, serialize_message(msg))
    return serialize


class TemplateEncoder:
    """Wire bytes of many messages of one fixed layout (stamped type, fixed frame_id, fixed
    names and array lengths) in bulk: the template message is serialized once by rclpy, numpy
    writes each message's stamp and float64 fields into copies of it. About 1 us a message
    instead of ~50 us for setting fields, serializing and cutting one by one.

    `fields`: float64 field paths into the template, e.g. "wrench.force.z" or "position[2]"
    (the template must hold arrays of the final length). `encode(stamps_ns, values)` takes
    stamps (n,) and values (n, len(fields))."""

    _SEC, _NSEC = 0x1A2B3C4D, 0x2B3C4D5E  # markers that find the stamp in the serialized template

    def __init__(self, type_name: str, template, fields: tuple[str, ...] | list[str]):
        import numpy as np
        from builtin_interfaces.msg import Time
        from rclpy.serialization import serialize_message
        template.header.stamp = Time(sec=self._SEC, nanosec=self._NSEC)
        markers = [1.0e-300 * (i + 3) for i in range(len(fields))]  # distinct, never real values
        for path, value in zip(fields, markers):
            _set_path(template, path, value)
        raw = wire_bytes(type_name, serialize_message(template))  # the layout only depends on the
        # template's strings and sequence lengths, which every encoded message shares
        self._sec = raw.index(np.int32(self._SEC).tobytes())
        self._nsec = raw.index(np.uint32(self._NSEC).tobytes())
        self._offsets = [raw.index(np.float64(v).tobytes()) for v in markers]
        self._template = np.frombuffer(raw, dtype=np.uint8)
        self._np = np

    def encode(self, stamps_ns, values) -> list[bytes]:
        np = self._np
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        n = stamps_ns.size
        buf = np.tile(self._template, (n, 1))
        buf[:, self._sec:self._sec + 4] = (stamps_ns // 1_000_000_000).astype("<i4").view(np.uint8).reshape(n, 4)
        buf[:, self._nsec:self._nsec + 4] = (stamps_ns % 1_000_000_000).astype("<u4").view(np.uint8).reshape(n, 4)
        v = np.ascontiguousarray(values, dtype="<f8").reshape(n, len(self._offsets))
        for j, off in enumerate(self._offsets):
            buf[:, off:off + 8] = v[:, j:j + 1].view(np.uint8)
        return [row.tobytes() for row in buf]

    def decode(self, rows):
        """The inverse of `encode` for messages of the template's layout, given as the rows of a
        (n, message length) uint8 array: (stamps_ns (n,), values (n, len(fields)))."""
        np = self._np
        rows = np.ascontiguousarray(rows, dtype=np.uint8)
        sec = rows[:, self._sec:self._sec + 4].copy().view("<i4")[:, 0].astype(np.int64)
        nsec = rows[:, self._nsec:self._nsec + 4].copy().view("<u4")[:, 0].astype(np.int64)
        values = np.column_stack([rows[:, off:off + 8].copy().view("<f8")[:, 0] for off in self._offsets])
        return sec * 1_000_000_000 + nsec, values

    @property
    def size(self) -> int:
        """Bytes of one message of the template's layout."""
        return int(self._template.size)


def _set_path(msg, path: str, value: float) -> None:
    *owners, last = path.split(".")
    for part in owners:
        msg = getattr(msg, part)
    name, _, index = last.partition("[")
    if index:
        getattr(msg, name)[int(index.rstrip("]"))] = value
    else:
        setattr(msg, name, value)

