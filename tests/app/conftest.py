"""A real studio in a subprocess and a real Chromium (Debian's, through Playwright from pip).

Screenshots go to tests/app/artifacts/ (or $STUDIO_TEST_ARTIFACTS).
"""

from __future__ import annotations

import io
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from studio.bench.studio import CHROMIUM, launch  # one set of launch flags

ARTIFACTS = Path(os.environ.get("STUDIO_TEST_ARTIFACTS", Path(__file__).parent / "artifacts"))


def text_input(page: object, label: str) -> object:
    """viser's text inputs are not tied to their <label> (no id), so find the input next to it."""
    exact = re.compile(f"^{re.escape(label)}$")
    lab = page.locator("label").filter(has_text=exact).first  # type: ignore[attr-defined]
    return lab.locator("xpath=ancestor::*[.//input][1]//input").first


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Studio:
    """`safenight studio` on a free port with its own data directory."""

    def __init__(self, data: Path, *, scenario: str = "mirror") -> None:
        self.data, self.scenario = data, scenario
        self.port = free_port()
        self.log = data.parent / f"studio-{self.port}.log"
        env = {**os.environ, "MUJOCO_GL": "egl"}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "studio.cli", "studio", "--port", str(self.port)]
            + ["--data", str(data), "--scenario", scenario],
            stdout=open(self.log, "w"),  # noqa: SIM115 - closed with the process
            stderr=subprocess.STDOUT,
            env=env,
        )
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            assert self.proc.poll() is None, self.log.read_text()
            try:
                with urllib.request.urlopen(self.url, timeout=2):
                    return
            except OSError:
                time.sleep(0.3)
        raise AssertionError("the studio did not serve its page in 90 s")

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    @property
    def page_url(self) -> str:
        """The page as the studio tells a browser without a GPU to open it (its 3D view drawn at
        half resolution): each open page then costs the machine less than half the compositing
        work, which the two test workers share with the studios they drive."""
        return f"{self.url}?fixedDpr=0.5"

    def stop(self) -> int:
        """SIGTERM, as a supervisor (or Ctrl-C) would; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return int(self.proc.returncode)


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="studio-test-") as d:
        yield Path(d)


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} missing: run `make setup` (scripts/setup_system.sh)")
    from playwright.sync_api import sync_playwright

    with (
        tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile,
        sync_playwright() as pw,
    ):
        context = launch(pw, profile, viewport={"width": 1400, "height": 1000})
        yield context
        context.close()


def screenshot(page: object, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path))  # type: ignore[attr-defined]
    return path


def pixels(page: object) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))  # type: ignore[attr-defined]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    """On a failure, keep the page's DOM and a screenshot next to the other artifacts."""
    outcome = yield
    report = outcome.get_result()
    page = getattr(item, "funcargs", {}).get("page")
    if report.failed and call.when == "call" and page is not None:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        try:
            (ARTIFACTS / f"{item.name}.html").write_text(page.content())
            page.screenshot(path=str(ARTIFACTS / f"{item.name}-failed.png"))
        except Exception:  # the page itself may be gone
            pass
