#!/usr/bin/env bash
# SPDX-License-Identifier: GPL-3.0-or-later
# Regenerates every figure of docs/benchmarks.md (sections "Peer comparison", "Micro-benchmarks",
# "Scaling", "Tunnel length", "Time per stage"). Usage: bash bench/run_all.sh [BUILD_DIR] [OUT_DIR]   (from the repository root)
# Needs: bash scripts/install-deps.sh --bench. Takes about half an hour on 2 cores.
set -euo pipefail
build=${1:-build-bench}
out=${2:-$build/bench-out}
pairs=${PAIRS:-3}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DSLIDEMAP_BUILD_BENCH=ON >/dev/null
cmake --build "$build" -j2 --target slidemap slidemap-bench slidemap-microbench slidemap-bench-length
mkdir -p "$out/micro"

# 1. Peer comparison: simulated worlds and the shared real pair, every method on the same voxel grid.
# The tunnel's scans are small (~3k points at 0.1 m), so it runs on a 0.05 m grid.
sac=${SAC_ITERATIONS:-10000}
"$build/slidemap-bench" compare --dataset tunnel --pairs "${TUNNEL_PAIRS:-5}" --voxel 0.05 --sac-iterations "$sac" \
  --out "$out/compare-tunnel"
datasets=(--dataset hall --dataset mine)
if [[ -d ../shared/datasets/fastgicp-pair ]]; then datasets+=(--dataset ../shared/datasets/fastgicp-pair); fi
"$build/slidemap-bench" compare "${datasets[@]}" --pairs "$pairs" --voxel 0.1 --sac-iterations "$sac" --out "$out/compare"

# 2. Micro-benchmarks on the first tunnel pair (without the scaling runs).
export SLIDEMAP_BENCH_WORLD="$out/compare-tunnel/data/world-tunnel" SLIDEMAP_BENCH_OUT="$out/micro"
"$build/slidemap-microbench" --benchmark_filter='^BM_[^S]|^BM_Slide' --benchmark_min_time=0.3 \
  --benchmark_out="$out/micro/micro.json" --benchmark_out_format=json | tee "$out/micro/micro.txt"
# Open3D's point-to-point ICP on the same 0.05 m voxel clouds, 1 and 11 iterations.
for it in 1 11; do
  /usr/bin/python3 bench/open3d_peers.py icp-time "$out/micro/micro_base.pcd" "$out/micro/micro_new.pcd" \
    --iterations "$it" --distance 1.0 --repeats 10
done | tee "$out/micro/open3d_icp.jsonl"

# 3. Scaling: one process per size, so the peak RSS counter belongs to that size alone.
: >"$out/micro/scaling.txt"
for m in Slide Fusion; do
  for n in 10000 50000 150000 500000 1000000; do
    "$build/slidemap-microbench" --benchmark_filter="BM_Scaling$m/points:$n/" | grep BM_ | tee -a "$out/micro/scaling.txt"
  done
done
/usr/bin/python3 bench/micro_report.py "$out/micro"

# 4. Tunnel length: merged scans seeing 10-80 m of one simulated tunnel, slide and fusion, 1 and 2
# threads, one process per size, method and thread count (peak RSS per size); single scans of a 4 m
# wide tunnel at 10-80 m range (constant points); then the stage times
# of one ~150k-point pair (pair 002-003 of the simulated tunnel, raw points), 1 and 2 threads.
bash bench/run_length.sh "$build" "$out/length"
