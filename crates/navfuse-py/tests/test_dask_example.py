"""The Dask example as a checked example: 8 jobs (4 simulated drives × 2 filter variants) on a
LocalCluster of 2 workers give the same table, bit for bit, as the same jobs run one after
the other in this process.

Skipped when dask[distributed] is not installed: CI installs only maturin, numpy, pandas and
pytest (`pip install "dask[distributed]"` to run it). Short drives (120 s at 50 Hz) keep it to
seconds.
"""

import importlib.util
import sys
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
