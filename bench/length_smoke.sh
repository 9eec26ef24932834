#!/usr/bin/env bash
# SPDX-License-Identifier: GPL-3.0-or-later
# ctest bench_length_smoke: slidemap-bench-length simulates one short merged pair and registers it with
# slide images; the JSON line must carry the stage times and a status. Usage: length_smoke.sh BIN OUT
set -euo pipefail
bin=$1
out=$2
rm -rf "$out"
"$bin" simulate --out "$out" --lengths 9 --voxel 0.03 >"$out.simulate.jsonl"
line=$("$bin" run --pair "$out/length-9" --method slide --repeats 1)
echo "$line" | cut -c1-400
for key in '"ms"' '"axis"' '"total"' '"status"' '"peak_rss_mb"' '"seen_m"'; do
  grep -q "$key" <<<"$line" || { echo "missing $key in the JSON line" >&2; exit 1; }
done
