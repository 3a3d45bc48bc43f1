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

# System libraries, best effort: only as root with apt, only when missing, and never with
# RESAMPLE_NO_APT=1. FFmpeg lets torchcodec load (otherwise every dataset read prints long
# tracebacks before falling back to PyAV); EGL/Mesa renders MuJoCo offscreen (MUJOCO_GL=egl, for
# pixel observations and ALOHA's cameras).
apt_install() {  # $1: what for; the rest: Debian packages
  local why=$1
  shift
  if [ -n "${RESAMPLE_NO_APT:-}" ] || [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    echo "setup: not installing $* ($why); install them yourself if you need that" >&2
    return 0
  fi
  echo "setup: installing Debian packages for $why: $* (RESAMPLE_NO_APT=1 skips this)"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null) \
    || echo "setup: could not install $*; $why will not work" >&2
}
if ! ldconfig -p 2>/dev/null | grep -q 'libavutil\.so'; then
  apt_install "torchcodec video decoding" \
    libavutil57 libavcodec59 libavformat59 libavdevice59 libavfilter8 libswscale6 libswresample4
fi
if ! ldconfig -p 2>/dev/null | grep -q 'libEGL\.so\.1'; then
  apt_install "offscreen MuJoCo rendering" libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgbm1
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
