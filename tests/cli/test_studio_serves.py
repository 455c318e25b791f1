"""`safenight studio` starts and serves the page on the requested host and port."""

from __future__ import annotations

import http.client
import os
import socket
import struct
import subprocess
import sys
import time
import urllib.request


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_studio_serves_the_page_and_the_pane_stream_on_localhost():
    port, pane_port = _free_port(), _free_port()
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "studio.cli", "studio", "--port", str(port)]
        + ["--pane-port", str(pane_port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
    )
    try:
        deadline = time.monotonic() + 60
        body = b""
        while time.monotonic() < deadline:
            assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else ""
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                    body = r.read()
                    break
            except OSError:
                time.sleep(0.5)
        assert b"<html" in body.lower() or b"<!doctype" in body.lower()
        time.sleep(2)  # the physics and sensor threads are running, not crashed
        assert proc.poll() is None
        # the live panes' stream: a JPEG record of the RGB view (224 px), rendered live
        conn = http.client.HTTPConnection("127.0.0.1", pane_port, timeout=10)
        conn.request("GET", "/pane/rgb.stream")
        r = conn.getresponse()
        assert r.status == 200
        n = 0
        for _ in range(10):  # zero-length heartbeats until the sensor thread's next picture
            (n,) = struct.unpack(">I", r.read(4))
            if n:
                break
        assert n > 1000 and r.read(n)[:2] == b"\xff\xd8"  # a JPEG's start-of-image marker
        conn.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_studio_refuses_a_port_that_is_not_one():
    out = subprocess.run(
        [sys.executable, "-m", "studio.cli", "studio", "--pane-port", "70000"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--pane-port" in lines[0] and "1..65535" in lines[0], out.stderr
