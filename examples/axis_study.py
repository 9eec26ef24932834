#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Axis study over a simulated run: every detector on every scan, against the true centreline.

Simulates a world, runs each axis detector on each scan, measures the detected axis's distance from
the world's true main centreline (slidemap.axis_distance, in the scan's frame), and writes a CSV of
every (scan, method) and a figure: the mean distance per scan for each method, and the top view of
the first scan with each detector's axis and the truth.

    python3 examples/axis_study.py --world tunnel --scans 6 --out axis_study
"""
import argparse
import csv
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import slidemap  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="tunnel", choices=["tunnel", "hall", "mine"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scans", type=int, default=6)
    ap.add_argument("--methods", default="slices,spline,hough,pca", help="comma-separated, from " + ", ".join(slidemap.axis_methods))
    ap.add_argument("--out", default="axis_study", help="output folder (CSV, JSON of the parameters, PNG)")
    args = ap.parse_args()
    methods = args.methods.split(",")
    os.makedirs(args.out, exist_ok=True)

    run = slidemap.simulate(args.world, seed=args.seed, path={"scans": args.scans, "up_and_back": False})
    truth_world = run.centerlines[0]["points"]
    rows, first = [], {}
    for i, (T, scan) in enumerate(zip(run.poses, run.scans)):
        T_sensor_world = np.linalg.inv(T)
        truth = truth_world @ T_sensor_world[:3, :3].T + T_sensor_world[:3, 3]
        for method in methods:
            r = slidemap.detect_axis(scan, method)
            d = slidemap.axis_distance(r, truth) if r.ok else {"mean_m": float("nan"), "max_m": float("nan"), "compared": 0}
            rows.append({"scan": i, "method": method, "status": r.status, "mean_m": d["mean_m"], "max_m": d["max_m"],
                         "compared": d["compared"], "length_m": r.length_m, "branches": len(r.branches),
                         "time_ms": r.timings["total_ms"]})
            if i == 0:
                first[method] = r.curve
        if i == 0:
            first["truth"], first["points"] = truth, scan.points

    with open(os.path.join(args.out, "axis_study.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(args.out, "axis_study.json"), "w") as f:
        json.dump({"world": args.world, "seed": args.seed, "scans": args.scans, "methods": methods,
                   "slidemap_version": slidemap.__version__}, f, indent=2)

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7.5), gridspec_kw={"height_ratios": [3, 2]})
    styles = ["-", "--", "-.", ":"]
    for k, method in enumerate(methods):
        mine = [r for r in rows if r["method"] == method]
        ax1.plot([r["scan"] for r in mine], [100 * r["mean_m"] for r in mine], "o" + styles[k % 4], label=method)
    ax1.set_xlabel("scan")
    ax1.xaxis.get_major_locator().set_params(integer=True)
    ax1.set_ylabel("mean distance from the true centre (cm)")
    ax1.set_title(f"{args.world}, seed {args.seed}: detected axis against the true centreline")
    ax1.legend()
    p = first["points"][::10]
    ax2.scatter(p[:, 0], p[:, 1], s=0.2, c="0.75")
    lo, hi = np.percentile(p[:, 0], [1, 99])
    hi = max([hi] + [first[m][:, 0].max() for m in methods if len(first[m])])
    keep = (first["truth"][:, 0] > lo - 1) & (first["truth"][:, 0] < hi + 1)
    ax2.plot(first["truth"][keep, 0], first["truth"][keep, 1], "k", lw=2.5, alpha=0.35, label="truth")
    for k, method in enumerate(methods):
        if len(first[method]):
            ax2.plot(first[method][:, 0], first[method][:, 1], styles[k % 4], lw=1.2, label=method)
    ax2.set_xlim(lo - 1, hi + 1)
    ax2.set_xlabel("x (m, frame of scan 0)")
    ax2.set_ylabel("y (m)")
    ax2.set_title("scan 0, top view")
    ax2.legend(fontsize=7, ncol=len(methods) + 1, loc="upper right")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "axis_study.png"), dpi=120)
    for method in methods:
        means = [r["mean_m"] for r in rows if r["method"] == method and r["status"] == "ok"]
        ok = len(means)
        print(f"{method:10s} ok {ok}/{args.scans}  mean {100 * np.mean(means) if means else float('nan'):.1f} cm")
    print(f"wrote {args.out}/axis_study.csv, axis_study.png")


if __name__ == "__main__":
    main()
