#!/usr/bin/env bash
# SPDX-License-Identifier: GPL-3.0-or-later
# Registration time against tunnel length, and the time per stage of one ~150k-point pair
# (docs/benchmarks.md "Tunnel length" and "Time per stage"). Usage, from the repository root, after a
# build with -DSLIDEMAP_BUILD_BENCH=ON:  bash bench/run_length.sh [BUILD_DIR] [OUT_DIR]
# LENGTHS, REPEATS, THREADS override the defaults; SKIP_LENGTH=1 / SKIP_WIDE=1 leave out those parts. Writes OUT_DIR/{length,stages}.jsonl, length.md,
# bench_length.png. About 15 minutes on 2 idle cores.
set -euo pipefail
build=${1:-build-bench}
out=${2:-$build/bench-out/length}
lengths=${LENGTHS:-10,20,40,80}
repeats=${REPEATS:-3}
threads=${THREADS:-1 2}
mkdir -p "$out"
cmake --build "$build" -j2 --target slidemap slidemap-bench-length >/dev/null
bin="$build/slidemap-bench-length"
log_load() { echo "{\"load\": \"$(cut -d' ' -f1-3 /proc/loadavg)\", \"utc\": \"$(date -u +%FT%TZ)\", \"what\": \"$1\"}"; }
# What was measured: the commit, and any uncommitted change in the code the bench links.
dirty=$(git status --short geometry axis registration simulation bench 2>/dev/null | tr '\n' ' ' | sed 's/"/ /g')
echo "{\"commit\": \"$(git rev-parse --short HEAD 2>/dev/null)\", \"uncommitted\": \"$dirty\"}" >"$out/provenance.json"

# 1. Tunnel length: merged scans, simulated once (data reused when already there).
if [[ -z "${SKIP_LENGTH:-}" ]]; then
if [[ ! -f "$out/data/length-${lengths##*,}/info.json" ]]; then
  "$bin" simulate --out "$out/data" --lengths "$lengths" --voxel 0.02 >"$out/simulate.jsonl"
fi
: >"$out/length.jsonl"
for t in $threads; do
  for m in slide fusion; do
    for L in ${lengths//,/ }; do
      log_load "length $L $m $t" >>"$out/length.jsonl"
      "$bin" run --pair "$out/data/length-$L" --method "$m" --threads "$t" --repeats "$repeats" | tee -a "$out/length.jsonl" | cut -c1-160
    done
  done
done
fi  # SKIP_LENGTH

# 1b. Single scans of a wider tunnel (4 x 4 m): a longer maximum range does lengthen what one scan sees
# there, at a constant number of points. 1 and 2 threads alternate in one process.
if [[ -z "${SKIP_WIDE:-}" ]]; then
if [[ ! -f "$out/data/wide/range-80/info.json" ]]; then
  "$bin" simulate --out "$out/data/wide" --ranges 10,20,40,80 --world-length 200 --width 4 --height 4 >"$out/simulate-wide.jsonl"
fi
: >"$out/wide.jsonl"
for m in slide fusion; do
  for r in 10 20 40 80; do
    log_load "wide $r $m" >>"$out/wide.jsonl"
    "$bin" run --pair "$out/data/wide/range-$r" --method "$m" --threads "${threads// /,}" --repeats "$repeats" \
      | tee -a "$out/wide.jsonl" | cut -c1-160
  done
done
fi  # SKIP_WIDE

# 2. Stage times: pair 002-003 of the simulated 8-scan up-and-back tunnel, raw points (~150k per scan),
# a plain pair on the way up. (A 2-scan run is up and back too: its second stop has turned round, faces
# the tunnel's start wall and has no axis.)
if [[ ! -f "$out/data/stage-pair/poses_kitti.txt" ]]; then
  "$build/slidemap" simulate tunnel --raw --scans 8 --seed 1 --out "$out/data/stage-pair" >/dev/null 2>&1
fi
: >"$out/stages.jsonl"
for m in slide fusion; do
  # 1 and 2 threads alternate run by run inside one process (a load change hits both alike).
  log_load "stages $m" >>"$out/stages.jsonl"
  "$bin" run --pair "$out/data/stage-pair" --index 2 --method "$m" --threads "${threads// /,}" --repeats "${STAGE_REPEATS:-7}" \
    | tee -a "$out/stages.jsonl" | cut -c1-160
done
log_load "end" >>"$out/stages.jsonl"
/usr/bin/python3 bench/length_report.py "$out"
