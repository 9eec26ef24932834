#!/usr/bin/env bash
# Runs every hostile input of docs/reliability.md through a built `slidemap` and prints one Markdown
# table row per case: what was tried, the exit code, wall time, peak memory (max RSS) and the first
# line of the message. Needs GNU time (/usr/bin/time, Debian's `time`).
# Usage: bash scripts/measure_hostile.sh [SLIDEMAP_BINARY]   (default: build/slidemap)
set -uo pipefail
cd "$(dirname "$0")/.."
bin="$(realpath "${1:-build/slidemap}")"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
fixture="$PWD/tests/data/pcl/fastgicp_sub_binary_compressed.pcd"

row() {  # row LABEL ARGS...
  local label="$1"; shift
  /usr/bin/time -f '%e %M' -o "$work/time" timeout -s KILL 60 "$bin" "$@" >"$work/out" 2>"$work/err"
  local code=$?
  read -r secs kb < <(tail -n 1 "$work/time") || true
  local msg
  msg="$(grep -m1 -v '^Run `' "$work/err" | sed "s|$work/||g; s|$PWD/||g" | cut -c1-150 | sed 's/|/\\|/g')"
  [[ -z "$msg" ]] && msg="(none)"
  printf '| %s | %s | %.2f | %.0f | %s |\n' "$label" "$code" "${secs:-0}" "$(( ${kb:-0} / 1024 ))" "$msg"
}

echo "| input | exit | time (s) | max RSS (MB) | message |"
echo "|---|---|---|---|---|"
# Big and special files, made here.
python3 -c "open('$work/spaces.3d','w').write(' '*50000+'1 x 1\n1 2 3\n')"
row "\`.3d\` whose first line is 50 kB of spaces (\`W x H\` header)" info "$work/spaces.3d"
python3 -c "open('$work/digits.3d','w').write('7'*60000+'\n1 2 3\n')"
row "\`.3d\` whose first line is 60 kB of digits" info "$work/digits.3d"
python3 -c "open('$work/line.xyz','w').write('1 2 3\n'+'5'*(50<<20)+'\n')"
row "\`.xyz\` with one 50 MB line" info "$work/line.xyz"
for ext in pcd ply xyz las ptx 3d; do
  truncate -s 3G "$work/zeros3g.$ext"
  row "3 GB file of zeros named \`.$ext\`" info "$work/zeros3g.$ext"
done
truncate -s 200G "$work/zeros200g.pcd"
row "200 GB (sparse) file of zeros named \`.pcd\`" info "$work/zeros200g.pcd"
ln -s /dev/zero "$work/zero.pcd"; row "\`/dev/zero\` behind a symlink \`x.pcd\`" info "$work/zero.pcd"
ln -s /dev/urandom "$work/random.ply"; row "\`/dev/urandom\` behind a symlink \`x.ply\`" info "$work/random.ply"
mkfifo "$work/fifo.xyz"; row "a FIFO named \`x.xyz\` (no writer)" info "$work/fifo.xyz"
mkdir "$work/dir.las"; row "a directory named \`x.las\`" info "$work/dir.las"
row "a missing file" info "$work/missing.pcd"
cp "$fixture" "$work/scan_$(printf '\xff\xfe').pcd"
row "a scan whose name is not UTF-8, \`info --json\`" info --json "$work/scan_$(printf '\xff\xfe').pcd"
row "LAZ file" info tests/data/las/simple.laz
# Every file of the committed corpus.
for f in tests/data/bad/*; do
  case "$f" in
    *.md | *.pose) continue ;;  # a .pose is read with its 3DTK scan only (the library test covers it)
    *kitti* | *poses*) "$bin" eval --help >/dev/null 2>&1 && row "\`${f#tests/data/}\` (\`eval --est\`)" eval --est "$f" --gt "$f" ;;
    *) row "\`${f#tests/data/}\`" info "$f" ;;
  esac
done
# Numeric options.
row "\`convert --voxel nan\`" convert "$fixture" "$work/o.pcd" --voxel nan
row "\`convert --voxel 1e-12\`" convert "$fixture" "$work/o.pcd" --voxel 1e-12
if "$bin" axis --help >/dev/null 2>&1; then
  row "\`axis --spacing 1e-12\`" axis "$fixture" --spacing 1e-12
  row "\`axis --spacing nan\`" axis "$fixture" --spacing nan
  row "\`axis --voxel nan\`" axis "$fixture" --voxel nan
fi
if "$bin" register --help >/dev/null 2>&1; then
  row "\`register --set slide.images.box_spacing_m=1e-12\`" register "$fixture" "$fixture" --set slide.images.box_spacing_m=1e-12
  row "\`register --set icp.voxel_m=nan\`" register "$fixture" "$fixture" --set icp.voxel_m=nan
fi
if "$bin" map --help >/dev/null 2>&1; then
  row "\`map --map-voxel 1e-300\`" map "$fixture" --out "$work/m" --map-voxel 1e-300
  row "\`map --map-voxel nan\`" map "$fixture" --out "$work/m" --map-voxel nan
fi
