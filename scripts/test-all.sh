#!/usr/bin/env bash
# Every check and every test, Rust and Python. CI (.ci/run) calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "== fmt";      cargo fmt --all -- --check
echo "== clippy";   cargo clippy --workspace --exclude rehab-py --all-targets --all-features -- -D warnings
cargo clippy -p rehab-py -- -D warnings
echo "== no_std";   cargo build -p rehab-core --no-default-features
echo "== docs";     RUSTDOCFLAGS="-D warnings" cargo doc --no-deps -p rehab-core -p rehab-sim
echo "== tests";    cargo test --workspace
echo "== python"
cargo build --release -p rehab-sim
# test dependencies: MCAP readers (log checks), matplotlib (plots, examples), Dask (the
# sweep on a LocalCluster), mypy (stubtest of the .pyi), pandas (read_mcap's DataFrames)
python3 -m pip install -q --disable-pip-version-check mcap mcap-ros2-support pytest \
  matplotlib "dask[distributed]" mypy pandas
python3 -m pip install -q --disable-pip-version-check .
echo "== sdist"     # builds, and the unpacked sdist compiles on its own (shared target dir)
rm -rf target/sdist && python3 -m maturin sdist -o target/sdist 2>/dev/null
tar xzf target/sdist/rehab-*.tar.gz -C target/sdist
(cd target/sdist/rehab-*/ && CARGO_TARGET_DIR="$PWD/../.." cargo check -q --offline -p rehab-py)
python3 -m pytest -q tests/python
