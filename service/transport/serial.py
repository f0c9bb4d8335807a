"""Serial transport: ``/dev/ttyACM0,115200`` (or ``serial:/dev/ttyUSB0:57600``), via pyserial."""

from __future__ import annotations

import time

from mavkin.transport import TransportError


class SerialTransport:
    def __init__(self, device: str, baud: int) -> None:
        try:
            import serial
        except ImportError:  # pragma: no cover - pyserial is a dependency
            raise TransportError("serial links need pyserial: pip install pyserial") from None
        self._serial_mod = serial
        self.device, self.baud = device, baud
        self.describe = f"{device},{baud}"
        self.port = None
        self.status = "reconnecting"
        self._open()
        if self.port is None:
            raise TransportError(
                f"cannot open serial port {device!r}: {self._error}. Check the device name "
                "and that you may use it (e.g. membership of the dialout group)."
            )

    def _open(self) -> None:
        try:
            self.port = self._serial_mod.Serial(self.device, self.baud, timeout=0)
            self.status = "up"
        except (OSError, self._serial_mod.SerialException) as exc:
            self._error = str(exc)
            self.port = None
            self.status = "reconnecting"

    def recv(self, timeout: float) -> bytes:
        if self.port is None:
            time.sleep(timeout)
            self._open()
            return b""
        try:
            self.port.timeout = timeout
            n = max(1, self.port.in_waiting)
            return self.port.read(n)
        except (OSError, self._serial_mod.SerialException):
            self.port = None  # unplugged: try to reopen
            self.status = "reconnecting"
            return b""

    def send(self, data: bytes) -> None:
        if self.port is not None:
            try:
                self.port.write(data)
            except (OSError, self._serial_mod.SerialException):
                self.port = None

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
