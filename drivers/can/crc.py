"""CRC-8/SAE-J1850: width 8, poly 0x1D, init 0xFF, no reflection, xorout 0xFF.

Check value: crc8(b"123456789") == 0x4B.
"""

from __future__ import annotations


def _table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return table


_TABLE = _table()


def crc8(data: bytes) -> int:
    """CRC-8/SAE-J1850 of `data`."""
    crc = 0xFF
    for byte in data:
        crc = _TABLE[crc ^ byte]
    return crc ^ 0xFF
