#!/usr/bin/env bash
# SPDX-License-Identifier: GPL-3.0-or-later
# The registration confusion benchmark (bench/confusion.py): simulates the sequences into a scratch
# folder (never into the repository), cuts the SubT survey map into virtual scans, registers every
# pair (i, i+1) and (i, i+2) and the two real pairs, and writes confusion.csv, confusion.md, pr.csv,
# pr.png into OUT.
#
#   bash bench/run_confusion.sh [--quick] [SCRATCH] [OUT] [-- more confusion.py options]
#
#   SCRATCH   default /tmp/slidemap-confusion (data; reused when a sequence's meta.json exists,
#             REGENERATE=1 simulates again)
#   OUT       default SCRATCH/out
#   SLIDEMAP  the binary (default build/slidemap of this repository);
#             METHODS (default fusion,icp)
#   --quick   seed 1 of each world, the first 8 pairs of each pair set (a smoke run)
# Full run: 9 simulated sequences + 2 survey drives, ~500 pairs x 2 methods on 2 processes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
quick=() pos=() extra=()
while (($#)); do
  case $1 in
    --quick) quick=(--quick) ;;
    --) shift; extra=("$@"); break ;;
    -*) echo "run_confusion: unknown option $1 (confusion.py options go after --)" >&2; exit 2 ;;
    *) pos+=("$1") ;;
  esac
  shift
done
scratch=${pos[0]:-/tmp/slidemap-confusion}
out=${pos[1]:-$scratch/out}
bin=${SLIDEMAP:-$here/../build/slidemap}
methods=${METHODS:-fusion,icp}
py=/usr/bin/python3
[[ -x $py ]] || py=python3
repo=$(cd "$here/.." && pwd)
case "$(realpath -m "$scratch")/" in "$repo"/*) echo "run_confusion: $scratch is inside the repository; give a scratch folder elsewhere" >&2; exit 2 ;; esac
[[ -x $bin ]] || { echo "run_confusion: $bin is not executable (set SLIDEMAP)" >&2; exit 2; }
mkdir -p "$scratch" "$out"
t0=$(date +%s)

simulate() {  # NAME ARGS...: one sequence into SCRATCH/NAME
  local name=$1; shift
  if [[ -f $scratch/$name/meta.json && -z ${REGENERATE:-} ]]; then
    echo "run_confusion: $name: reusing $scratch/$name" >&2
    return
  fi
  rm -rf "${scratch:?}/$name"
  echo "run_confusion: simulating $name: slidemap simulate $*" >&2
  "$bin" simulate "$@" --out "$scratch/$name" 2>"$scratch/$name.simulate.log" || {
    echo "run_confusion: simulate $name failed:" >&2; tail -5 "$scratch/$name.simulate.log" >&2; exit 1; }
}

seeds=(1 2 3)
survey_seeds=(1 2)
if [[ ${#quick[@]} -gt 0 ]]; then seeds=(1); survey_seeds=(1); fi
for world in tunnel hall mine; do
  for s in "${seeds[@]}"; do simulate "$world-s$s" "$world" --seed "$s"; done
done

# The SubT survey map, unzipped into the scratch folder.
zip=$(ls "$here"/../../shared/datasets/subt-urban-alpha-lower/*.zip | head -1)
mkdir -p "$scratch/subt"
pcd=$(ls "$scratch"/subt/*.pcd 2>/dev/null | head -1 || true)
if [[ -z $pcd ]]; then
  "$py" -m zipfile -e "$zip" "$scratch/subt"
  pcd=$(find "$scratch/subt" -name '*.pcd' | sort | head -1)
fi
[[ -n $pcd ]] || { echo "run_confusion: no .pcd in $zip" >&2; exit 1; }
for s in "${survey_seeds[@]}"; do
  simulate "survey-s$s" survey --survey "$pcd" --waypoints 25,3,-5,3,-5,75 --seed "$s"
done

echo "run_confusion: data ready after $(( $(date +%s) - t0 )) s; registering" >&2
"$py" "$here/confusion.py" --data "$scratch" --out "$out" --slidemap "$bin" --methods "$methods" "${quick[@]}" "${extra[@]}"
echo "run_confusion: done in $(( $(date +%s) - t0 )) s; outputs in $out" >&2
