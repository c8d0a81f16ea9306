"""The functions a shared library exports, read from its bytes as data (the library is never loaded),
and the ``fmi2*`` functions an FMU's binary must export for its model description.

`exported_functions` reads an ELF file's dynamic symbol table (``.dynsym``: defined global or weak
symbols of default or protected visibility) or a PE file's export directory (the names it exports);
every offset and count is checked against the data, so a truncated or hostile file is a
`BinaryFormatError`, never an exception of another kind or a read past the end. `export_finding` turns
that into a finding of `fmibuild.archive.inspect_fmu` and ``eyecosim validate``: a ``.so`` that is really
libz loads, but FMPy then finds no ``fmi2Instantiate`` and the run fails.
"""
from __future__ import annotations

import struct
from xml.etree import ElementTree as ET

__all__ = ["BinaryFormatError", "UnsupportedBinary", "exported_functions", "needed_functions", "export_finding",
           "FMI2_COMMON", "FMI2_CO_SIMULATION", "FMI2_MODEL_EXCHANGE"]

#: The functions of every FMI 2.0 binary (FMI 2.0.4, sec. 2.1.9: every function is exported, even when
#: a capability flag says it is not supported).
FMI2_COMMON = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative")
#: ... of a co-simulation FMU (sec. 4.2).
FMI2_CO_SIMULATION = (
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep",
    "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus")
#: ... of a model-exchange FMU (sec. 3.2).
FMI2_MODEL_EXCHANGE = (
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep",
    "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
    "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates")

_SHT_DYNSYM = 11
_STB_GLOBAL, _STB_WEAK = 1, 2
_STT_NOTYPE, _STT_FUNC, _STT_GNU_IFUNC = 0, 2, 10


class BinaryFormatError(ValueError):
    """The bytes are not a readable ELF or PE shared library; the message says where it breaks."""


class UnsupportedBinary(BinaryFormatError):
    """A shared library of a format this reader does not read (Mach-O)."""


def _unpack(fmt: str, data: bytes, offset: int) -> tuple:
    if offset < 0 or offset + struct.calcsize(fmt) > len(data):
        raise BinaryFormatError(f"truncated: {struct.calcsize(fmt)} bytes at offset {offset} of {len(data)}")
    return struct.unpack_from(fmt, data, offset)


def _c_string(data: bytes, start: int, end: int) -> str:
    """The NUL-terminated string at ``start``, which must end before ``end``."""
    if not 0 <= start < end <= len(data):
        raise BinaryFormatError(f"a name at offset {start} lies outside its table")
    stop = data.find(b"\0", start, end)
    if stop < 0:
        raise BinaryFormatError(f"the name at offset {start} is not terminated in its table")
    return data[start:stop].decode("latin-1")


def _elf_sections(data: bytes) -> tuple[str, bool, list[tuple[int, int, int, int, int]]]:
    """(byte order, 64-bit, [(type, offset, size, link, entsize)]) of an ELF file's section headers."""
    if len(data) < 16 or data[4] not in (1, 2) or data[5] not in (1, 2):
        raise BinaryFormatError("an ELF header with an unknown class or byte order")
    wide, order = data[4] == 2, "<" if data[5] == 1 else ">"
    if wide:
        shoff, = _unpack(order + "Q", data, 0x28)
        entsize, count = _unpack(order + "HH", data, 0x3A)
        layout, used = order + "IIQQQQIIQQ", 64
    else:
        shoff, = _unpack(order + "I", data, 0x20)
        entsize, count = _unpack(order + "HH", data, 0x2E)
        layout, used = order + "IIIIIIIIII", 40
    if count == 0 or shoff == 0:
        raise BinaryFormatError("no section headers (a stripped layout whose symbols cannot be read)")
    if entsize < used:
        raise BinaryFormatError(f"section headers of {entsize} bytes; expected {used}")
    sections = []
    for index in range(count):
        header = _unpack(layout, data, shoff + index * entsize)
        sh_type, offset, size, link, sh_entsize = header[1], header[4], header[5], header[6], header[9]
        sections.append((sh_type, offset, size, link, sh_entsize))
    return order, wide, sections


def _elf_exports(data: bytes) -> frozenset[str]:
    order, wide, sections = _elf_sections(data)
    dynsym = next((s for s in sections if s[0] == _SHT_DYNSYM), None)
    if dynsym is None:
        return frozenset()  # no dynamic symbols: nothing is exported
    _, offset, size, link, entsize = dynsym
    if link >= len(sections):
        raise BinaryFormatError(f"the dynamic symbol table links to section {link} of {len(sections)}")
    _, str_offset, str_size, _, _ = sections[link]
    str_end = str_offset + str_size
    if str_end > len(data) or offset + size > len(data):
        raise BinaryFormatError("the dynamic symbol or string table runs past the end of the file")
    layout = order + ("IBBHQQ" if wide else "IIIBBH")
    if entsize < struct.calcsize(layout):
        raise BinaryFormatError(f"dynamic symbols of {entsize} bytes")
    names = set()
    for start in range(offset, offset + size - entsize + 1, entsize):
        fields = _unpack(layout, data, start)
        name, info, other, shndx = (fields[0], fields[1], fields[2], fields[3]) if wide else \
            (fields[0], fields[3], fields[4], fields[5])
        if shndx == 0 or (info >> 4) not in (_STB_GLOBAL, _STB_WEAK) or other & 3 not in (0, 3):
            continue  # undefined (imported), local, hidden or internal
        if info & 0xF in (_STT_FUNC, _STT_GNU_IFUNC, _STT_NOTYPE) and name:
            names.add(_c_string(data, str_offset + name, str_end))
    return frozenset(names)


def _pe_exports(data: bytes) -> frozenset[str]:
    pe, = _unpack("<I", data, 0x3C)
    if _unpack("4s", data, pe)[0] != b"PE\0\0":
        raise BinaryFormatError("an MZ header without a PE signature")
    sections_count, optional_size = _unpack("<H", data, pe + 6)[0], _unpack("<H", data, pe + 20)[0]
    optional = pe + 24
    magic, = _unpack("<H", data, optional)
    if magic not in (0x10B, 0x20B):
        raise BinaryFormatError(f"an optional header of unknown magic {magic:#x}")
    directories = optional + (96 if magic == 0x10B else 112)
    count, = _unpack("<I", data, directories - 4)
    if count == 0:
        return frozenset()
    export_rva, export_size = _unpack("<II", data, directories)
    if export_rva == 0:
        return frozenset()  # no export directory
    table = optional + optional_size
    sections = [_unpack("<IIII", data, table + 40 * i + 8) for i in range(sections_count)]

    def offset_of(rva: int) -> int:
        for virtual_size, address, raw_size, raw_offset in sections:
            if address <= rva < address + max(virtual_size, raw_size):
                return rva - address + raw_offset
        raise BinaryFormatError(f"address {rva:#x} lies in no section")

    directory = offset_of(export_rva)
    names_count, = _unpack("<I", data, directory + 24)  # NumberOfNames
    names_rva, = _unpack("<I", data, directory + 32)  # AddressOfNames
    if names_count > len(data) // 4:
        raise BinaryFormatError(f"{names_count} exported names in a file of {len(data)} bytes")
    names_table = offset_of(names_rva) if names_count else 0
    names = set()
    for index in range(names_count):
        name_rva, = _unpack("<I", data, names_table + 4 * index)
        start = offset_of(name_rva)
        names.add(_c_string(data, start, min(len(data), start + 4096)))
    return frozenset(names)


def exported_functions(data: bytes) -> frozenset[str]:
    """The names a shared library exports (ELF or PE); `UnsupportedBinary` for Mach-O,
    `BinaryFormatError` for anything that is not a readable shared library."""
    if data[:4] == b"\x7fELF":
        return _elf_exports(data)
    if data[:2] == b"MZ":
        return _pe_exports(data)
    if data[:4] in (b"\xcf\xfa\xed\xfe", b"\xce\xfa\xed\xfe", b"\xca\xfe\xba\xbe", b"\xfe\xed\xfa\xcf"):
        raise UnsupportedBinary("a Mach-O file (its exports are not read)")
    raise BinaryFormatError("neither an ELF nor a PE file")


def needed_functions(root: ET.Element) -> tuple[str, ...]:
    """The fmi2 functions an FMU's binary must export: the common ones, plus those of each interface
    (CoSimulation, ModelExchange) its model description declares."""
    needed = list(FMI2_COMMON)
    if root.find("CoSimulation") is not None:
        needed += FMI2_CO_SIMULATION
    if root.find("ModelExchange") is not None:
        needed += FMI2_MODEL_EXCHANGE
    return tuple(needed)


def export_finding(binary_name: str, data: bytes, root: ET.Element) -> str | None:
    """Why the binary cannot serve its model description (it is no shared library, or functions are
    missing), or None; a Mach-O binary is not read (None)."""
    try:
        exported = exported_functions(data)
    except UnsupportedBinary:
        return None
    except BinaryFormatError as exc:
        return f"binary '{binary_name}' cannot be read as a shared library ({exc})"
    needed = needed_functions(root)
    missing = [name for name in needed if name not in exported]
    if not missing:
        return None
    shown = ", ".join(missing[:4]) + (f" and {len(missing) - 4} more" if len(missing) > 4 else "")
    return (f"binary '{binary_name}' does not export {len(missing)} of the {len(needed)} fmi2 functions its "
            f"model description needs: {shown} (not an FMU binary, or built from another model?)")
