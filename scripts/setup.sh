#!/usr/bin/env bash
# Install the system libraries the workspace links against (Debian/Ubuntu):
# - OpenBLAS + LAPACK and libgfortran for clarabel's SDP solver (robust certificates);
# - DejaVu fonts for chart labels.
# Idempotent: installs only what is missing. Needs root (or sudo) only when something is missing.
set -euo pipefail
need=()
for pkg in libopenblas-dev liblapack-dev libgfortran-12-dev fonts-dejavu-core pkg-config; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing ${need[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq || true
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
command -v cargo >/dev/null || { echo "setup: cargo not found; install Rust from https://rustup.rs" >&2; exit 1; }
