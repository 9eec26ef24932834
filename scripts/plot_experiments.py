#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Every figure of a `slidemap experiment` folder, made from its CSV files alone (so a figure can be
restyled without re-running the experiment):

    /usr/bin/python3 scripts/plot_experiments.py DIR

Reads DIR/params.json (which experiment), DIR/results.csv and DIR/data/*; writes DIR/figures/*.png.
Colours follow the thesis: per-pair bars slide image blue, ICP red, fusion green (Figures IV.7, IV.14);
overlays base scan blue, ground truth green, slide image red, ICP magenta, fusion black (IV.6, IV.15).
Needs numpy and matplotlib (Debian: /usr/bin/python3 with python3-matplotlib).
"""
import csv
import glob
import json
import math
import os
import sys

import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

BAR = {"slide": "tab:blue", "icp": "tab:red", "fusion": "tab:green"}
OVERLAY = {"base": "blue", "truth": "green", "slide": "red", "icp": "magenta", "fusion": "black"}
LABEL = {"slide": "Slide Image", "icp": "ICP", "fusion": "Fusion", "truth": "Ground truth", "base": "Base scan"}
DPI = 90


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def num(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def save(fig, out, name):
    os.makedirs(os.path.join(out, "figures"), exist_ok=True)
    path = os.path.join(out, "figures", name)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    print(f"plot_experiments: {path}", file=sys.stderr)


def datasets_of(rows):
    seen = []
    for r in rows:
        if r["dataset"] not in seen:
            seen.append(r["dataset"])
    return seen


def pair_errors(rows, dataset, methods, variant="default"):
    """{pair: {method: error_cm}} and the pair labels (base->new)."""
    per, labels = {}, {}
    for r in rows:
        if r["dataset"] == dataset and r["variant"] == variant and r["method"] in methods:
            p = int(r["pair"])
            per.setdefault(p, {})[r["method"]] = num(r["error_cm"])
            labels[p] = f'{r["base"]}-{r["new"]}'
    return per, labels


def plot_pair_bars(out, rows, methods, title_fmt):
    """Figures IV.7 / IV.11 / IV.14 / IV.16: per-pair mean point error, one colour per method."""
    for d in datasets_of(rows):
        per, labels = pair_errors(rows, d, methods)
        if not per:
            continue
        pairs = sorted(per)
        x = np.arange(len(pairs))
        width = 0.8 / len(methods)
        fig, ax = plt.subplots(figsize=(max(6, 0.45 * len(pairs) + 2), 3.6))
        for k, m in enumerate(methods):
            y = [max(per[p].get(m, math.nan), 0.05) for p in pairs]
            ax.bar(x + (k - (len(methods) - 1) / 2) * width, y, width, color=BAR[m], label=LABEL[m])
        inter = {int(r["pair"]) for r in rows if r["dataset"] == d and r["intersection"] == "1"}
        ax.set_xticks(x)
        ax.set_xticklabels([labels[p] + ("*" if p in inter else "") for p in pairs], rotation=60, fontsize=7)
        ax.set_yscale("log")
        ax.set_ylabel("mean point error (cm, log)")
        ax.set_xlabel("scan pair (* = intersection pair, from the true centerlines)")
        ax.set_title(title_fmt.format(dataset=d))
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, out, f"errors_{d}.png")


def plot_overlays(out, methods_order):
    """Figures IV.6 / IV.12 / IV.13 / IV.15 / IV.17-style top-down overlays, one panel per method."""
    index_path = os.path.join(out, "data", "overlays.json")
    if not os.path.exists(index_path):
        return
    with open(index_path) as f:
        index = json.load(f)
    for item in index:
        rows = read_csv(os.path.join(out, "data", item["file"]))
        layers = {}
        for r in rows:
            layers.setdefault(r["layer"], []).append((float(r["x"]), float(r["y"])))
        layers = {k: np.array(v) for k, v in layers.items()}
        methods = [m for m in methods_order if m in layers]
        allp = np.vstack([v for v in layers.values() if len(v)])
        span = np.ptp(allp, axis=0) + 1e-6
        width = 10.0
        height = min(4.5, max(1.6, width * span[1] / span[0]))
        fig, axes = plt.subplots(len(methods), 1, figsize=(width, height * len(methods) + 0.8), squeeze=False)
        for ax, m in zip(axes[:, 0], methods):
            for layer in ("base", "truth", m):
                p = layers.get(layer)
                if p is not None and len(p):
                    ax.scatter(p[:, 0], p[:, 1], s=0.3, color=OVERLAY[layer], label=LABEL[layer], rasterized=True)
            err = item.get("errors_cm", {}).get(m, math.nan)
            ax.set_title(f'{LABEL[m]}: {err:.1f} cm', fontsize=10)
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel("x (m, base frame)")
            ax.set_ylabel("y (m)")
            ax.legend(markerscale=12, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.suptitle(f'{item["dataset"]} scans {item["base"]}-{item["new"]} ({item["tag"]}), top down')
        save(fig, out, f'overlay_{item["tag"]}_{item["dataset"]}.png')


def plot_axis_study(out, rows, params):
    dets = params.get("detectors") or sorted({r["variant"] for r in rows})
    sets = datasets_of(rows)
    colours = plt.cm.tab10(np.linspace(0, 1, 10))
    fig, axes = plt.subplots(1, len(sets), figsize=(5 * len(sets), 4), squeeze=False)
    summary = {}
    for ax, d in zip(axes[0], sets):
        for k, det in enumerate(dets):
            xs, ys = [], []
            per_scan = {}
            fus = []
            for r in rows:
                if r["dataset"] != d or r["variant"] != det:
                    continue
                ab, an = num(r["axis_error_base_cm"]), num(r["axis_error_new_cm"])
                if not math.isnan(ab):
                    per_scan[r["base"]] = ab
                if not math.isnan(an):
                    per_scan[r["new"]] = an
                if r["method"] == "fusion":
                    fus.append(num(r["error_cm"]))
                    if not (math.isnan(ab) or math.isnan(an)):
                        xs.append(0.5 * (ab + an))
                        ys.append(max(num(r["error_cm"]), 0.05))
            ax.scatter(xs, ys, color=colours[k % 10], label=det, s=18)
            summary.setdefault(d, {})[det] = (np.mean(list(per_scan.values())) if per_scan else math.nan,
                                              np.median(fus) if fus else math.nan)
        ax.set_yscale("log")
        ax.set_xlabel("axis error of the pair's scans (cm)")
        ax.set_ylabel("fusion error (cm, log)")
        ax.set_title(d)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Does a better axis give a better registration?")
    save(fig, out, "axis_study.png")
    fig, axes = plt.subplots(1, len(sets), figsize=(5 * len(sets), 3.6), squeeze=False)
    for ax, d in zip(axes[0], sets):
        x = np.arange(len(dets))
        a = [summary[d].get(det, (math.nan, math.nan))[0] for det in dets]
        f = [summary[d].get(det, (math.nan, math.nan))[1] for det in dets]
        ax.bar(x - 0.2, a, 0.4, color="tab:gray", label="mean axis error (cm)")
        ax.bar(x + 0.2, f, 0.4, color=BAR["fusion"], label="median fusion error (cm)")
        ax.set_xticks(x)
        ax.set_xticklabels(dets, rotation=30, fontsize=8)
        ax.set_title(d)
        ax.legend(fontsize=7)
    save(fig, out, "axis_study_bars.png")


def plot_ablation(out, rows, params):
    sweeps = params.get("sweeps", [])
    sets = datasets_of(rows)
    if not sweeps or not sets:
        return
    d = sets[0]

    def stats(variant, method):
        v = [num(r["error_cm"]) for r in rows if r["dataset"] == d and r["variant"] == variant and r["method"] == method]
        v = [x for x in v if not math.isnan(x)]
        return (np.mean(v), np.median(v)) if v else (math.nan, math.nan)

    def draw(ax, s):
        values = s["values"]
        variants = ["default" if v == s["default"] else f'{s["key"]}={v}' for v in values]
        x = np.arange(len(values))
        for k, m in enumerate(("slide", "fusion")):
            mean = [stats(v, m)[0] for v in variants]
            med = [stats(v, m)[1] for v in variants]
            ax.bar(x + (k - 0.5) * 0.4, mean, 0.4, color=BAR[m], alpha=0.45, label=f"{LABEL[m]} mean")
            ax.plot(x + (k - 0.5) * 0.4, med, "o", color=BAR[m], label=f"{LABEL[m]} median")
        ax.set_xticks(x)
        ax.set_xticklabels([v + ("\n(default)" if v == s["default"] else "") for v in values], fontsize=7)
        ax.set_yscale("log")
        ax.set_title(s["key"], fontsize=9)
        ax.grid(axis="y", alpha=0.3)

    for s in sweeps:
        fig, ax = plt.subplots(figsize=(5, 3.4))
        draw(ax, s)
        ax.set_ylabel("mean point error (cm, log)")
        ax.legend(fontsize=7)
        save(fig, out, f'ablation_{s["key"].replace(".", "_")}.png')
    cols = 4
    rows_n = int(math.ceil(len(sweeps) / cols))
    fig, axes = plt.subplots(rows_n, cols, figsize=(3.6 * cols, 2.9 * rows_n), squeeze=False)
    for i, s in enumerate(sweeps):
        draw(axes[i // cols][i % cols], s)
    for j in range(len(sweeps), rows_n * cols):
        axes[j // cols][j % cols].axis("off")
    axes[0][0].legend(fontsize=6)
    fig.suptitle(f"Ablations on {d}: mean (bars) and median (dots) point error, cm, log scale")
    fig.tight_layout()
    save(fig, out, "ablation_all.png")


def plot_method_figures(out):
    data = os.path.join(out, "data")
    for path in sorted(glob.glob(os.path.join(data, "fig_points_*.csv"))):
        d = os.path.basename(path)[len("fig_points_"):-4]
        pts = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in read_csv(path)])
        axes_rows = read_csv(os.path.join(data, f"fig_axes_{d}.csv"))
        dets = []
        for r in axes_rows:
            if r["detector"] not in dets:
                dets.append(r["detector"])
        fig, axs = plt.subplots(2, 1, figsize=(8, 6.5))
        for ax, (i, j, name) in zip(axs, ((0, 1, "top (x-y)"), (0, 2, "side (x-z)"))):
            ax.scatter(pts[:, i], pts[:, j], s=0.2, color="0.6", rasterized=True)
            for det in dets:
                a = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in axes_rows if r["detector"] == det])
                style = dict(color="green", lw=1.2, ls="--", zorder=2) if det == "truth" else dict(lw=1.6, zorder=3)
                ax.plot(a[:, i], a[:, j], label=det, **style)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{d}: projection {name} with every detector's axis", fontsize=9)
        axs[0].legend(fontsize=7, ncol=3)
        save(fig, out, f"fig_projections_{d}.png")
        boxes_path = os.path.join(data, f"fig_boxes_{d}.csv")
        if os.path.exists(boxes_path):
            boxes = read_csv(boxes_path)
            fig, ax = plt.subplots(figsize=(8, 4))
            ax.scatter(pts[:, 0], pts[:, 1], s=0.2, color="0.6", rasterized=True)
            for k, b in enumerate(boxes):
                if k % 5:
                    continue
                c = np.array([num(b["cx"]), num(b["cy"])])
                t = np.array([num(b["tx"]), num(b["ty"])])
                t = t / (np.linalg.norm(t) or 1.0)
                n = np.array([-t[1], t[0]])
                h, r = 0.5 * num(b["length_m"]), num(b["radius_m"])
                corners = np.array([c + h * t + r * n, c - h * t + r * n, c - h * t - r * n, c + h * t - r * n, c + h * t + r * n])
                ax.plot(corners[:, 0], corners[:, 1], color="tab:blue" if b["valid"] == "1" else "tab:red", lw=0.6)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{d}: boxes along the axis (every 5th; red = too few points), top down", fontsize=9)
            save(fig, out, f"fig_boxes_{d}.png")
    for path in sorted(glob.glob(os.path.join(data, "fig_slide_image_*.csv"))):
        d = os.path.basename(path)[len("fig_slide_image_"):-4]
        rows = read_csv(path)
        rmax = next((num(r["value"]) for r in rows if r["kind"] == "meta"), 1.0)
        fig, axs = plt.subplots(1, 2, figsize=(9, 3.6))
        for ax, kind in zip(axs, ("raw", "blurred")):
            rr = [r for r in rows if r["kind"] == kind]
            if not rr:
                continue
            nt = max(int(r["rot"]) for r in rr) + 1
            nr = max(int(r["rad"]) for r in rr) + 1
            img = np.zeros((nr, nt))
            for r in rr:
                img[int(r["rad"]), int(r["rot"])] = num(r["value"])
            im = ax.imshow(img, origin="lower", aspect="auto", cmap="hot", extent=(0, 360, 0, rmax))
            ax.set_xlabel("theta (deg from gravity)")
            ax.set_ylabel("r (m)")
            what = "raw" if kind == "raw" else "blurred (sigma >= 2 radial bins)"
            ax.set_title(f"{what} slide image (thesis Fig. III.{7 if kind == 'raw' else 8})", fontsize=9)
            fig.colorbar(im, ax=ax)
        save(fig, out, f"fig_slide_images_{d}.png")
    for path in sorted(glob.glob(os.path.join(data, "fig_theta_*.csv"))):
        d = os.path.basename(path)[len("fig_theta_"):-4]
        rows = read_csv(path)
        if not rows:
            continue
        fig, ax = plt.subplots(figsize=(6, 3))
        ax.plot([num(r["s_m"]) for r in rows], [num(r["theta_deg"]) for r in rows], "o-")
        ax.set_xlabel("position along the new scan's axis (m)")
        ax.set_ylabel("theta (deg)")
        ax.set_title(f"{d}: roll theta per group of m images (thesis Fig. III.9)", fontsize=9)
        ax.grid(alpha=0.3)
        save(fig, out, f"fig_theta_{d}.png")
    for path in sorted(glob.glob(os.path.join(data, "fig_d_curve_*.csv"))):
        d = os.path.basename(path)[len("fig_d_curve_"):-4]
        rows = read_csv(path)
        curve = [r for r in rows if r["chosen"] in ("0", "1")]
        chosen = [num(r["d_m"]) for r in rows if r["chosen"] == "chosen_d"]
        if not curve:
            continue
        fig, ax = plt.subplots(figsize=(6, 3))
        ax.plot([num(r["d_m"]) for r in curve], [num(r["score"]) for r in curve], "-", color="tab:blue")
        for c in chosen:
            ax.axvline(c, color="tab:red", ls="--", label=f"chosen d = {c:.2f} m")
        ax.set_xlabel("d (m): offset of the new images along the base axis")
        ax.set_ylabel("mean image difference")
        ax.set_title(f"{d}: the d score curve of a match", fontsize=9)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save(fig, out, f"fig_d_curve_{d}.png")


def main():
    if len(sys.argv) != 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__, file=sys.stderr)
        return 2
    out = sys.argv[1]
    try:
        with open(os.path.join(out, "params.json")) as f:
            params = json.load(f)
        rows = read_csv(os.path.join(out, "results.csv"))
    except (OSError, ValueError) as e:
        print(f"plot_experiments: error: {out}: {e}", file=sys.stderr)
        return 1
    name = params.get("experiment")
    if name == "slide-vs-icp":
        plot_pair_bars(out, rows, ["slide", "icp"], "{dataset}: per-pair point error (thesis Fig. IV.7 / IV.11)")
        plot_overlays(out, ["slide", "icp"])
    elif name == "fusion":
        plot_pair_bars(out, rows, ["slide", "fusion", "icp"], "{dataset}: per-pair point error (thesis Fig. IV.14 / IV.16)")
        plot_overlays(out, ["fusion", "slide"])
    elif name == "axis-study":
        plot_axis_study(out, rows, params)
    elif name == "ablation":
        plot_ablation(out, rows, params)
    elif name == "figures":
        plot_method_figures(out)
    else:
        print(f"plot_experiments: error: {out}/params.json: unknown experiment '{name}'", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
