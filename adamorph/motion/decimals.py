"""A compiled reader for the decimal numbers of a BVH MOTION block (numba).

Why our own: the MOTION block is nearly all of a BVH file, and NumPy's C text readers
(``np.loadtxt``, ``np.fromstring``) spend ~5 ns per character on it (~7 us per Bandai frame of
132 channels, the largest single cost of ``convert``). Capture files write plain decimals
("-0.872149", "80.036700"), for which one exact integer and one division by an exact power of
ten give the correctly rounded double (Clinger's fast path: both operands are exact doubles when
the digits fit 2^53 and the power is at most 10^22, and IEEE division rounds once). That is the
same double ``strtod`` returns, so the values are bit-for-bit those of the NumPy readers (a test
checks it on real files). Anything outside that grammar (more than 17 significant digits,
``nan``/``inf``, hex, stray characters) makes the reader give up, and the caller uses NumPy.
"""

from __future__ import annotations

import numpy as np

_GAVE_UP = -1
_EXACT_POWERS = np.array([10.0**k for k in range(23)])  # 10^0 .. 10^22, all exact in float64
_MAX_EXACT_INTEGER = 2**53
_MAX_SIGNIFICANT_DIGITS = 17  # 10^17 < 2^63: the integer cannot overflow before the 2^53 check


def _build_reader():  # numba is imported on first use: `import adamorph` stays light
    import numba

    powers = _EXACT_POWERS

    @numba.njit(cache=True, nogil=True)
    def read_decimals(chars: np.ndarray, start: int, out: np.ndarray) -> int:
        """Parse whitespace-separated decimals from ``chars[start:]`` (uint8) into ``out``.

        Returns how many numbers the text holds (only the first ``out.size`` are stored), or
        ``_GAVE_UP`` at the first token outside the fast grammar."""
        size = chars.size
        capacity = out.size
        count = 0
        i = start
        while True:
            while i < size and (chars[i] == 32 or chars[i] == 10 or chars[i] == 13 or chars[i] == 9):
                i += 1
            if i >= size:
                return count
            negative = False
            if chars[i] == 45:  # '-'
                negative = True
                i += 1
            elif chars[i] == 43:  # '+'
                i += 1
            mantissa = 0
            significant = 0
            exponent = 0
            any_digit = False
            while i < size and 48 <= chars[i] <= 57:
                digit = chars[i] - 48
                if mantissa > 0 or digit > 0:
                    significant += 1
                mantissa = mantissa * 10 + digit
                any_digit = True
                i += 1
            if i < size and chars[i] == 46:  # '.'
                i += 1
                while i < size and 48 <= chars[i] <= 57:
                    digit = chars[i] - 48
                    if mantissa > 0 or digit > 0:
                        significant += 1
                    mantissa = mantissa * 10 + digit
                    exponent -= 1
                    any_digit = True
                    i += 1
            if not any_digit or significant > _MAX_SIGNIFICANT_DIGITS:
                return _GAVE_UP
            if i < size and (chars[i] == 101 or chars[i] == 69):  # 'e' / 'E'
                i += 1
                exp_negative = False
                if i < size and (chars[i] == 45 or chars[i] == 43):
                    exp_negative = chars[i] == 45
                    i += 1
                written = 0
                exp_value = 0
                while i < size and 48 <= chars[i] <= 57:
                    if written == 4:
                        return _GAVE_UP
                    exp_value = exp_value * 10 + (chars[i] - 48)
                    written += 1
                    i += 1
                if written == 0:
                    return _GAVE_UP
                exponent += -exp_value if exp_negative else exp_value
            if i < size and not (chars[i] == 32 or chars[i] == 10 or chars[i] == 13 or chars[i] == 9):
                return _GAVE_UP
            if mantissa == 0:
                value = 0.0
            elif mantissa > _MAX_EXACT_INTEGER or exponent < -22 or exponent > 22:
                return _GAVE_UP
            elif exponent < 0:
                value = mantissa / powers[-exponent]
            else:
                value = mantissa * powers[exponent]
            if count < capacity:
                out[count] = -value if negative else value
            count += 1

    return read_decimals


_READER = None


def read_decimals(data: bytes, start: int, expected: int) -> np.ndarray | None:
    """The ``expected`` numbers of ``data[start:]``, exactly as ``strtod`` reads them; None if
    the text holds another count or anything but plain decimals (the caller then decides with
    NumPy's readers, which also word the errors)."""
    global _READER
    if _READER is None:
        _READER = _build_reader()
    out = np.empty(expected, dtype=np.float64)
    count = _READER(np.frombuffer(data, dtype=np.uint8), start, out)
    return out if count == expected else None
