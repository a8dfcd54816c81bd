#!/usr/bin/env bash
# Installs the Debian packages the tests need when they are missing: EGL (headless rendering) and FFmpeg's
# shared libraries (torchcodec decodes LeRobot video features with them).
set -euo pipefail
packages=(ffmpeg libegl1 libegl-mesa0 libgl1-mesa-dri)
have() { ldconfig -p | grep -q "$1"; }
if have libavcodec.so && have libEGL.so.1 && have libEGL_mesa.so; then
  exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
  echo "missing FFmpeg or EGL libraries; install them with: sudo apt-get install ${packages[*]}" >&2
  exit 1
fi
echo "installing ${packages[*]} (video decoding and headless rendering)"
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${packages[@]}" >/dev/null
