#!/usr/bin/env bash
# Builds the tests with AddressSanitizer and UndefinedBehaviorSanitizer (g++: float-cast-overflow,
# which -fsanitize=undefined leaves out; every report fatal) in build-asan and runs them. Leaks are
# reported too, but for TBB's known 40-byte observer list (scripts/lsan.supp).
# Usage: bash scripts/sanitize.sh [all]
#   default: geometry and io only (the readers, the command's info/convert, every hostile input),
#            about 4 min on 2 cores;
#   all:     every module and the whole suite (measure before making it the CI default).
set -euo pipefail
cd "$(dirname "$0")/.."
flags="-O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fsanitize=float-cast-overflow -fno-sanitize-recover=all -DSLIDEMAP_SANITIZED"
modules=""
build=build-asan
if [[ "${1:-}" == "all" ]]; then
  modules="simulation;axis;registration;mapping;experiments"
  build=build-asan-all
fi
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS="$flags" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" -DSLIDEMAP_MODULES="$modules" >/dev/null
# The command and the GoogleTest programs only (not the Python module: a sanitized extension needs the
# ASan runtime preloaded into python).
tests=(test_geometry test_io)
if [[ -n "$modules" ]]; then tests+=(test_simulation test_axis test_registration test_mapping test_experiments); fi
cmake --build "$build" -j2 --target slidemap "${tests[@]}"
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1"
export LSAN_OPTIONS="suppressions=$PWD/scripts/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# Each program runs its tests in one process, so a leak or a report anywhere in it fails the run.
for t in "${tests[@]}"; do
  echo "sanitize.sh: $t" >&2
  "./$build/tests/$t" --gtest_brief=1
done
echo "sanitize.sh: no sanitizer report in ${tests[*]}" >&2
