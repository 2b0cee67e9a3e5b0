"""The sensors' vendor APIs, recorded: a serial port (the Bota F/T sensor) and pyrealsense2; and
a loopback HTTP server (the rc_visard's REST API)."""

from __future__ import annotations

import http.server
import threading
import types

import numpy as np
import pytest


class FakeSerial:
    def __init__(self, data: bytes = b"", answers: dict[bytes, bytes] | None = None):
        self.buf = bytearray(data)
        self.answers = answers or {}
        self.written = []

    def __call__(self, port, baud, timeout):
        return self

    def read(self, n=1):
        out, self.buf = bytes(self.buf[:n]), self.buf[n:]
        return out

    def read_until(self, expected):
        i = self.buf.find(expected)
        n = len(self.buf) if i < 0 else i + len(expected)
        return self.read(n)

    def write(self, data):
        self.written.append(bytes(data))
        self.buf += self.answers.get(bytes(data)[:1], b"")

    def reset_input_buffer(self):
        self.buf.clear()

    def close(self):
        pass


class FakeRealSense:
    """The pyrealsense2 calls RealSense.capture makes, recorded."""

    def __init__(self, log):
        self.log = log
        self.stream = types.SimpleNamespace(depth="depth", color="color")
        self.format = types.SimpleNamespace(z16="z16", rgb8="rgb8")
        fake = self

        class Video:
            def get_data(self):
                return self.data

            def get_timestamp(self):
                return 5000.0

            def __bool__(self):
                return True

        depth, colour = Video(), Video()
        depth.data = np.full((480, 640), 1000, np.uint16)
        colour.data = np.zeros((480, 640, 3), np.uint8)
        intr = types.SimpleNamespace(width=640, height=480, fx=610.0, fy=611.0, ppx=321.0, ppy=240.5, coeffs=[0.0] * 5)
        colour.profile = types.SimpleNamespace(as_video_stream_profile=lambda: types.SimpleNamespace(
            get_intrinsics=lambda: intr))
        frames = types.SimpleNamespace(get_depth_frame=lambda: depth, get_color_frame=lambda: colour)
        sensor = types.SimpleNamespace(get_depth_scale=lambda: 0.001)
        profile = types.SimpleNamespace(get_device=lambda: types.SimpleNamespace(first_depth_sensor=lambda: sensor))

        class Config:
            def enable_device(self, serial):
                fake.log.append(("enable_device", serial))

            def enable_stream(self, *args):
                fake.log.append(("enable_stream", args))

        class Pipeline:
            def start(self, config):
                fake.log.append(("start", ()))
                return profile

            def wait_for_frames(self, ms):
                fake.log.append(("wait_for_frames", ms))
                return "frameset"

            def stop(self):
                fake.log.append(("stop", ()))

        self.config, self.pipeline = Config, Pipeline
        self.align = lambda to: types.SimpleNamespace(process=lambda fs: frames)


class _Api(http.server.BaseHTTPRequestHandler):
    routes: dict[str, bytes] = {}

    def do_GET(self):
        body = self.routes.get(self.path)
        self.send_response(200 if body is not None else 404)
        self.end_headers()
        self.wfile.write(body or b"not found")

    def log_message(self, *args):
        pass


@pytest.fixture
def http_server():
    servers = []

    def serve(routes):
        handler = type("Api", (_Api,), {"routes": routes})
        s = http.server.HTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=s.serve_forever, daemon=True).start()
        servers.append(s)
        return f"127.0.0.1:{s.server_port}"

    yield serve
    for s in servers:
        s.shutdown()
        s.server_close()
