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
python3 -m pip install -q --disable-pip-version-check mcap mcap-ros2-support pytest
if [ -f crates/rehab-py/pyproject.toml ]; then
  python3 -m pip install -q --disable-pip-version-check ./crates/rehab-py
fi
python3 -m pytest -q tests/python
