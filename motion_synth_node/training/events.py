"""TensorBoard-compatible scalar event files, written without TensorFlow or the tensorboard package.

A file is a TFRecord stream of ``Event`` protocol buffers (wall_time, step,
summary.value{tag, simple_value}); each record is framed as
length (uint64) | masked crc32c(length) | payload | masked crc32c(payload).
"""
from __future__ import annotations

import socket
import struct
import time
from pathlib import Path

_CRC_TABLE = []
for _byte in range(256):
    _crc = _byte
    for _ in range(8):
        _crc = (_crc >> 1) ^ 0x82F63B78 if _crc & 1 else _crc >> 1
    _CRC_TABLE.append(_crc)


def crc32c(data: bytes) -> int:
    """Return the CRC-32C (Castagnoli) of ``data``."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc = _CRC_TABLE[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def masked_crc32c(data: bytes) -> int:
    """Return the TFRecord-masked CRC-32C of ``data``."""
    crc = crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        bits, value = value & 0x7F, value >> 7
        out.append(bits | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _field(number: int, wire_type: int, payload: bytes) -> bytes:
    return _varint(number << 3 | wire_type) + payload


def _length_delimited(number: int, payload: bytes) -> bytes:
    return _field(number, 2, _varint(len(payload)) + payload)


def encode_event(wall_time: float, step: int = 0, scalars: dict | None = None,
                 file_version: str | None = None) -> bytes:
    """Return a serialised ``tensorflow.Event`` with optional scalar summary values."""
    event = _field(1, 1, struct.pack('<d', wall_time)) + _field(2, 0, _varint(step))
    if file_version is not None:
        event += _length_delimited(3, file_version.encode())
    if scalars:
        values = b''.join(_length_delimited(1, _length_delimited(1, tag.encode())
                                            + _field(2, 5, struct.pack('<f', float(value))))
                          for tag, value in scalars.items())
        event += _length_delimited(5, values)
    return event


def read_records(path) -> list[bytes]:
    """Return the payloads of a TFRecord file; ValueError on a bad length or checksum."""
    data, records, offset = Path(path).read_bytes(), [], 0
    while offset < len(data):
        header = data[offset:offset + 8]
        length, = struct.unpack('<Q', header)
        if struct.unpack('<I', data[offset + 8:offset + 12])[0] != masked_crc32c(header):
            raise ValueError(f'{path}: bad length checksum at byte {offset}')
        payload = data[offset + 12:offset + 12 + length]
        if struct.unpack('<I', data[offset + 12 + length:offset + 16 + length])[0] != masked_crc32c(payload):
            raise ValueError(f'{path}: bad payload checksum at byte {offset}')
        records.append(payload)
        offset += 16 + length
    return records


class EventWriter:
    """Append scalars to ``DIR/events.out.tfevents.<time>.<host>`` (what TensorBoard's --logdir reads)."""

    def __init__(self, log_dir):
        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.path = log_dir / f'events.out.tfevents.{int(time.time())}.{socket.gethostname()}'
        self._file = open(self.path, 'ab')
        self._write(encode_event(time.time(), file_version='brain.Event:2'))

    def _write(self, payload: bytes) -> None:
        header = struct.pack('<Q', len(payload))
        self._file.write(header + struct.pack('<I', masked_crc32c(header)) + payload
                         + struct.pack('<I', masked_crc32c(payload)))

    def add_scalars(self, step: int, scalars: dict) -> None:
        """Write one event holding every ``tag -> value`` of ``scalars`` at ``step``."""
        self._write(encode_event(time.time(), step, scalars))

    def flush(self) -> None:
        """Flush to disk."""
        self._file.flush()

    def close(self) -> None:
        """Flush and close the file."""
        self._file.close()
