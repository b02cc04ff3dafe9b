"""Wall and CPU time of one three-species DP solve at the default grid, without and with
implementation error (s_i = 0.3): ``python benchmarks/dp_timing.py [--model model3]``.

Numba compiles first on a coarse grid, so the times are the solves' own. Run it on an idle
machine; it prints the load average beside each time (the solves use two numba threads).
"""

from __future__ import annotations

import argparse
import os
import resource
import time

from pdgc_core.core.models import make_model
from pdgc_core.optimal import solve


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="model3")
    ap.add_argument("--impl-noise", type=float, default=0.3)
    args = ap.parse_args()
    specs = {
        "no implementation error": make_model(args.model),
        f"s_i = {args.impl_noise:g}": make_model(args.model, impl_noise=args.impl_noise),
    }
    for spec in specs.values():  # compile the kernels of both
        solve(spec, grid=(11, 11, 11))
    for name, spec in specs.items():
        cpu, wall = _cpu(), time.perf_counter()
        solve(spec)
        print(
            f"{args.model}, {name}: {time.perf_counter() - wall:.1f} s wall, "
            f"{_cpu() - cpu:.1f} CPU-s, load {os.getloadavg()[0]:.2f}"
        )


if __name__ == "__main__":
    main()
