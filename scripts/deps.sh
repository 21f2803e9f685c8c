#!/usr/bin/env bash
# Installs what insitu needs to build, test and benchmark on Debian 12 (run as root).
set -eu
export DEBIAN_FRONTEND=noninteractive
PKGS="build-essential meson ninja-build pkg-config libopenmpi-dev openmpi-bin libyaml-dev
  zlib1g-dev libdeflate-dev libexpat1-dev libpng-dev libosmesa6-dev libopenexr-dev libavcodec-dev libavformat-dev
  libavutil-dev libswscale-dev libcmocka-dev libfreetype-dev fonts-dejavu-core
  libexodusii-dev gfortran g++ python3 python3-vtk9 python3-numpy ffmpeg clang libclang-rt-14-dev valgrind
  libwebsockets-dev libexpat1-dev chromium python3-websockets"
# insitu-view's page is bundled from npm packages at build time (viewer/web): node and npm,
# from Debian when this machine has no node of its own (a node installed otherwise, with its
# own npm, is kept: Debian's npm package would conflict with it).
if ! command -v node > /dev/null 2>&1 || ! command -v npm > /dev/null 2>&1; then
  PKGS="$PKGS nodejs npm"
fi
missing=""
for p in $PKGS; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  apt-get update
  apt-get install -y --no-install-recommends $missing
fi
