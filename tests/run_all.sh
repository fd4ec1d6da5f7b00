#!/usr/bin/env bash
# FootContact: the one test command. Builds the FMUs (FootContact.fmu and FootDynamics.fmu, Linux
# and Windows binaries) and the CLI,
# runs the Rust tests, the Rust tests of the Windows binary under Wine and the FMPy-driven
# Python tests. Needs a Rust toolchain and Python 3.11 (python3) with venv/pip, and for the
# Windows binary the Rust target x86_64-pc-windows-gnu, MinGW-w64 and Wine (.ci/run installs
# them); the Python packages are installed here. Exits non-zero on any failure.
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
# $CARGO_TARGET_DIR/fmu/FootContact.fmu, FootDynamics.fmu and $CARGO_TARGET_DIR/release/footcontact).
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
# The project's Python package (python/: footcontact_opensim, the footcontact-* commands),
# editable so that it reads the repository's data and FMU in place.
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e python/
# fmu_build's own test validates a packaged FMU with FMPy: give it this venv and make it required.
export FMPY_PYTHON="$ROOT/.venv/bin/python"
export FMU_BUILD_REQUIRE_FMPY=1

# --- Windows binary and fmi-sim: what they need, said by name when missing ---------------------
WINDOWS_TARGET=x86_64-pc-windows-gnu
WINE="${FOOTCONTACT_WINE:-wine}"
missing=()
if command -v rustup >/dev/null 2>&1 && ! rustup target list --installed | grep -qx "$WINDOWS_TARGET"; then
  missing+=("the Rust target $WINDOWS_TARGET (rustup target add $WINDOWS_TARGET)")
fi
command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || missing+=("MinGW-w64's linker x86_64-w64-mingw32-gcc (apt-get install gcc-mingw-w64-x86-64)")
command -v "$WINE" >/dev/null 2>&1 || missing+=("Wine, $WINE (apt-get install wine wine64)")
# fmi-sim: a Rust FMI host, the third the FMUs are run in (tests/python/test_fmi_sim.py).
command -v fmi-sim >/dev/null 2>&1 || missing+=("fmi-sim (apt-get install libclang-dev; cargo install --locked fmi-sim --version 0.7.0)")
export FOOTCONTACT_REQUIRE_FMI_SIM=1
if [ ${#missing[@]} -gt 0 ]; then
  printf 'missing for the Windows binary of the FMU and its tests, or fmi-sim (.ci/run installs them):\n' >&2
  printf '  - %s\n' "${missing[@]}" >&2
  exit 1
fi
# --- end Windows binary ------------------------------------------------------------------------

# Lints are part of the tests: clippy on every crate and target, warnings included.
if ! cargo clippy --version >/dev/null 2>&1; then
  echo "cargo clippy is missing (rustup component add clippy; .ci/run does)" >&2
  exit 1
fi
step "Lints: cargo clippy --release --workspace --all-targets -- -D warnings"
cargo clippy --release --workspace --all-targets -- -D warnings

step "Build the FMU: cargo run --release -p fmu_build"
cargo run --release -p fmu_build

LOGS="$(mktemp -d)"
trap 'rm -rf "$LOGS"' EXIT

# --- Windows binary: the test host built for Windows, a Wine prefix ---------------------------
# The Rust tests that go through the C ABI, cross-compiled: the same host (fmi2_host, with
# LoadLibrary) and the same assertions, on binaries/win64/FootContact.dll (and FootDynamics.dll, the
# same binary, where a test instantiates FootDynamics). platform_parity is
# run by its Linux half (in the Rust tests below), which compares the two binaries.
WINDOWS_TESTS=(c_abi call_sequences bad_inputs c_abi_depth threads resource_location platform_parity)
WINDOWS_TEST_ARGS=(--release --target "$WINDOWS_TARGET")
for t in "${WINDOWS_TESTS[@]}"; do WINDOWS_TEST_ARGS+=(--test "$t"); done
step "Windows test host: cargo test ${WINDOWS_TEST_ARGS[*]} --no-run"
cargo test "${WINDOWS_TEST_ARGS[@]}" --no-run 2>&1 | tee "$LOGS/windows-build.log"
FOOTCONTACT_WINDOWS_PARITY_TEST="$(sed -n 's/.*Executable tests\/platform_parity.rs (\(.*\))$/\1/p' "$LOGS/windows-build.log" | head -n 1)"
case "$FOOTCONTACT_WINDOWS_PARITY_TEST" in /*) ;; *) FOOTCONTACT_WINDOWS_PARITY_TEST="$ROOT/$FOOTCONTACT_WINDOWS_PARITY_TEST" ;; esac
export FOOTCONTACT_WINDOWS_PARITY_TEST FOOTCONTACT_WINE="$WINE" FOOTCONTACT_REQUIRE_WINE=1
# The Wine prefix lives in the target directory; made once (wineboot, ~15 s).
export WINEPREFIX="${WINEPREFIX:-$CARGO_TARGET_DIR/wine/prefix}" WINEDEBUG="${WINEDEBUG:--all}"
if [ ! -f "$WINEPREFIX/system.reg" ]; then
  step "Wine prefix: wineboot -i in $WINEPREFIX"
  mkdir -p "$WINEPREFIX"
  "$WINE" wineboot -i
fi
# Wine 8 (Debian bookworm) lacks bcryptprimitives.dll, which Windows 10+ has and Rust's standard
# library imports (ProcessPrng); a later Wine puts its own in system32. tests/wine/ has a stand-in.
SYSTEM32="$WINEPREFIX/drive_c/windows/system32"
if [ ! -f "$SYSTEM32/bcryptprimitives.dll" ]; then
  step "Wine: bcryptprimitives.dll stand-in (tests/wine/bcryptprimitives.c) into $SYSTEM32"
  x86_64-w64-mingw32-gcc -shared -O2 -s -o "$SYSTEM32/bcryptprimitives.dll" tests/wine/bcryptprimitives.c -ladvapi32
fi
# --- end Windows binary ------------------------------------------------------------------------

step "Rust tests: cargo test --workspace --release"
cargo test --workspace --release 2>&1 | tee "$LOGS/cargo-test.log"
read -r RUST_PASSED RUST_FAILED RUST_IGNORED < <(awk '/^test result:/ {
    for (i = 2; i <= NF; i++) {
      if ($i == "passed;") p += $(i - 1); if ($i == "failed;") f += $(i - 1); if ($i == "ignored;") s += $(i - 1)
    } } END { print p + 0, f + 0, s + 0 }' "$LOGS/cargo-test.log")

# --- Leak check ----------------------------------------------------------------------------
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

# --- Windows binary: its tests under Wine ------------------------------------------------------
step "Windows binary under Wine: cargo test ${WINDOWS_TEST_ARGS[*]} (runner: $WINE)"
CARGO_TARGET_X86_64_PC_WINDOWS_GNU_RUNNER="$WINE" cargo test "${WINDOWS_TEST_ARGS[@]}" 2>&1 | tee "$LOGS/wine-test.log"
read -r WINE_PASSED WINE_FAILED WINE_IGNORED < <(awk '/^test result:/ {
    for (i = 2; i <= NF; i++) {
      if ($i == "passed;") p += $(i - 1); if ($i == "failed;") f += $(i - 1); if ($i == "ignored;") s += $(i - 1)
    } } END { print p + 0, f + 0, s + 0 }' "$LOGS/wine-test.log")
# --- end Windows binary ------------------------------------------------------------------------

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
echo "Rust on the Windows binary (Wine): $WINE_PASSED passed, $WINE_FAILED failed, $WINE_IGNORED ignored"
echo "Python (pytest):   $PY_PASSED passed, $PY_FAILED failed, $PY_SKIPPED skipped"
echo "all: $((RUST_PASSED + WINE_PASSED + PY_PASSED)) passed, $((RUST_FAILED + WINE_FAILED + PY_FAILED)) failed, $((RUST_IGNORED + WINE_IGNORED + PY_SKIPPED)) skipped"
