#!/bin/sh
# Checks for the Debian packages tailbeat needs. As root it installs what is
# missing (apt-get update once, then install); otherwise it prints the exact
# apt-get command and stops with status 1.
set -u
PKGS="build-essential pkg-config libsundials-dev libgsl-dev libopencv-dev libavformat-dev libavcodec-dev libswscale-dev ffmpeg parallel clang libclang-rt-14-dev chromium"
[ -n "${TB_EXTRA_PKGS:-}" ] && PKGS="$PKGS $TB_EXTRA_PKGS"
missing=""
for p in $PKGS; do
  s=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null)
  case "$s" in *"install ok installed"*) ;; *) missing="$missing $p" ;; esac
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ]; then
  echo "deps: installing:$missing" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq && apt-get install -y -qq --no-install-recommends $missing >&2 || {
    echo "deps: apt-get failed; run: apt-get update && apt-get install -y$missing" >&2; exit 1; }
else
  echo "deps: missing Debian packages:$missing" >&2
  echo "deps: run: sudo apt-get update && sudo apt-get install -y$missing" >&2
  exit 1
fi
