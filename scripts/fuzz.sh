#!/usr/bin/env bash
# Builds the libFuzzer targets of every file reader (clang, ASan + UBSan) in build-fuzz and runs each
# for SECONDS (default 45; seven readers, so about 5 minutes), seeded with the fixtures of tests/data
# that reader reads. Fails on any crash, leak, sanitizer report, timeout or out-of-memory; the input
# that caused it is kept in build-fuzz/.
# Usage: bash scripts/fuzz.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-45}"
targets=(pcd ply xyz 3dtk poses las ptx)
declare -A patterns=(
  [pcd]="*.pcd" [ply]="*.ply" [xyz]="*.xyz *.csv *.pts" [3dtk]="*.3d *.pose"
  [poses]="*kitti*.txt *tum*.txt *poses*.txt *.pose" [las]="*.las" [ptx]="*.ptx"
)
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSLIDEMAP_BUILD_FUZZ=ON >/dev/null
cmake --build build-fuzz -j2 --target "${targets[@]/#/fuzz_}"
for t in "${targets[@]}"; do
  seeds="build-fuzz/seeds-$t"
  corpus="build-fuzz/corpus-$t"  # grows across runs; the seeds are re-copied each time
  mkdir -p "$seeds" "$corpus"
  for p in ${patterns[$t]}; do
    find tests/data -name "$p" -size -64k -exec cp {} "$seeds/" \;
  done
  echo "fuzz.sh: fuzzing the $t reader for ${seconds}s" >&2
  if ! ./build-fuzz/fuzz/fuzz_$t -max_total_time="$seconds" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
      -malloc_limit_mb=1024 -dict="fuzz/$t.dict" -artifact_prefix="build-fuzz/crash-$t-" -print_final_stats=1 \
      "$corpus" "$seeds" 2>"build-fuzz/fuzz-$t.log"; then
    tail -n 60 "build-fuzz/fuzz-$t.log" >&2
    echo "fuzz.sh: the $t reader failed; reproduce with ./build-fuzz/fuzz/fuzz_$t build-fuzz/crash-$t-*" >&2
    exit 1
  fi
  grep -E '^stat::number_of_executed_units' "build-fuzz/fuzz-$t.log" | sed "s/^/fuzz.sh: $t /" >&2 || true
done
echo "fuzz.sh: no crash in ${seconds}s per reader (${#targets[@]} readers)" >&2
