#!/usr/bin/env bash
# The project's Python packages into the virtual environment: torch's CPU build first (so that
# the open `torch>=2.4` range never pulls a CUDA build), then the project with its test extras.
# Through uv where it installs (the same packages in ~15 s instead of ~70 s with pip, on this
# 2-core machine), else through pip. uv reads no pip configuration, so pip's own (its config
# files and PIP_* variables: the machine's indexes, find-links and constraints) is handed to it.
# pip compiles no bytecode here: scripts/write_bytecode.py writes it for what is used.
# Usage: install_python.sh VENV_BIN TORCH_REQUIREMENT
set -euo pipefail
bin=$1 torch=$2

pip_install() {
  { "$bin/python" -c "import torch" 2>/dev/null || "$bin/pip" install -q --no-compile "$torch"; } \
    && "$bin/pip" install -q --no-compile -e ".[test]"
}

# every value pip has for KEY (config files and environment), one per line
pip_config() {
  "$bin/pip" config list 2>/dev/null | sed -n "s/^[^.]*\.$1='\(.*\)'$/\1/p" | tr ' ' '\n' \
    | sed '/^$/d' | sort -u
}

uv_install() {
  "$bin/pip" install -q --no-compile uv >/dev/null 2>&1 || return 1
  local args=(--python "$bin/python" --index-strategy unsafe-best-match --quiet)
  local v
  while read -r v; do args+=(--index-url "$v"); done < <(pip_config index-url)
  while read -r v; do args+=(--extra-index-url "$v"); done < <(pip_config extra-index-url)
  while read -r v; do args+=(--find-links "$v"); done < <(pip_config find-links)
  while read -r v; do args+=(--constraint "$v"); done < <(pip_config constraint)
  "$bin/uv" pip install "${args[@]}" "$torch" && "$bin/uv" pip install "${args[@]}" -e ".[test]"
}

uv_install || { echo "uv unavailable or failed: installing with pip" >&2; pip_install; }
