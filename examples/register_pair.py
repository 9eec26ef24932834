#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Registers your own scan pair: prints T_base_new, the status and every verified hypothesis.

    python3 examples/register_pair.py base.pcd new.pcd [--method fusion] [--init T.txt]
                                      [--set min_fit=0.5 --set fusion.icp.max_iterations=10]
                                      [--aligned out.ply] [--json]

--set takes the PairConfig's own keys (dotted for nested structs; docs/python.md); values are read as
JSON (numbers, true/false, strings). --aligned writes the new scan moved into the base's frame.
"""
import argparse
import json
import sys

import numpy as np

import slidemap


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base")
    ap.add_argument("new")
    ap.add_argument("--method", default="fusion", choices=slidemap.pair_methods)
    ap.add_argument("--init", help="a file of 16 numbers: the 4x4 initial guess of T_base_new")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--aligned", help="write the new scan in the base's frame here (.pcd or .ply)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args()

    settings = {}
    for s in args.set:
        key, _, value = s.partition("=")
        try:
            settings[key] = json.loads(value)
        except json.JSONDecodeError:
            settings[key] = value
    init = np.loadtxt(args.init).reshape(4, 4) if args.init else None
    base, new = slidemap.read_cloud(args.base), slidemap.read_cloud(args.new)
    try:
        r = slidemap.register(base, new, method=args.method, init=init, **settings)
    except ValueError as e:
        sys.exit(f"register_pair: {e}")

    if args.aligned:
        T = r.transform
        moved = new.points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
        slidemap.write_cloud(args.aligned, moved, intensity=new.intensity)
    if args.json:
        out = {"status": r.status, "registered": r.registered, "message": r.message,
               "transform": r.transform.tolist(), "time_ms": r.time_ms,
               "hypotheses": [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in h.items()
                               if k in ("source", "transform", "fit", "free_space", "score", "chosen")}
                              for h in r.hypotheses]}
        print(json.dumps(out, indent=2))
    else:
        print(f"status: {r.status}" + (f" ({r.message})" if r.message else ""))
        print("T_base_new:")
        print(np.array2string(r.transform, precision=6, suppress_small=True))
        print(f"{'source':10s} {'fit':>6s} {'free':>6s} {'score':>6s}")
        for h in r.hypotheses:
            print(f"{h['source']:10s} {h['fit']:6.3f} {h['free_space']:6.3f} {h.get('score', float('nan')):6.3f}"
                  + ("  <- chosen" if h["chosen"] else ""))
        print(f"time: {r.time_ms['total']:.0f} ms")
    return 0 if r.registered else 1


if __name__ == "__main__":
    sys.exit(main())
