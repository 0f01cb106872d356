#!/usr/bin/env bash
# Set up a fresh machine for mjlearn: system libraries (ffmpeg, headless GL, Chromium for the test that
# opens a study's index.html in a headless browser), PyTorch, the package.
# Torch: a CPU build unless an NVIDIA GPU is visible (then PyPI's default CUDA build). Override with
# TORCH_SPEC, e.g. TORCH_SPEC="torch==2.13.0" to take PyPI's CUDA build anyway.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}

if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
need=()
for pkg in ffmpeg libosmesa6 libegl1 libegl-mesa0 libgl1; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing ${need[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
  echo "setup: installing chromium (the headless browser that tests a study's index.html)"
  { [ ${#need[@]} -gt 0 ] || $SUDO apt-get update -qq; } \
    && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null \
    || echo "setup: no chromium package here; the study page's browser test will be skipped"
fi

if ! "$PYTHON" -c "import torch" >/dev/null 2>&1; then
  if [ -n "${TORCH_SPEC:-}" ]; then
    "$PYTHON" -m pip install -q "$TORCH_SPEC"
  elif command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi >/dev/null 2>&1; then
    "$PYTHON" -m pip install -q "torch==2.13.0"
  else
    "$PYTHON" -m pip install -q "torch==2.13.0+cpu" --extra-index-url https://download.pytorch.org/whl/cpu
  fi
fi
# the clients extra, then mbrl-lib without its pins (they would replace gymnasium 1.x; docs/clients.md)
"$PYTHON" -m pip install -q -e ".[dev,ray,gym,tensorboard,clients]" && "$PYTHON" -m pip install -q --no-deps "mbrl==0.2.0"
command -v pyenv >/dev/null 2>&1 && pyenv rehash  # make the new `mjlearn` command visible
echo "setup: done ($("$PYTHON" -c 'import torch, mujoco; print("torch", torch.__version__, "mujoco", mujoco.__version__)'))"
