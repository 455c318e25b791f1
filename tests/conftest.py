"""Test-wide settings: MuJoCo renders offscreen through EGL (Mesa on the CPU); the order.

`make test` runs pytest on two xdist workers, a test file at a time, in the order below
(`--dist loadfile --no-loadscope-reorder`): the two long modules go first, one to each worker
(the 160 scripted episodes, on their own pool of two processes, and the browser tests), and
the other files follow on whichever worker is free. Nothing in the suite asserts a speed
(figures are `safenight bench`'s), so sharing the two cores changes no outcome.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

HEAVY_FIRST = ("tests/teleop/test_scripted.py", "tests/app/test_studio_browser.py")

# Property tests draw the same examples on every run (CI is reproducible); a counterexample
# found while developing is kept as an explicit regression test.
settings.register_profile("default", derandomize=True, print_blob=True)
settings.load_profile("default")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    def rank(item: pytest.Item) -> int:
        path = item.nodeid.split("::")[0]
        return HEAVY_FIRST.index(path) if path in HEAVY_FIRST else len(HEAVY_FIRST)

    items.sort(key=rank)  # stable: collection order within each rank


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory: pytest.TempPathFactory):
    """Two tiny checkpoints (rgb, rgbt; 2 steps on synthetic episodes) under one folder, as
    `RUNS_DIR/<variant>/`: enough for a sweep to load and act with real policies."""
    from policy.config import preset
    from policy.data import SyntheticEpisodes
    from policy.train import train

    root = tmp_path_factory.mktemp("runs")
    for v in ("rgb", "rgbt"):
        cfg = preset("tiny", model={"variant": v, "text_encoder": "hash"}, steps=2)
        train(cfg, SyntheticEpisodes(2, horizon=cfg.model.horizon), root / v, device="cpu")
    return root
