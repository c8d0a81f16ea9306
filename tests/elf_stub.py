"""A stand-in shared library for crafted test FMUs: the smallest ELF64 file whose dynamic symbol table
(`fmibuild.binary_exports`) exports the given functions. It is never loaded (it has no code)."""
from __future__ import annotations

import struct

from fmibuild.binary_exports import FMI2_CO_SIMULATION, FMI2_COMMON

__all__ = ["elf_exporting"]


def elf_exporting(names=FMI2_COMMON + FMI2_CO_SIMULATION, tail: bytes = b"") -> bytes:
    """ELF64 little-endian: header, .dynstr, .dynsym (a defined global function per name), ``tail``
    (e.g. a GUID string), then the section headers [null, .dynsym, .dynstr]."""
    strings = b"\0" + b"".join(name.encode() + b"\0" for name in names)
    symbols = bytes(24)  # the null symbol
    position = 1
    for name in names:
        symbols += struct.pack("<IBBHQQ", position, 0x12, 0, 1, 0, 0)  # GLOBAL FUNC, defined in section 1
        position += len(name) + 1
    dynstr_at = 64
    dynsym_at = dynstr_at + len(strings)
    tail_at = dynsym_at + len(symbols)
    sections_at = tail_at + len(tail)
    header = b"\x7fELF\x02\x01\x01" + bytes(9) + struct.pack("<HHIQQQIHHHHHH", 3, 62, 1, 0, 0, sections_at, 0, 64,
                                                           0, 0, 64, 3, 0)
    null = bytes(64)
    dynsym = struct.pack("<IIQQQQIIQQ", 0, 11, 2, 0, dynsym_at, len(symbols), 2, 1, 8, 24)
    dynstr = struct.pack("<IIQQQQIIQQ", 0, 3, 2, 0, dynstr_at, len(strings), 0, 0, 1, 0)
    return header + strings + symbols + tail + null + dynsym + dynstr
