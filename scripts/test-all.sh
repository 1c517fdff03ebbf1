#!/usr/bin/env bash
# Every check and every test, Rust and Python. CI (.ci/run) calls exactly this.
# The time of each stage is printed at the end (also when a stage fails).
set -euo pipefail
cd "$(dirname "$0")/.."

stage_name=""
stage_start=$SECONDS
times=()
stage() {
  if [ -n "$stage_name" ]; then times+=("$stage_name $((SECONDS - stage_start)) s"); fi
  stage_name="$1"
  stage_start=$SECONDS
  echo "== $1"
}
report() {
  local rc=$?
  if [ -n "$stage_name" ]; then times+=("$stage_name $((SECONDS - stage_start)) s"); fi
  echo "== stage times (total ${SECONDS} s):"
  printf '   %s\n' "${times[@]}"
  exit $rc
}
trap report EXIT

stage setup;    bash scripts/setup.sh
stage fmt;      cargo fmt --all -- --check
stage clippy;   cargo clippy --workspace --all-targets --all-features -- -D warnings
stage no_std;   cargo build -p rehab-core --no-default-features
stage no-blas   # everything but the robust certificate compiles without BLAS: no BLAS crate
# in the tree, and rehab-core's build script links nothing without `robust` (a full debug
# build of this feature set would cost 5 minutes and share little with the tests)
cargo check --no-default-features --all-targets
if cargo tree --no-default-features -e normal,build --prefix none | grep -E '^(clarabel|blas|lapack)'; then
  echo "a BLAS crate is in the --no-default-features tree" >&2; exit 1
fi
stage deps      # no TLS stack in the tree (openblas-src's build dependencies brought one)
if cargo tree --workspace -e normal,build --prefix none | grep -E '^(ureq|rustls|aws-lc|openssl)'; then
  echo "a TLS crate is in the dependency tree" >&2; exit 1
fi
stage docs;     RUSTDOCFLAGS="-D warnings" cargo doc --no-deps -p rehab-core -p rehab-rtde -p rehab-sim
stage tests;    cargo test   # the default members: rehab-py has no Rust tests (pytest below)
stage blas-trap # the library hidden: the build stops naming the packages; in place: it links
trap_dir=$(mktemp -d)
# no -p: the features then unify as in the tests stage, so only rehab-core itself rebuilds
if REHAB_OPENBLAS_LIB_DIR="$trap_dir" cargo test -q --test links_openblas --no-run \
     2>"$trap_dir/err"; then
  echo "built without OpenBLAS" >&2; exit 1
fi
grep -q "libopenblas-dev" "$trap_dir/err" && grep -q "scripts/setup.sh" "$trap_dir/err" \
  || { cat "$trap_dir/err" >&2; echo "the error does not name the packages" >&2; exit 1; }
lib=$(ls /usr/lib/*/openblas-pthread/libopenblas.so /usr/lib/*/libopenblas.so 2>/dev/null | head -n 1)
ln -s "$lib" "$trap_dir/libopenblas.so"   # "installed": the same build, no cleaning
REHAB_OPENBLAS_LIB_DIR="$trap_dir" cargo test -q --test links_openblas
rm -rf "$trap_dir"
stage python
# the Python tests drive the rehab-sim binary the tests stage built (debug, dependencies
# optimised): the release build would add minutes and test nothing more
export REHAB_SIM_BIN="$PWD/target/debug/rehab-sim"
# test dependencies: MCAP readers (log checks), matplotlib (plots, examples), Dask (the
# sweep on a LocalCluster), Ray (the sweep through rehab.RayExecutor on a local Ray), mypy
# (stubtest of the .pyi), pandas (read_mcap's DataFrames), ur_rtde (an RTDE client that is
# not ours, against serve-ur), pin (Pinocchio: the whole-tree model the Robot is checked against),
# pdoc (the API reference, built with warnings as errors), nbclient, nbformat and ipykernel (the
# tutorial notebook, executed)
# (installed once, into the wheel stage's venv)
test_deps=(numpy mcap mcap-ros2-support pytest hypothesis matplotlib "dask[distributed]" ray mypy pandas ur_rtde pin pdoc nbclient nbformat ipykernel)
# `pip install .` from the source tree
python3 -m pip install -q --disable-pip-version-check .
(cd /tmp && python3 -c "import rehab; assert rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03).critical_gain > 0")
stage sdist     # builds, and the unpacked sdist compiles on its own (shared target dir)
rm -rf target/sdist && python3 -m maturin sdist -o target/sdist 2>/dev/null
tar xzf target/sdist/rehab-*.tar.gz -C target/sdist
(cd target/sdist/rehab-*/ && CARGO_TARGET_DIR="$PWD/../.." cargo check -q --offline -p rehab-py)
stage wheel     # the self-contained wheel in a fresh venv: BLAS from the wheel, every test
rm -rf target/wheels-ci target/venv-ci
bash scripts/build-wheel.sh target/wheels-ci
python3 -m venv target/venv-ci
target/venv-ci/bin/python -m pip install -q --disable-pip-version-check "${test_deps[@]}" target/wheels-ci/rehab-*manylinux*.whl
venv_py="$PWD/target/venv-ci/bin/python"
ext=$(cd /tmp && "$venv_py" -c "import rehab._rehab as m; print(m.__file__)")
ldd "$ext" | grep -E "openblas|gfortran"
if ldd "$ext" | grep -E "openblas|gfortran" | grep -v "rehab.libs"; then
  echo "the installed extension resolves BLAS outside the wheel" >&2; exit 1
fi
target/venv-ci/bin/python -m pytest -q tests/python
