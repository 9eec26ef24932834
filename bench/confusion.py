#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""How trustworthy is `slidemap register`? A confusion table of right/wrong answers against
accepted/refused, on simulated sequences with exact ground truth and on real pairs.

  confusion.py --data DIR --out DIR [--slidemap BIN] [--methods fusion,icp] [--jobs 2] [--quick]

DIR (made by bench/run_confusion.sh) holds one folder per simulated sequence, named WORLD-sSEED
(tunnel-s1, hall-s2, survey-s1, ...), each as `slidemap simulate` writes it (scans/scan_NNN.pcd,
poses_kitti.txt). The real pairs are read from ../shared/datasets beside the repository (--real DIR). Pairs: (i, i+1) and
(i, i+2) of every sequence, plus the two real pairs. Every pair x method runs
`BIN register BASE NEW --method M --json` (at most --jobs processes at a time); the raw stdout, exit
code and wall time are kept under OUT/raw/ (--reuse reads them back instead of running again).

Classes (per pair and method; T_gt = inv(pose_base) * pose_new):
  correct    point error < 10 cm (mean distance between NEW's points moved by T_est and by T_gt)
  wrong      translation error > 0.5 m or rotation error > 5 deg (of inv(T_gt) * T_est)
  imprecise  neither
  accepted   for a correct answer: exit 0 and status "ok"; for an imprecise or wrong answer: exit 0
             whatever the status (a caller that checks the exit code uses it); "ambiguous" status is
             its own column for wrong answers (any exit code, 3 expected)
  error      no JSON or no transform (crash, timeout, bad input)
pcl-room's reference is only good to ~0.5 m / a few degrees: there "correct" is within 0.5 m and 5 deg
of it, "wrong" beyond 1 m or 10 deg (footnoted in confusion.md).

Outputs in OUT: confusion.csv (one row per pair x method), confusion.md (tables per method),
pr.csv (per pair x method: the scores the JSON has) and pr.png (precision/recall of "score >= t" vs
"correct" as t sweeps, per score field). Progress on stderr. Needs python3 + numpy (+ matplotlib for
the figure); no scipy, no Open3D (the neighbour searches are a numpy cell grid).
"""
import argparse
import concurrent.futures
import csv
import json
import math
import os
import struct
import subprocess
import sys
import time

import numpy as np

WORLDS = ["tunnel", "hall", "mine", "survey"]
SEEDS = [1, 2, 3]
CORRECT_M = 0.10
WRONG_T_M, WRONG_R_DEG = 0.5, 5.0
# pcl-room: the reference is an initial guess good to ~0.5 m / a few degrees (datasets/README.md).
LOOSE = {"pcl-room": (0.5, 5.0, 1.0, 10.0)}  # correct within (t, r), wrong beyond (t, r)
OVERLAP_SAMPLE = 5000
CLASSES = ["correct_accepted", "correct_refused", "imprecise_accepted", "imprecise_refused", "wrong_ambiguous",
           "wrong_refused", "WRONG_ACCEPTED", "error"]
CLASS_TITLES = {"correct_accepted": "correct, accepted", "correct_refused": "correct, refused",
                "imprecise_accepted": "imprecise, accepted", "imprecise_refused": "imprecise, refused",
                "wrong_ambiguous": "wrong, flagged ambiguous", "wrong_refused": "wrong, refused",
                "WRONG_ACCEPTED": "**WRONG, ACCEPTED**", "error": "no answer (crash/timeout)"}


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------------------
# PCD reading (ascii, binary, binary_compressed with LZF), x y z only, NaNs dropped.

def lzf_decompress(data, out_len):
    out = bytearray(out_len)
    i = o = 0
    n = len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:
            ln = ctrl + 1
            out[o:o + ln] = data[i:i + ln]
            i += ln
            o += ln
        else:
            ln = ctrl >> 5
            ref = o - ((ctrl & 0x1f) << 8) - 1
            if ln == 7:
                ln += data[i]
                i += 1
            ref -= data[i]
            i += 1
            ln += 2
            if ref < 0:
                raise ValueError("LZF: bad back reference")
            if ref + ln <= o:
                out[o:o + ln] = out[ref:ref + ln]
                o += ln
            else:  # overlapping copy, byte by byte
                for _ in range(ln):
                    out[o] = out[ref]
                    o += 1
                    ref += 1
    if o != out_len:
        raise ValueError(f"LZF: {o} bytes, expected {out_len}")
    return bytes(out)


def read_pcd(path):
    with open(path, "rb") as f:
        raw = f.read()
    header, pos = {}, 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, val = line.partition(" ")
        header[key.upper()] = val.split()
        if key.upper() == "DATA":
            break
    fields = header["FIELDS"]
    sizes = [int(s) for s in header["SIZE"]]
    types = header["TYPE"]
    counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
    npts = int(header["POINTS"][0]) if "POINTS" in header else int(header["WIDTH"][0]) * int(header["HEIGHT"][0])
    kind = header["DATA"][0].lower()
    codes = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
             ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}
    names = []
    dt = []
    for k, (name, s, t, c) in enumerate(zip(fields, sizes, types, counts)):
        nm = name if name not in names else f"{name}_{k}"
        names.append(nm)
        dt.append((nm, codes[(t, s)], (c,)) if c > 1 else (nm, codes[(t, s)]))
    dtype = np.dtype(dt)
    if kind == "ascii":
        text = raw[pos:].decode("ascii", "replace").split("\n")
        cols = [fields.index(a) for a in ("x", "y", "z")]
        flat = [sum(counts[:k]) for k in cols]
        rows = [ln.split() for ln in text if ln.strip()]
        xyz = np.array([[float(r[c]) for c in flat] for r in rows[:npts]], dtype=np.float64).reshape(-1, 3)
    elif kind == "binary":
        arr = np.frombuffer(raw, dtype=dtype, count=npts, offset=pos)
        xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float64)
    elif kind == "binary_compressed":
        csize, usize = struct.unpack("<II", raw[pos:pos + 8])
        data = lzf_decompress(raw[pos + 8:pos + 8 + csize], usize)
        cols, off = {}, 0
        for name, s, t, c in zip(fields, sizes, types, counts):
            n = s * c * npts
            if name in ("x", "y", "z"):
                cols[name] = np.frombuffer(data[off:off + n], dtype=codes[(t, s)]).astype(np.float64)
            off += n
        xyz = np.stack([cols["x"], cols["y"], cols["z"]], axis=1)
    else:
        raise ValueError(f"{path}: DATA {kind} not supported")
    return xyz[np.all(np.isfinite(xyz), axis=1)]


def read_kitti(path):
    poses = []
    for line in open(path):
        v = [float(x) for x in line.split()]
        if len(v) != 12:
            continue
        T = np.eye(4)
        T[:3, :4] = np.array(v).reshape(3, 4)
        poses.append(T)
    return poses


def read_matrix(path):
    v = [float(x) for x in open(path).read().split()]
    return np.array(v[:16]).reshape(4, 4)


# ----------------------------------------------------------------------------------------------------
# Neighbour search on a cell grid (exact within the cell size h: every point within h is in the 27 cells).

class CellGrid:
    def __init__(self, pts, h):
        self.h = h
        self.pts = pts
        key = np.floor(pts / h).astype(np.int64)
        self.k = self._hash(key)
        self.order = np.argsort(self.k, kind="stable")
        self.sorted = self.k[self.order]

    @staticmethod
    def _hash(key):
        # Cells within +-2^20 per axis: exact packing into one int64.
        key = key + (1 << 20)
        return (key[:, 0] << 42) | (key[:, 1] << 21) | key[:, 2]

    def nearest(self, q, exclude_self=False, chunk=20000):
        """Distance to the nearest grid point per query (inf if none within the 27 cells)."""
        best = np.full(len(q), np.inf)
        for c0 in range(0, len(q), chunk):
            qq = q[c0:c0 + chunk]
            qkey = np.floor(qq / self.h).astype(np.int64)
            b = np.full(len(qq), np.inf)
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        kk = self._hash(qkey + np.array([dx, dy, dz]))
                        lo = np.searchsorted(self.sorted, kk, "left")
                        hi = np.searchsorted(self.sorted, kk, "right")
                        cnt = hi - lo
                        tot = int(cnt.sum())
                        if tot == 0:
                            continue
                        qi = np.repeat(np.arange(len(qq)), cnt)
                        start = np.repeat(lo - np.concatenate(([0], np.cumsum(cnt)[:-1])), cnt)
                        pi = self.order[start + np.arange(tot)]
                        d = np.linalg.norm(self.pts[pi] - qq[qi], axis=1)
                        if exclude_self:
                            d[d == 0] = np.inf
                        np.minimum.at(b, qi, d)
            best[c0:c0 + chunk] = b
        return best


def subsample(pts, n):
    if len(pts) <= n:
        return pts
    idx = np.linspace(0, len(pts) - 1, n).round().astype(np.int64)  # deterministic, spread over the scan
    return pts[idx]


def median_spacing(pts):
    q = subsample(pts, 2000)
    h = 0.02
    for _ in range(12):
        d = CellGrid(pts, h).nearest(q, exclude_self=True)
        m = float(np.median(d))
        if m <= h:
            return m
        h *= 2
    return m


def overlap(base, new, T_gt):
    spacing = median_spacing(base)
    r = max(0.05, 3 * spacing)
    q = subsample(new, OVERLAP_SAMPLE)
    q = q @ T_gt[:3, :3].T + T_gt[:3, 3]
    d = CellGrid(base, r).nearest(q)
    return float(np.mean(d <= r)), spacing, r


# ----------------------------------------------------------------------------------------------------
# Pairs

class Seq:
    def __init__(self, scene, name, scans, poses, world, seed):
        self.scene, self.name, self.scans, self.poses, self.world, self.seed = scene, name, scans, poses, world, seed


def find_sequences(data, quick):
    seqs = []
    for w in WORLDS:
        for s in SEEDS if w != "survey" else [1, 2, 3, 4]:
            if quick and s != 1:
                continue
            d = os.path.join(data, f"{w}-s{s}")
            if not os.path.isdir(d):
                continue
            scans = sorted(os.path.join(d, "scans", f) for f in os.listdir(os.path.join(d, "scans")) if f.endswith(".pcd"))
            poses = read_kitti(os.path.join(d, "poses_kitti.txt"))
            if len(poses) != len(scans):
                log(f"confusion: {d}: {len(scans)} scans but {len(poses)} poses; skipped")
                continue
            scene = "survey" if w == "survey" else f"{w} s{s}"
            seqs.append(Seq(scene, f"{w}-s{s}", scans, poses, w, s))
    return seqs


def make_pairs(seqs, real, max_pairs, steps):
    pairs = []
    for sq in seqs:
        for step in steps:
            n = len(sq.scans) - step
            for i in range(min(n, max_pairs) if max_pairs else n):
                T_gt = np.linalg.inv(sq.poses[i]) @ sq.poses[i + step]
                pairs.append(dict(scene=sq.scene, sequence=sq.name, step=step, i=i, j=i + step, base=sq.scans[i],
                                  new=sq.scans[i + step], T_gt=T_gt))
    fg = os.path.join(real, "fastgicp-pair")
    if os.path.isdir(fg):
        pairs.append(dict(scene="fastgicp", sequence="fastgicp", step=1, i=0, j=1,
                          base=os.path.join(fg, "251370668.pcd"), new=os.path.join(fg, "251371071.pcd"),
                          T_gt=read_matrix(os.path.join(fg, "relative.txt"))))
    room = os.path.join(real, "pcl-room-scans")
    if os.path.isdir(room):
        a = 0.6931
        T = np.eye(4)
        T[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
        T[:3, 3] = [1.79387, 0.720047, 0]
        pairs.append(dict(scene="pcl-room", sequence="pcl-room", step=1, i=0, j=1,
                          base=os.path.join(room, "room_scan1.pcd"), new=os.path.join(room, "room_scan2.pcd"), T_gt=T))
    return pairs


def pair_id(p):
    return f"{p['sequence']}_{p['i']:03d}-{p['j']:03d}"


# ----------------------------------------------------------------------------------------------------
# Running

def run_one(binary, p, method, raw_dir, reuse, timeout):
    stem = os.path.join(raw_dir, f"{pair_id(p)}_{method}")
    if reuse and os.path.exists(stem + ".run.json"):
        with open(stem + ".run.json") as f:
            run = json.load(f)
        run["stdout"] = open(stem + ".json").read() if os.path.exists(stem + ".json") else ""
        run["reused"] = True
        return run
    cmd = [binary, "register", p["base"], p["new"], "--method", method, "--json"]
    t0 = time.perf_counter()
    try:
        cp = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        code, out, err = cp.returncode, cp.stdout, cp.stderr
    except subprocess.TimeoutExpired:
        code, out, err = "timeout", "", f"timeout after {timeout} s"
    wall = time.perf_counter() - t0
    run = {"cmd": cmd, "exit": code, "wall_s": wall, "stderr": err[-4000:] if isinstance(err, str) else ""}
    with open(stem + ".json", "w") as f:
        f.write(out)
    with open(stem + ".run.json", "w") as f:
        json.dump(run, f, indent=1)
    run["stdout"] = out
    return run


def rot_deg(R):
    c = (np.trace(R) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def delta(A, B):
    """Translation (m) and rotation (deg) between two 4x4 transforms."""
    D = np.linalg.inv(A) @ B
    return float(np.linalg.norm(D[:3, 3])), rot_deg(D[:3, :3])


def as_matrix(m):
    try:
        a = np.array(m, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if a.shape == (4, 4):
        return a
    if a.shape == (16,):
        return a.reshape(4, 4)
    return None


def margin_of(cands, T_chosen, fit_key):
    """Fit of the candidate nearest the reported transform minus the best fit of a candidate that is a
    different answer (> 0.5 m or > 5 deg from it); with no such rival the runner-up counts as 0."""
    cs = []
    for c in cands:
        T = as_matrix(c.get("transform"))
        f = c.get(fit_key)
        if T is None or not isinstance(f, (int, float)) or f is None:
            continue
        cs.append((T, float(f), c))
    if not cs:
        return None, None, None
    dist = [delta(T_chosen, T) for T, _, _ in cs]
    k = min(range(len(cs)), key=lambda n: (dist[n][0] + dist[n][1] / 10, -cs[n][1]))
    rivals = [cs[n][1] for n in range(len(cs)) if dist[n][0] > WRONG_T_M or dist[n][1] > WRONG_R_DEG]
    runner = max(rivals) if rivals else None
    return cs[k][1] - (runner if runner is not None else 0.0), runner, cs[k][2]


def num(x):
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def analyse(p, method, run, new_pts):
    row = {"scene": p["scene"], "sequence": p["sequence"], "pair_set": f"i,i+{p['step']}", "base_index": p["i"],
           "new_index": p["j"], "method": method, "exit": run["exit"], "wall_s": round(run["wall_s"], 3)}
    js = None
    try:
        js = json.loads(run["stdout"]) if run["stdout"].strip() else None
    except json.JSONDecodeError:
        js = None
    T_est = as_matrix(js.get("transform")) if isinstance(js, dict) else None
    row["status"] = js.get("status", "") if isinstance(js, dict) else ""
    row["registered"] = js.get("registered", "") if isinstance(js, dict) else ""
    tm = js.get("time_ms", {}) if isinstance(js, dict) else {}
    row["time_total_ms"] = num(tm.get("total"))
    row["time_load_ms"] = num(tm.get("load"))
    row["time_after_load_ms"] = (row["time_total_ms"] - row["time_load_ms"]) if row["time_total_ms"] is not None and row["time_load_ms"] is not None else None
    ver = js.get("verification") if isinstance(js, dict) else None
    row["fit"] = num(ver.get("quality")) if isinstance(ver, dict) else None
    ref = js.get("refine") if isinstance(js, dict) else None
    row["icp_fitness"] = num(ref.get("fitness")) if isinstance(ref, dict) else None
    sl = js.get("slide") if isinstance(js, dict) else None
    row["slide_confidence"] = num(sl.get("confidence")) if isinstance(sl, dict) else None
    hyps = js.get("hypotheses") if isinstance(js, dict) else None
    row["hypotheses"] = len(hyps) if isinstance(hyps, list) else None
    row["free_space"] = row["margin"] = row["runner_up_fit"] = row["chosen_source"] = None
    row["score"] = None
    if T_est is not None and isinstance(hyps, list) and hyps:
        flagged = [h for h in hyps if isinstance(h, dict) and h.get("chosen") is True]
        if flagged and any("runner_up" in h for h in hyps):
            # The binary names its choice and its runner-up: margin = their fit difference (no runner-up: 0).
            chosen = flagged[0]
            runner = [num(h.get("fit")) for h in hyps if h.get("runner_up") is True]
            runner = runner[0] if runner else None
            cf = num(chosen.get("fit"))
            m = cf - (runner or 0.0) if cf is not None else None
        else:
            m, runner, chosen = margin_of(hyps, T_est, "fit")
        if chosen is not None:
            row["margin"], row["runner_up_fit"] = m, runner
            row["free_space"] = num(chosen.get("free_space"))
            row["score"] = num(chosen.get("score"))
            row["chosen_source"] = chosen.get("source")
    if isinstance(js, dict) and "free_space" in js:
        row["free_space"] = num(js.get("free_space"))
    row["trial_margin"] = None
    if T_est is not None and isinstance(ver, dict) and isinstance(ver.get("trials"), list):
        row["trial_margin"] = margin_of(ver["trials"], T_est, "quality")[0]
    for k in ("t_err_m", "r_err_deg", "point_err_m", "correct"):
        row[k] = None
    row["accepted_ok"] = run["exit"] == 0 and row["status"] == "ok"
    if T_est is None:
        row["class"] = "error"
        return row, js
    T_gt = p["T_gt"]
    row["t_err_m"], row["r_err_deg"] = delta(T_gt, T_est)
    d = new_pts @ (T_est[:3, :3] - T_gt[:3, :3]).T + (T_est[:3, 3] - T_gt[:3, 3])
    row["point_err_m"] = float(np.mean(np.linalg.norm(d, axis=1)))
    ct, cr, wt, wr = LOOSE.get(p["scene"], (None, None, WRONG_T_M, WRONG_R_DEG))
    if ct is not None:
        correct = row["t_err_m"] <= ct and row["r_err_deg"] <= cr
    else:
        correct = row["point_err_m"] < CORRECT_M
    wrong = not correct and (row["t_err_m"] > wt or row["r_err_deg"] > wr)
    code, status = run["exit"], row["status"]
    row["correct"] = correct
    if correct:
        row["class"] = "correct_accepted" if row["accepted_ok"] else "correct_refused"
    elif wrong:
        row["class"] = "wrong_ambiguous" if status == "ambiguous" else ("WRONG_ACCEPTED" if code == 0 else "wrong_refused")
    else:
        row["class"] = "imprecise_accepted" if code == 0 else "imprecise_refused"
    return row, js


# ----------------------------------------------------------------------------------------------------
# Reports

SCENE_ORDER = [f"{w} s{s}" for w in ("tunnel", "hall", "mine") for s in SEEDS] + ["survey", "fastgicp", "pcl-room"]


def scene_key(s):
    return SCENE_ORDER.index(s) if s in SCENE_ORDER else len(SCENE_ORDER)


def fmt(x, nd=3):
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def median(v):
    v = sorted(x for x in v if x is not None)
    return float(np.median(v)) if v else None


def write_md(path, rows, methods, info):
    L = ["# Registration confusion table", "", info, "",
         "Classes: **correct** = mean point error < 10 cm; **wrong** = translation error > 0.5 m or rotation error "
         "> 5°; **imprecise** = in between. **accepted** = exit 0 and status `ok` for a correct answer; for an "
         "imprecise or wrong one, exit 0 whatever the status (`icp_fallback`, `max_iterations`, … count: a caller "
         "that checks the exit code uses the answer). **refused** = the rest (exit 1 `poor_fit`, or exit 0 with a "
         "status other than `ok` for a correct answer). **flagged ambiguous** = status `ambiguous`. pcl-room "
         "(reference good to ~0.5 m / a few degrees): correct = within 0.5 m and 5° of the reference, wrong = beyond "
         "1 m or 10°.", ""]
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        if not rs:
            continue
        scenes = sorted({r["scene"] for r in rs}, key=scene_key)
        cols = [c for c in CLASSES if c != "error" or any(r["class"] == "error" for r in rs)]
        L += [f"## `--method {m}`", "",
              "| scene | pairs | " + " | ".join(CLASS_TITLES[c] for c in cols) + " |",
              "|---|" + "---:|" * (len(cols) + 1)]

        def line(name, sub):
            cnt = {c: sum(r["class"] == c for r in sub) for c in cols}
            cells = [str(cnt[c]) if cnt[c] else "·" for c in cols]
            if cnt.get("WRONG_ACCEPTED"):
                cells[cols.index("WRONG_ACCEPTED")] = f"**{cnt['WRONG_ACCEPTED']}**"
            return f"| {name} | {len(sub)} | " + " | ".join(cells) + " |"

        for s in scenes:
            L.append(line(s, [r for r in rs if r["scene"] == s]))
        for ps in sorted({r["pair_set"] for r in rs}):
            L.append(line(f"*total ({ps})*", [r for r in rs if r["pair_set"] == ps]))
        L.append(line("**total**", rs))
        L += ["", f"Per scene (`--method {m}`; both pair sets): pairs with overlap ≥ 1/3 and the share of them "
              "accepted within 10 cm; median point error of the accepted pairs; time after loading (JSON `total - "
              "load`) median and max; max whole-process wall time.", "",
              "| scene | pairs | overlap ≥ 1/3 | of them accepted < 10 cm | median error accepted (m) | "
              "median time (ms) | max time (ms) | max process (s) |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for s in scenes + ["**all**"]:
            sub = rs if s == "**all**" else [r for r in rs if r["scene"] == s]
            ov = [r for r in sub if r["overlap"] is not None and r["overlap"] >= 1 / 3]
            good = [r for r in ov if r["accepted_ok"] and r["point_err_m"] is not None and r["point_err_m"] < CORRECT_M]
            acc = [r["point_err_m"] for r in sub if r.get("accepted_ok") and r["point_err_m"] is not None]
            tl = [r["time_after_load_ms"] for r in sub if r["time_after_load_ms"] is not None]
            wall = [r["wall_s"] for r in sub]
            share = f"{len(good)}/{len(ov)} ({100 * len(good) / len(ov):.0f} %)" if ov else "–"
            L.append(f"| {s} | {len(sub)} | {len(ov)} | {share} | {fmt(median(acc))} | {fmt(median(tl), 0)} | "
                     f"{fmt(max(tl) if tl else None, 0)} | {fmt(max(wall) if wall else None, 2)} |")
        bad = [r for r in rs if r["class"] == "WRONG_ACCEPTED"]
        L += ["", f"WRONG AND ACCEPTED (`--method {m}`): {len(bad)}", ""]
        if bad:
            L += ["| scene | pair | t err (m) | rot err (°) | point err (m) | status | exit | fit | overlap |",
                  "|---|---|---:|---:|---:|---|---:|---:|---:|"]
            for r in bad:
                L.append(f"| {r['scene']} | {r['sequence']} {r['base_index']}-{r['new_index']} | {fmt(r['t_err_m'])} | "
                         f"{fmt(r['r_err_deg'], 2)} | {fmt(r['point_err_m'])} | {r['status']} | {r['exit']} | "
                         f"{fmt(r['fit'])} | {fmt(r['overlap'], 2)} |")
        L.append("")
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


PR_SCORES = ["fit", "free_space", "margin", "score", "trial_margin", "slide_confidence", "icp_fitness"]


LOWER_BETTER = {"free_space"}  # the share of points in the base's free space: accept when <= t


def pr_curve(rows, key):
    sign = -1.0 if key in LOWER_BETTER else 1.0
    pts = [(sign * r[key], r["correct"]) for r in rows if r.get(key) is not None and r.get("correct") is not None]
    if len(pts) < 2:
        return None
    pts.sort(key=lambda x: -x[0])
    total_correct = sum(c for _, c in pts)
    if total_correct == 0:
        return None
    prec, rec, thr = [], [], []
    tp = fp = 0
    for k, (s, c) in enumerate(pts):
        tp += c
        fp += not c
        if k + 1 < len(pts) and pts[k + 1][0] == s:
            continue  # ties: one point per threshold
        prec.append(tp / (tp + fp))
        rec.append(tp / total_correct)
        thr.append(sign * s)
    return prec, rec, thr, len(pts), total_correct


def write_pr(out, rows, methods):
    keys = ["scene", "sequence", "pair_set", "base_index", "new_index", "method", "correct", "accepted_ok", "exit",
            "status", "point_err_m"] + PR_SCORES + ["runner_up_fit", "hypotheses", "chosen_source"]
    with open(os.path.join(out, "pr.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for r in rows:
            w.writerow([fmt(r.get(k), 6) if isinstance(r.get(k), float) else r.get(k, "") for k in keys])
    summary = []
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log("confusion: matplotlib missing: no pr.png")
        plt = None
    ms = [m for m in methods if any(r["method"] == m for r in rows)]
    for m in ms:
        rs = [r for r in rows if r["method"] == m and r["class"] != "error"]
        acc = [r for r in rs if r["accepted_ok"]]
        nc = sum(r["correct"] for r in rs)
        tp = sum(r["correct"] for r in acc)
        summary.append((m, "the binary (exit 0, status ok)", len(rs), nc,
                        (tp / nc if nc else 0.0, None), tp / len(acc) if acc else None))
    if plt:
        fig, axes = plt.subplots(1, len(ms), figsize=(5.5 * len(ms), 4.6), squeeze=False)
    for a, m in enumerate(ms):
        rs = [r for r in rows if r["method"] == m and r["class"] != "error"]
        if plt:
            ax = axes[0][a]
        for key in PR_SCORES:
            c = pr_curve(rs, key)
            if not c:
                continue
            prec, rec, thr, n, nc = c
            # Highest recall at precision 1 (every accepted pair correct), and the threshold that gives it.
            best = max((rec[k], thr[k]) for k in range(len(prec)) if prec[k] == 1.0) if any(p == 1.0 for p in prec) else (0.0, None)
            summary.append((m, f"{key} {'≤' if key in LOWER_BETTER else '≥'} t", n, nc, best, None))
            if plt:
                rel = "≤" if key in LOWER_BETTER else "≥"
                ax.plot(rec, prec, drawstyle="steps-post", marker=".", ms=3, label=f"{key} {rel} t (n={n})")
        if plt:
            acc = [r for r in rs if r["accepted_ok"]]
            nc = sum(r["correct"] for r in rs)
            if acc and nc:
                ax.plot([sum(r["correct"] for r in acc) / nc], [sum(r["correct"] for r in acc) / len(acc)], "k*", ms=12,
                        label="the binary's exit 0 + ok")
            ax.set_title(f"--method {m}: accept if score passes t")
            ax.set_xlabel("recall (correct pairs accepted / correct pairs)")
            ax.set_ylabel("precision (correct / accepted)")
            ax.set_xlim(0, 1.02)
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="lower left")
    if plt:
        fig.tight_layout()
        fig.savefig(os.path.join(out, "pr.png"), dpi=110)
    return summary


# ----------------------------------------------------------------------------------------------------

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="folder with the simulated sequences (WORLD-sSEED/)")
    ap.add_argument("--out", required=True, help="output folder")
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("--slidemap", default=os.path.join(repo, "build", "slidemap"))
    ap.add_argument("--methods", default="fusion,icp", help="comma list of fusion, slide, icp, fusion-ndt")
    ap.add_argument("--jobs", type=int, default=2, help="parallel register processes (at most 2)")
    ap.add_argument("--quick", action="store_true", help="seed 1 of each world, the first 8 pairs of each pair set")
    ap.add_argument("--max-pairs", type=int, default=0, help="per sequence and pair set (0: all)")
    ap.add_argument("--steps", default="1,2", help="pair sets: (i, i+k) for each k")
    ap.add_argument("--real", default=os.path.join(os.path.dirname(repo), "shared", "datasets"),
                    help="folder with fastgicp-pair/ and pcl-room-scans/")
    ap.add_argument("--no-real", action="store_true")
    ap.add_argument("--timeout", type=float, default=900, help="seconds per register process")
    ap.add_argument("--reuse", action="store_true", help="read OUT/raw/ results instead of running again")
    a = ap.parse_args()
    methods = [m.strip() for m in a.methods.split(",") if m.strip()]
    for m in methods:
        if m not in ("fusion", "slide", "icp", "fusion-ndt"):
            ap.error(f"unknown method {m}")
    jobs = max(1, min(2, a.jobs))
    max_pairs = 8 if a.quick and not a.max_pairs else a.max_pairs
    steps = [int(s) for s in a.steps.split(",")]
    if not (os.path.isfile(a.slidemap) and os.access(a.slidemap, os.X_OK)):
        sys.exit(f"confusion: {a.slidemap}: no executable (give --slidemap)")
    raw_dir = os.path.join(a.out, "raw")
    os.makedirs(raw_dir, exist_ok=True)
    t_start = time.perf_counter()

    seqs = find_sequences(a.data, a.quick)
    if not seqs:
        sys.exit(f"confusion: no sequences in {a.data}")
    pairs = make_pairs(seqs, "/nonexistent" if a.no_real else a.real, max_pairs, steps)
    log(f"confusion: {len(seqs)} sequences, {len(pairs)} pairs, methods {', '.join(methods)}, {jobs} processes")

    # Points and per-scan checks (the survey scans must not be empty).
    cache = {}

    def points(path):
        if path not in cache:
            cache[path] = read_pcd(path)
        return cache[path]

    data_lines, empty = [], set()
    for sq in seqs:
        n = [len(points(s)) for s in sq.scans]
        for s, k in zip(sq.scans, n):
            if k == 0:
                empty.add(s)
        data_lines.append(f"{sq.name}: {len(sq.scans)} scans, {min(n)}-{max(n)} points (median {int(np.median(n))})")
        if min(n) == 0:
            log(f"confusion: WARNING {sq.name}: {sum(k == 0 for k in n)} empty scans")
    log("confusion: data: " + "; ".join(data_lines))

    # Overlap per pair (needs only the data).
    for k, p in enumerate(pairs):
        b, nw = points(p["base"]), points(p["new"])
        if len(b) == 0 or len(nw) == 0:
            p["overlap"], p["spacing"], p["radius"] = None, None, None
        else:
            p["overlap"], p["spacing"], p["radius"] = overlap(b, nw, p["T_gt"])
        if (k + 1) % 50 == 0 or k + 1 == len(pairs):
            log(f"confusion: overlap {k + 1}/{len(pairs)}")

    # Register (deterministic order of submission and of the results).
    jobs_list = [(p, m) for p in pairs for m in methods]
    results = {}
    done = 0
    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as ex:
        futs = {ex.submit(run_one, a.slidemap, p, m, raw_dir, a.reuse, a.timeout): (k, m) for k, (p, m) in enumerate(jobs_list)}
        for fu in concurrent.futures.as_completed(futs):
            k, m = futs[fu]
            results[k] = fu.result()
            done += 1
            p = jobs_list[k][0]
            log(f"confusion: [{done}/{len(jobs_list)}] {pair_id(p)} {m}: exit {results[k]['exit']}, "
                f"{results[k]['wall_s']:.1f} s")

    rows = []
    for k, (p, m) in enumerate(jobs_list):
        row, _ = analyse(p, m, results[k], points(p["new"]))
        row["overlap"] = p["overlap"]
        row["base_spacing_m"] = p["spacing"]
        row["overlap_radius_m"] = p["radius"]
        row["base"] = p["base"]
        row["new"] = p["new"]
        rows.append(row)
    rows.sort(key=lambda r: (methods.index(r["method"]), scene_key(r["scene"]), r["sequence"], r["pair_set"], r["base_index"]))

    keys = ["scene", "sequence", "pair_set", "base_index", "new_index", "method", "class", "correct", "accepted_ok",
            "exit", "status", "registered", "t_err_m", "r_err_deg", "point_err_m", "overlap", "base_spacing_m",
            "overlap_radius_m", "fit", "free_space", "margin", "score", "runner_up_fit", "trial_margin", "slide_confidence",
            "icp_fitness", "hypotheses", "chosen_source", "time_total_ms", "time_load_ms", "time_after_load_ms",
            "wall_s", "base", "new"]
    with open(os.path.join(a.out, "confusion.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for r in rows:
            w.writerow([fmt(r.get(k), 6) if isinstance(r.get(k), float) else ("" if r.get(k) is None else r.get(k)) for k in keys])
    summary = write_pr(a.out, rows, methods)
    version = ""
    try:
        version = subprocess.run([a.slidemap, "--version"], capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    elapsed = time.perf_counter() - t_start
    reused = sum(1 for r in results.values() if r.get("reused"))
    when = (f"{reused} of {len(results)} results read back from raw/ (--reuse), sum of their process times "
            f"{sum(r['wall_s'] for r in results.values()) / 60:.1f} min" if reused else f"this script's run {elapsed / 60:.1f} min")
    info = (f"Binary `{a.slidemap}` ({version or 'version unknown'}); {len(pairs)} pairs x {len(methods)} methods, "
            f"{jobs} processes at a time; {when}. Data: " + "; ".join(data_lines) +
            (f"; real pairs from {a.real}" if not a.no_real else "") + ".")
    write_md(os.path.join(a.out, "confusion.md"), rows, methods, info)
    with open(os.path.join(a.out, "confusion.md"), "a") as f:
        f.write("## Precision/recall (pr.csv, pr.png)\n\nAccept a pair when its score passes a threshold t (both pair "
                "sets, every scene; correct as above). Per score: the highest recall at precision 1 (no imprecise or "
                "wrong pair accepted) and its t; first, the binary's own decision for comparison:\n\n"
                "| method | score | pairs | correct | recall at precision 1 | t |\n|---|---|---:|---:|---:|---:|\n")
        for m, key, n, nc, (rec, thr), prec in sorted(summary, key=lambda x: methods.index(x[0])):
            if key.startswith("the binary"):
                f.write(f"| {m} | {key}: recall {rec:.2f}, precision {fmt(prec, 2)} | {n} | {nc} | | |\n")
            else:
                f.write(f"| {m} | {key} | {n} | {nc} | {rec:.2f} | {'' if thr is None else f'{thr:.4g}'} |\n")
        missing = [k for k in ("free_space", "margin") if not any(r.get(k) is not None for r in rows)]
        if missing:
            f.write(f"\n(No `{'`, `'.join(missing)}` in this binary's JSON: its `hypotheses` list is absent; "
                    "`trial_margin` is the same runner-up margin computed from `verification.trials`.)\n")
    log(f"confusion: wrote {a.out}/confusion.csv, confusion.md, pr.csv, pr.png ({elapsed / 60:.1f} min)")


if __name__ == "__main__":
    main()
