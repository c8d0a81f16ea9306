"""Reference.fmu's number reader (``native/c/ec_number.c``) against Python's ``float()`` (issue 19 item 1).

10⁵ strings generated here (seeded): reprs of random bit patterns, random decimals with signs and exponents,
mantissas of hundreds of digits, the exact decimal expansions of the midpoints between adjacent doubles
(normal and subnormal, cut short or one digit above them, and with a tail hundreds of digits further down
that only the reader's dropped-digit flag can see), the overflow and underflow boundaries, and
junk (inf/nan spellings, white space, underscores, commas, non-ASCII digits, stray signs and points).
The C reader, compiled with AddressSanitizer and UBSan into a small program, must give for each string
exactly the bits ``float()`` gives when it accepts it, accept exactly the strings of our grammar
(`orchestrator.reference_fmu.tables.NUMBER`, which the pythonfmu flavour uses) and refuse only what
the grammar excludes on purpose. No tolerance: correct rounding is exact.
"""
from __future__ import annotations

import math
import random
import re
import struct
import subprocess
from fractions import Fraction
from pathlib import Path

import pytest

from orchestrator.reference_fmu.tables import NUMBER, TableTextError, read_table, table_text

NATIVE = Path(__file__).resolve().parent.parent / "orchestrator" / "reference_fmu" / "native" / "c"
COUNT = 100_000

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "ec_number.h"

int main(void) {
    static char line[1 << 16];
    while (fgets(line, sizeof line, stdin) != NULL) {
        size_t n = strlen(line);
        double x;
        unsigned long long bits;
        char written[64];
        if (n && line[n - 1] == '\n') line[--n] = '\0';
        if (ec_read_number(line, n, &x) != 0) { puts("E"); continue; }
        memcpy(&bits, &x, sizeof bits);
        ec_write_number(x, written, sizeof written);
        printf("%016llx %s\n", bits, written);
    }
    return 0;
}
"""


def _bits(x: float) -> str:
    return struct.pack(">d", x).hex()


def _digits(rng: random.Random, n: int) -> str:
    return str(rng.getrandbits(4 * n + 8)).zfill(n)[-n:] if n else ""


def _exact_midpoint(x: float) -> tuple[str, int]:
    """(digits, exponent) of the point halfway between x > 0 and the next double, exactly:
    the value is 0.digits * 10^exponent (a dyadic rational n / 2^k is n 5^k / 10^k)."""
    half = (Fraction(x) + Fraction(math.nextafter(x, math.inf))) / 2
    k = half.denominator.bit_length() - 1
    digits = str(half.numerator * 5 ** k)
    return digits, len(digits) - k


def _random_positive(rng: random.Random) -> float:
    if rng.random() < 0.3:
        return struct.unpack("<d", struct.pack("<Q", rng.randrange(1, 1 << 52)))[0]  # subnormal
    x = abs(struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0])
    return x if math.isfinite(x) and x > 0.0 else 1.0


def _midpoint(rng: random.Random) -> str:
    """The exact decimal expansion of the point halfway between a double and the next one."""
    digits, exponent = _exact_midpoint(_random_positive(rng))
    if rng.random() < 0.4:  # one unit more in a digit past the end: decides the rounding
        digits += "1"
    elif rng.random() < 0.2:
        digits = digits[:max(1, len(digits) - rng.randrange(1, 5))]
    if rng.random() < 0.5 and -30 < exponent < 30:
        if exponent <= 0:
            return "0." + "0" * -exponent + digits
        return digits[:exponent] + "." + digits[exponent:] if exponent < len(digits) else digits + "0" * (exponent - len(digits))
    return f"{digits[0]}.{digits[1:]}e{exponent - 1}"


def _near_tie(rng: random.Random) -> str:
    """A midpoint's digits with a tail a few hundred digits further down, just above or just below it:
    the digits dropped past the 800 the reader keeps (at reading or while scaling) decide the rounding."""
    x = struct.unpack("<d", struct.pack("<Q", rng.randrange(1, 0x7FF0 << 48)))[0]
    digits, exponent = _exact_midpoint(x)
    length = max(len(digits) + 2, rng.choice([700, 790, 799, 805, 900]))
    if rng.random() < 0.5:
        digits = digits + "0" * (length - len(digits)) + "1"
    else:
        digits = digits[:-1] + str(int(digits[-1]) - 1) + "9" * (length - len(digits))
    return f"{digits[0]}.{digits[1:]}e{exponent - 1}"


def _decimal(rng: random.Random) -> str:
    sign = rng.choice(["", "", "-", "+"])
    whole = _digits(rng, rng.choice([0, 1, 1, 2, 5, 17, 25]))
    fraction = _digits(rng, rng.choice([0, 1, 3, 16, 17, 25]))
    if not whole and not fraction:
        whole = "0"
    body = whole + ("." + fraction if fraction or rng.random() < 0.2 else "")
    if rng.random() < 0.6:
        body += rng.choice("eE") + rng.choice(["", "+", "-"]) + str(rng.choice([0, 1, 5, 22, 23, 99, 300, 308, 309,
                                                                                  320, 323, 324, 330, 400]))
    return sign + body


def _long_mantissa(rng: random.Random) -> str:
    n = rng.choice([100, 400, 780, 800, 801, 1200])
    return f"{rng.choice(['', '-'])}{rng.randrange(1, 10)}.{_digits(rng, n)}e{rng.randrange(-340, 310)}"


BOUNDARIES = ["1.7976931348623157e308", "1.7976931348623158e308", "1.797693134862315807937289714053e308",
              "1.7976931348623159e308", "1e309", "1e999", "-1e999", "4.9406564584124654e-324", "5e-324",
              "2.4703282292062327e-324", "2.4703282292062328e-324", "2.47032822920623272e-324", "1e-330",
              "2.2250738585072011e-308", "2.2250738585072014e-308", "0e999999999999", "0.0", "-0", "-0.0e-5",
              "1" + "0" * 400 + "e-400", "0." + "0" * 500 + "1e500", "9" * 30, "." + "9" * 30,
              "1e2147483648", "1e-2147483649", "123456789012345678901234567890e-29"]
JUNK = ["inf", "-inf", "+inf", "Infinity", "-infinity", "INF", "nan", "-nan", "NaN", "+nan", "1_000", "1e1_0",
        " 1", "1 ", "\t2.5", "2.5\r", "0,5", "1,000.5", "0x10", "0x1p3", "1e", "e1", "1e+", "1e-", ".", "-", "+", "",
        "1.2.3", "--1", "+-1", "1..2", ".e5", "1.5e5.0", "\u0661\u0662", "\uff11", "1\u00a0", "\u20132", "1d5",
        "1.5f", "0b1", "1e5e5"]


def _junk(rng: random.Random) -> str:
    if rng.random() < 0.5:
        return rng.choice(JUNK)
    return "".join(rng.choice("0123456789.eE+-_ ,xnaifIN\u00e9") for _ in range(rng.randrange(1, 12)))


def _strings() -> list[str]:
    rng = random.Random(20261224)
    out = list(BOUNDARIES + JUNK)
    while len(out) < COUNT:
        u = rng.random()
        if u < 0.2:
            x = struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]
            out.append(repr(x) if math.isfinite(x) else _decimal(rng))
        elif u < 0.55:
            out.append(_decimal(rng))
        elif u < 0.6:
            out.append(_long_mantissa(rng))
        elif u < 0.7:
            out.append(_midpoint(rng))
        elif u < 0.75:
            out.append(_near_tie(rng))
        elif u < 0.8:
            out.append(repr(struct.unpack("<d", struct.pack("<Q", rng.randrange(1, 1 << 52)))[0]))  # subnormal
        else:
            out.append(_junk(rng))
    return out


def _refused_on_purpose(text: str) -> bool:
    """float() takes it, our grammar does not: inf/nan spellings, white space, underscores, non-ASCII."""
    return (re.search(r"inf|nan", text, re.IGNORECASE) is not None or "_" in text or text != text.strip()
            or not text.isascii())


@pytest.fixture(scope="module")
def reader(tmp_path_factory):
    from fmibuild.native import c_compiler

    compiler = c_compiler()
    if compiler is None:
        pytest.skip("no C compiler")
    folder = tmp_path_factory.mktemp("ec_number")
    (folder / "harness.c").write_text(HARNESS)
    program = folder / "read_numbers"
    flags = ["-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off"]
    sanitizers = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    command = [compiler, *flags, "-I", str(NATIVE), "-o", str(program), str(folder / "harness.c"),
               str(NATIVE / "ec_number.c"), "-lm"]
    compiled = subprocess.run(command[:1] + sanitizers + command[1:], capture_output=True, text=True)
    if compiled.returncode != 0 and "sanitizer" in compiled.stderr:
        compiled = subprocess.run(command, capture_output=True, text=True)  # no sanitizer runtime here
    assert compiled.returncode == 0, compiled.stderr

    def read(strings: list[str]) -> list[str]:
        data = "".join(s + "\n" for s in strings).encode("utf-8")
        result = subprocess.run([str(program)], input=data, capture_output=True, timeout=300)
        assert result.returncode == 0 and b"runtime error" not in result.stderr, result.stderr.decode()[-3000:]
        return result.stdout.decode().splitlines()

    return read


def test_the_c_reader_gives_float_s_bits_on_100000_random_strings(reader):
    strings = _strings()
    assert all("\n" not in s and "\0" not in s for s in strings)
    answers = reader(strings)
    assert len(answers) == len(strings)
    accepted = 0
    for text, answer in zip(strings, answers, strict=False):
        ours = NUMBER.fullmatch(text) is not None
        assert (answer != "E") == ours, f"C and tables.NUMBER disagree on {text!r}: {answer}"
        try:
            expected = float(text)
        except ValueError:
            expected = None
        if answer == "E":
            assert expected is None or _refused_on_purpose(text), f"refused {text!r}; float() gives {expected!r}"
            continue
        accepted += 1
        bits, written = answer.split()
        assert expected is not None and bits == _bits(expected), f"{text!r}: C {bits}, float() {_bits(expected)}"
        assert written == "%.17g" % expected, text
    assert accepted > 0.6 * len(strings)  # the comparison is not carried by the refusals


def test_the_python_table_reader_reads_the_grammar_and_names_what_it_refuses():
    assert read_table("times", " 0.25\t1.5e0\r\n2.5  -0 ") == [0.25, 1.5, 2.5, -0.0]
    assert read_table("times", "") == [] and read_table("times", " \n ") == []
    values = [0.1, -2.5e-300, 5e-324, 1.7976931348623157e308, 1e22, 123456.789]
    assert read_table("values", table_text(values)) == values
    for text, shown in (("0.5 0,5", "entry 1 '0,5'"), ("1 2 inf", "entry 2 'inf'"), ("nan", "entry 0 'nan'"),
                        ("1 \u00e9", "entry 1 is not"), ("1_0", "entry 0 '1_0'"), ("1 " + "9" * 50 + "x", "entry 1 is not")):
        with pytest.raises(TableTextError, match=re.escape(f"parameter 'values': {shown}")):
            read_table("values", text)
