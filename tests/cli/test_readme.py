"""The README is a user's guide: every file and folder it names exists in the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_every_path_the_readme_names_exists() -> None:
    text = (ROOT / "README.md").read_text()
    named = set(re.findall(r"\]\(([^)#]+)\)", text))  # markdown links and images
    roots = ("docs/", "studio/", "recorder/", "policy/", "tests/", "scripts/", "web_assets/")
    named |= {p for p in re.findall(r"`([A-Za-z0-9_./-]+)`", text) if p.startswith(roots)}
    assert named, "the README names no file"
    # a folder the tests write (git ignores it) exists only once they have run
    made = subprocess.run(
        ["git", "check-ignore", *sorted(named)], cwd=ROOT, capture_output=True, text=True
    ).stdout.split()
    missing = sorted(p for p in named if not (ROOT / p).exists() and p not in made)
    assert not missing, f"README.md names files that are not in the repository: {missing}"
