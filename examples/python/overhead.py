"""The Python package's overhead against the CLI on the 1 h / 200 Hz KF-GINS-style job.

    python examples/python/overhead.py [--rounds 3] [--data DIR]

Simulates (once, into DIR, default target/py-bench/60min) the built-in ICM-20602 drive
repeated to 3600 s at 200 Hz with its KF-GINS configuration (as benches/full_job.rs), then
alternates, each round: `navfuse run kf-gins.yaml --out A` (wall time of the process) and
`navfuse.run(kf-gins.yaml, out_dir=B)` in this process (wall time of the call; the same
outputs are written), and the time to load `Result.solution` (720 000 × 45 values) as a
DataFrame. Prints the minimum over the rounds and the overhead.
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import navfuse  # noqa: E402
from monte_carlo_dask import drive_config  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--data", default=str(REPO / "target" / "py-bench" / "60min"))
    ap.add_argument("--cli", default=str(REPO / "target" / "release" / "navfuse"))
    args = ap.parse_args()
    data = Path(args.data)
    cfg = data / "kf-gins.yaml"
    if not cfg.exists():
        sim = navfuse.simulate(data, drive_config(3600.0, 200.0), seed=1)
        print(f"simulated {sim['imu_samples']} IMU samples into {data}")
    out = data.parent / "out"
    cli_t, py_t, py_upd_t, load_t = [], [], [], []
    for k in range(args.rounds):
        t = time.perf_counter()
        subprocess.run([args.cli, "run", str(cfg), "--out", str(out / "cli")], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cli_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        r = navfuse.run(cfg, out_dir=out / "py", updates=False, allow_degraded=True)
        py_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        navfuse.run(cfg, out_dir=out / "py-upd", updates=True, allow_degraded=True)
        py_upd_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        n = len(r.solution)
        load_t.append(time.perf_counter() - t)
        print(f"round {k}: CLI {cli_t[-1]:.3f} s, navfuse.run {py_t[-1]:.3f} s, with updates "
              f"{py_upd_t[-1]:.3f} s, solution DataFrame ({n} rows) {load_t[-1]:.3f} s", flush=True)
    c, p, u = min(cli_t), min(py_t), min(py_upd_t)
    print(f"min: CLI {c:.3f} s, navfuse.run {p:.3f} s ({100 * (p - c) / c:+.1f} %), with per-update "
          f"records {u:.3f} s ({100 * (u - c) / c:+.1f} %), loading the solution {min(load_t):.3f} s")
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
