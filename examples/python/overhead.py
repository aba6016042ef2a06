"""The Python package's overhead per run against the CLI on the 1 h / 200 Hz KF-GINS job.

    python examples/python/overhead.py [--rounds 3] [--data DIR]

The job is that of BENCHMARKS.md §2 ("full job"): the built-in ICM-20602 drive stretched to
3600 s at 200 Hz, GNSS at 1 Hz, run from its KF-GINS configuration with outputs at every IMU
epoch (719 999 epochs). Its dataset is `target/full-job/60min/` — the one `cargo bench
--bench full_job` simulates; when it is not there this script simulates it there, with the
same configuration (`drive_config(3600, 200)`, the built-in seed), so that either command
makes it and both reuse it.

Each round, back to back:
- `navfuse run kf-gins.yaml --out A` (the CLI: wall time of the process);
- `navfuse.run(kf-gins.yaml, out_dir=B)` in this process (wall time of the call; the same
  files are written, so the difference is the Python overhead per run);
- `navfuse.run(kf-gins.yaml)` with no out_dir: nothing written, the solution kept in memory
  and returned as a DataFrame (the time includes building it);
- the time to load `Result.solution` of the run with files (719 999 rows; 0 when the
  configuration writes no `solution.csv`).

Prints the minimum over the rounds and the overheads against the CLI (target ≤ 5 %), and
beside the wall times the CPU seconds (user + system) of each (the CLI's from its rusage, the
calls' from this process's), which a loaded machine changes less than the wall time.
"""

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import navfuse  # noqa: E402
from monte_carlo_dask import drive_config  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def dataset(data: Path) -> Path:
    """The KF-GINS configuration of the 1 h job, simulated into `data` when missing (as
    benches/full_job.rs does: same drive, same name, the built-in seed)."""
    cfg = data / "kf-gins.yaml"
    if not cfg.exists():
        c = drive_config(3600.0, 200.0)
        c["name"] = "sim-icm20602-drive-3600s"
        t = time.perf_counter()
        sim = navfuse.simulate(data, c)
        print(f"simulated {sim['imu_samples']} IMU samples into {data} in {time.perf_counter() - t:.1f} s",
              flush=True)
    return cfg


def children_cpu_s() -> float:
    """User + system CPU seconds of the finished child processes."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def self_cpu_s() -> float:
    """User + system CPU seconds of this process (all its threads)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--data", default=str(REPO / "target" / "full-job" / "60min"))
    ap.add_argument("--out", default=str(REPO / "target" / "py-bench" / "out"), help="output folders")
    ap.add_argument("--cli", default=str(REPO / "target" / "release" / "navfuse"))
    args = ap.parse_args()
    cfg = dataset(Path(args.data))
    out = Path(args.out)
    cli_t, py_t, mem_t, load_t = [], [], [], []
    cli_c, py_c, mem_c = [], [], []
    n_mem = 0
    for k in range(args.rounds):
        t, c = time.perf_counter(), children_cpu_s()
        subprocess.run([args.cli, "run", str(cfg), "--out", str(out / "cli")], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cli_t.append(time.perf_counter() - t)
        cli_c.append(children_cpu_s() - c)
        t, c = time.perf_counter(), self_cpu_s()
        r = navfuse.run(cfg, out_dir=out / "py", updates=False, allow_degraded=True)
        py_t.append(time.perf_counter() - t)
        py_c.append(self_cpu_s() - c)
        t, c = time.perf_counter(), self_cpu_s()
        m = navfuse.run(cfg, updates=False, allow_degraded=True)
        n_mem = len(m.solution)
        mem_t.append(time.perf_counter() - t)
        mem_c.append(self_cpu_s() - c)
        del m
        t = time.perf_counter()
        # The KF-GINS configuration may write no solution.csv (output.csv: false).
        n = len(r.solution) if (out / "py" / "solution.csv").exists() else 0
        load_t.append(time.perf_counter() - t)
        print(f"round {k}: CLI {cli_t[-1]:.3f} s (CPU {cli_c[-1]:.3f} s), navfuse.run(out_dir) {py_t[-1]:.3f} s "
              f"(CPU {py_c[-1]:.3f} s), in memory {mem_t[-1]:.3f} s (CPU {mem_c[-1]:.3f} s, {n_mem} rows), "
              f"loading the solution file ({n} rows) {load_t[-1]:.3f} s", flush=True)
    c, p, m = min(cli_t), min(py_t), min(mem_t)
    print(f"min over {args.rounds} rounds: CLI {c:.3f} s, navfuse.run(out_dir) {p:.3f} s "
          f"(overhead {100 * (p - c) / c:+.1f} %, target ≤ 5 %), in memory {m:.3f} s ({100 * (m - c) / c:+.1f} %), "
          f"loading solution.csv {min(load_t):.3f} s")
    cc, pc, mc = min(cli_c), min(py_c), min(mem_c)
    print(f"CPU seconds, min over rounds: CLI {cc:.3f} s, navfuse.run(out_dir) {pc:.3f} s ({100 * (pc - cc) / cc:+.1f} %), "
          f"in memory {mc:.3f} s ({100 * (mc - cc) / cc:+.1f} %)")
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
