"""Monte Carlo on Dask: N simulated drives × M filter variants, one table of RMSE and drift.

    python examples/python/monte_carlo_dask.py                      # LocalCluster, 2 workers
    python examples/python/monte_carlo_dask.py --scheduler tcp://host:8786
    python examples/python/monte_carlo_dask.py --drives 4 --variants 2 --workers 2 --compare-workers 1

Two kinds of tasks:
- `drive(seed)`: simulates one drive (deterministic from the seed) into a temporary folder of
  the worker and returns it in memory — the scenario and the arrays of its sources (IMU, GNSS,
  reference, speed), the files read back number for number (`navfuse.read_table`);
- `job(drive, variant)`: runs one variant on those arrays (`navfuse.run_arrays`, GNSS outages,
  nothing written, no solution kept) and returns one row: horizontal and vertical RMSE
  against the truth, and the mean of the maximum horizontal drift inside the outages.

So each drive is simulated once, not once per variant (the simulation costs about twice a run
at 600 s / 100 Hz), and the jobs of a drive run where Dask has its arrays (or Dask moves them:
about 4 MB). A run on the arrays equals the run on the files. The GIL is released while navfuse
runs, but the workers are processes (one thread each) so that the runs do not share an
interpreter; the LocalCluster's workers run without Dask's statistical profiler (a thread that
samples every task's stack every 10 ms: CPU taken from the runs on a machine with as many
cores as workers — set `DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False` on the workers of a
real cluster for the same).

By default (8 jobs: 4 drives × 2 variants) the same jobs are then run one after the other in
this process and the table is checked identical (same numbers, bit for bit;
`--no-check-serial` to skip). `--compare-workers K` times the same jobs on a LocalCluster of
K workers too and prints the speed-up (`bench_dask.py` is the benchmark).
`crates/navfuse-py/tests/test_dask_example.py` runs this check (skipped without dask).

Requires `pip install "dask[distributed]"` beside navfuse.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from typing import Any, Dict, List, Tuple

import pandas as pd

import navfuse

#: Filter variants: scenario overrides by dotted key (see navfuse.run).
VARIANTS: Dict[str, Dict[str, Any]] = {
    "baseline": {},
    "no-scale-factors": {"imu_model.estimate_scale_factors": False},
    "gnss-gate-0.999": {"measurements.0.gnss_position.gate_probability": 0.999},
    "bias-std-x2": {"imu_model.corr_time_h": 0.5},
}

#: GNSS outages of every run: FIRST,PERIOD,DURATION (s), as `navfuse run --gnss-outages`.
OUTAGES = "100,150,30"


def drive_config(duration_s: float, rate_hz: float) -> Dict[str, Any]:
    """The built-in simulated drive, its segments repeated up to `duration_s`, cut at the last
    stop and completed by a static period (as benches/full_job.rs)."""
    cfg = navfuse.default_simulation()
    segs = cfg["trajectory"]["segments"]
    out, t = [segs[0]], _duration(segs[0])
    at_rest = (1, t)
    full = False
    while not full:
        for s in segs[1:]:
            if t + _duration(s) > duration_s:
                full = True
                break
            t += _duration(s)
            out.append(s)
            if next(iter(s)) in ("stop", "static"):
                at_rest = (len(out), t)
    out = out[: at_rest[0]]
    if duration_s > at_rest[1]:
        out.append({"static": {"duration_s": duration_s - at_rest[1]}})
    cfg["trajectory"]["segments"] = out
    cfg["imu"]["rate_hz"] = rate_hz
    cfg["name"] = f"mc-{duration_s:.0f}s-{rate_hz:.0f}hz"
    return cfg


def _duration(seg: Dict[str, Any]) -> float:
    (body,) = seg.values()
    return float(body["duration_s"])


#: The data sources of a simulated drive's scenario that `drive` reads into arrays.
SOURCES = ("imu", "gnss", "reference", "speed")


def drive(seed: int, duration_s: float, rate_hz: float) -> Dict[str, Any]:
    """Simulates drive `seed` and returns it in memory: `{"seed", "scenario", "arrays"}`, the
    scenario (a `navfuse.Scenario`) and the arrays of its data sources (nothing stays on disk)."""
    with tempfile.TemporaryDirectory(prefix=f"navfuse-mc-{seed}-") as d:
        sim = navfuse.simulate(d, drive_config(duration_s, rate_hz), seed=seed)
        scenario = navfuse.Scenario.load(sim["scenario_path"])
        data = scenario.to_dict()["data"]
        # Read as the pipeline reads the files: the run on the arrays is the run on the files.
        arrays = {k: navfuse.read_table(os.path.join(d, data[k]["path"])) for k in SOURCES if data.get(k)}
    return {"seed": seed, "scenario": scenario, "arrays": arrays}


def job(d: Dict[str, Any], variant: str) -> Dict[str, Any]:
    """One drive (from `drive`) × one variant → one row of the table."""
    overrides = {k.replace(".", "__"): v for k, v in VARIANTS[variant].items()}
    r = navfuse.run_arrays(d["scenario"], **d["arrays"], gnss_outages=OUTAGES, updates=False,
                           allow_degraded=True, solution=False, **overrides)
    m, o = r.summary["navfuse"], r.summary.get("outages") or {}
    return {
        "seed": d["seed"],
        "variant": variant,
        "epochs": r.summary["imu_epochs"],
        "h_rmse_m": m["horizontal_rmse_m"],
        "v_rmse_m": m["vertical_rmse_m"],
        "outage_max_drift_mean_m": (o.get("max_horizontal_m") or {}).get("mean", float("nan")),
        "trusted": r.summary["integrity"]["trusted"],
    }


def jobs(drives: int, variants: int) -> List[Tuple[int, str]]:
    names = list(VARIANTS)[:variants]
    return [(seed, v) for seed in range(1, drives + 1) for v in names]


def table(rows: List[Dict[str, Any]]) -> pd.DataFrame:
    return pd.DataFrame(rows).sort_values(["variant", "seed"], kind="stable").reset_index(drop=True)


def run_dask(client: Any, todo: List[Tuple[int, str]], duration_s: float, rate_hz: float) -> Tuple[pd.DataFrame, float]:
    """The jobs on `client`: one `drive` task per seed, one `job` task per (seed, variant) on
    its drive's future; returns the table and the wall time.

    The drives are dealt round-robin to the workers (sorted by address) and each drive's jobs
    run where the drive is: the jobs of this example cost the same, so that splits the work
    evenly and no drive's arrays (≈ 4 MB each) travel between workers. Left to the scheduler,
    the busiest of 2 workers did 52–57 % of the work (BENCHMARKS.md §9).
    """
    t = time.perf_counter()
    workers = sorted(client.scheduler_info()["workers"])
    seeds = list(dict.fromkeys(s for s, _ in todo))
    home = {s: [workers[i % len(workers)]] for i, s in enumerate(seeds)}
    drives = {s: client.submit(drive, s, duration_s, rate_hz, pure=False, workers=home[s]) for s in seeds}
    futures = [client.submit(job, drives[s], v, pure=False, workers=home[s]) for s, v in todo]
    rows = client.gather(futures)
    return table(rows), time.perf_counter() - t


def local_client(workers: int) -> Any:
    import dask
    from dask.distributed import Client, LocalCluster

    # The workers take the configuration in force when they are started.
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    if __name__ != "__main__":
        # Imported (bench_dask.py, the test): the workers import the jobs' module by name.
        client.upload_file(__file__)
    return client


def warm_here(rate_hz: float) -> int:
    """A short drive and job here (imports, first run)."""
    job(drive(99, 30.0, rate_hz), "baseline")
    return os.getpid()


def warm(client: Any, rate_hz: float) -> None:
    """A short drive and job on every worker (imports, first run) before anything is timed."""
    client.run(warm_here, rate_hz)


def serial(todo: List[Tuple[int, str]], duration_s: float, rate_hz: float) -> pd.DataFrame:
    """The same jobs one after the other in this process (each drive simulated once)."""
    drives = {s: drive(s, duration_s, rate_hz) for s in dict.fromkeys(s for s, _ in todo)}
    return table([job(drives[s], v) for s, v in todo])


def check_identical(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """The two tables hold the same rows and numbers, bit for bit (AssertionError otherwise)."""
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=4, help="simulated drives (seeds 1..N)")
    ap.add_argument("--variants", type=int, default=2, help=f"filter variants (first M of {list(VARIANTS)})")
    ap.add_argument("--duration", type=float, default=600.0, help="drive duration (s)")
    ap.add_argument("--rate", type=float, default=100.0, help="IMU rate (Hz)")
    ap.add_argument("--scheduler", help="address of a running dask scheduler (default: a LocalCluster)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers")
    ap.add_argument("--compare-workers", type=int, help="also time a LocalCluster of K workers")
    ap.add_argument("--check-serial", action=argparse.BooleanOptionalAction, default=True,
                    help="check against a serial run in this process (default: on)")
    args = ap.parse_args()
    from dask.distributed import Client

    todo = jobs(args.drives, args.variants)
    print(f"{len(todo)} jobs: {args.drives} drives × {args.variants} variants, "
          f"{args.duration:.0f} s at {args.rate:.0f} Hz, outages {OUTAGES}")
    timings = {}
    client = Client(args.scheduler) if args.scheduler else local_client(args.workers)
    with client:
        warm(client, args.rate)
        result, timings[args.workers] = run_dask(client, todo, args.duration, args.rate)
    if args.compare_workers and not args.scheduler:
        with local_client(args.compare_workers) as c:
            warm(c, args.rate)
            other, timings[args.compare_workers] = run_dask(c, todo, args.duration, args.rate)
        check_identical(result, other)
    with pd.option_context("display.width", 120, "display.precision", 4):
        print(result.to_string(index=False))
        print(result.groupby("variant")[["h_rmse_m", "v_rmse_m", "outage_max_drift_mean_m"]].mean())
    for w, t in sorted(timings.items()):
        print(f"{w} worker(s): {t:.2f} s for {len(todo)} jobs")
    if len(timings) == 2:
        (w1, t1), (w2, t2) = sorted(timings.items())
        print(f"speed-up {w2} vs {w1} worker(s): {t1 / t2:.2f}×")
    if args.check_serial:
        t = time.perf_counter()
        check_identical(result, serial(todo, args.duration, args.rate))
        print(f"serial run in this process: identical table ({time.perf_counter() - t:.2f} s)")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
