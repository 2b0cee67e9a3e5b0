"""The Bota Systems SensONE wrist F/T sensor over its serial protocol (``pyserial``).

The protocol implemented, as in Bota Systems' ``bota_serial_example.py`` (their python_interface
examples; the serial driver of their ROS package reads the same frames):

* Set-up, ASCII, each command answered by ``r,0,<cmd>,0``: ``C`` (config mode);
  ``c,<temperature compensation>,<use calibration>,<data format>,<baud code>`` with 0,1,0,4
  (no temperature compensation, calibrated N / N m, binary frames, 460800 baud);
  ``f,<sinc length>,<chop>,<fast>,<FIR disable>`` (filter); ``R`` (run mode: the sensor streams).
* Each streamed frame is 37 bytes: header ``0xAA``, a 34-byte payload, then a CRC-16/X-25
  (poly 0x1021 reflected, init 0xFFFF, final xor 0xFFFF) of the payload, little-endian uint16.
* Payload, little-endian: uint16 status, six float32 Fx Fy Fz Mx My Mz (N, N m, sensor frame),
  uint32 timestamp (us), float32 temperature (deg C).
* Status bits, LSB first (Bota's serial driver): app took too long, over-range, invalid
  measurements, raw measurements. A frame with over-range or invalid measurements is refused,
  and so is one whose CRC does not match: no wrench is ever made up from a bad frame.
"""

from __future__ import annotations

import dataclasses
import struct
import time

import numpy as np

from dlo.errors import ActionError
from dlo.real import vendor

HEADER = 0xAA
PAYLOAD = 34
FRAME = 1 + PAYLOAD + 2
STATUS_OVERRANGE = 1 << 1
STATUS_INVALID = 1 << 2
BAUD_CODES = {9600: 0, 57600: 1, 115200: 2, 230400: 3, 460800: 4}


def crc16_x25(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc ^ 0xFFFF


@dataclasses.dataclass
class Reading:
    status: int
    wrench: np.ndarray  # fx fy fz tx ty tz, N and N m
    timestamp_us: int
    temperature: float


class BadFrame(ActionError):
    pass


def parse_frame(frame: bytes) -> Reading:
    """One 37-byte frame (header included) -> a reading; a wrong header, length, CRC or a status
    with over-range / invalid measurements is refused."""
    if len(frame) != FRAME or frame[0] != HEADER:
        raise BadFrame(f"Bota frame: expected {FRAME} bytes starting 0x{HEADER:02X}")
    payload = frame[1:1 + PAYLOAD]
    (crc,) = struct.unpack_from("<H", frame, 1 + PAYLOAD)
    if crc16_x25(payload) != crc:
        raise BadFrame(f"Bota frame: CRC mismatch (got 0x{crc:04X}, computed 0x{crc16_x25(payload):04X})")
    status, fx, fy, fz, mx, my, mz, stamp, temperature = struct.unpack("<H6fIf", payload)
    if status & (STATUS_OVERRANGE | STATUS_INVALID):
        raise BadFrame(f"Bota frame: status 0x{status:04X} (over-range or invalid measurements)")
    return Reading(status, np.array([fx, fy, fz, mx, my, mz], float), stamp, temperature)


def encode_frame(wrench, status: int = 0, timestamp_us: int = 0, temperature: float = 25.0) -> bytes:
    """The inverse of ``parse_frame`` (what the sensor sends)."""
    payload = struct.pack("<H6fIf", status, *map(float, wrench), timestamp_us, temperature)
    return bytes([HEADER]) + payload + struct.pack("<H", crc16_x25(payload))


class BotaSensONE:
    """``open`` is pyserial's ``serial.Serial`` by default (the tests pass a fake port)."""

    def __init__(self, port: str, baud: int = 460800, sinc_length: int = 64, timeout: float = 2.0, open=None):
        if baud not in BAUD_CODES:
            raise ActionError(f"Bota SensONE: baud {baud} is none of {sorted(BAUD_CODES)}")
        self.port_name, self.baud, self.sinc_length, self.timeout = port, baud, sinc_length, timeout
        self._open = open
        self._port = None

    def _serial(self):
        if self._port is None:
            opener = self._open or vendor("serial", "pyserial").Serial
            try:
                self._port = opener(self.port_name, self.baud, timeout=self.timeout)
            except (OSError, ValueError) as e:  # pyserial's SerialException is an OSError
                raise ActionError(f"Bota SensONE at {self.port_name}: {e}") from None
        return self._port

    def _command(self, text: str) -> None:
        port = self._serial()
        port.write(text.encode("ascii"))
        answer = f"r,0,{text[0]},0".encode("ascii")
        got = port.read_until(answer)
        if not got.endswith(answer):
            raise ActionError(f"Bota SensONE at {self.port_name}: {text!r} not acknowledged (got {got[-40:]!r})")

    def configure(self) -> None:
        """Config mode, calibrated binary frames at the port's baud rate, the filter, run mode."""
        port = self._serial()
        port.reset_input_buffer()
        self._command("C")
        self._command(f"c,0,1,0,{BAUD_CODES[self.baud]}")
        self._command(f"f,{self.sinc_length},0,0,1")
        self._command("R")

    def read(self) -> Reading:
        """The next valid frame: bytes are skipped up to a header whose frame's CRC checks, within
        the timeout (a stream of bad frames is an error, not a zero wrench)."""
        port = self._serial()
        deadline = time.monotonic() + self.timeout
        last = "no data"
        while time.monotonic() < deadline:
            b = port.read(1)
            if not b:
                last = "no data"
                continue
            if b[0] != HEADER:
                continue
            rest = port.read(FRAME - 1)
            try:
                return parse_frame(b + rest)
            except BadFrame as e:
                last = str(e)
        raise ActionError(f"Bota SensONE at {self.port_name}: no valid frame within {self.timeout} s ({last})")

    def wrench(self, samples: int = 60) -> np.ndarray:
        """Mean wrench of ``samples`` consecutive frames, sensor frame."""
        return np.mean([self.read().wrench for _ in range(max(1, samples))], axis=0)

    def close(self) -> None:
        if self._port is not None:
            self._port.close()
            self._port = None
