#!/usr/bin/env bash
# Outside check of both exports with LeRobot's own readers (not run by `make test`: the readers
# need torch + torchvision + torchcodec + ffmpeg, and no CPU torchvision matches the CPU torch
# wheel this machine installs offline; their environment is ~6 GB of CUDA wheels).
#   scripts/check_lerobot_readers.sh DATASET_DIR
# Exports DATASET_DIR (every episode) as v2.1 and v3.0, iterates every frame of each with
# lerobot 0.3.3 (v2.1) and lerobot-dataset 0.4.4 (v3.0), and compares frame 0 with the MCAP.
set -euo pipefail
cd "$(dirname "$0")/.."
DS=${1:?usage: scripts/check_lerobot_readers.sh DATASET_DIR}
ENV=.venv-readers
if [ ! -x $ENV/bin/python ]; then
  python3.11 -m venv $ENV
  $ENV/bin/pip install -q "lerobot-dataset==0.4.4" "torch==2.14.1" "torchvision==0.29.1" \
    "torchcodec==1.0.0" jsonlines
  $ENV/bin/pip install -q --no-deps --target $ENV/v21 "lerobot==0.3.3" "datasets==3.6.0" \
    "fsspec==2025.3.0"   # the v2.1 reader, with the datasets it was written for
  command -v ffmpeg >/dev/null || apt-get install -y -q --no-install-recommends ffmpeg
fi
OUT=$(mktemp -d)
for fmt in lerobot lerobot-v3; do
  .venv/bin/safenight dataset export "$DS" --format $fmt --out "$OUT/$fmt" --all >/dev/null
done
rm -rf ~/.cache/huggingface/datasets  # a cache from the other datasets version misleads either
PYTHONPATH=$ENV/v21 $ENV/bin/python scripts/read_with_lerobot.py "$OUT/lerobot" v2.1 "$OUT/v21.npy"
$ENV/bin/python scripts/read_with_lerobot.py "$OUT/lerobot-v3" v3.0 "$OUT/v30.npy"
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
    img = np.load(out / f"{name}.npy").astype(int)
    print(f"{name}: frame 0 rgb vs the MCAP's first image: mean |diff| {np.abs(img - rgb).mean():.2f}"
          f"/255; MCAP first slave joint4 {state[3]:.4f} rad")
PY
