# %% [markdown]
# # navfuse from Python: a quick start
#
# Notebook-style (`# %%` cells: run them one by one in VS Code or Jupyter with jupytext, or the
# whole file with `python examples/python/quickstart.py` from the repository root).
# Install first: `pip install ./crates/navfuse-py`.

# %%
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

import navfuse

REPO = Path(__file__).resolve().parents[2]
work = Path(tempfile.mkdtemp(prefix="navfuse-quickstart-"))

# %% [markdown]
# ## 1. A simulated drive and its run
# `simulate` writes a drive with its truth and a scenario; `run` returns a `Result`.
# A short drive: the built-in configuration, cut to its first segments.

# %%
cfg = navfuse.default_simulation()
cfg["trajectory"]["segments"] = cfg["trajectory"]["segments"][:6]
sim = navfuse.simulate(work / "drive", cfg, seed=1)
print(f"{sim['duration_s']:.0f} s, {sim['imu_samples']} IMU samples, {sim['gnss_epochs']} GNSS fixes")

r = navfuse.run(sim["scenario_path"])
print(r)
print("horizontal RMSE vs the truth:", round(r.summary["navfuse"]["horizontal_rmse_m"], 3), "m")

# %% [markdown]
# ## 2. The results as pandas DataFrames
# `solution` is `solution.csv` (value and σ of every state, every epoch), `imu_errors` the IMU
# error columns, `updates` one row per measurement update, `measurements` the counts.

# %%
sol = r.solution
print(sol[["t_s", "lat_deg", "lon_deg", "h_m", "yaw_deg", "sigma_pos_n_m"]].tail(3))
print(r.imu_errors.iloc[-1].round(2).head(8))
u = r.updates
print(u.groupby("measurement", observed=True)["nis"].describe()[["count", "mean", "50%"]])
print(r.measurements[["name", "accepted", "rejected"]])

# %% [markdown]
# ## 3. Variants: overrides by dotted key (`__` for the dots), scenarios as objects
# A `Scenario` is validated when built and is picklable (it travels to Dask or Ray workers).

# %%
sc = navfuse.Scenario(sim["scenario_path"])
no_scale = navfuse.run(sc, imu_model__estimate_scale_factors=False, updates=False)
outages = navfuse.run(sc, gnss_outages="60,120,20", updates=False)
print("without scale factors:", round(no_scale.summary["navfuse"]["horizontal_rmse_m"], 3), "m")
print("20 s outages every 120 s, mean max drift:",
      round(outages.summary["outages"]["max_horizontal_m"]["mean"], 2), "m")

# %% [markdown]
# ## 4. In-memory arrays instead of files
# `run_arrays` takes the sources as arrays with the columns the scenario describes; the same
# numbers give the same solution as the files.

# %%
imu = pd.read_csv(sim["imu_path"], sep=r"\s+", comment="#", header=None).to_numpy()
gnss = pd.read_csv(sim["gnss_path"], sep=r"\s+", comment="#", header=None).to_numpy()
ra = navfuse.run_arrays(sc, imu=imu, gnss=gnss, updates=False)
pd.testing.assert_frame_equal(ra.solution, r.solution)
print("arrays: the same solution as the files,", len(ra.solution), "epochs")

# %% [markdown]
# ## 5. Errors are Python exceptions with the CLI's one-line message

# %%
try:
    navfuse.run(sc, imu_model__corr_time_h=-1)
except navfuse.NavfuseError as e:
    print("NavfuseError:", e)

# %% [markdown]
# ## 6. The recorded Kingston drive (when it is here) and `eval`

# %%
kingston = REPO / "scenarios" / "kingston" / "default.yaml"
try:
    k = navfuse.run(kingston, out_dir=work / "kingston")
    print("Kingston:", k.summary["navfuse"]["horizontal_rmse_m"], "m horizontal RMSE")
    m = navfuse.eval(work / "kingston" / "solution.nav", scenario=kingston)
    print("navfuse eval of solution.nav:", round(m["horizontal_rmse_m"], 4), "m")
except navfuse.NavfuseError as e:
    print("Kingston skipped:", e)
