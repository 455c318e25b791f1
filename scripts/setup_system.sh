#!/usr/bin/env bash
# System packages the tests need. Idempotent: does nothing when they are already present.
# Mesa's EGL (software rendering for MuJoCo, MUJOCO_GL=egl) is needed on a bare machine, and
# Chromium for the studio's real-browser tests (Playwright from pip drives /usr/bin/chromium;
# `playwright install` is never used); ffmpeg's libraries for torchcodec, the video decoder of
# LeRobot's readers (scripts/install_readers.sh). The package index is refreshed once, only
# when needed.
set -euo pipefail
need=()
ldconfig -p 2>/dev/null | grep -q "libEGL.so.1" || need+=(libegl1 libgl1 libgles2)
ldconfig -p 2>/dev/null | grep -q "libEGL_mesa" || need+=(libegl-mesa0 libgl1-mesa-dri)
[ -x /usr/bin/chromium ] || need+=(chromium)
ldconfig -p 2>/dev/null | grep -q "libavcodec.so" || need+=(ffmpeg)
if [ ${#need[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "installing system packages: ${need[*]}"
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
  else
    echo "missing system packages (install them, e.g. apt-get install ${need[*]})" >&2
    exit 1
  fi
fi
