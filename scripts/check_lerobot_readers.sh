#!/usr/bin/env bash
# Outside check of both exports of a dataset of yours with LeRobot's own readers (the tests run
# the same readers on synthetic episodes: tests/recorder/test_lerobot_readers.py).
#   scripts/check_lerobot_readers.sh DATASET_DIR
# Exports DATASET_DIR (every episode) as v2.1 and v3.0, iterates every frame of each with
# lerobot 0.3.3 (v2.1) and lerobot-dataset 0.4.4 (v3.0), and compares frame 0 with the MCAP.
set -euo pipefail
cd "$(dirname "$0")/.."
DS=${1:?usage: scripts/check_lerobot_readers.sh DATASET_DIR}
ENV=.venv-readers
[ -f $ENV/.setup-stamp ] || make --no-print-directory .venv-readers/.setup-stamp system
OUT=$(mktemp -d)
for fmt in lerobot lerobot-v3; do
  .venv/bin/safenight dataset export "$DS" --format $fmt --out "$OUT/$fmt" --all >/dev/null
done
export HF_HOME=$OUT/hf  # a cache from the other `datasets` version misleads either reader
PYTHONPATH=$ENV/v21 $ENV/bin/python scripts/read_with_lerobot.py "$OUT/lerobot" v2.1 "$OUT/v21.npz"
$ENV/bin/python scripts/read_with_lerobot.py "$OUT/lerobot-v3" v3.0 "$OUT/v30.npz"
.venv/bin/python - "$DS" "$OUT" <<'PY'
import sys
from pathlib import Path
import numpy as np
from recorder import Dataset, EpisodeReader, topics
ds_dir, out = sys.argv[1], Path(sys.argv[2])
with Dataset.open(ds_dir) as ds:
    rows, _ = ds.episodes()
with EpisodeReader.open(Path(ds_dir) / rows[0].path) as r:
    state = next(r.iter_topic(topics.SLAVE_JOINT_STATES)).position
    rgb = next(r.iter_topic(topics.CAMERA_RGB)).image.astype(int)
for name in ("v21", "v30"):
    got = np.load(out / f"{name}.npz")
    diff = np.abs(got["rgb"][0].astype(int) - rgb).mean()
    print(f"{name}: frame 0 rgb vs the MCAP's first image: mean |diff| {diff:.2f}/255; "
          f"state joint4 {got['state'][0, 3]:.4f} rad, MCAP's first slave joint4 {state[3]:.4f}")
PY
rm -rf "$OUT"
