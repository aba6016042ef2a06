"""The Dask example as a checked example: 8 jobs (4 simulated drives × 2 filter variants) on a
LocalCluster of 2 workers give the same table, bit for bit, as the same jobs run one after
the other in this process; and a job on a drive's arrays gives the figures of the run on the
drive's files.

Skipped when dask[distributed] is not installed: CI installs only maturin, numpy, pandas and
pytest (`pip install "dask[distributed]"` to run it). Short drives (120 s at 50 Hz) keep it to
seconds.
"""

import importlib.util
import sys
import tempfile
from pathlib import Path

import pytest

distributed = pytest.importorskip(
    "dask.distributed", reason="dask[distributed] is not installed (not part of CI: pip install 'dask[distributed]')")

REPO = Path(__file__).resolve().parents[3]


EXAMPLES = REPO / "examples" / "python"


def example(monkeypatch):
    spec = importlib.util.spec_from_file_location("monte_carlo_dask", EXAMPLES / "monte_carlo_dask.py")
    mc = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "monte_carlo_dask", mc)
    spec.loader.exec_module(mc)
    return mc


def test_dask_8_jobs_on_2_workers_equal_a_serial_run(monkeypatch):
    mc = example(monkeypatch)
    todo = mc.jobs(4, 2)
    assert len(todo) == 8
    duration_s, rate_hz = 120.0, 50.0
    with mc.local_client(2) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        result, _ = mc.run_dask(client, todo, duration_s, rate_hz)
    assert len(result) == 8 and result["epochs"].min() > 0
    mc.check_identical(result, mc.serial(todo, duration_s, rate_hz))
    # Not a table of copies: the drives and the variants differ.
    assert result["h_rmse_m"].nunique() == 8


def test_job_on_the_drive_arrays_equals_the_run_on_its_files(monkeypatch):
    import navfuse

    mc = example(monkeypatch)
    duration_s, rate_hz = 120.0, 50.0
    d = mc.drive(3, duration_s, rate_hz)
    assert set(d["arrays"]) == set(mc.SOURCES)
    row = mc.job(d, "no-scale-factors")
    with tempfile.TemporaryDirectory() as tmp:
        sim = navfuse.simulate(tmp, mc.drive_config(duration_s, rate_hz), seed=3)
        r = navfuse.run(sim["scenario_path"], gnss_outages=mc.OUTAGES, updates=False, allow_degraded=True,
                        imu_model__estimate_scale_factors=False)
    m = r.summary["navfuse"]
    assert (row["epochs"], row["h_rmse_m"], row["v_rmse_m"]) == (r.summary["imu_epochs"], m["horizontal_rmse_m"],
                                                                  m["vertical_rmse_m"])
