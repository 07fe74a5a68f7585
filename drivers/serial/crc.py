"""CRC-16/CCITT-FALSE (also catalogued as CRC-16/IBM-3740).

Width 16, polynomial 0x1021, initial value 0xFFFF, no reflection, no final
XOR; check value: crc16(b"123456789") == 0x29B1. `binascii.crc_hqx` computes
exactly this polynomial without reflection, in C.
"""

from __future__ import annotations

import binascii


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of `data`."""
    return binascii.crc_hqx(data, 0xFFFF)
