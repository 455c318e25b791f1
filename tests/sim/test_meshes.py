"""The visual-mesh cache under several processes building worlds at once on a bare cache."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from pathlib import Path

from policy.safety.panda import panda_description_dir
from studio.sim.meshes import visual_parts

WORKERS = 4


class _Collect(logging.Handler):
    def __init__(self, into: list[str]) -> None:
        super().__init__()
        self.into = into

    def emit(self, record: logging.LogRecord) -> None:
        self.into.append(record.getMessage())


def _convert(cache: str, src: str, start: object, results: object) -> None:
    os.environ["SAFENIGHT_CACHE"] = cache
    converted: list[str] = []
    log = logging.getLogger("studio.sim.meshes")
    log.setLevel(logging.INFO)
    log.addHandler(_Collect(converted))
    start.wait()  # type: ignore[attr-defined]
    try:
        parts = visual_parts(Path(src))
        conversions = sum(m.startswith("converting ") for m in converted)
        results.put(([(str(p.path), p.rgba) for p in parts], conversions))  # type: ignore[attr-defined]
    except Exception as e:  # noqa: BLE001 - the failure is what this test reports
        results.put(f"{type(e).__name__}: {e}")  # type: ignore[attr-defined]


def test_processes_converting_the_same_mesh_at_once_all_get_its_parts(tmp_path: Path) -> None:
    ctx = mp.get_context("fork")
    start, results = ctx.Barrier(WORKERS), ctx.Queue()
    src = panda_description_dir() / "meshes" / "visual" / "link0.dae"
    procs = [
        ctx.Process(target=_convert, args=(str(tmp_path), str(src), start, results))
        for _ in range(WORKERS)
    ]
    for p in procs:
        p.start()
    got = [results.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=30)
    assert all(isinstance(g, tuple) for g in got), got
    parts = [g[0] for g in got]
    assert all(p == parts[0] for p in parts)
    assert parts[0] and all(Path(path).is_file() for path, _ in parts[0])
    assert sum(g[1] for g in got) == 1  # one process converted; the others waited and read it
    leftovers = [f.name for f in tmp_path.rglob("*.tmp")]
    assert not leftovers
