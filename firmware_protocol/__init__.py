"""Bytes to messages and back for every wire format the studio speaks (stdlib only, no I/O).

Dialects: `native` (the studio's own COBS+CRC protocol), `nxp` (NXP Sensor Fusion Toolbox),
`motioncal` (MotionCal/Adafruit text and calibration packet), `hid` (HID sensor reports).
Every parser is incremental: `feed(chunk) -> list[message | DecodeError]`.
"""

from firmware_protocol.errors import DecodeError as DecodeError
