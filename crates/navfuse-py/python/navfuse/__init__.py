"""navfuse from Python: the GNSS/INS error-state EKF of the navfuse Rust workspace.

>>> import navfuse
>>> r = navfuse.run("scenarios/kingston/default.yaml")         # doctest: +SKIP
>>> r.summary["navfuse"]["horizontal_rmse_m"]                  # doctest: +SKIP
>>> r.solution.head()                                          # doctest: +SKIP

- :func:`run` runs a scenario (a path, YAML text, a dict or a :class:`Scenario`);
- :func:`run_arrays` runs a scenario on numpy arrays (IMU, GNSS, reference, speed) instead of
  the files it names;
- :func:`simulate` writes a simulated drive with its truth and scenario; :func:`eval` scores a
  solution file against a reference, as ``navfuse eval``.

Errors raise :class:`NavfuseError` with the command line's one-line message. The GIL is
released while the Rust code runs, so threads (and Dask's threaded workers) run in parallel.
:class:`Scenario` and :class:`Result` are picklable (they travel to Dask or Ray workers).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np
import pandas as pd

from . import _navfuse
from ._navfuse import NavfuseError

__version__ = _navfuse.__version__
__all__ = [
    "NavfuseError",
    "Scenario",
    "Result",
    "run",
    "run_arrays",
    "simulate",
    "default_simulation",
    "eval",
    "set_data_dir",
]

ScenarioLike = Union["Scenario", str, "os.PathLike[str]", Mapping[str, Any]]

#: Keyword arguments of :func:`run` that are not scenario overrides.
_RUN_OPTIONS = ("out_dir", "gnss_outages", "updates", "allow_degraded")


def set_data_dir(path: Union[str, "os.PathLike[str]"]) -> None:
    """Folder of the recorded drives that scenarios name with ``${NAVFUSE_DATA}`` (as
    ``navfuse --data-dir``), for this process."""
    _navfuse.set_data_dir(os.fspath(path))


def _looks_like_path(s: str) -> bool:
    """A one-line string naming an existing file or a ``.yaml``/``.yml`` file (else: YAML text)."""
    return "\n" not in s and (s.endswith((".yaml", ".yml")) or os.path.isfile(s))


def _overrides_json(overrides: Mapping[str, Any]) -> Optional[str]:
    """``time__end_s=10`` → ``{"time.end_s": 10}`` (``__`` separates the keys)."""
    if not overrides:
        return None
    return json.dumps({k.replace("__", "."): v for k, v in overrides.items()})


class Scenario:
    """A scenario: its YAML text and the path that anchors its relative paths and names it in
    messages. Picklable; the ``${NAVFUSE_DATA}`` placeholders are expanded where it runs.

    Build it with :meth:`load` (a file; a KF-GINS configuration is converted), :meth:`from_yaml`,
    :meth:`from_dict`, or ``Scenario(x)`` for any of those. Overrides (``time__end_s=600``, or
    ``**{"measurements.0.gnss_position.gate_probability": 0.999}``) replace values by dotted key;
    the scenario is validated when built (:class:`NavfuseError` otherwise).
    """

    __slots__ = ("text", "anchor", "warnings")

    def __init__(self, source: ScenarioLike, base_dir: Union[str, "os.PathLike[str]", None] = None,
                 **overrides: Any) -> None:
        if isinstance(source, Scenario):
            text, anchor, warnings = source.text, source.anchor, list(source.warnings)
        elif isinstance(source, Mapping):
            # JSON is YAML: the dict goes through the same parser and checks as a file.
            text = json.dumps(source, indent=1)
            anchor = str(Path(base_dir or os.getcwd()) / "<dict>.yaml")
            warnings = []
        elif isinstance(source, os.PathLike) or _looks_like_path(str(source)):
            path = os.fspath(source)
            text, warnings = _navfuse.load_text(path)
            anchor = path
        else:
            text = str(source)
            anchor = str(Path(base_dir or os.getcwd()) / "<string>.yaml")
            warnings = []
        self.text: str = _navfuse.check(text, anchor, _overrides_json(overrides))
        self.anchor: str = anchor
        self.warnings: List[str] = warnings

    @classmethod
    def load(cls, path: Union[str, "os.PathLike[str]"], **overrides: Any) -> "Scenario":
        """A scenario file (or KF-GINS configuration), with optional overrides."""
        return cls(Path(path), **overrides)

    @classmethod
    def from_yaml(cls, text: str, base_dir: Union[str, "os.PathLike[str]", None] = None,
                  **overrides: Any) -> "Scenario":
        """YAML text; relative paths are relative to ``base_dir`` (default: the current folder)."""
        s = cls.__new__(cls)
        s.anchor = str(Path(base_dir or os.getcwd()) / "<string>.yaml")
        s.text = _navfuse.check(text, s.anchor, _overrides_json(overrides))
        s.warnings = []
        return s

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], base_dir: Union[str, "os.PathLike[str]", None] = None,
                  **overrides: Any) -> "Scenario":
        """A dict of the YAML's structure."""
        return cls(d, base_dir=base_dir, **overrides)

    def to_dict(self) -> Dict[str, Any]:
        """The scenario as a dict (the YAML's structure), e.g. to edit and give back."""
        return json.loads(_navfuse.to_json(self.text, self.anchor))

    def with_overrides(self, **overrides: Any) -> "Scenario":
        """A copy with values replaced by dotted key (``imu_model__corr_time_h=2``)."""
        return Scenario(self, **overrides)

    def __getstate__(self) -> Dict[str, Any]:
        return {"text": self.text, "anchor": self.anchor, "warnings": self.warnings}

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self.text, self.anchor, self.warnings = state["text"], state["anchor"], state["warnings"]

    def __repr__(self) -> str:
        return f"Scenario({self.anchor!r})"


def _frame(cols: List[Any]) -> pd.DataFrame:
    """``[(name, float64 bytes), …]`` → DataFrame (integer columns as int64)."""
    data = {}
    for name, buf in cols:
        a = np.frombuffer(buf, dtype=np.float64)
        data[name] = a
    df = pd.DataFrame(data, copy=False)
    if "gps_week" in df.columns and np.isfinite(df["gps_week"]).all():
        df["gps_week"] = df["gps_week"].astype(np.int64)
    return df


class Result:
    """What a run gave.

    - ``summary``: ``summary.json`` as a dict;
    - ``solution``: ``solution.csv`` as a DataFrame (the same numbers and column names; read
      on first use; with smoothing also the ``smoothed_*`` columns beside the forward ones);
    - ``imu_errors``: the time and the IMU error columns of the solution, with their σ;
    - ``updates``: one row per measurement update (time, measurement, dimension, NIS, gate
      threshold, accepted, re-acquired, over the residual bound);
    - ``measurements``: the per-measurement statistics of the summary;
    - ``output_dir``: where the files are, when ``out_dir`` was given (``None`` otherwise:
      nothing was written, the solution came back in memory).

    Picklable: pickling reads the solution, so the copy holds the data, not the folder.
    """

    def __init__(self, summary: Dict[str, Any], output_dir: Optional[str], updates: Optional[pd.DataFrame],
                 solution: Optional[pd.DataFrame] = None, warnings: Optional[List[str]] = None,
                 solution_kept: bool = True) -> None:
        self.summary: Dict[str, Any] = summary
        self.output_dir: Optional[str] = output_dir
        self.updates: Optional[pd.DataFrame] = updates
        self.warnings: List[str] = list(warnings or []) + list(summary.get("warnings", []))
        self._solution: Optional[pd.DataFrame] = solution
        self._solution_kept: bool = solution_kept

    @property
    def solution(self) -> pd.DataFrame:
        """``solution.csv`` as a DataFrame (t_s, gps_week, lat_deg, …, sigma_*, static, and with
        smoothing smoothed_lat_deg, …, smoothed_sigma_*)."""
        if self._solution is None:
            if self.output_dir is None:
                why = "the run was given solution=False" if not self._solution_kept else \
                    "the result was pickled without it"
                raise NavfuseError(f"the solution was not kept ({why})")
            self._solution = _frame(_navfuse.read_csv(os.path.join(self.output_dir, "solution.csv")))
        return self._solution

    @property
    def imu_errors(self) -> pd.DataFrame:
        """Time, estimated IMU errors (deg/h, mGal, ppm) and their σ."""
        s = self.solution
        keys = ("gyro_bias", "accel_bias", "gyro_scale", "accel_scale")
        cols = [c for c in s.columns if c == "t_s" or c.startswith(keys) or c.startswith(tuple("sigma_" + k for k in keys))]
        return s[cols]

    @property
    def measurements(self) -> pd.DataFrame:
        """One row per measurement: counts and NIS statistics (``summary['measurements']``)."""
        return pd.DataFrame(self.summary.get("measurements", []))

    @property
    def metrics(self) -> Optional[Dict[str, Any]]:
        """Accuracy against the reference (``summary['navfuse']``), if there is one."""
        return self.summary.get("navfuse")

    def __getstate__(self) -> Dict[str, Any]:
        solution = self.solution if self._solution_kept or self.output_dir is not None else None
        return {"summary": self.summary, "solution": solution, "updates": self.updates,
                "warnings": self.warnings, "solution_kept": solution is not None}

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self.summary, self._solution = state["summary"], state["solution"]
        self.updates, self.warnings = state["updates"], state["warnings"]
        self._solution_kept = state.get("solution_kept", True)
        self.output_dir = None

    def __repr__(self) -> str:
        m = self.metrics
        rmse = f", horizontal RMSE {m['horizontal_rmse_m']:.3f} m" if m else ""
        return f"<navfuse.Result {self.summary.get('name')!r}: {self.summary.get('imu_epochs')} epochs{rmse}>"


def _updates_frame(u: Any) -> Optional[pd.DataFrame]:
    if u is None:
        return None
    names, cols = u
    df = _frame(cols)
    df["measurement"] = pd.Categorical.from_codes(df["measurement"].astype(np.int64), categories=names)
    df["dim"] = df["dim"].astype(np.int64)
    for c in ("accepted", "reacquired", "over_bound"):
        df[c] = df[c].astype(bool)
    return df


def run(scenario: ScenarioLike, *, out_dir: Union[str, "os.PathLike[str]", None] = None,
        gnss_outages: Optional[str] = None, updates: bool = True, allow_degraded: bool = False,
        solution: bool = True, **overrides: Any) -> Result:
    """Runs a scenario (path, YAML text, dict or :class:`Scenario`) and returns its
    :class:`Result`.

    ``out_dir``: where the files go (default: none, nothing is written — not even the
    scenario's ``output.dir`` — and the solution comes back in memory);
    ``gnss_outages``: as ``navfuse run --gnss-outages`` (``"FIRST,PERIOD,DURATION"`` in seconds);
    ``updates``: record the per-update statistics; ``allow_degraded``: as the CLI's flag (an
    untrusted run raises otherwise, with the CLI's message, the result in ``err.result``);
    ``solution``: without ``out_dir``, keep the solution in memory (``False``: the summary
    and the updates only, for runs that need the figures alone — a Monte Carlo job; reading
    ``Result.solution`` then raises :class:`NavfuseError`); other keywords override scenario values by dotted key, ``__`` for the dots
    (``time__end_s=152500``).
    """
    sc = scenario.with_overrides(**overrides) if isinstance(scenario, Scenario) and overrides else (
        scenario if isinstance(scenario, Scenario) else Scenario(scenario, **overrides))
    return _run(sc, None, out_dir, gnss_outages, updates, allow_degraded, solution)


def _run(sc: "Scenario", tables: Optional[List[Any]], out_dir: Union[str, "os.PathLike[str]", None],
         gnss_outages: Optional[str], updates: bool, allow_degraded: bool, keep_solution: bool) -> Result:
    out = None if out_dir is None else os.fspath(out_dir)
    summary_text, upd, sol = _navfuse.run(sc.text, sc.anchor, out, gnss_outages, updates, tables, keep_solution)
    solution = None if sol is None else _frame(sol)
    result = Result(json.loads(summary_text), out, _updates_frame(upd), solution, sc.warnings,
                    solution_kept=keep_solution)
    cause = (result.summary.get("integrity") or {}).get("cause")
    if cause and not allow_degraded:
        e = NavfuseError(f"{cause} (the outputs are written; --allow-degraded to accept)")
        e.result = result  # type: ignore[attr-defined]
        raise e
    return result


def _table(a: Any, name: str) -> Any:
    """``a`` as a C-contiguous float64 2-D array, or :class:`NavfuseError` naming the array."""
    try:
        t = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    except (TypeError, ValueError) as e:
        raise NavfuseError(f"{name} array: not numbers ({e})") from None
    if t.ndim != 2:
        raise NavfuseError(f"{name} array: a 2-D array (rows × the file's columns) is needed, not {t.ndim}-D")
    if t.shape[1] == 0:
        raise NavfuseError(f"{name} array: no column")
    return t


def run_arrays(scenario: ScenarioLike, imu: Any, gnss: Any = None, reference: Any = None,
               speed: Any = None, *, out_dir: Union[str, "os.PathLike[str]", None] = None,
               gnss_outages: Optional[str] = None, updates: bool = True, allow_degraded: bool = False,
               solution: bool = True, **overrides: Any) -> Result:
    """Runs ``scenario`` on in-memory arrays instead of the files its ``data`` sources name.

    Each array (numpy, or a DataFrame's ``.to_numpy()``) holds the rows of the source with the
    columns the scenario's source describes (``time_column``, ``gyro_columns``, …: the same
    layout as the file), in the source's units (rates or increments as ``gyro_unit`` says).
    The sources whose array is ``None`` keep their file. The other keywords are those of
    :func:`run`.

    No file is written or read for the arrays: they go straight into the pipeline's in-memory
    inputs, through the same readers as a file (every float64 is taken as it is), so the
    solution equals the run from files holding the same numbers, and a bad value, a time going
    backwards or a wrong unit gives the file's one-line message naming the array and its
    0-based row (``imu array row 11: column 'gyro_x': not a finite number: "NaN"``).
    """
    sc = Scenario(scenario, **overrides)
    tables = []
    for key, a in (("imu", imu), ("gnss", gnss), ("reference", reference), ("speed", speed)):
        if a is None:
            continue
        t = _table(a, key)
        tables.append((key, t.tobytes(), t.shape[1]))
    return _run(sc, tables, out_dir, gnss_outages, updates, allow_degraded, solution)


def read_table(path: Union[str, "os.PathLike[str]"]) -> np.ndarray:
    """A text file of numbers (white space or commas; ``#`` comments and blank lines skipped),
    e.g. a simulated drive's ``imu.txt``, as a 2-D float64 array (rows × columns), each number
    parsed as navfuse's readers parse it (correctly rounded): :func:`run_arrays` on it gives the
    run on the file. A bad value or a short line raises :class:`NavfuseError` naming the file
    and the line."""
    buf, cols = _navfuse.read_table(os.fspath(path))
    a = np.frombuffer(buf, dtype=np.float64)
    return a.reshape(-1, cols) if cols else a.reshape(0, 0)


def default_simulation() -> Dict[str, Any]:
    """The built-in simulation configuration (``navfuse simulate`` without a file) as a dict,
    to edit and give to :func:`simulate`."""
    return json.loads(_navfuse.default_simulation())


def simulate(out_dir: Union[str, "os.PathLike[str]"], config: Union[None, str, "os.PathLike[str]", Mapping[str, Any]] = None,
             *, seed: Optional[int] = None, force: bool = False) -> Dict[str, Any]:
    """Simulates a drive into ``out_dir`` (IMU, GNSS, odometer, truth, ``scenario.yaml``,
    ``kf-gins.yaml``), as ``navfuse simulate``. ``config``: a YAML file, YAML text or a dict
    (default: the built-in drive); ``seed`` replaces its seed; ``force`` overwrites.
    Returns what was written (paths, counts, drawn errors)."""
    name = None
    if config is None:
        text = None
    elif isinstance(config, Mapping):
        text = json.dumps(config)
    elif isinstance(config, os.PathLike) or _looks_like_path(str(config)):
        name = os.fspath(config)
        text = Path(name).read_text()
    else:
        text = str(config)
    return json.loads(_navfuse.simulate(os.fspath(out_dir), text, name, seed, force))


def eval(solution: Union[str, "os.PathLike[str]"], reference: Union[str, "os.PathLike[str]", None] = None,
         scenario: Union[str, "os.PathLike[str]", None] = None, *, allow_partial: bool = False) -> Dict[str, Any]:
    """Scores a solution (``solution.nav`` or KF-GINS ``.nav``) against a reference file or a
    scenario's reference, as ``navfuse eval``; returns the metrics as a dict."""
    text, _warnings = _navfuse.eval(os.fspath(solution), None if reference is None else os.fspath(reference),
                                    None if scenario is None else os.fspath(scenario), allow_partial)
    return json.loads(text)

