#!/usr/bin/env bash
# FootContact: the one test command. Builds the FMU and the CLI, runs the Rust tests and the
# FMPy-driven Python tests. Needs a Rust toolchain and Python 3.11 (python3) with venv/pip;
# everything else is installed here. Exits non-zero on any failure.
#
#   bash tests/run_all.sh
#
# Everything is built in the release profile: the FMU binary is release, and `cargo test
# --release` then shares the compiled dependencies (and the cdylib the C-ABI tests load) with
# it and with the CLI instead of compiling the workspace a second time in debug.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

# One target directory for cargo and for the Python tests (which look for
# $CARGO_TARGET_DIR/fmu/FootContact.fmu and $CARGO_TARGET_DIR/release/footcontact).
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
case "$CARGO_TARGET_DIR" in /*) ;; *) CARGO_TARGET_DIR="$ROOT/$CARGO_TARGET_DIR" ;; esac
export CARGO_TARGET_DIR

step() { printf '\n==> %s\n' "$*"; }

PYTHON="${PYTHON:-}"
if [ -z "$PYTHON" ]; then
  if command -v python3.11 >/dev/null 2>&1; then PYTHON=python3.11; else PYTHON=python3; fi
fi

step "Python venv (.venv) and tests/python/requirements.txt"
if ! .venv/bin/python -c 'import sys; sys.exit(sys.version_info < (3, 9))' >/dev/null 2>&1; then
  rm -rf .venv
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
# The project's Python package (python/: footcontact_opensim, the footcontact-predict command),
# editable so that it reads the repository's data and FMU in place.
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e python/
# fmu_build's own test validates a packaged FMU with FMPy: give it this venv and make it required.
export FMPY_PYTHON="$ROOT/.venv/bin/python"
export FMU_BUILD_REQUIRE_FMPY=1

step "Build the FMU: cargo run --release -p fmu_build"
cargo run --release -p fmu_build

LOGS="$(mktemp -d)"
trap 'rm -rf "$LOGS"' EXIT

step "Rust tests: cargo test --workspace --release"
cargo test --workspace --release 2>&1 | tee "$LOGS/cargo-test.log"
read -r RUST_PASSED RUST_FAILED RUST_IGNORED < <(awk '/^test result:/ {
    for (i = 2; i <= NF; i++) {
      if ($i == "passed;") p += $(i - 1); if ($i == "failed;") f += $(i - 1); if ($i == "ignored;") s += $(i - 1)
    } } END { print p + 0, f + 0, s + 0 }' "$LOGS/cargo-test.log")

# --- issue 4 tests: leak check -------------------------------------------------------------
# The instantiate/step/free cycles of tests/memory_cycles.rs under valgrind memcheck: no memory
# error, 0 bytes definitely lost (.ci/run installs valgrind; the 10^5-cycle run is documented
# in that file). FOOTCONTACT_VALGRIND_CYCLES overrides the count.
step "Leak check: valgrind memcheck, tests/memory_cycles.rs"
MEMORY_TEST="$(cargo test --release --test memory_cycles --no-run 2>&1 | sed -n 's/.*Executable .*(\(.*\))$/\1/p')"
if ! command -v valgrind >/dev/null 2>&1; then
  echo "valgrind is missing (install it: apt-get install valgrind; .ci/run does)" >&2
  exit 1
fi
FOOTCONTACT_CYCLES="${FOOTCONTACT_VALGRIND_CYCLES:-1000}" valgrind --quiet --leak-check=full --show-leak-kinds=definite \
  --errors-for-leak-kinds=definite --error-exitcode=1 "$MEMORY_TEST" --exact cycles_under_valgrind \
  2>&1 | tee "$LOGS/valgrind.log"
read -r VALGRIND_PASSED VALGRIND_FAILED < <(awk '/^test result:/ { print $4 + 0, $6 + 0 }' "$LOGS/valgrind.log")
RUST_PASSED=$((RUST_PASSED + ${VALGRIND_PASSED:-0}))
RUST_FAILED=$((RUST_FAILED + ${VALGRIND_FAILED:-1}))
# --- end issue 4 tests ------------------------------------------------------------------------

step "Build the CLI: cargo build --release -p footcontact-cli"
cargo build --release -p footcontact-cli

step "Python tests: pytest tests/python"
.venv/bin/python -m pytest tests/python -q -p no:cacheprovider --junitxml="$LOGS/pytest.xml"
read -r PY_PASSED PY_FAILED PY_SKIPPED < <(.venv/bin/python - "$LOGS/pytest.xml" <<'PY'
import sys, xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
suites = [root] if root.tag == "testsuite" else list(root)
n = lambda k: sum(int(s.get(k, 0)) for s in suites)
failed = n("failures") + n("errors")
print(n("tests") - failed - n("skipped"), failed, n("skipped"))
PY
)

step "Summary"
echo "Rust (cargo test): $RUST_PASSED passed, $RUST_FAILED failed, $RUST_IGNORED ignored"
echo "Python (pytest):   $PY_PASSED passed, $PY_FAILED failed, $PY_SKIPPED skipped"
echo "all: $((RUST_PASSED + PY_PASSED)) passed, $((RUST_FAILED + PY_FAILED)) failed, $((RUST_IGNORED + PY_SKIPPED)) skipped"
