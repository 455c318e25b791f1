#!/usr/bin/env bash
# LeRobot's own dataset readers, in an environment of their own (the tests read the exports
# with them): lerobot-dataset 0.4.4 (v3.0) with torch + torchvision + torchcodec, and lerobot
# 0.3.3 (v2.1) with the `datasets` it was written for, in a folder put on PYTHONPATH only for
# it. They cannot share the project's environment: no PyPI torchvision imports beside the CPU
# torch build it installs, so this one takes PyPI's CUDA build (~6 GB on disk, unused on a CPU).
# uv installs it in ~30 s; pip, the fallback, in ~2.5 min. torchcodec decodes through the
# system's ffmpeg (scripts/setup_system.sh).
# Usage: install_readers.sh PROJECT_VENV_BIN READERS_VENV
set -euo pipefail
bin=$1 env=$2
readers=("lerobot-dataset==0.4.4" "torch==2.14.1" "torchvision==0.29.1" "torchcodec==1.0.0")
v21=("lerobot==0.3.3" "datasets==3.6.0" "fsspec==2025.3.0")

rm -rf "$env"
"$bin/python" -m venv "$env"
if [ -x "$bin/uv" ]; then
  args=(--index-strategy unsafe-best-match --quiet)
  while read -r v; do args+=(--extra-index-url "$v"); done < <(
    "$bin/pip" config list 2>/dev/null | sed -n "s/^[^.]*\.extra-index-url='\(.*\)'$/\1/p" \
      | tr ' ' '\n' | sed '/^$/d' | sort -u)
  "$bin/uv" pip install --python "$env/bin/python" "${args[@]}" "${readers[@]}"
  "$bin/uv" pip install --python "$env/bin/python" --target "$env/v21" --no-deps "${args[@]}" \
    "${v21[@]}"
else
  "$env/bin/pip" install -q --no-compile "${readers[@]}"
  "$env/bin/pip" install -q --no-compile --no-deps --target "$env/v21" "${v21[@]}"
fi
