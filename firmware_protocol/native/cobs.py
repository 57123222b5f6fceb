"""Consistent Overhead Byte Stuffing: removes every 0x00 from a frame so that 0x00 can delimit frames.

COBS (Cheshire & Baker, 1999) replaces each zero by the distance to the next one. A block holds at most
254 data bytes (code 0xFF = 254 bytes and no implied zero), so the overhead is at most 1 byte per 254
and never more: `max_encoded_len(n) = n + 1 + n // 254`. The encoder is canonical: a body that ends
exactly after a 254-byte run gets a final 0x01 block, as in the paper and the common C implementations.
The decoder also accepts the variant that omits it.
"""

from __future__ import annotations


def max_encoded_len(n: int) -> int:
    """The longest COBS encoding of `n` bytes (excluding the 0x00 delimiter)."""
    return n + 1 + n // 254


def cobs_encode(data: bytes | bytearray | memoryview) -> bytes:
    """COBS-encode `data`; the result contains no 0x00 (append the delimiter yourself)."""
    out = bytearray()
    for chunk in bytes(data).split(b"\x00"):
        while len(chunk) >= 254:
            out.append(0xFF)
            out += chunk[:254]
            chunk = chunk[254:]
        out.append(len(chunk) + 1)
        out += chunk
    return bytes(out)


def cobs_decode(encoded: bytes | bytearray | memoryview) -> bytes | None:
    """Decode one COBS block sequence (without the delimiter); None when it is not valid COBS.

    Invalid means: a 0x00 inside, or a code that points past the end. The empty input is invalid too
    (every encoding has at least one code byte).
    """
    enc = bytes(encoded)
    n = len(enc)
    if n == 0 or 0 in enc:
        return None
    out = bytearray()
    i = 0
    while i < n:
        code = enc[i]
        end = i + code
        if code == 0 or end > n:
            return None
        out += enc[i + 1 : end]
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)
