#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Where a registration spends its time, from a sampled call-graph profile:

  perf record -F 997 --call-graph dwarf,8192 -o P slidemap-bench-length run --pair D --index 2 --method fusion --threads 1
  perf script -i P -F period,sym | profile_report.py

Each sample goes to the first rule (innermost caller first) that matches a frame of its stack; the
table gives each category's share of the samples spent inside register_pair (so file reading and the
bench's own partition re-timing are left out).
"""
import sys

# (category, substring of a frame's function name, optional substring an outer frame must contain)
RULES = [
    ("refine: verification (plane fit, full resolution)", "plane_fit_quality", None),
    ("refine: overlap fit (nearest neighbours)", "overlap_fit", None),
    ("refine: ICP normals / target", "IcpTarget::IcpTarget", None),
    ("refine: ICP iterations, nearest-neighbour queries", "KnnIndex::nearest", "align_icp"),
    ("refine: ICP iterations, the rest", "align_icp", None),
    ("refine: search tree over the full base (verification)", "KnnIndex::KnnIndex", "register_fusion"),
    ("refine: voxel grid", "voxel_downsample", "register_fusion"),
    ("axis: scale estimate (search tree over all points)", "estimate_scene_scale", None),
    ("axis: working cloud (voxel grid)", "working_cloud", None),
    ("axis: slices (box search tree build)", "BoxSearch::Impl::Impl", "slices_curve"),
    ("axis: slices (box queries)", "BoxSearch::query", "slices_curve"),
    ("axis: slices (sections, circle fits)", "slices_curve", None),
    ("axis: assess", "assess", "detect_axis"),
    ("axis: other", "detect_axis", None),
    ("slide images: box search tree build", "BoxSearch::Impl::Impl", "make_slide_images"),
    ("slide images: box queries", "BoxSearch::query", "make_slide_images"),
    ("slide images: histograms, blur, axis extension", "make_slide_images", None),
    ("compare", "compare_slide_images", None),
    ("transform", "extract_slide_transform", None),
    ("refine: other (overlap cut, hypotheses)", "register_fusion", None),
    ("other in register_pair", "register_pair", None),
]


def classify(stack):
    # stack: innermost first
    for name, sub, outer in RULES:
        for i, f in enumerate(stack):
            if sub in f and (outer is None or any(outer in g for g in stack[i + 1:])):
                return name
    return None


def main():
    counts, par, total, stack = {}, {}, 0, []

    def flush():
        nonlocal total
        if stack and any("register_pair" in f for f in stack):
            c = classify(stack) or "other in register_pair"
            counts[c] = counts.get(c, 0) + 1
            # Inside a TBB parallel_for body: work a second thread could share.
            if any("tbb::detail::d1::start_for" in f for f in stack):
                par[c] = par.get(c, 0) + 1
            total += 1

    for line in sys.stdin:
        s = line.strip()
        if not s:
            flush()
            stack = []
            continue
        parts = s.split(None, 1)
        if len(parts) == 2 and all(ch in "0123456789abcdef" for ch in parts[0].lower()) and not line[0].isdigit():
            stack.append(parts[1])
    flush()
    print(f"{total} samples inside register_pair\n")
    print("| where | share | of it inside parallel loops |\n|---|---:|---:|")
    order = [r[0] for r in RULES]
    for name in sorted(counts, key=lambda n: order.index(n) if n in order else 99):
        print(f"| {name} | {100.0 * counts[name] / total:.1f} % | {100.0 * par.get(name, 0) / counts[name]:.0f} % |")
    p = sum(par.values()) / total
    print(f"\nInside TBB parallel loops: {100 * p:.0f} % of the samples; Amdahl's bound for 2 threads: "
          f"{1 / ((1 - p) + p / 2):.2f}x (for a one-thread profile).")


if __name__ == "__main__":
    main()
