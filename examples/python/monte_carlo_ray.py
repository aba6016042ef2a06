"""The Monte Carlo of monte_carlo_dask.py on Ray: the same tasks (N simulated drives, each
simulated once, × M filter variants run on its arrays), the same table.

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
from monte_carlo_dask import OUTAGES, drive, job, jobs, serial, table  # noqa: E402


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
    remote_drive = ray.remote(num_cpus=1)(drive)
    remote_job = ray.remote(num_cpus=1)(job)
    todo = jobs(args.drives, args.variants)
    print(f"{len(todo)} jobs on Ray: {args.drives} drives × {args.variants} variants, "
          f"{args.duration:.0f} s at {args.rate:.0f} Hz, outages {OUTAGES}")
    warm = remote_drive.remote(99, 30.0, args.rate)
    ray.get([remote_job.remote(warm, "baseline") for _ in range(args.cpus)])  # warm up
    t = time.perf_counter()
    drives = {s: remote_drive.remote(s, args.duration, args.rate) for s in dict.fromkeys(s for s, _ in todo)}
    result = table(ray.get([remote_job.remote(drives[s], v) for s, v in todo]))
    elapsed = time.perf_counter() - t
    with pd.option_context("display.width", 120, "display.precision", 4):
        print(result.to_string(index=False))
    print(f"Ray: {elapsed:.2f} s for {len(todo)} jobs")
    if args.check_serial:
        pd.testing.assert_frame_equal(result, serial(todo, args.duration, args.rate), check_exact=True)
        print("serial run in this process: identical table")
    ray.shutdown()


if __name__ == "__main__":
    main()
