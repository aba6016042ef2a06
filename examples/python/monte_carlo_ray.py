"""The Monte Carlo of monte_carlo_dask.py on Ray: the same jobs (N simulated drives × M filter
variants), the same table.

    python examples/python/monte_carlo_ray.py                     # a local Ray, 2 CPUs
    python examples/python/monte_carlo_ray.py --address auto      # a running Ray cluster
    python examples/python/monte_carlo_ray.py --drives 4 --variants 2 --check-serial

Requires `pip install ray` beside navfuse.
"""

import argparse
import sys
import time
from pathlib import Path

import pandas as pd
import ray

sys.path.insert(0, str(Path(__file__).resolve().parent))
from monte_carlo_dask import OUTAGES, job, jobs, table  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=4)
    ap.add_argument("--variants", type=int, default=2)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--address", help="address of a running Ray cluster (default: start one here)")
    ap.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray")
    ap.add_argument("--check-serial", action="store_true")
    args = ap.parse_args()
    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=args.cpus, include_dashboard=False, log_to_driver=False)
    remote_job = ray.remote(num_cpus=1)(job)
    todo = jobs(args.drives, args.variants)
    print(f"{len(todo)} jobs on Ray: {args.drives} drives × {args.variants} variants, "
          f"{args.duration:.0f} s at {args.rate:.0f} Hz, outages {OUTAGES}")
    ray.get([remote_job.remote(99, "baseline", 30.0, args.rate) for _ in range(args.cpus)])  # warm up
    t = time.perf_counter()
    result = table(ray.get([remote_job.remote(s, v, args.duration, args.rate) for s, v in todo]))
    elapsed = time.perf_counter() - t
    with pd.option_context("display.width", 120, "display.precision", 4):
        print(result.to_string(index=False))
    print(f"Ray: {elapsed:.2f} s for {len(todo)} jobs")
    if args.check_serial:
        serial = table([job(s, v, args.duration, args.rate) for s, v in todo])
        pd.testing.assert_frame_equal(result, serial, check_exact=True)
        print("serial run in this process: identical table")
    ray.shutdown()


if __name__ == "__main__":
    main()
