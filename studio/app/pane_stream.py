"""The live panes' own stream: JPEGs over HTTP into frames of the page that draw in a process of
their own, so a slow 3D view cannot hold them back.

Why not viser's image elements: viser applies incoming messages once per drawn 3D frame, and in
a browser without a GPU (software WebGL and compositing, e.g. headless Chromium with
`--disable-gpu`) the page's main thread also waits for every WebGL frame to be read back
(`CommandBufferHelper::Finish` in a Chromium trace). With the two arms moving a frame takes
a large fraction of a second there, and nothing else on that page, the panes included, moves
meanwhile. An `<img>` fed outside viser's message queue but on the same page is held back the
same way; one in a *cross-site* iframe gets its own renderer process (site isolation) and
draws at the stream's rate beside the same 3D view (figures: docs/studio_performance.md).

So each pane is an `<iframe>` in the Teleop tab whose `srcdoc` forwards it to this server under
the *other* loopback name (the page on 127.0.0.1 loads its panes from localhost and vice versa:
a different site, hence a process of its own). On another host name the panes load from the
same name on this server's port: they still bypass viser's queue, and a browser with a GPU does
not read WebGL frames back.

Protocol (GET only; nothing is read from the browser but the path and, for a gamepad, its
query):
- `/gamepad/<client>`: a page's gamepad frame, which sends its pad's state to
  `/gamepad/<client>/input?k=<pad|spacemouse>&a=<axes>&b=<buttons>` (`studio.app.gamepad`);
- `/pane/<key>`: the pane's document, one `<img>` and a script that reads the stream;
- `/pane/<key>.stream`: one long response, a record per new picture: a 4-byte big-endian
  length, then that many bytes of JPEG; a zero length every `POLL_S` without a new picture (a
  heartbeat, which also finds clients that left). Each record is the newest picture when it is
  written, so a slow client gets fewer, never stale, pictures: no request per picture, no
  queue.
A pane document holds its stream open only while its picture is in view (an
IntersectionObserver): one in a hidden tab or folder, or scrolled away, closes it and opens it
again when shown, getting the newest picture at once. Besides sparing the encoding of unseen
panes, this keeps the page within the browser's 6 connections per host and port: the studio
has 8 panes (3 Teleop, 2 Replay, 3 Dataset), and with all streaming, the panes past the
sixth connection would wait forever.
`publish` encodes a pane only while a stream of it is open; it keeps the newest picture of one
nobody watches, encoded when a stream opens (a pane shown after the picture was published).
The Teleop tab's live panes, the Dataset tab's review panes and the Replay tab's rollout panes
all come this way (`pane_html`).
"""

from __future__ import annotations

import html
import logging
import re
import socket
import struct
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qs, urlsplit

import cv2
import numpy as np

from studio.app.assets import style

log = logging.getLogger(__name__)
POLL_S = 2.0  # heartbeat period of a stream without new pictures
JPEG_QUALITY = 80
HEARTBEAT = struct.pack(">I", 0)
_PATH = re.compile(r"^/pane/([A-Za-z_]+)(\.stream)?$")
_GAMEPAD = re.compile(r"^/gamepad/([0-9]{1,9})(/input)?$")

PANE_DOC = """<!doctype html><html><head><meta charset="utf-8"><title>{title}</title><style>
html,body{{margin:0;height:100%;background:#111;overflow:hidden}}
img{{width:100%;height:100%;object-fit:contain;display:block}}
</style></head><body><img id="pane" alt="{title}"><script>
const img = document.getElementById("pane");
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
let pending = null, busy = false, shown = null;
async function draw() {{  // one decode at a time; a picture that waited is replaced by a newer one
  busy = true;
  while (pending) {{
    const url = URL.createObjectURL(new Blob([pending], {{type: "image/jpeg"}}));
    pending = null;
    img.src = url;
    try {{ await img.decode(); }} catch (e) {{}}
    if (shown) URL.revokeObjectURL(shown);
    shown = url;
  }}
  busy = false;
}}
// Stream only while the pane is in view (the module doc says why: 6 connections per host).
let ctrl = null;
async function stream(c) {{
  while (ctrl === c) {{
    try {{
      const got = await fetch("/pane/{key}.stream", {{cache: "no-store", signal: c.signal}});
      const reader = got.body.getReader();
      let buf = new Uint8Array(0);
      for (;;) {{
        const {{value, done}} = await reader.read();
        if (done) break;
        const joined = new Uint8Array(buf.length + value.length);
        joined.set(buf);
        joined.set(value, buf.length);
        buf = joined;
        while (buf.length >= 4) {{
          const n = new DataView(buf.buffer, buf.byteOffset, 4).getUint32(0);
          if (buf.length < 4 + n) break;
          if (n > 0) pending = buf.slice(4, 4 + n);
          buf = buf.subarray(4 + n);
        }}
        if (pending && !busy) draw();
      }}
    }} catch (e) {{}}
    if (ctrl === c) await sleep(1000);  // the studio restarting or gone: connect again
  }}
}}
new IntersectionObserver((entries) => {{
  const inView = entries[entries.length - 1].isIntersecting;
  if (inView && !ctrl) {{ ctrl = new AbortController(); stream(ctrl); }}
  if (!inView && ctrl) {{ ctrl.abort(); ctrl = null; }}
}}).observe(img);
</script></body></html>"""

# Runs in the iframe's srcdoc (same origin as the viser page): forward to the pane server under
# the other loopback name, so the pane document is cross-site and gets its own process.
FORWARD = (
    "<script>const h = parent.location.hostname;"
    "const alt = (h === 'localhost') ? '127.0.0.1' : "
    "((h === '127.0.0.1' || h === '[::1]') ? 'localhost' : h);"
    "location.replace(parent.location.protocol + '//' + alt + ':{port}{path}');</script>"
)


class PaneStream:
    """The newest JPEG of each pane, served to the page's pane frames (see the module doc)."""

    def __init__(self, keys: tuple[str, ...], *, host: str = "127.0.0.1", port: int = 0):
        self.keys = keys
        self._cond = threading.Condition()
        self._latest: dict[str, tuple[int, bytes]] = {}
        self._seq = 0
        self._streams = dict.fromkeys(keys, 0)  # open streams per pane
        self._unsent: dict[str, np.ndarray] = {}  # newest picture of a pane nobody watched
        self.bytes_served = 0  # JPEG bytes sent, for `bench studio`
        # (client id, axes, buttons, kind) of a page's gamepad (`studio.app.gamepad`); None: ignored
        self.on_gamepad: Callable[[int, list[float], list[float], str], None] | None = None
        self._closed = False
        server = _Server6 if ":" in host else _Server  # "::1" is IPv6
        handler = _handler(self)
        try:
            self._http = server((host, port), handler)
        except OSError as exc:
            if port == 0:
                raise
            log.warning("pane port %d: %s; serving the panes on a free port instead", port, exc)
            self._http = server((host, 0), handler)
        self._http.daemon_threads = True
        self.port = int(self._http.server_address[1])
        self._thread = threading.Thread(
            target=self._http.serve_forever, name="pane-stream", daemon=True
        )
        self._thread.start()

    # ---- sensor thread -------------------------------------------------------------------------
    def watched(self, key: str) -> bool:
        """Whether a stream of pane `key` is open (else `publish` skips its encoding)."""
        return self._streams[key] > 0

    def publish(self, images: dict[str, np.ndarray]) -> None:
        """New RGB (H, W, 3) uint8 pictures for some panes; encoded here, on the caller's thread."""
        with self._cond:  # against `watching`: a picture is either encoded or kept unsent
            watched = {k: rgb for k, rgb in images.items() if self._streams[k] > 0}
            self._unsent.update((k, rgb) for k, rgb in images.items() if k not in watched)
        self._store({k: _jpeg(rgb) for k, rgb in watched.items()})

    def _store(self, encoded: dict[str, bytes], *, if_not_newer_than: int | None = None) -> None:
        if not encoded:
            return
        with self._cond:
            self._seq += 1
            for key, jpeg in encoded.items():
                if (
                    if_not_newer_than is None
                    or self._latest.get(key, (-1,))[0] <= if_not_newer_than
                ):
                    self._latest[key] = (self._seq, jpeg)
            self._cond.notify_all()

    # ---- HTTP threads ----------------------------------------------------------------------------
    @contextmanager
    def watching(self, key: str) -> Iterator[None]:
        with self._cond:
            self._streams[key] += 1
            unsent, seq = self._unsent.pop(key, None), self._seq
        if unsent is not None:  # unless `publish` stored a newer picture meanwhile
            self._store({key: _jpeg(unsent)}, if_not_newer_than=seq)
        try:
            yield
        finally:
            with self._cond:
                self._streams[key] -= 1

    def next_picture(self, key: str, after: int) -> tuple[int, bytes] | None:
        """The newest picture of `key` newer than `after`, waiting up to `POLL_S` (else None)."""
        with self._cond:
            self._cond.wait_for(
                lambda: self._closed or self._latest.get(key, (-1, b""))[0] > after, POLL_S
            )
            got = self._latest.get(key)
            if self._closed or got is None or got[0] <= after:
                return None
            self.bytes_served += len(got[1])
            return got

    @property
    def closed(self) -> bool:
        return self._closed

    def frame_html(self, key: str, title: str, aspect: float = 1.0) -> str:
        """The `<iframe>` of one pane (width / height = `aspect`)."""
        srcdoc = self.forward(f"/pane/{key}")
        return (
            f'<iframe class="sn-pane" title="{html.escape(title)}" srcdoc="{srcdoc}" '
            f'style="width:100%;aspect-ratio:{aspect:.4f};border:0;display:block"></iframe>'
        )

    def forward(self, path: str) -> str:
        """An iframe `srcdoc` (escaped) that loads `path` from this server, cross-site."""
        return html.escape(FORWARD.format(port=self.port, path=path), quote=True)

    def pane_html(self, key: str, label: str, aspect: float = 1.0) -> str:
        """A labelled pane, the content of a viser HTML element."""
        return f'{style()}<div class="sn-pane-label">{html.escape(label)}</div>' + self.frame_html(
            key, label, aspect
        )

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._http.shutdown()
        self._http.server_close()


def _jpeg(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(
        ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
    )
    if not ok:
        raise ValueError(f"could not encode a picture of shape {rgb.shape} as JPEG")
    return bytes(buf.tobytes())


class _Server(ThreadingHTTPServer):
    def handle_error(self, request: Any, client_address: Any) -> None:
        """A page that closed or reloaded resets its kept-alive connections: not an error."""
        if isinstance(sys.exc_info()[1], (ConnectionResetError, BrokenPipeError)):
            log.debug("pane stream: %s went away", client_address)
            return
        super().handle_error(request, client_address)


class _Server6(_Server):
    address_family = socket.AF_INET6


def _handler(stream: PaneStream) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, format: str, *args: Any) -> None:
            log.debug("pane stream: " + format, *args)

        def do_GET(self) -> None:
            try:
                self._get()
            except (BrokenPipeError, ConnectionResetError):  # the page closed or reloaded
                log.debug("pane stream: the client went away mid-response")

        def _get(self) -> None:
            url = urlsplit(self.path)
            pad = _GAMEPAD.match(url.path)
            if pad is not None and pad.group(2) is None:
                from studio.app.gamepad import document

                self._send(HTTPStatus.OK, document().encode(), "text/html; charset=utf-8")
                return
            if pad is not None:
                self._gamepad(int(pad.group(1)), url.query)
                return
            m = _PATH.match(url.path)
            if m is None or m.group(1) not in stream.keys:
                self._send(HTTPStatus.NOT_FOUND, b"unknown pane\n", "text/plain")
                return
            key = m.group(1)
            if m.group(2) is None:
                doc = PANE_DOC.format(key=key, title=html.escape(key))
                self._send(HTTPStatus.OK, doc.encode(), "text/html; charset=utf-8")
                return
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", "application/octet-stream")
            self.send_header("Cache-Control", "no-store")
            self.send_header("Connection", "close")  # the body ends when the stream does
            self.end_headers()
            self.close_connection = True
            seq = -1
            with stream.watching(key):
                while not stream.closed:
                    got = stream.next_picture(key, seq)
                    if got is None:
                        self.wfile.write(HEARTBEAT)
                        continue
                    seq, jpeg = got
                    self.wfile.write(struct.pack(">I", len(jpeg)) + jpeg)

        def _gamepad(self, client_id: int, query: str) -> None:
            from studio.app.gamepad import parse

            got = parse(parse_qs(query))
            if got is None:
                self._send(
                    HTTPStatus.BAD_REQUEST, b"axes in [-1, 1], buttons in [0, 1]\n", "text/plain"
                )
                return
            if stream.on_gamepad is not None:
                stream.on_gamepad(client_id, *got)
            self._send(HTTPStatus.OK, b"", "text/plain")

        def _send(self, status: HTTPStatus, body: bytes, ctype: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

    return Handler
