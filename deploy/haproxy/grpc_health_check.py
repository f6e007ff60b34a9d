#!/usr/bin/env python3
"""Prints the `tcp-check` lines of haproxy.cfg: a gRPC health check spoken as raw HTTP/2.

HAProxy's `http-check send` cannot carry a gRPC request: its body is a C string, and every gRPC
message starts with a NUL byte (the compression flag). So the check writes the HTTP/2 frames
itself: the client preface, an empty SETTINGS frame, one HEADERS frame (HPACK literals, no
Huffman, no dynamic table) for `POST /grpc.health.v1.Health/Check`, and one DATA frame holding
`HealthCheckRequest{service}`. It passes when the answer holds the gRPC message
`HealthCheckResponse{status: SERVING}` (00 00000002 0801); NOT_SERVING (0802), an error status
(no message) or no answer fail it.

Usage: python3 deploy/haproxy/grpc_health_check.py [SERVICE]   (default graspd.v1.GraspPlanner)
tests/test_deploy_validate.py checks that haproxy.cfg holds exactly these lines.
"""

from __future__ import annotations

import struct
import sys

DEFAULT_SERVICE = "graspd.v1.GraspPlanner"
PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
SERVING_MESSAGE = bytes.fromhex("00000000020801")


def frame(kind: int, flags: int, stream: int, payload: bytes) -> bytes:
    """One HTTP/2 frame: 24-bit length, type, flags, 31-bit stream id, payload."""
    length = struct.pack(">I", len(payload))[1:]
    return length + bytes([kind, flags]) + struct.pack(">I", stream) + payload


def literal(name_index: int, value: str) -> bytes:
    """HPACK literal header field without indexing, name from the static table."""
    data = value.encode()
    assert len(data) < 127
    prefix = bytes([name_index]) if name_index < 15 else bytes([0x0F, name_index - 15])
    return prefix + bytes([len(data)]) + data


def literal_new(name: str, value: str) -> bytes:
    """HPACK literal header field without indexing, new name."""
    return b"\x00" + bytes([len(name)]) + name.encode() + bytes([len(value)]) + value.encode()


def check_frames(service: str = DEFAULT_SERVICE) -> list[tuple[str, bytes]]:
    headers = (
        b"\x83"  # :method POST (static 3)
        + b"\x86"  # :scheme http (static 6)
        + literal(4, "/grpc.health.v1.Health/Check")  # :path
        + literal(1, "graspd")  # :authority
        + literal(31, "application/grpc")  # content-type
        + literal_new("te", "trailers")
    )
    name = service.encode()
    message = (b"\x0a" + bytes([len(name)]) + name) if name else b""
    grpc_frame = b"\x00" + struct.pack(">I", len(message)) + message
    return [
        ("client preface", PREFACE),
        ("SETTINGS, empty", frame(0x4, 0x0, 0, b"")),
        ("HEADERS, stream 1, END_HEADERS", frame(0x1, 0x4, 1, headers)),
        (f"DATA, stream 1, END_STREAM: HealthCheckRequest{{service: {service!r}}}",
         frame(0x0, 0x1, 1, grpc_frame)),
    ]


def config_lines(service: str = DEFAULT_SERVICE) -> list[str]:
    lines = ["option tcp-check", "tcp-check connect"]
    for what, data in check_frames(service):
        lines.append(f"tcp-check send-binary {data.hex()}  # {what}")
    serving = SERVING_MESSAGE.hex()
    lines.append(f"tcp-check expect binary {serving}  # HealthCheckResponse{{SERVING}}")
    return lines


if __name__ == "__main__":
    for line in config_lines(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_SERVICE):
        print("    " + line)
