"""The serialized FMU state of both flavours: our own byte format, never pickle (stdlib only).

Layout (little-endian; str = u32 length + UTF-8 bytes), written and read exactly as the native glue
does (``fmibuild/native/c/eyecosim_fmi_state.c``), so a state moves between processes and flavours:
"ECFMUST\\0", u32 version, u32 total size, str model name, str GUID (of the variable table), str
model state layout, u32 FMI state bit, u32 last step discarded, f64 start time, last successful
time, last step, u32 counts (Real, Integer, Boolean, String variables, model numbers), f64 reals,
i32 integers, u8 booleans, str strings, str failure of initialization, f64 model numbers, u64
FNV-1a hash of all that. `decode` checks every field and raises `FmuStateError` naming what is wrong.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

__all__ = ["FmuState", "FmuStateError", "encode", "decode", "VERSION", "MAGIC"]

MAGIC = b"ECFMUST\0"
VERSION = 1
_MAX_STRING = 1 << 20
_FNV_OFFSET, _FNV_PRIME, _MASK = 14695981039346656037, 1099511628211, (1 << 64) - 1


class FmuStateError(ValueError):
    """A serialized state that is not one of this FMU (message names the field at fault)."""


@dataclass
class FmuState:
    """The content of an FMU state, the native glue's EcSnapshot."""

    model_name: str
    guid: str
    layout: str
    fmi_state: int
    last_step_discarded: bool
    start_time: float
    last_successful_time: float
    last_step: float
    reals: list = field(default_factory=list)
    integers: list = field(default_factory=list)
    booleans: list = field(default_factory=list)
    strings: list = field(default_factory=list)
    init_failure: str = ""
    model: list = field(default_factory=list)


def _fnv(data: bytes) -> int:
    h = _FNV_OFFSET
    for byte in data:
        h = ((h ^ byte) * _FNV_PRIME) & _MASK
    return h


def _text(value: str) -> bytes:
    data = value.encode("utf-8")
    return struct.pack("<I", len(data)) + data


def encode(state: FmuState) -> bytes:
    """The bytes of ``state`` (the native flavour writes the same for the same content)."""
    body = [_text(state.model_name), _text(state.guid), _text(state.layout),
            struct.pack("<IIddd", state.fmi_state, int(bool(state.last_step_discarded)), state.start_time,
                        state.last_successful_time, state.last_step),
            struct.pack("<5I", len(state.reals), len(state.integers), len(state.booleans),
                        len(state.strings), len(state.model)),
            struct.pack(f"<{len(state.reals)}d", *state.reals),
            struct.pack(f"<{len(state.integers)}i", *state.integers),
            bytes(1 if b else 0 for b in state.booleans),
            *(_text(s) for s in state.strings), _text(state.init_failure),
            struct.pack(f"<{len(state.model)}d", *state.model)]
    rest = b"".join(body)
    total = len(MAGIC) + 8 + len(rest) + 8
    data = MAGIC + struct.pack("<II", VERSION, total) + rest
    return data + struct.pack("<Q", _fnv(data))


class _Reader:
    def __init__(self, data: bytes):
        self.data, self.at = data, 0

    def take(self, n: int, what: str) -> bytes:
        if n > len(self.data) - self.at:
            raise FmuStateError(f"the state ends inside {what} (byte {self.at} of {len(self.data)}): truncated")
        chunk = self.data[self.at:self.at + n]
        self.at += n
        return chunk

    def unpack(self, fmt: str, what: str):
        return struct.unpack(fmt, self.take(struct.calcsize(fmt), what))

    def text(self, what: str) -> str:
        (n,) = self.unpack("<I", what)
        if n > _MAX_STRING:
            raise FmuStateError(f"{what} is {n} bytes long; expected at most {_MAX_STRING}")
        raw = self.take(n, what)
        if b"\0" in raw:
            raise FmuStateError(f"{what} contains a NUL byte")
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise FmuStateError(f"{what} is not UTF-8") from None


def _expect(found: str, expected: str, what: str) -> None:
    if found != expected:
        raise FmuStateError(f"the state's {what} is '{found[:200]}'; this FMU's is '{expected}'")


def decode(data: bytes, model_name: str, guid: str, layout: str, counts: tuple[int, int, int, int],
           max_model: int) -> FmuState:
    """The state in ``data`` if it is one of this FMU (name, GUID, layout, counts), else FmuStateError."""
    data = bytes(data)
    r = _Reader(data)
    if r.take(min(8, len(data)), "the magic") != MAGIC:
        raise FmuStateError('not an eyecosim FMU state (it does not start with "ECFMUST")')
    (version,) = r.unpack("<I", "the format version")
    if version != VERSION:
        raise FmuStateError(f"format version {version}; this FMU reads version {VERSION}")
    (total,) = r.unpack("<I", "the size")
    if total != len(data):
        raise FmuStateError(f"the state says it is {total} bytes, but {len(data)} were given (truncated or resized)")
    _expect(r.text("model name"), model_name, "model name")
    _expect(r.text("GUID"), guid, "GUID")
    _expect(r.text("model state layout"), layout, "model state layout")
    fmi_state, discarded, start, last_time, last_step = r.unpack("<IIddd", "the FMI state")
    if fmi_state not in (1, 2, 4, 8, 16):
        raise FmuStateError(f"FMI state {fmi_state} is not a state of this FMU")
    found = r.unpack("<4I", "the variable counts")
    for n, expected, kind in zip(found, counts, ("Real", "Integer", "Boolean", "String"), strict=False):
        if n != expected:
            raise FmuStateError(f"the state has {n} {kind} variables; this FMU has {expected}")
    (n_model,) = r.unpack("<I", "the model state count")
    if n_model > max_model:
        raise FmuStateError(f"the model state has {n_model} numbers; this FMU's has at most {max_model}")
    state = FmuState(model_name, guid, layout, fmi_state, discarded != 0, start, last_time, last_step)
    state.reals = list(r.unpack(f"<{counts[0]}d", "a Real variable"))
    state.integers = list(r.unpack(f"<{counts[1]}i", "an Integer variable"))
    state.booleans = [b != 0 for b in r.take(counts[2], "a Boolean variable")]
    state.strings = [r.text("a String variable") for _ in range(counts[3])]
    state.init_failure = r.text("the failure of initialization")
    state.model = list(r.unpack(f"<{n_model}d", "the model state"))
    hash_at = r.at
    (checksum,) = r.unpack("<Q", "the checksum")
    if checksum != _fnv(data[:hash_at]):
        raise FmuStateError("the checksum does not match the content (corrupted)")
    if r.at != len(data):
        raise FmuStateError(f"{len(data) - r.at} bytes follow the state's end (resized)")
    return state
