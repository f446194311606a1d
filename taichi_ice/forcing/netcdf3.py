"""Is a NetCDF classic file (CDF-1, CDF-2 or CDF-5) as long as its header says?

The netCDF library reads a classic file whose end was cut off without an error: the
values past the end come back as zeros (or fill values), so a truncated forcing file
would silently drive a run with no wind.  HDF5-based files (NetCDF-4) carry their length
in the superblock and fail to open when cut; classic files do not, so their header is
parsed here and every variable's last byte checked against the file's size.

The layout follows the NetCDF classic format specification (Unidata, "NetCDF File Format
Specifications"): ``'CDF' version numrecs dim_list gatt_list var_list``, big-endian,
names and values padded to 4 bytes; CDF-5 widens counts, sizes and dimension ids to 8
bytes, CDF-2 and CDF-5 widen a variable's offset to 8 bytes.  A record variable's records
lie ``recsize`` apart, the sum of every record variable's (padded) size of one record; a
file with a single record variable does not pad it.
"""
from __future__ import annotations

import struct
from pathlib import Path

_TAG_DIM, _TAG_VAR, _TAG_ATT = 10, 11, 12
_TYPE_SIZE = {1: 1, 2: 1, 3: 2, 4: 4, 5: 4, 6: 8, 7: 1, 8: 2, 9: 4, 10: 8, 11: 8}
_STREAMING = (1 << 32) - 1


class ClassicHeaderError(ValueError):
    """The header itself is cut off or not a classic header."""


class _Reader:
    def __init__(self, data: bytes, version: int):
        self.data, self.pos = data, 4
        self.wide = version == 5             # 8-byte counts, sizes and dim ids
        self.offset = 4 if version == 1 else 8

    def _take(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise ClassicHeaderError("the header ends early")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def int32(self) -> int:
        return struct.unpack(">I", self._take(4))[0]

    def count(self) -> int:
        return struct.unpack(">Q", self._take(8))[0] if self.wide else self.int32()

    def off(self) -> int:
        return struct.unpack(">Q" if self.offset == 8 else ">I", self._take(self.offset))[0]

    def skip_padded(self, n: int) -> None:
        self._take((n + 3) // 4 * 4)

    def name(self) -> str:
        n = self.count()
        raw = self.data[self.pos:self.pos + n]
        self.skip_padded(n)
        return raw.decode("utf-8", "replace")

    def tagged(self, tag: int) -> int:
        """The element count of a list (0 for an absent list)."""
        t = self.int32()
        n = self.count()
        if t not in (0, tag) or (t == 0 and n != 0):
            raise ClassicHeaderError(f"bad list tag {t}")
        return n

    def attributes(self) -> None:
        for _ in range(self.tagged(_TAG_ATT)):
            self.name()
            size = _TYPE_SIZE.get(self.int32())
            if size is None:
                raise ClassicHeaderError("unknown attribute type")
            self.skip_padded(size * self.count())


def _header(head: bytes):
    """(numrecs, [(name, begin, bytes of one record or of the whole variable, is a record
    variable)]) of a classic header."""
    r = _Reader(head, head[3])
    numrecs = r.count()
    dims = []
    for _ in range(r.tagged(_TAG_DIM)):
        r.name()
        dims.append(r.count())
    r.attributes()
    out = []
    for _ in range(r.tagged(_TAG_VAR)):
        name = r.name()
        ids = [r.count() for _ in range(r.count())]
        r.attributes()
        size = _TYPE_SIZE.get(r.int32())
        if size is None or any(i >= len(dims) for i in ids):
            raise ClassicHeaderError(f"variable {name!r} has an unknown type or dimension")
        r.count()                            # vsize: may overflow for big variables
        begin = r.off()
        record = bool(ids) and dims[ids[0]] == 0
        for i in ids[1:] if record else ids:
            size *= dims[i]
        out.append((name, begin, size, record))
    return numrecs, out


def truncation(path) -> str | None:
    """What is missing from a classic file shorter than its header says, in words
    (``"cut off: variable 'v' needs 26476 bytes, the file has 20676"``); None for a whole
    classic file or a file of another format."""
    p = Path(path)
    with open(p, "rb") as f:
        magic = f.read(4)
        if len(magic) < 4 or magic[:3] != b"CDF" or magic[3] not in (1, 2, 5):
            return None
        f.seek(0)
        head = f.read(1 << 20)
    have = p.stat().st_size
    try:
        try:
            numrecs, variables = _header(head)
        except ClassicHeaderError:
            if len(head) == have:
                raise
            numrecs, variables = _header(p.read_bytes())     # a header over 1 MiB
    except ClassicHeaderError as e:
        return f"cut off or damaged NetCDF classic header ({e}; the file has {have} bytes)"
    recs = [v for v in variables if v[3]]
    pad = (lambda n: n) if len(recs) == 1 else (lambda n: (n + 3) // 4 * 4)
    recsize = sum(pad(v[2]) for v in recs)
    cut, need_max = [], 0
    for name, begin, size, record in variables:
        if record:
            if numrecs in (_STREAMING, 0):
                continue
            need = begin + (numrecs - 1) * recsize + size
        else:
            need = begin + size
        need_max = max(need_max, need)
        if need > have:
            cut.append(repr(name))
    if not cut:
        return None
    names = ", ".join(cut[:4]) + (f" and {len(cut) - 4} more" if len(cut) > 4 else "")
    return (f"cut off: {have} of the {need_max} bytes its header describes (the end of "
            f"{names} is missing)")
