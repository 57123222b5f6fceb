"""CRC-16/CCITT-FALSE, the checksum of every native frame (poly 0x1021, init 0xFFFF, no reflection, no xorout).

`binascii.crc_hqx(data, 0xFFFF)` computes exactly this CRC in C, so the hot path uses it; the bitwise
`crc16_reference` exists so that tests can check the fast one against the definition.
The catalogue check value is CRC("123456789") = 0x29B1.
"""

from __future__ import annotations

import binascii

CRC16_INIT = 0xFFFF
CRC16_POLY = 0x1021
CRC16_CHECK = 0x29B1
"""The CRC catalogue's check value: the CRC of the ASCII bytes "123456789"."""


def crc16(data: bytes | bytearray | memoryview, crc: int = CRC16_INIT) -> int:
    """CRC-16/CCITT-FALSE of `data`; pass a previous result as `crc` to continue over more bytes."""
    return binascii.crc_hqx(data, crc)


def crc16_reference(data: bytes | bytearray | memoryview, crc: int = CRC16_INIT) -> int:
    """The same CRC, bit by bit as the catalogue defines it (slow; for tests and for reading)."""
    for byte in bytes(data):
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC16_POLY) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc
