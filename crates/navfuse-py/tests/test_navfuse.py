"""Tests of the Python package navfuse (run by scripts/test-all.sh after the Rust tests).

Short simulated drives (95 s at 100 Hz) and one recorded Kingston comparison (skipped
without the drive, a failure under CI=true).
"""

import hashlib
import json
import os
import pickle
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import navfuse

REPO = Path(__file__).resolve().parents[3]
CLI = Path(os.environ.get("NAVFUSE_BIN", REPO / "target" / "release" / "navfuse"))

SHORT_DRIVE = """
seed: 7
gps_week: 2200
start_sow_s: 300000
trajectory:
  start_lat_lon_deg_h_m: [30.5, 114.3, 25.0]
  initial_heading_deg: 45
  segments:
    - static: { duration_s: 20 }
    - accelerate: { duration_s: 10, accel_mps2: 1.0 }
    - turn: { duration_s: 30, yaw_rate_deg_per_s: 3 }
    - climb: { duration_s: 20, grade: 0.05 }
    - stop: { duration_s: 15 }
imu: { rate_hz: 100, grade: icm20602 }
gnss: { rate_hz: 1, pos_std_ned_m: [0.3, 0.3, 0.6], outages_start_duration_s: [[40, 10]] }
"""


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("drive")
    return navfuse.simulate(d, SHORT_DRIVE)


def kingston():
    d = Path(os.environ.get("NAVFUSE_DATA", REPO.parent / "shared" / "data")) / "kingston2008-navinst"
    for cand in [d, REPO.parents[1] / "shared" / "data" / "kingston2008-navinst", Path("/work/shared/data/kingston2008-navinst")]:
        if (cand / "imu_10hz.txt").is_file():
            return cand
    if os.environ.get("CI") == "true":
        pytest.fail("the Kingston drive is missing (CI=true)")
    pytest.skip("the Kingston drive is not here")


def read_text_table(path):
    return pd.read_csv(path, sep=r"\s+", comment="#", header=None).to_numpy()


def test_run_equals_files_and_cli(drive, tmp_path):
    r = navfuse.run(drive["scenario_path"], out_dir=tmp_path / "py")
    out = Path(r.output_dir)
    # The DataFrame is solution.csv, number for number, with its column names.
    pd.testing.assert_frame_equal(r.solution, pd.read_csv(out / "solution.csv"))
    assert r.summary == json.loads((out / "summary.json").read_text())
    assert r.summary["navfuse"]["horizontal_rmse_m"] < 5.0
    assert len(r.solution) == r.summary["imu_epochs"]
    # The CLI on the same scenario gives the same figures.
    if not CLI.is_file():
        pytest.skip(f"{CLI} not built")
    subprocess.run([str(CLI), "run", drive["scenario_path"], "--out", str(tmp_path / "cli")], check=True,
                   capture_output=True)
    cli = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert cli["navfuse"] == r.summary["navfuse"]
    assert cli["final_imu_errors"] == r.summary["final_imu_errors"]
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "cli" / "solution.csv"), r.solution)


# Runs `navfuse.run` and `navfuse.run_arrays` with no out_dir in a fresh interpreter whose
# current folder and TMPDIR are empty folders, and prints a digest of each solution.
NO_FILES_SCRIPT = """
import hashlib, json, sys
import numpy as np, pandas as pd
import navfuse
scenario, imu, gnss = sys.argv[1:4]
table = lambda p: pd.read_csv(p, sep=r"\\s+", comment="#", header=None).to_numpy()
digest = lambda df: [list(df.columns), len(df), hashlib.sha256(np.ascontiguousarray(df.to_numpy(np.float64)).tobytes()).hexdigest()]
a = navfuse.run(scenario, updates=False)
b = navfuse.run_arrays(scenario, imu=table(imu), gnss=table(gnss), updates=False)
print(json.dumps({"run": digest(a.solution), "arrays": digest(b.solution), "dirs": [a.output_dir, b.output_dir]}))
"""


def tree(d):
    return sorted((str(p.relative_to(d)), p.stat().st_size, p.stat().st_mtime_ns) for p in Path(d).rglob("*"))


def test_no_out_dir_writes_nothing_and_equals_the_file_run(drive, tmp_path):
    work, tmp = tmp_path / "cwd", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    drive_dir = Path(drive["scenario_path"]).parent
    before = tree(drive_dir)
    env = {**os.environ, "TMPDIR": str(tmp), "TEMP": str(tmp), "TMP": str(tmp)}
    p = subprocess.run([sys.executable, "-c", NO_FILES_SCRIPT, drive["scenario_path"], drive["imu_path"],
                        drive["gnss_path"]], cwd=work, env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    # Nothing written: not in the current folder, not in TMPDIR, not beside the data.
    assert list(work.iterdir()) == [] and list(tmp.iterdir()) == []
    assert tree(drive_dir) == before
    assert got["dirs"] == [None, None]
    # The in-memory solutions (from the files, from the arrays) are solution.csv to the last digit.
    files = navfuse.run(drive["scenario_path"], out_dir=tmp_path / "out", updates=False).solution
    want = [list(files.columns), len(files),
            hashlib.sha256(np.ascontiguousarray(files.to_numpy(np.float64)).tobytes()).hexdigest()]
    assert got["run"] == want and got["arrays"] == want


def test_run_arrays_errors_name_the_array_and_row(drive):
    imu = read_text_table(drive["imu_path"])
    gnss = read_text_table(drive["gnss_path"])
    sc = drive["scenario_path"]

    def message(**arrays):
        with pytest.raises(navfuse.NavfuseError) as e:
            navfuse.run_arrays(sc, **{"imu": imu, "gnss": gnss, **arrays}, updates=False)
        msg = str(e.value)
        assert "\n" not in msg
        return msg

    bad = imu.copy()
    bad[11, 2] = np.nan
    m = message(imu=bad)
    assert m.startswith("imu array row 11: column 'dtheta_y'") and "finite" in m, m
    back = imu.copy()
    back[20, 0] = back[18, 0]
    m = message(imu=back)
    assert m.startswith("imu array row 20:") and "backwards" in m, m
    g = gnss.copy()
    g[3, 1] = np.inf
    assert message(gnss=g).startswith("gnss array row 3:"), message(gnss=g)
    assert "too few columns" in message(imu=imu[:, :4])
    assert message(imu=imu[:, 0]) == "imu array: a 2-D array (rows × the file's columns) is needed, not 1-D"
    assert message(imu=[["a", "b"]]).startswith("imu array: not numbers")
    # Units: rates declared as increments are caught as for a file (the specific force check).
    m = message(imu=np.column_stack([imu[:, 0], imu[:, 1:] * 100.0]))
    assert "accel" in m or "rate" in m, m


def test_updates_and_imu_errors(drive):
    r = navfuse.run(drive["scenario_path"])
    u = r.updates
    for m in r.summary["measurements"]:
        rows = u[u["measurement"] == m["name"]]
        assert rows["accepted"].sum() == m["accepted"], m["name"]
        assert (~rows["accepted"]).sum() == m["rejected"], m["name"]
        assert np.isclose(rows.loc[rows["accepted"], "nis"].sum(), m["nis_sum_accepted"], rtol=1e-12)
    assert (u["t_s"].diff().dropna() >= 0).all()
    e = r.imu_errors
    assert e.columns[0] == "t_s" and "gyro_bias_z_deg_per_h" in e and "sigma_accel_bias_x_mgal" in e
    g = r.summary["final_imu_errors"]["gyro_bias_deg_per_h"]
    assert np.allclose(e.iloc[-1][["gyro_bias_x_deg_per_h", "gyro_bias_y_deg_per_h", "gyro_bias_z_deg_per_h"]],
                       g, atol=1e-3)
    assert navfuse.run(drive["scenario_path"], updates=False).updates is None


def test_run_arrays_equals_files_simulated(drive):
    r_files = navfuse.run(drive["scenario_path"])
    r_arrays = navfuse.run_arrays(drive["scenario_path"], imu=read_text_table(drive["imu_path"]),
                                  gnss=read_text_table(drive["gnss_path"]))
    pd.testing.assert_frame_equal(r_files.solution, r_arrays.solution)
    assert r_files.summary["navfuse"] == r_arrays.summary["navfuse"]


def test_kingston_from_arrays_equals_files():
    d = kingston()
    navfuse.set_data_dir(d.parent)
    scenario = REPO / "scenarios" / "kingston" / "default.yaml"
    r_files = navfuse.run(scenario, time__end_s=152400.0)
    r_arrays = navfuse.run_arrays(scenario, imu=read_text_table(d / "imu_10hz.txt"),
                                  gnss=read_text_table(d / "gnss_bestgps_1hz.txt"),
                                  reference=read_text_table(d / "truth_inspva_1hz.txt"),
                                  time__end_s=152400.0)
    assert len(r_files.solution) > 2000
    pd.testing.assert_frame_equal(r_files.solution, r_arrays.solution)
    assert r_files.summary["navfuse"] == r_arrays.summary["navfuse"]


def test_scenario_forms_and_overrides(drive):
    path = drive["scenario_path"]
    text = Path(path).read_text()
    end = drive["first_imu_sow_s"] + 40.0
    a = navfuse.run(path, time__end_s=end, updates=False)
    b = navfuse.run(navfuse.Scenario.from_yaml(text, base_dir=Path(path).parent), time__end_s=end, updates=False)
    assert a.summary["imu_epochs"] == b.summary["imu_epochs"] == 4000
    pd.testing.assert_frame_equal(a.solution, b.solution)
    sc = navfuse.Scenario(path)
    d = pickle.loads(pickle.dumps(sc))
    assert d.text == sc.text and d.anchor == sc.anchor
    c = navfuse.run(d.with_overrides(time__end_s=end), updates=False)
    pd.testing.assert_frame_equal(a.solution, c.solution)


def test_dict_scenario(drive):
    sc = navfuse.Scenario(drive["scenario_path"])
    d = sc.to_dict()
    assert d["imu_model"]["estimate_biases"] in (True, False)
    d["time"] = {**d.get("time", {}), "end_s": drive["first_imu_sow_s"] + 30.0}
    a = navfuse.run(navfuse.Scenario(d, base_dir=Path(drive["scenario_path"]).parent), updates=False)
    b = navfuse.run(sc, time__end_s=drive["first_imu_sow_s"] + 30.0, updates=False)
    assert a.summary["imu_epochs"] == 3000
    pd.testing.assert_frame_equal(a.solution, b.solution)


def test_solution_false_keeps_the_figures_only(drive):
    full = navfuse.run(drive["scenario_path"], updates=False)
    r = navfuse.run(drive["scenario_path"], updates=False, solution=False)
    # The same run: the same summary (but its wall time), without the solution's columns.
    same = lambda s: {k: v for k, v in s.items() if k != "wall_time_s"}  # noqa: E731
    assert same(r.summary) == same(full.summary) and r.output_dir is None
    with pytest.raises(navfuse.NavfuseError, match="solution=False"):
        r.solution
    r2 = pickle.loads(pickle.dumps(r))
    assert r2.summary == r.summary
    with pytest.raises(navfuse.NavfuseError, match="not kept"):
        r2.solution


def test_read_table_reads_as_the_readers(drive, tmp_path):
    for key in ("imu_path", "gnss_path", "truth_path"):
        a = navfuse.read_table(drive[key])
        b = np.loadtxt(drive[key], ndmin=2)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), key
    bad = tmp_path / "bad.txt"
    bad.write_text("# t x\n1.0 2.0\n\n2.0 abc\n")
    with pytest.raises(navfuse.NavfuseError, match=r"bad.txt:4.*column 1"):
        navfuse.read_table(bad)
    bad.write_text("1.0 2.0\n2.0\n")
    with pytest.raises(navfuse.NavfuseError, match=r"bad.txt:2.*1 columns"):
        navfuse.read_table(bad)


def test_result_pickles(drive):
    r = navfuse.run(drive["scenario_path"])
    r2 = pickle.loads(pickle.dumps(r))
    assert r2.output_dir is None
    pd.testing.assert_frame_equal(r.solution, r2.solution)
    pd.testing.assert_frame_equal(r.updates, r2.updates)
    assert r2.summary == r.summary


def test_errors_carry_the_cli_message(tmp_path, drive):
    bad = tmp_path / "bad.yaml"
    text = Path(drive["scenario_path"]).read_text().replace("imu_model:", "imu_model:\n  no_such_key: 1", 1)
    bad.write_text(text.replace("imu.txt", str(Path(drive["imu_path"]))))
    with pytest.raises(navfuse.NavfuseError) as e:
        navfuse.run(bad)
    msg = str(e.value)
    assert "bad.yaml:" in msg and "no_such_key" in msg and "\n" not in msg
    if CLI.is_file():
        p = subprocess.run([str(CLI), "run", str(bad)], capture_output=True, text=True)
        assert p.returncode != 0
        assert p.stderr.strip().splitlines()[-1] == f"navfuse: error: {msg}"
    with pytest.raises(navfuse.NavfuseError, match="cannot read"):
        navfuse.run(tmp_path / "missing.yaml")
    with pytest.raises(navfuse.NavfuseError, match="time.end_s"):
        navfuse.run(drive["scenario_path"], time__end_s="soon")


def test_gil_is_released_during_a_run(drive):
    # A Python thread counts while the run is in Rust: with the GIL held it could not run.
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        before = count[0]
        navfuse.run(drive["scenario_path"], updates=False)
        during = count[0] - before
    finally:
        stop.set()
        t.join()
    assert during > 1000


def test_simulate_and_eval(drive, tmp_path):
    r = navfuse.run(drive["scenario_path"], out_dir=tmp_path)
    m = navfuse.eval(Path(r.output_dir) / "solution.nav", drive["truth_path"])
    # solution.nav holds rounded values: the same figures within its rounding.
    assert m["epochs"] > 0
    assert abs(m["horizontal_rmse_m"] - r.summary["navfuse"]["horizontal_rmse_m"]) < 1e-3
    with pytest.raises(navfuse.NavfuseError):
        navfuse.eval(Path(r.output_dir) / "missing.nav", drive["truth_path"])
    cfg = navfuse.default_simulation()
    assert cfg["imu"]["rate_hz"] > 0 and cfg["seed"] == navfuse.default_simulation()["seed"]
