#!/usr/bin/env bash
# Creates .venv (Python >= 3.12) and installs lerobot-resample with its test extras.
# Safe to run any number of times: it reinstalls only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."

find_python() {
  local candidate
  for candidate in "${PYTHON:-}" python3.12 python3.13 python3 \
      "$HOME"/.pyenv/versions/3.12*/bin/python3.12 "$HOME"/.pyenv/versions/3.13*/bin/python3.13; do
    [ -n "$candidate" ] || continue
    if "$candidate" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
      echo "$candidate"
      return 0
    fi
  done
  echo "setup: no Python >= 3.12 found; set PYTHON=/path/to/python3.12" >&2
  return 1
}

# FFmpeg libraries let torchcodec load (otherwise every dataset read prints long tracebacks
# before falling back to PyAV). Best effort: only as root with apt, and only when missing.
if ! ldconfig -p 2>/dev/null | grep -q 'libavutil\.so'; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing FFmpeg libraries for torchcodec"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
      libavutil57 libavcodec59 libavformat59 libavdevice59 libavfilter8 libswscale6 libswresample4 \
      >/dev/null) || echo "setup: FFmpeg libraries not installed; datasets fall back to PyAV" >&2
  fi
fi

# EGL for offscreen MuJoCo rendering (ALOHA's cameras; MUJOCO_GL=egl). Best effort, as above.
if ! ldconfig -p 2>/dev/null | grep -q 'libEGL\.so\.1'; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing EGL/Mesa libraries for offscreen rendering"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
      libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgbm1 >/dev/null) \
      || echo "setup: EGL libraries not installed; rendering envs (ALOHA) will fail" >&2
  fi
fi

if [ ! -x .venv/bin/python ]; then
  py=$(find_python)
  echo "setup: creating .venv with $("$py" --version)"
  "$py" -m venv .venv
fi

stamp=.venv/.lerobot-resample-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! .venv/bin/python -c 'import lerobot_resample' 2>/dev/null; then
  echo "setup: installing lerobot-resample and its dependencies into .venv (a few minutes the first time)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[test]"
  echo "$want" > "$stamp"
fi
echo "setup: ready ($(.venv/bin/python --version), lerobot $(.venv/bin/python -c 'import importlib.metadata as m; print(m.version("lerobot"))'))"
