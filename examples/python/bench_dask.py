"""Benchmark: the same 8 Monte Carlo jobs on a Dask LocalCluster of 1 worker and of 2 workers.

    python examples/python/bench_dask.py [--rounds 3] [--duration 600] [--rate 100]

The jobs are those of `monte_carlo_dask.py` (4 simulated drives × 2 filter variants: one task
per drive simulating it, one per job running the variant on the drive's arrays with GNSS
outages). Each cluster has processes of one thread each (`threads_per_worker=1`) and is warmed
(a short drive and job on every worker) before it is timed. Each round times the 8 jobs on 1
worker then on 2 workers, back to back; the minimum over the rounds is reported, with the
speed-up (target ≥ 1.7× on 2 cores), and every table is checked identical, bit for bit, to the
first one and to a serial run in this process. Beside the wall time, each batch's CPU seconds
(user + system) of the workers and of this process (client and scheduler) are printed: on a
loaded machine they show where the time went when the wall times do not. Run it on a quiet
machine: on a loaded one the seconds are indicative only.

Requires `pip install "dask[distributed]"` beside navfuse.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import monte_carlo_dask as mc  # noqa: E402  (its local_client uploads it to the workers)


def cpu_s() -> float:
    """User + system CPU seconds of the calling process (all its threads)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def workers_cpu_s(client) -> dict:
    """The CPU seconds of each of the client's workers (by address)."""
    return client.run(cpu_s)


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
    cpu = {1: [], 2: []}
    first = None
    try:
        for c in clients.values():
            mc.warm(c, args.rate)
        for k in range(args.rounds):
            for w, c in clients.items():
                wc, mc0 = workers_cpu_s(c), cpu_s()
                result, t = mc.run_dask(c, todo, args.duration, args.rate)
                times[w].append(t)
                per_worker = [v - wc[a] for a, v in workers_cpu_s(c).items()]
                cpu[w].append((sum(per_worker), cpu_s() - mc0, max(per_worker)))
                if first is None:
                    first = result
                else:
                    mc.check_identical(first, result)
            print(f"round {k}: 1 worker {times[1][-1]:.2f} s, 2 workers {times[2][-1]:.2f} s "
                  f"({times[1][-1] / times[2][-1]:.2f}×); CPU s of the workers (busiest) / this process: "
                  f"1 worker {cpu[1][-1][0]:.2f} / {cpu[1][-1][1]:.2f}, 2 workers {cpu[2][-1][0]:.2f} "
                  f"({cpu[2][-1][2]:.2f}) / {cpu[2][-1][1]:.2f}; load average {os.getloadavg()[0]:.1f}", flush=True)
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
