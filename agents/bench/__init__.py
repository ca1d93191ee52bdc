"""``zennet bench``: benchmarks measured as ratios within one run, printed and written as JSON.

A leaf: nothing in the runtime imports it (the ``zennet`` command calls :func:`main` for ``zennet
bench`` only). Suites, one module each: :mod:`design`, :mod:`network` (with the bare transport
process :mod:`probe`), :mod:`emulation`, :mod:`soak`, :mod:`peers`; :mod:`trend` fits the memory
series they read.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(args: argparse.Namespace) -> int:
    say = print
    if args.suite == "emulation":
        from agents.bench.emulation import bench_emulation

        result = bench_emulation(args.quick, say)
    elif args.suite == "peers":
        from agents.bench.peers import bench_peers

        result = bench_peers(args.quick, say)
    elif args.suite == "soak":
        from agents.bench.soak import bench_soak

        result = bench_soak(args.quick, say, rerun=getattr(args, "rerun", None) or "save",
                            duration=getattr(args, "duration", None))
    elif args.suite == "network":
        from agents.bench.network import bench_network

        result = bench_network(args.quick, say)
    else:
        from agents.bench.design import bench_designer

        result = bench_designer(args.quick, say)
    out = Path(args.output or f"bench-{args.suite}.json")
    out.write_text(json.dumps(result, indent=2, default=float) + "\n")
    say(f"wrote {out}")
    return 0
