"""The live panes' HTTP stream (studio/app/pane_stream.py), read back over real sockets."""

from __future__ import annotations

import http.client
import struct
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from studio.app import pane_stream
from studio.app.pane_stream import PaneStream

KEYS = ("rgb", "thermal")


@pytest.fixture
def stream(monkeypatch: pytest.MonkeyPatch) -> Iterator[PaneStream]:
    monkeypatch.setattr(pane_stream, "POLL_S", 0.2)  # a short heartbeat keeps the tests quick
    s = PaneStream(KEYS)
    yield s
    s.close()


def picture(level: int) -> np.ndarray:
    img = np.zeros((32, 48, 3), np.uint8)
    img[..., 0] = level  # red channel: checks the RGB -> BGR order of the encoder
    return img


def open_stream(s: PaneStream, key: str) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", s.port, timeout=10)
    conn.request("GET", f"/pane/{key}.stream")
    r = conn.getresponse()
    assert r.status == 200
    return r


def read_record(r: http.client.HTTPResponse) -> bytes:
    (n,) = struct.unpack(">I", r.read(4))
    return r.read(n) if n else b""


def next_picture(r: http.client.HTTPResponse) -> np.ndarray:
    for _ in range(50):
        rec = read_record(r)
        if rec:
            img = cv2.imdecode(np.frombuffer(rec, np.uint8), cv2.IMREAD_COLOR)
            return np.asarray(img[..., ::-1])
    raise AssertionError("only heartbeats on the stream")


def wait_until(cond: object, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(0.02)
    return False


def test_unknown_panes_are_404_and_a_pane_document_reads_its_own_stream(
    stream: PaneStream,
) -> None:
    conn = http.client.HTTPConnection("127.0.0.1", stream.port, timeout=10)
    for path in ("/pane/depth", "/pane/../etc/passwd", "/", "/pane/rgb.jpg"):
        conn.request("GET", path)
        r = conn.getresponse()
        r.read()
        assert r.status == 404, path
    conn.request("GET", "/pane/rgb")
    r = conn.getresponse()
    doc = r.read().decode()
    assert r.status == 200 and r.getheader("Content-Type", "").startswith("text/html")
    assert '"/pane/rgb.stream"' in doc and "thermal" not in doc


def test_a_stream_delivers_the_newest_picture_then_each_new_one(stream: PaneStream) -> None:
    r = open_stream(stream, "rgb")
    r_thermal = open_stream(stream, "thermal")
    assert wait_until(lambda: stream.watched("rgb") and stream.watched("thermal"))
    for level in (10, 20, 30):  # each new picture reaches an open stream, red as published
        stream.publish({"rgb": picture(level), "thermal": picture(200 + level // 10)})
        got = next_picture(r)
        assert int(np.median(got[..., 0])) == pytest.approx(level, abs=3)
        assert int(got[..., 2].max()) < 8  # not swapped to blue
    r.close()
    r_thermal.close()
    # a stream opened after three pictures starts at the newest one
    r2 = open_stream(stream, "thermal")
    assert int(np.median(next_picture(r2)[..., 0])) == pytest.approx(203, abs=2)
    r2.close()


def test_pictures_are_encoded_only_while_a_stream_is_open(stream: PaneStream) -> None:
    assert not stream.watched("rgb")
    stream.publish({"rgb": picture(40)})
    stream.publish({"rgb": picture(50)})
    assert stream.next_picture("rgb", -1) is None  # nothing encoded: nobody watching
    r = open_stream(stream, "rgb")
    assert wait_until(lambda: stream.watched("rgb")) and not stream.watched("thermal")
    # the newest picture published while nobody watched comes first, then the new ones
    assert int(np.median(next_picture(r)[..., 0])) == pytest.approx(50, abs=3)
    stream.publish({"rgb": picture(60), "thermal": picture(70)})
    assert int(np.median(next_picture(r)[..., 0])) == pytest.approx(60, abs=3)
    assert stream.next_picture("thermal", -1) is None  # its pane is not open
    r.close()
    # the heartbeat finds the client gone
    assert wait_until(lambda: not stream.watched("rgb"))


def test_a_quiet_stream_sends_heartbeats_and_close_ends_it(stream: PaneStream) -> None:
    r = open_stream(stream, "rgb")
    assert read_record(r) == b""  # nothing published: a zero-length heartbeat after POLL_S
    stream.close()
    assert wait_until(lambda: r.read(4) == b"")  # the server ended the body


def test_frame_html_forwards_to_the_other_loopback_name_on_the_stream_port(
    stream: PaneStream,
) -> None:
    html = stream.frame_html("rgb", 'RGB "view"')
    assert html.startswith("<iframe") and 'title="RGB &quot;view&quot;"' in html
    assert f":{stream.port}/pane/rgb" in html and "localhost" in html and "srcdoc=" in html
