"""Benchmark: the same 8 Monte Carlo jobs on a Dask LocalCluster of 1 worker and of 2 workers.

    python examples/python/bench_dask.py [--rounds 3] [--duration 600] [--rate 100]

The jobs are those of `monte_carlo_dask.py` (4 simulated drives × 2 filter variants, each job
simulating its drive and running the variant with GNSS outages). Each cluster has processes
of one thread each (`threads_per_worker=1`) and is warmed (one short job per worker) before
it is timed. Each round times the 8 jobs on 1 worker then on 2 workers, back to back; the
minimum over the rounds is reported, with the speed-up (target ≥ 1.7× on 2 cores), and every
table is checked identical, bit for bit, to the first one and to a serial run in this
process. Run it on a quiet machine: on a loaded one the seconds are indicative only.

Requires `pip install "dask[distributed]"` beside navfuse.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import monte_carlo_dask as mc  # noqa: E402  (its local_client uploads it to the workers)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--drives", type=int, default=4)
    ap.add_argument("--variants", type=int, default=2)
    ap.add_argument("--duration", type=float, default=600.0, help="drive duration (s)")
    ap.add_argument("--rate", type=float, default=100.0, help="IMU rate (Hz)")
    args = ap.parse_args()
    todo = mc.jobs(args.drives, args.variants)
    print(f"{len(todo)} jobs: {args.drives} drives × {args.variants} variants, {args.duration:.0f} s at "
          f"{args.rate:.0f} Hz; load average {os.getloadavg()[0]:.1f}", flush=True)
    clients = {w: mc.local_client(w) for w in (1, 2)}
    times = {1: [], 2: []}
    first = None
    try:
        for c in clients.values():
            mc.warm(c, args.rate)
        for k in range(args.rounds):
            for w, c in clients.items():
                result, t = mc.run_dask(c, todo, args.duration, args.rate)
                times[w].append(t)
                if first is None:
                    first = result
                else:
                    mc.check_identical(first, result)
            print(f"round {k}: 1 worker {times[1][-1]:.2f} s, 2 workers {times[2][-1]:.2f} s "
                  f"({times[1][-1] / times[2][-1]:.2f}×)", flush=True)
    finally:
        for c in clients.values():
            c.close()
            c.cluster.close()
    t = time.perf_counter()
    mc.check_identical(first, mc.serial(todo, args.duration, args.rate))
    serial_s = time.perf_counter() - t
    t1, t2 = min(times[1]), min(times[2])
    print(f"min over {args.rounds} rounds: 1 worker {t1:.2f} s, 2 workers {t2:.2f} s, speed-up {t1 / t2:.2f}× "
          f"(target ≥ 1.7×); serial in this process {serial_s:.2f} s; all tables identical")
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
