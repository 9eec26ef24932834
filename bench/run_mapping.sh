#!/usr/bin/env bash
# SPDX-License-Identifier: GPL-3.0-or-later
# The mapping benchmark: simulates sequences into a scratch folder (never into the repository) —
# the tunnel up and back (3 seeds, and turns with 0, 1, 2 and 5 m of translation), the hall and the
# mine (3 seeds each), drives cut from the real SubT survey map (2 seeds) — maps each with
# `slidemap map --loop-closure --allow-gaps`, evaluates it against the simulator's poses and writes
# mapping.csv and mapping.md (ATE RMSE, the worst scan's error, rejected pairs, gaps, time) into OUT.
#
#   bash bench/run_mapping.sh [--quick] [SCRATCH] [OUT] [-- more `slidemap map` options]
#
#   SCRATCH   default /tmp/slidemap-mapping (reused when a sequence's meta.json exists,
#             REGENERATE=1 simulates again)
#   OUT       default SCRATCH/out
#   SLIDEMAP  the binary (default build/slidemap of this repository); JOBS parallel maps (default 2)
#   --quick   seed 1 of each world only
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
quick=0 pos=() extra=()
while (($#)); do
  case $1 in
    --quick) quick=1 ;;
    --) shift; extra=("$@"); break ;;
    -*) echo "run_mapping: unknown option $1 (map options go after --)" >&2; exit 2 ;;
    *) pos+=("$1") ;;
  esac
  shift
done
scratch=${pos[0]:-/tmp/slidemap-mapping}
out=${pos[1]:-$scratch/out}
bin=${SLIDEMAP:-$here/../build/slidemap}
jobs=${JOBS:-2}
py=/usr/bin/python3
[[ -x $py ]] || py=python3
repo=$(cd "$here/.." && pwd)
case "$(realpath -m "$scratch")/" in "$repo"/*) echo "run_mapping: $scratch is inside the repository" >&2; exit 2 ;; esac
[[ -x $bin ]] || { echo "run_mapping: $bin is not executable (set SLIDEMAP)" >&2; exit 2; }
mkdir -p "$scratch" "$out"
t0=$(date +%s)

simulate() {  # NAME ARGS...: one sequence into SCRATCH/NAME
  local name=$1; shift
  if [[ -f $scratch/$name/meta.json && -z ${REGENERATE:-} ]]; then return; fi
  rm -rf "${scratch:?}/$name"
  echo "run_mapping: simulating $name: slidemap simulate $*" >&2
  "$bin" simulate "$@" --out "$scratch/$name" 2>"$scratch/$name.simulate.log" || {
    echo "run_mapping: simulate $name failed:" >&2; tail -5 "$scratch/$name.simulate.log" >&2; exit 1; }
}

names=()
seeds=(1 2 3); survey_seeds=(1 2); offsets=(0 1 2 5)
if ((quick)); then seeds=(1); survey_seeds=(1); offsets=(2); fi
for s in "${seeds[@]}"; do simulate "tunnel-s$s" tunnel --seed "$s"; names+=("tunnel-s$s"); done
for o in "${offsets[@]}"; do simulate "tunnel-turn${o}m" tunnel --seed 4 --turn-offset "$o"; names+=("tunnel-turn${o}m"); done
for w in hall mine; do
  for s in "${seeds[@]}"; do simulate "$w-s$s" "$w" --seed "$s"; names+=("$w-s$s"); done
done
zip=$(ls "$here"/../../shared/datasets/subt-urban-alpha-lower/*.zip 2>/dev/null | head -1 || true)
if [[ -n $zip ]]; then
  mkdir -p "$scratch/subt"
  pcd=$(find "$scratch/subt" -name '*.pcd' | sort | head -1)
  if [[ -z $pcd ]]; then "$py" -m zipfile -e "$zip" "$scratch/subt"; pcd=$(find "$scratch/subt" -name '*.pcd' | sort | head -1); fi
  for s in "${survey_seeds[@]}"; do
    simulate "survey-s$s" survey --survey "$pcd" --waypoints 25,3,-5,3,-5,75 --seed "$s"; names+=("survey-s$s")
  done
fi
echo "run_mapping: data ready after $(( $(date +%s) - t0 )) s; mapping ${#names[@]} sequences" >&2

map_one() {  # NAME: map and evaluate one sequence
  local name=$1 d=$scratch/$1 t
  t=$(date +%s%N)
  "$bin" map "$d/scans" --out "$d/map" --loop-closure --allow-gaps ${extra[@]+"${extra[@]}"} 2>"$d/map.log" || {
    echo "run_mapping: map $name failed:" >&2; tail -5 "$d/map.log" >&2; return 1; }
  echo "$(( ($(date +%s%N) - t) / 1000000 ))e-3" > "$d/map.seconds"
  "$bin" eval --est "$d/map/poses_kitti.txt" --gt "$d/poses_kitti.txt" --json > "$d/eval.json" 2>"$d/eval.log"
  echo "run_mapping: $name done" >&2
}
running=0
for n in "${names[@]}"; do
  map_one "$n" &
  running=$((running + 1))
  if ((running >= jobs)); then wait -n; running=$((running - 1)); fi
done
wait

"$py" - "$scratch" "$out" "${names[@]}" <<'EOF'
import csv, json, os, sys
scratch, out, names = sys.argv[1], sys.argv[2], sys.argv[3:]
rows = []
for n in names:
    d = os.path.join(scratch, n)
    ev = json.load(open(os.path.join(d, "eval.json")))
    rep = json.load(open(os.path.join(d, "map", "report.json")))
    per = ev.get("per_pose_ate_m", [])
    rows.append({
        "sequence": n, "scans": rep["scans"], "ate_rmse_m": ev["ate_m"]["rmse"], "max_m": max(per) if per else float("nan"),
        "rejected_pairs": rep.get("rejected_pairs", 0), "weak": rep.get("weak_scans", 0), "gaps": rep.get("gaps", 0),
        "loops": f'{rep.get("loops_accepted", 0)}/{rep.get("loop_candidates", 0)}',
        "seconds": float(open(os.path.join(d, "map.seconds")).read()),
    })
with open(os.path.join(out, "mapping.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
    w.writeheader(); w.writerows(rows)
with open(os.path.join(out, "mapping.md"), "w") as f:
    f.write("| sequence | scans | ATE RMSE (m) | worst scan (m) | pairs rejected | weak scans | gaps | loops used | time (s) |\n")
    f.write("|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        f.write(f'| {r["sequence"]} | {r["scans"]} | {r["ate_rmse_m"]:.3f} | {r["max_m"]:.3f} | {r["rejected_pairs"]} | '
                f'{r["weak"]} | {r["gaps"]} | {r["loops"]} | {r["seconds"]:.0f} |\n')
print(open(os.path.join(out, "mapping.md")).read())
EOF
echo "run_mapping: done in $(( $(date +%s) - t0 )) s; outputs in $out" >&2
