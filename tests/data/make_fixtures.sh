#!/usr/bin/env bash
# Regenerates the committed fixtures of tests/data from ../shared/datasets with PCL's own tools
# (pcl-tools) and Open3D (python3-open3d), and records what an independent oracle (numpy parsing the
# ascii files, cross-checked against Open3D's readers) says about each file in expected.json.
# The tests compare slidemap's readers with expected.json, never with slidemap's own output.
# Needs: pcl-tools, python3-open3d, python3-numpy, and /work/shared/datasets (not needed by the tests).
set -euo pipefail
cd "$(dirname "$0")"
SHARED="${SLIDEMAP_SHARED_DIR:-../../../shared}/datasets"
PY=/usr/bin/python3   # Debian's python, where python3-open3d lives (a pyenv python may shadow it)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p pcl open3d text 3dtk handmade

# --- PCL-written PCD: subsampled room scan (x y z), ascii / binary / binary_compressed ----------
pcl_voxel_grid "$SHARED/pcl-room-scans/room_scan1.pcd" "$tmp/room.pcd" -leaf 0.3,0.3,0.3 >/dev/null
pcl_convert_pcd_ascii_binary "$tmp/room.pcd" pcl/room_sub_ascii.pcd 0 9 >/dev/null
pcl_convert_pcd_ascii_binary pcl/room_sub_ascii.pcd pcl/room_sub_binary.pcd 1 >/dev/null
pcl_convert_pcd_ascii_binary pcl/room_sub_ascii.pcd pcl/room_sub_binary_compressed.pcd 2 >/dev/null
# NaN points plus an extra U4 field (rgba), written by PCL's own NaN tool, then compressed by PCL.
pcl_pcd_introduce_nan pcl/room_sub_binary.pcd "$tmp/nan.pcd" 10 >/dev/null 2>&1
pcl_convert_pcd_ascii_binary "$tmp/nan.pcd" pcl/room_sub_nan_rgba_ascii.pcd 0 9 >/dev/null
pcl_convert_pcd_ascii_binary pcl/room_sub_nan_rgba_ascii.pcd pcl/room_sub_nan_rgba_binary_compressed.pcd 2 >/dev/null
# PLY written by PCL (ascii and binary; PCL adds a `camera` element after the vertices).
pcl_pcd2ply -format 0 pcl/room_sub_binary.pcd pcl/room_sub_pcl_ascii.ply >/dev/null
pcl_pcd2ply -format 1 pcl/room_sub_binary.pcd pcl/room_sub_pcl_binary.ply >/dev/null

# --- PCL-written PCD with intensity: subsampled fast_gicp lidar scan ---------------------------
pcl_voxel_grid "$SHARED/fastgicp-pair/251370668.pcd" "$tmp/f.pcd" -leaf 1.0,1.0,1.0 >/dev/null
pcl_convert_pcd_ascii_binary "$tmp/f.pcd" pcl/fastgicp_sub_ascii.pcd 0 9 >/dev/null
pcl_convert_pcd_ascii_binary pcl/fastgicp_sub_ascii.pcd pcl/fastgicp_sub_binary.pcd 1 >/dev/null
pcl_convert_pcd_ascii_binary pcl/fastgicp_sub_ascii.pcd pcl/fastgicp_sub_binary_compressed.pcd 2 >/dev/null
pcl_pcd2ply -format 1 pcl/fastgicp_sub_binary.pcd pcl/fastgicp_sub_pcl_binary.ply >/dev/null
# The whole pair, finer, for registration tests (feature hypotheses against fast_gicp's relative.txt).
mkdir -p fastgicp
for f in 251370668 251371071; do
  pcl_voxel_grid "$SHARED/fastgicp-pair/$f.pcd" "$tmp/$f.pcd" -leaf 0.15,0.15,0.15 >/dev/null
  pcl_convert_pcd_ascii_binary "$tmp/$f.pcd" "fastgicp/${f}_sub.pcd" 2 >/dev/null
done

# --- An organized cloud (40 x 30, with NaN holes): numpy writes ascii, PCL rewrites it binary ----
"$PY" - <<'PYEOF'
import numpy as np
w, h = 40, 30
u, v = np.meshgrid(np.arange(w), np.arange(h))
x = 2.0 + 0.05 * np.sin(u / 5.0)              # a wavy wall 2 m ahead
y = (u - w / 2) * 0.02
z = (v - h / 2) * 0.02
inten = (u * 3 + v).astype(np.float32)
pts = np.stack([x, y, z], -1).reshape(-1, 3).astype(np.float32)
holes = ((u - 10) ** 2 + (v - 12) ** 2 < 20).reshape(-1) | (v.reshape(-1) == 0)
pts[holes] = np.nan
with open("pcl/organized_nan_source_ascii.pcd", "w") as f:
    f.write("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\n"
            "SIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH %d\nHEIGHT %d\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA ascii\n" % (w, h, w * h))
    for p, i in zip(pts, inten.reshape(-1)):
        f.write(" ".join("nan" if np.isnan(c) else repr(float(c)) for c in p) + " %r\n" % float(i))
PYEOF
pcl_convert_pcd_ascii_binary pcl/organized_nan_source_ascii.pcd pcl/organized_nan_binary.pcd 1 >/dev/null
pcl_convert_pcd_ascii_binary pcl/organized_nan_source_ascii.pcd pcl/organized_nan_binary_compressed.pcd 2 >/dev/null

# --- Open3D-written files, text files, 3DTK folder, a hand-made big-endian PLY; then the oracle --
"$PY" - <<'PYEOF'
import json, math, struct
import numpy as np
import open3d as o3d

def read_ascii_pcd(path):
    """Independent oracle: numpy over the data lines of a PCL-written ascii PCD."""
    with open(path) as f:
        lines = f.read().splitlines()
    hdr = {}
    for k, line in enumerate(lines):
        t = line.split()
        if t and not t[0].startswith("#"):
            hdr[t[0]] = t[1:]
        if t and t[0] == "DATA":
            body = lines[k + 1:]
            break
    fields = hdr["FIELDS"]
    data = np.array([[float(v) for v in l.split()] for l in body if l.strip()], dtype=np.float64)
    return fields, data, int(hdr["WIDTH"][0]), int(hdr["HEIGHT"][0])

def summary(xyz, inten=None, width=None, height=None, fields=None):
    xyz = np.asarray(xyz, dtype=np.float64)
    finite = np.isfinite(xyz.astype(np.float32)).all(axis=1)
    good = xyz[finite]
    e = {"points": int(finite.sum()), "dropped_nonfinite": int((~finite).sum()),
         "bbox_min": good.min(0).tolist(), "bbox_max": good.max(0).tolist(),
         "first": good[0].tolist(), "last": good[-1].tolist()}
    if inten is not None:
        gi = np.asarray(inten, dtype=np.float64)[finite]
        e["intensity_first"], e["intensity_last"] = float(gi[0]), float(gi[-1])
        e["intensity_sum"] = float(gi.sum())
    if width is not None:
        e["width"], e["height"] = width, height
    if fields is not None:
        e["fields"] = fields
    return e

def o3d_agrees(path, e, tol=1e-4):
    """Cross-check the oracle with Open3D's own reader (it drops NaN points)."""
    pc = o3d.io.read_point_cloud(path, remove_nan_points=True, remove_infinite_points=True)
    p = np.asarray(pc.points)
    assert len(p) == e["points"], (path, len(p), e["points"])
    assert np.allclose(p.min(0), e["bbox_min"], atol=tol) and np.allclose(p.max(0), e["bbox_max"], atol=tol), path

expected = {}
f, d, w, h = read_ascii_pcd("pcl/room_sub_ascii.pcd")
room = summary(d[:, :3], fields=f)
for name in ["pcl/room_sub_ascii.pcd", "pcl/room_sub_binary.pcd", "pcl/room_sub_binary_compressed.pcd",
             "pcl/room_sub_pcl_ascii.ply", "pcl/room_sub_pcl_binary.ply"]:
    expected[name] = dict(room)
    o3d_agrees(name, room)

f, d, w, h = read_ascii_pcd("pcl/room_sub_nan_rgba_ascii.pcd")
nan = summary(d[:, :3], fields=f)
for name in ["pcl/room_sub_nan_rgba_ascii.pcd", "pcl/room_sub_nan_rgba_binary_compressed.pcd"]:
    expected[name] = dict(nan)
    o3d_agrees(name, nan)

f, d, w, h = read_ascii_pcd("pcl/fastgicp_sub_ascii.pcd")
fg = summary(d[:, :3], d[:, 3], fields=f)
for name in ["pcl/fastgicp_sub_ascii.pcd", "pcl/fastgicp_sub_binary.pcd", "pcl/fastgicp_sub_binary_compressed.pcd",
             "pcl/fastgicp_sub_pcl_binary.ply"]:
    expected[name] = dict(fg)
    o3d_agrees(name, fg)

f, d, w, h = read_ascii_pcd("pcl/organized_nan_source_ascii.pcd")
org = summary(d[:, :3], d[:, 3], w, h, fields=f)
for name in ["pcl/organized_nan_source_ascii.pcd", "pcl/organized_nan_binary.pcd", "pcl/organized_nan_binary_compressed.pcd"]:
    expected[name] = dict(org)
    o3d_agrees(name, org)

# Open3D writers, from the room subsample as Open3D reads it.
pc = o3d.io.read_point_cloud("pcl/room_sub_binary.pcd")
o3d.io.write_point_cloud("open3d/room_sub_o3d_ascii.ply", pc, write_ascii=True)
o3d.io.write_point_cloud("open3d/room_sub_o3d_binary.ply", pc)
o3d.io.write_point_cloud("open3d/room_sub_o3d_ascii.pcd", pc, write_ascii=True)
o3d.io.write_point_cloud("open3d/room_sub_o3d_binary.pcd", pc)
o3d.io.write_point_cloud("open3d/room_sub_o3d_binary_compressed.pcd", pc, compressed=True)
# Open3D's ascii PLY keeps 6 significant digits: its oracle is numpy over that file's own numbers.
with open("open3d/room_sub_o3d_ascii.ply") as f:
    body = f.read().split("end_header\n", 1)[1]
o3d_ascii = summary(np.array([[float(v) for v in l.split()[:3]] for l in body.splitlines() if l.strip()]))
expected["open3d/room_sub_o3d_ascii.ply"] = o3d_ascii
o3d_agrees("open3d/room_sub_o3d_ascii.ply", o3d_ascii)
for name in ["open3d/room_sub_o3d_binary.ply", "open3d/room_sub_o3d_ascii.pcd",
             "open3d/room_sub_o3d_binary.pcd", "open3d/room_sub_o3d_binary_compressed.pcd"]:
    expected[name] = dict(room)
    expected[name].pop("fields")
    o3d_agrees(name, room)
# Open3D's tensor API keeps intensity as a vertex property.
t = o3d.t.io.read_point_cloud("pcl/fastgicp_sub_binary.pcd")
o3d.t.io.write_point_cloud("open3d/fastgicp_sub_o3d_intensity.ply", t)
tt = o3d.t.io.read_point_cloud("open3d/fastgicp_sub_o3d_intensity.ply")
fgi = summary(tt.point.positions.numpy(), tt.point.intensity.numpy().reshape(-1))
assert fgi["points"] == fg["points"] and abs(fgi["intensity_sum"] - fg["intensity_sum"]) < 1e-3 * max(1, abs(fg["intensity_sum"]))
expected["open3d/fastgicp_sub_o3d_intensity.ply"] = fgi
# A mesh: vertices followed by faces (list properties), as Open3D writes it.
box = o3d.geometry.TriangleMesh.create_box(1.0, 2.0, 3.0)
o3d.io.write_triangle_mesh("open3d/box_mesh_o3d_ascii.ply", box, write_ascii=True)
o3d.io.write_triangle_mesh("open3d/box_mesh_o3d_binary.ply", box)
bv = np.asarray(box.vertices)
for name in ["open3d/box_mesh_o3d_ascii.ply", "open3d/box_mesh_o3d_binary.ply"]:
    expected[name] = summary(bv)

# Text files from the oracle's numbers.
_, rd, _, _ = read_ascii_pcd("pcl/room_sub_ascii.pcd")
_, fd, _, _ = read_ascii_pcd("pcl/fastgicp_sub_ascii.pcd")
np.savetxt("text/room_sub.xyz", rd[:, :3], fmt="%.9g")
np.savetxt("text/fastgicp_sub.csv", fd[:, :4], fmt="%.9g", delimiter=",", header="x,y,z,intensity", comments="")
with open("text/fastgicp_sub.pts", "w") as out:
    out.write("%d\n" % len(fd))
    np.savetxt(out, np.hstack([fd[:, :4], np.full((len(fd), 3), 128)]), fmt="%.9g")
expected["text/room_sub.xyz"] = summary(rd[:, :3])
expected["text/fastgicp_sub.csv"] = summary(fd[:, :3], fd[:, 3])
expected["text/fastgicp_sub.pts"] = summary(fd[:, :3], fd[:, 3])

# 3DTK folder: two scans of the room subsample, as a 3DTK user would have them (left-handed, cm),
# with the inverse of the documented mapping p_3dtk = 100 * M^T p  (M: x = z3, y = -x3, z = y3).
M = np.array([[0, 0, 1], [-1, 0, 0], [0, 1, 0]], dtype=np.float64)
def rx(a): c, s = math.cos(a), math.sin(a); return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
def ry(a): c, s = math.cos(a), math.sin(a); return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
def rz(a): c, s = math.cos(a), math.sin(a); return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
scans = [(rd[:400, :3], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], True),
         (rd[400:700, :3], [120.0, -5.0, 300.0], [2.0, 30.0, -1.5], False)]
poses = []
for k, (p, pos_cm, th_deg, header) in enumerate(scans):
    p3 = 100.0 * p @ M          # rows: (M^T p)^T
    refl = np.arange(len(p)) % 50
    with open("3dtk/scan%03d.3d" % k, "w") as out:
        if header:
            out.write("%d x %d\n" % (len(p), 1))
        for q, r in zip(p3, refl):
            out.write("%.6f %.6f %.6f %d\n" % (q[0], q[1], q[2], r))
    with open("3dtk/scan%03d.pose" % k, "w") as out:
        out.write("%g %g %g\n%g %g %g\n" % (*pos_cm, *th_deg))
    R3 = rx(math.radians(th_deg[0])) @ ry(math.radians(th_deg[1])) @ rz(math.radians(th_deg[2]))
    T = np.eye(4)
    T[:3, :3] = M @ R3 @ M.T
    T[:3, 3] = M @ np.array(pos_cm) / 100.0
    poses.append(T.tolist())
    p_back = (p3 @ M.T) / 100.0
    expected["3dtk/scan%03d.3d" % k] = summary(p_back, refl)
expected["3dtk/poses"] = poses

# Hand-made big-endian PLY: a `camera` element with a list before the vertices, doubles and a
# uchar intensity among other properties, faces after.
pts = rd[:50, :3]
with open("handmade/big_endian_double.ply", "wb") as out:
    out.write(b"ply\nformat binary_big_endian 1.0\ncomment hand-made by make_fixtures.sh\n"
              b"element camera 2\nproperty float view\nproperty list uchar int ids\n"
              b"element vertex %d\nproperty double x\nproperty short extra\nproperty double y\n"
              b"property double z\nproperty uchar intensity\n"
              b"element face 1\nproperty list uchar int vertex_indices\nend_header\n" % len(pts))
    out.write(struct.pack(">fB3i", 1.5, 3, 1, 2, 3) + struct.pack(">fB", 2.5, 0))
    for k, p in enumerate(pts):
        out.write(struct.pack(">dhddB", p[0], -k, p[1], p[2], k % 256))
    out.write(struct.pack(">B3i", 3, 0, 1, 2))
expected["handmade/big_endian_double.ply"] = summary(pts, np.arange(len(pts)) % 256)

with open("expected.json", "w") as out:
    json.dump(expected, out, indent=1, sort_keys=True)
print("fixtures written:", len(expected), "entries")
PYEOF
