"""`safenight train` as a child process of the studio: start, follow its JSON lines, cancel.

On a Ray cluster the child is `safenight train --ray ADDRESS`, which runs the trainer as a task
on a node and prints the same lines, so it is followed and cancelled in the same way.

The episodes picked in the Train tab are hard-linked (copied across file systems) into
`RUN_DIR/data/`, each with a label sidecar that keeps its trim and marks it unlabelled, so the
trainer's rule ("success, or all when none is labelled") trains on exactly the picked ones.
Cancel sends SIGTERM (the trainer checkpoints and prints `stopped`; under torchrun the agent
passes it to every rank, which agree on the step to stop at); server exit does the same and
kills a child that does not stop within `STOP_TIMEOUT_S`.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recorder import sidecar
from recorder.catalog import EpisodeRow

log = logging.getLogger(__name__)
STOP_TIMEOUT_S = 20.0
TORCHRUN_GRACE_S = 30.0  # torchrun's wait for its ranks after passing them a SIGTERM


def select_episodes(rows: Sequence[EpisodeRow], source: Path, out: Path) -> int:
    """Link the rows' files into `out` with their trims; returns how many."""
    out.mkdir(parents=True, exist_ok=False)
    for row in rows:
        src, dst = source / row.path, out / row.path
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)
        labels = sidecar.Labels(trim_start_s=row.trim_start_s, trim_end_s=row.trim_end_s)
        sidecar.write(dst, labels.touched(note=f"picked from {row.episode_id}"))
    return len(rows)


@dataclass
class TrainingProgress:
    step: int = 0
    steps: int = 0
    eta_s: float | None = None
    losses: list[tuple[int, float]] = field(default_factory=list)
    state: str = "starting"  # starting, running, done, stopped, failed
    message: str = ""


class TrainingRun:
    """One `safenight train` child; `progress` is updated by its reader thread."""

    def __init__(
        self,
        data_dir: Path,
        run_dir: Path,
        *,
        variant: str,
        preset: str,
        steps: int,
        processes: int = 1,
        ray: str | None = None,
    ):
        self.run_dir = run_dir
        self.processes = processes
        self.progress = TrainingProgress(steps=steps)
        self._lock = threading.Lock()
        # several processes: torchrun's DDP on this machine (policy/train.py), its rank 0 prints
        launcher: tuple[str, ...] = (sys.executable, "-m", "studio.cli")
        if processes > 1:
            launcher = (
                *(sys.executable, "-m", "torch.distributed.run", "--standalone"),
                *("--nproc_per_node", str(processes), "-m", "studio.cli"),
            )
        cmd = [
            *launcher,
            *("train", str(data_dir)),
            *("--variant", variant, "--preset", preset, "--steps", str(steps)),
            *("--out", str(run_dir)),
            # on a cluster the task asks for a GPU where one is (studio/cluster/training.py)
            *(("--device", "auto", "--ray", ray) if ray is not None else ("--device", "cpu")),
        ]
        log.info("training: %s", " ".join(cmd))
        self.proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,  # Ctrl-C in the studio's terminal reaches us, not the child
        )
        self._tail: list[str] = []
        self._reader = threading.Thread(target=self._read, name="train-reader", daemon=True)
        self._reader.start()

    def snapshot(self) -> TrainingProgress:
        with self._lock:
            p = self.progress
            return TrainingProgress(p.step, p.steps, p.eta_s, list(p.losses), p.state, p.message)

    @property
    def finished(self) -> bool:
        return self.snapshot().state in ("done", "stopped", "failed")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            event = _parse(line)
            if event is None:
                self._tail = (self._tail + [line.rstrip()])[-5:]
                continue
            with self._lock:
                p = self.progress
                kind = event.get("event")
                if kind == "start":
                    p.state, p.steps = "running", int(event.get("steps", p.steps))
                elif kind == "step":
                    p.step = int(event["step"])
                    p.eta_s = event.get("eta_s")
                    if "loss" in event:
                        p.losses.append((p.step, float(event["loss"])))
                elif kind in ("done", "stopped"):
                    p.state, p.step = kind, int(event.get("step", p.step))
        code = self.proc.wait()
        with self._lock:
            if self.progress.state not in ("done", "stopped"):
                self.progress.state = "failed"
                self.progress.message = f"exit code {code}: " + " / ".join(self._tail)[-400:]

    def cancel(self) -> None:
        """SIGTERM: the trainer finishes its step, checkpoints and exits."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)

    def stop(self, timeout_s: float | None = None) -> None:
        """Cancel and wait; kill the child (and under torchrun its ranks, which run in sessions
        of their own) if it has not stopped in `timeout_s` (default: `STOP_TIMEOUT_S`, plus
        the 30 s torchrun gives its ranks before it kills them itself)."""
        if timeout_s is None:
            timeout_s = STOP_TIMEOUT_S + (TORCHRUN_GRACE_S if self.processes > 1 else 0.0)
        self.cancel()
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            log.warning("training child %s did not stop; killing it", self.proc.pid)
            ranks = _descendants(self.proc.pid)  # alive now: their ids are not reused yet
            self.proc.kill()
            for pid in ranks:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            self.proc.wait()
        self._reader.join(timeout=5)


def _descendants(pid: int) -> list[int]:
    """The processes below `pid` (Linux /proc), children first."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rpartition(")")[2].split()[1])
    found, frontier = [], [pid]
    while frontier:
        kids = [p for p, parent in parents.items() if parent in frontier]
        found += kids
        frontier = kids
    return found


def _parse(line: str) -> dict[str, Any] | None:
    line = line.strip()
    if not line.startswith("{"):
        return None
    try:
        event = json.loads(line)
    except ValueError:
        return None
    return event if isinstance(event, dict) else None


def finished_runs(runs: Path) -> list[Path]:
    """Run folders with at least one checkpoint, newest first."""
    found = [p for p in runs.iterdir() if p.is_dir() and any((p / "checkpoints").glob("*.pt"))]
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)
