#!/usr/bin/env bash
# Build a self-contained wheel of the Python package into DIR:
#   bash scripts/build-wheel.sh DIR
# maturin builds the extension (release); auditwheel then copies the shared libraries it links
# outside the manylinux policy (libopenblas, libgfortran, libquadmath) into the wheel's
# `rehab.libs/` folder, points the extension's RPATH at them, and tags the wheel with the
# manylinux tag its symbol versions allow. `pip install DIR/rehab-*.whl` then needs no system
# BLAS. The wheel's contents are listed at the end.
set -euo pipefail
out="${1:?usage: scripts/build-wheel.sh DIR}"
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# auditwheel, and the patchelf it drives (both from PyPI)
python3 -m pip install -q --disable-pip-version-check "auditwheel>=6" patchelf
raw=target/wheel-raw
rm -rf "$raw" && mkdir -p "$raw" "$out"
python3 -m maturin build --release --auditwheel skip --out "$raw"
wheel=$(ls "$raw"/rehab-*.whl)
python3 -m auditwheel repair --wheel-dir "$out" "$wheel"
repaired=$(ls -t "$out"/rehab-*manylinux*.whl | head -n 1)
echo "wheel: $repaired"
python3 -m auditwheel show "$repaired"
python3 - "$repaired" <<'EOF'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
libs = [n for n in names if n.startswith("rehab.libs/")]
print("bundled libraries:", *libs, sep="\n  ")
if not any("openblas" in n for n in libs):
    sys.exit("the wheel does not bundle libopenblas")
EOF
