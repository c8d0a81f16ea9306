"""Read what a shared library imports and exports: 64-bit ELF (.so) and PE32+ (.dll), from bytes.

`read_elf` gives the machine, the DT_NEEDED libraries and the defined global dynamic symbols;
`read_pe` the machine, the imported DLLs and the exported names. Used to check every native
binary of every platform the same way without the target's binutils. Malformed input raises
`BinaryFormatError` (never an IndexError or a struct.error).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = ["BinaryFormatError", "BinaryInfo", "read_elf", "read_pe"]

_ELF_MACHINES = {62: "x86_64", 183: "aarch64", 3: "x86", 40: "arm"}
_PE_MACHINES = {0x8664: "x86_64", 0xAA64: "aarch64", 0x14C: "x86"}


class BinaryFormatError(ValueError):
    """The bytes are not the library format expected (truncated, wrong magic, bad offsets)."""


@dataclass(frozen=True)
class BinaryInfo:
    machine: str
    imports: tuple[str, ...]  # ELF: DT_NEEDED; PE: the DLL names of the import directory
    exports: tuple[str, ...]  # ELF: defined global/weak dynamic symbols; PE: the export names


def _unpack(fmt: str, data: bytes, offset: int) -> tuple:
    if offset < 0 or offset + struct.calcsize(fmt) > len(data):
        raise BinaryFormatError(f"truncated: {struct.calcsize(fmt)} bytes at offset {offset} of {len(data)}")
    return struct.unpack_from(fmt, data, offset)


def _string(data: bytes, offset: int) -> str:
    if offset < 0 or offset >= len(data):
        raise BinaryFormatError(f"string offset {offset} outside the file ({len(data)} bytes)")
    end = data.find(b"\0", offset)
    if end < 0:
        raise BinaryFormatError(f"unterminated string at offset {offset}")
    return data[offset:end].decode("latin-1")


def read_elf(data: bytes) -> BinaryInfo:
    """A little-endian ELF64 shared object's machine, DT_NEEDED and exported symbols."""
    if data[:4] != b"\x7fELF" or data[4:6] != b"\x02\x01":
        raise BinaryFormatError("not a little-endian 64-bit ELF file")
    machine, = _unpack("<H", data, 18)
    shoff, = _unpack("<Q", data, 40)
    shentsize, shnum = _unpack("<HH", data, 58)
    sections = [_unpack("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    imports, exports = [], []
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind not in (6, 11):  # SHT_DYNAMIC, SHT_DYNSYM
            continue
        if link >= len(sections) or entsize <= 0:
            raise BinaryFormatError("bad section link or entry size")
        strtab = sections[link][4]
        for i in range(size // entsize):
            if kind == 6:
                tag, value = _unpack("<qQ", data, offset + i * entsize)
                if tag == 1:  # DT_NEEDED
                    imports.append(_string(data, strtab + value))
            else:
                name, info, other, shndx, _, _ = _unpack("<IBBHQQ", data, offset + i * entsize)
                if shndx != 0 and info >> 4 in (1, 2) and other & 3 in (0, 3) and name:
                    exports.append(_string(data, strtab + name))
    return BinaryInfo(_ELF_MACHINES.get(machine, f"ELF machine {machine}"), tuple(imports), tuple(exports))


def read_pe(data: bytes) -> BinaryInfo:
    """A PE32+ DLL's machine, imported DLL names and exported names."""
    if data[:2] != b"MZ":
        raise BinaryFormatError("no MZ header")
    pe, = _unpack("<I", data, 0x3C)
    if data[pe:pe + 4] != b"PE\0\0":
        raise BinaryFormatError("no PE signature")
    machine, nsections, _, _, _, optsize, _ = _unpack("<HHIIIHH", data, pe + 4)
    optional = pe + 24
    magic, = _unpack("<H", data, optional)
    if magic != 0x20B:
        raise BinaryFormatError(f"optional header magic {magic:#x}; expected PE32+ (0x20b)")
    ndirs, = _unpack("<I", data, optional + 108)
    dirs = [_unpack("<II", data, optional + 112 + 8 * i) for i in range(min(ndirs, 16))]
    table = optional + optsize
    sections = [_unpack("<8sIIII", data, table + 40 * i) for i in range(nsections)]

    def offset(rva: int) -> int:
        for _, vsize, vaddr, rawsize, rawptr in sections:
            if vaddr <= rva < vaddr + max(vsize, rawsize):
                return rawptr + rva - vaddr
        raise BinaryFormatError(f"RVA {rva:#x} is in no section")

    exports, imports = [], []
    if len(dirs) > 0 and dirs[0][0]:
        export = offset(dirs[0][0])
        nnames, = _unpack("<I", data, export + 24)
        names, = _unpack("<I", data, export + 32)
        for i in range(nnames):
            rva, = _unpack("<I", data, offset(names) + 4 * i)
            exports.append(_string(data, offset(rva)))
    if len(dirs) > 1 and dirs[1][0]:
        entry = offset(dirs[1][0])
        while True:
            lookup, _, _, name, thunk = _unpack("<IIIII", data, entry)
            if not (lookup or name or thunk):
                break
            imports.append(_string(data, offset(name)))
            entry += 20
    return BinaryInfo(_PE_MACHINES.get(machine, f"PE machine {machine:#x}"), tuple(imports), tuple(exports))
