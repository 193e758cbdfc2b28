"""pamexo: simulate, identify, sweep and control joints driven by pneumatic artificial muscles.

The flagship model is the two-degree-of-freedom wrist exoskeleton of "Development of an
exoskeleton for wrist-joint rehabilitation" (four McKibben muscles, 5/3 valves, one-way flow
control valves). The engine is Rust; this package hands it scenarios and returns NumPy arrays.

Quick start::

    import pamexo
    s = pamexo.Scenario.preset("wrist-paper")
    s.set("joints.fe.wrist_stiffness_n_m_per_rad", 3.0)
    r = pamexo.simulate(s)
    r.trace["theta_fe_deg"]        # a NumPy array, degrees
    r.summary["integrator"]        # a dict
    df = r.to_pandas()             # with pandas installed

    table = pamexo.sweep("wrist-paper",
                         {"joints.fe.wrist_stiffness_n_m_per_rad": [0, 1, 3]})

Every key is documented in docs/scenario.md; errors carry the same messages as the
command-line program (file, line, key path).
"""

from __future__ import annotations

import json
import math
import numbers
import os
import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _native
from ._native import LinkError, Scenario

__all__ = [
    "Scenario",
    "LinkError",
    "Plant",
    "DeviceSim",
    "Result",
    "Fit",
    "Estimate",
    "Uniform",
    "LogUniform",
    "Normal",
    "Random",
    "LatinHypercube",
    "presets",
    "simulate",
    "identify",
    "builtin_force_map",
    "sweep",
    "plot_sweep",
    "standard_metrics",
    "__version__",
]

__version__ = _native.__version__


def presets() -> List[str]:
    """The names of the built-in presets (``pamexo presets`` on the command line)."""
    return _native.presets_list()


def _scenario(s: Union[Scenario, str]) -> Scenario:
    """A Scenario, a preset name or a path to a scenario file, as a Scenario."""
    if isinstance(s, Scenario):
        return s
    if isinstance(s, (str, os.PathLike)):
        if os.path.exists(s):
            return Scenario.load(os.fspath(s))
        return Scenario.preset(str(s))
    raise TypeError(f"expected a Scenario, a preset name or a file path, got {type(s).__name__}")


class Result:
    """The result of :func:`simulate`.

    Attributes:
        trace: a dict from column name (the unit in the name: ``theta_fe_deg``,
            ``p_fe_ext_bar_abs``, ``torque_fe_n_m``, ...) to a 1-D NumPy array, one value per
            output time (``time_s``).
        solve_seconds: the time Rust spent integrating and computing the columns.
    """

    def __init__(self, trace: Dict[str, np.ndarray], run: Any, solve_seconds: float):
        self.trace = trace
        self._run = run
        self.solve_seconds = solve_seconds

    @cached_property
    def summary(self) -> Dict[str, Any]:
        """Per column the extremes (with their times) and the final value, the integrator's
        settings and counters, the valve switches and warnings (``pamexo simulate --summary``).
        Computed on first access."""
        return json.loads(self._run.summary_json())

    def to_pandas(self):
        """The trace as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.trace)

    def to_polars(self):
        """The trace as a polars DataFrame (needs polars)."""
        import polars as pl

        return pl.DataFrame(self.trace)

    def __getstate__(self) -> Dict[str, Any]:
        # the native run is not pickled: its summary is, computed now
        state = {k: v for k, v in self.__dict__.items() if k != "_run"}
        state["summary"] = self.summary
        return state

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._run = None

    def __repr__(self) -> str:
        rows = len(self.trace.get("time_s", ()))
        return f"Result({rows} rows x {len(self.trace)} columns)"


def simulate(scenario: Union[Scenario, str], columns: Optional[Sequence[str]] = None) -> Result:
    """Runs a scenario (a :class:`Scenario`, a preset name or a file path).

    ``columns`` limits the trace to those columns (``time_s`` is always kept); the muscle
    observations are then computed only when needed. The GIL is released while Rust runs.
    """
    trace, run, seconds = _native.simulate(
        _scenario(scenario), None if columns is None else list(columns)
    )
    return Result(trace, run, seconds)


# --- stepping a plant through the supervisor ----------------------------------------------


class Plant:
    """A simulated plant stepped through the safety supervisor, Gymnasium style.

    ``Plant(scenario, profile="passive", period_ms=1.0)``: the plant of a scenario (its model,
    initial state and safety valves), checked every ``period_ms`` against the limits of a
    patient profile (``passive``, ``stiff``, ``healthy`` or a profile file). ``reset()`` returns
    the first observation; ``step(command, dt)`` proposes valve states for ``dt`` seconds (a
    whole number of periods) and returns ``(observation, info)``. A command is a list in
    :attr:`muscles` order or a dict muscle -> state, each ``"charge"``, ``"block"``,
    ``"exhaust"`` (or 1, 0, -1). The supervisor passes a safe command and replaces an unsafe
    one with its reaction; ``info`` says what was applied, the supervisor's events, the breaches
    that started and the reaction in force.
    """

    def __init__(self, scenario: Union[Scenario, str], profile: str = "passive", period_ms: float = 1.0):
        self._plant = _native.Plant(_scenario(scenario), profile, period_ms)

    @classmethod
    def over_device(
        cls,
        scenario: Union[Scenario, str],
        device: str = "example",
        address: Optional[str] = None,
        profile: str = "passive",
        period_ms: float = 1.0,
        fifo: Optional[int] = None,
        lock_memory: bool = False,
        cpu: Optional[int] = None,
    ) -> "Plant":
        """The same supervised plant on a valve terminal over Modbus/TCP (docs/hardware.md):
        ``device`` is a device file or ``"example"``, ``address`` overrides its HOST:PORT, and
        the scenario's model is the supervisor's nominal model. The terminal is checked before
        anything moves, and every period takes its time on the clock.

        It starts from the device as it is, not from the scenario's initial state: a terminal
        whose dump valves vent until the first command starts near 1 bar in every muscle,
        where the simulated ``Plant`` starts at the scenario's initial pressures (6 bar in
        ``wrist-paper``). Charge the muscles with a first ``step`` to start alike.

        ``fifo`` (a SCHED_FIFO priority, 1 to 99), ``lock_memory`` (mlockall) and ``cpu`` (pin
        to one CPU) are the real-time options of ``pamexo session``, for the thread that steps
        the plant (this one); what the kernel refuses is in :attr:`realtime_notes`. A failed
        link raises :class:`LinkError`, and so does every later ``step``."""
        plant = cls.__new__(cls)
        plant._plant = _native.Plant.over_device(
            _scenario(scenario), device, address, profile, period_ms, fifo, bool(lock_memory), cpu
        )
        return plant

    @property
    def realtime_notes(self) -> List[str]:
        """What the real-time options of :meth:`over_device` got, one line each (empty for the
        simulated plant)."""
        return self._plant.realtime_notes

    @property
    def muscles(self) -> List[str]:
        """The muscle names, in command order."""
        return self._plant.muscles()

    def reset(self) -> Dict[str, Any]:
        """Back to the scenario's initial state; the first observation."""
        return self._plant.reset()

    def step(self, command: Any, dt: float):
        """Proposes ``command`` for ``dt`` s; returns ``(observation, info)``."""
        return self._plant.step(command, dt)


class DeviceSim:
    """The simulated plant of a scenario behind a real Modbus/TCP server, with the register map
    of a device file (``pamexo device-sim``), for :meth:`Plant.over_device` without hardware.

    ``DeviceSim(scenario, device="example", listen="127.0.0.1:0", noise_bar=0, latency_ms=0,
    drop_rate=0, faults=[], seed=1)``; ``faults`` are ``"KIND@SECONDS"`` (``connection_lost``,
    ``timeout``, ``stale``, ``register_error``) after the first period. ``address`` is where it
    listens; ``events()`` what the terminal did; ``stop()`` ends it (also on ``with`` exit).
    """

    def __init__(
        self,
        scenario: Union[Scenario, str],
        device: str = "example",
        listen: str = "127.0.0.1:0",
        noise_bar: float = 0.0,
        latency_ms: float = 0.0,
        drop_rate: float = 0.0,
        faults: Optional[List[str]] = None,
        seed: int = 1,
    ):
        self._sim = _native.DeviceSim(
            _scenario(scenario), device, listen, noise_bar, latency_ms, drop_rate, list(faults or []), seed
        )

    @property
    def address(self) -> str:
        """HOST:PORT it listens on."""
        return self._sim.address

    def events(self) -> List[tuple]:
        """What the terminal did: (plant time s, what)."""
        return self._sim.events()

    def stop(self) -> None:
        """Stops serving."""
        self._sim.stop()

    def __enter__(self) -> "DeviceSim":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


# --- identification ---------------------------------------------------------------------


@dataclass
class Estimate:
    """One fitted coefficient: value, unit, standard error and 95 % interval (None when the
    fit is singular)."""

    name: str
    unit: str
    value: float
    standard_error: Optional[float]
    ci95: Optional[tuple]


@dataclass
class Fit:
    """A force law fitted to a force map (``pamexo identify``).

    ``coefficients`` maps each name to its :class:`Estimate`; ``statistics`` holds rmse,
    max_error, r, r2, aic, points, condition_number and the rest of fit.json.
    """

    law: str
    coefficients: Dict[str, Estimate]
    statistics: Dict[str, Any]
    source: str
    notices: List[str] = field(default_factory=list)

    def values(self) -> Dict[str, float]:
        """The coefficients' values by name."""
        return {k: e.value for k, e in self.coefficients.items()}

    def force(self, pressure_kpa: Any, contraction: Any) -> np.ndarray:
        """The fitted law's force (N) at gauge pressures (kPa) and contractions (fractions,
        0.1 = 10 %), element by element; unclamped, so it may be negative where a muscle would
        go slack."""
        p = np.atleast_1d(np.asarray(pressure_kpa, dtype=float))
        e = np.atleast_1d(np.asarray(contraction, dtype=float))
        p, e = np.broadcast_arrays(p, e)
        length = self.statistics.get("nominal_length_m") or 1.0
        theta = [c.value for c in self.coefficients.values()]
        out = _native.law_force(self.law, theta, float(length), p.ravel().tolist(), e.ravel().tolist())
        return np.asarray(out).reshape(p.shape)


def builtin_force_map() -> str:
    """The built-in force map (a Festo DMSP-10-250, Martens and Boblan 2017) as CSV text:
    ``pressure_kpa`` (gauge), ``length_m``, ``force_n``, with ``# nominal_length_m = ...``."""
    return _native.builtin_force_map()


def _table_csv(data: Any) -> str:
    """A pandas or polars DataFrame, or a dict of column name -> array, as CSV text (header on
    line 1, row i on line i + 2)."""
    if isinstance(data, Mapping):
        names = [str(k) for k in data]
        columns = [np.atleast_1d(np.asarray(v)) for v in data.values()]
        if any(c.ndim != 1 for c in columns):
            raise ValueError("data: every column of the dict must be one-dimensional")
        lengths = {len(c) for c in columns}
        if len(lengths) > 1:
            sizes = ", ".join(f"{n}: {len(c)}" for n, c in zip(names, columns))
            raise ValueError(f"data: the dict's columns differ in length ({sizes})")
        lines = [",".join(names)]
        lines += [",".join(repr(float(x)) if isinstance(x, numbers.Real) else str(x) for x in row)
                  for row in zip(*columns)]
        return "\n".join(lines) + "\n"
    if hasattr(data, "write_csv"):  # polars
        return data.write_csv()
    if hasattr(data, "to_csv"):  # pandas
        return data.to_csv(index=False)
    raise TypeError(
        f"data: expected a path, a pandas or polars DataFrame, a dict of arrays or None, got {type(data).__name__}"
    )


def _in_rows(message: str) -> str:
    """An in-memory table's message in its own terms: rows counted from 0 (not CSV lines) and
    the argument's name (not the command-line flag)."""
    message = re.sub(r"\bdata:1: ", "data (the column names): ", message)
    message = re.sub(r"\bdata:(\d+): ", lambda m: f"data row {int(m.group(1)) - 2}: ", message)
    return message.replace("pass --nominal-length-m", "pass nominal_length_m=")


def identify(
    data: Any = None,
    law: str = "sarosi",
    starts: int = 10,
    seed: int = 1,
    nominal_length_m: Optional[float] = None,
) -> Union[Fit, Dict[str, Fit]]:
    """Fits a force law to a measured force map.

    ``data``: a CSV path; a pandas or polars DataFrame, or a dict of column name -> array,
    with the columns of docs/identification.md (errors name the row, counted from 0); or None
    for the built-in DMSP-10-250 map. ``law``: ``sarosi``, ``chou-hannaford``,
    ``tondu-lopez`` or ``all`` (then a dict law -> Fit is returned).
    """
    if data is None:
        text, source = _native.builtin_force_map(), "dmsp-10-250-force-map.csv (built in)"
    elif isinstance(data, (str, os.PathLike)):
        source = os.fspath(data)
        try:
            with open(source, encoding="utf-8-sig") as f:
                text = f.read()
        except OSError as e:
            raise ValueError(f"{source}: cannot read it: {e}") from None
    else:
        text, source = _table_csv(data), "data"
    laws = ["sarosi", "chou-hannaford", "tondu-lopez"] if law == "all" else [law]
    try:
        doc_json, notices = _native.identify(text, source, laws, starts, seed, nominal_length_m)
    except ValueError as e:
        if source != "data":
            raise
        raise ValueError(_in_rows(str(e))) from None
    if source == "data":
        notices = [_in_rows(n) for n in notices]
    doc = json.loads(doc_json)
    fits = {}
    for entry in doc["laws"]:
        coefficients = {
            c["name"]: Estimate(
                c["name"],
                c["unit"],
                c["value"],
                c["standard_error"],
                tuple(c["ci95"]) if c["ci95"] is not None else None,
            )
            for c in entry["coefficients"]
        }
        stats = {k: v for k, v in entry.items() if k not in ("law", "coefficients")}
        fits[entry["law"]] = Fit(entry["law"], coefficients, stats, doc["source"], list(notices))
    return fits if law == "all" else fits[law]


# --- sweeps -------------------------------------------------------------------------------


@dataclass
class Uniform:
    """Uniform on [low, high]."""

    low: float
    high: float

    def _spec(self) -> dict:
        return {"distribution": "uniform", "low": self.low, "high": self.high}


@dataclass
class LogUniform:
    """Uniform in log on [low, high], 0 < low."""

    low: float
    high: float

    def _spec(self) -> dict:
        return {"distribution": "log_uniform", "low": self.low, "high": self.high}


@dataclass
class Normal:
    """Normal (mean, sd), optionally truncated to [low, high]."""

    mean: float
    sd: float
    low: Optional[float] = None
    high: Optional[float] = None

    def _spec(self) -> dict:
        s = {"distribution": "normal", "mean": self.mean, "sd": self.sd}
        if self.low is not None:
            s["low"] = self.low
        if self.high is not None:
            s["high"] = self.high
        return s


def _number(key: str, what: str, v: Any) -> float:
    """A design's number, finite, or an error naming the key."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"design[{key!r}]: {what} {v!r} is not a number")
    f = float(v)
    if not math.isfinite(f):
        raise ValueError(f"design[{key!r}]: {what} {v!r} is not a finite number")
    return f


def _parameter(key: str, d: Any) -> dict:
    if isinstance(d, (Uniform, LogUniform, Normal)):
        spec = d._spec()
        for name, v in spec.items():
            if name != "distribution":
                spec[name] = _number(key, name, v)
        return {"key": key, **spec}
    if isinstance(d, (list, tuple, np.ndarray)):
        return {"key": key, "values": [_number(key, f"value {i}", v) for i, v in enumerate(d)]}
    raise TypeError(
        f"design[{key!r}]: expected a list of values or Uniform/LogUniform/Normal, got {type(d).__name__}"
    )


@dataclass
class _Sampled:
    """A design of ``samples`` drawn points over the keys (a dict key -> distribution or list)."""

    samples: int
    parameters: Mapping[str, Any]
    seed: int = 1
    kind = ""  # the sweep file's design.kind, per subclass


class Random(_Sampled):
    """``samples`` independent draws of every key (a dict key -> distribution or list)."""

    kind = "random"


class LatinHypercube(_Sampled):
    """A Latin hypercube of ``samples`` points over the keys (a dict key -> distribution or
    list): one draw per equal-probability stratum of every key."""

    kind = "lhs"


def _design_json(design: Any) -> str:
    if isinstance(design, Mapping):
        spec = {"kind": "grid", "parameter": [_parameter(k, v) for k, v in design.items()]}
    elif isinstance(design, _Sampled):
        spec = {
            "kind": design.kind,
            "samples": int(design.samples),
            "seed": int(design.seed),
            "parameter": [_parameter(k, v) for k, v in design.parameters.items()],
        }
    else:
        raise TypeError(
            f"design: expected a dict key -> values (a grid), Random or LatinHypercube, got {type(design).__name__}"
        )
    return json.dumps(spec)


def standard_metrics(base: Union[Scenario, str]) -> List[str]:
    """The metrics a sweep reads when none are given: per DOF the angle's range, extremes and
    final value and the peak torque; per muscle the largest pressure."""
    return _native.standard_metrics(_scenario(base))


def _table(columns: Dict[str, np.ndarray], status: List[str], keys: Sequence[str], grid: bool):
    columns = dict(columns)
    columns["status"] = np.array(status, dtype=object)
    try:
        import pandas as pd
    except ImportError:
        return columns
    df = pd.DataFrame(columns)
    # what plot_sweep needs to tell keys from metrics
    df.attrs["pamexo_keys"] = list(keys)
    df.attrs["pamexo_grid"] = bool(grid)
    return df


def plot_sweep(result: Any, out_dir: Union[str, os.PathLike], keys: Optional[Sequence[str]] = None) -> str:
    """Writes the report of a :func:`sweep` result into ``out_dir`` (a new folder): a histogram
    of each metric, a scatter of each metric against each key, and the keys ranked by their
    influence (Spearman's rank correlation; first-order Sobol indices when the design was a full
    grid), as SVG and PNG, ``influence.csv`` and ``index.html``. Returns the page's path.
    ``keys``: the varied keys, when ``result`` is a dict rather than the DataFrame ``sweep``
    returns."""
    attrs = getattr(result, "attrs", {})
    keys = list(keys if keys is not None else attrs.get("pamexo_keys", []))
    if not keys:
        raise ValueError("keys: give the varied keys (a dict result does not carry them)")
    names = [c for c in result.keys() if c not in keys and c not in ("run", "status", "rhs_evaluations")]
    missing = [k for k in keys if k not in result]
    if missing:
        raise ValueError(f"keys {missing}: not columns of the result")
    rows = np.column_stack([np.asarray(result[c], dtype=float) for c in keys + names]).tolist()
    status = [str(s) for s in result["status"]]
    _native.sweep_report(keys, names, rows, status, os.fspath(out_dir), bool(attrs.get("pamexo_grid", False)))
    return os.path.join(os.fspath(out_dir), "index.html")


def _ray_chunk(base_toml: str, keys, points, metrics, first):
    """One Ray task: a chunk of points in one Rust call (one core)."""
    from pamexo import _native as native

    base = native.Scenario.from_toml(base_toml, "sweep base")
    cols, status = native.sweep_points(base, keys, points, metrics, 1, first)
    return cols, status


def _threads(n_jobs: Optional[int]) -> Optional[int]:
    """``n_jobs`` as joblib reads it: None or -1 every core, -2 all but one, and so on; a
    positive count as it is."""
    if n_jobs is None:
        return None
    if isinstance(n_jobs, (bool, np.bool_)) or not isinstance(n_jobs, numbers.Integral):
        raise TypeError(f"n_jobs: expected an integer, got {n_jobs!r}")
    n = int(n_jobs)
    cores = os.cpu_count() or 1
    if n == 0 or n < -cores:
        raise ValueError(f"n_jobs = {n}: expected 1 or more, or -1 (every core) down to -{cores}")
    if n > 1024:
        raise ValueError(f"n_jobs = {n}: expected at most 1024 threads")
    return n if n > 0 else cores + 1 + n


def sweep(
    base: Union[Scenario, str],
    design: Any,
    metrics: Optional[Sequence[str]] = None,
    n_jobs: Optional[int] = None,
    backend: str = "threads",
    chunk_size: Optional[int] = None,
):
    """Runs every point of ``design`` on ``base`` and returns one row per point (a pandas
    DataFrame when pandas is installed, else a dict of arrays).

    ``design``: a dict key -> list of values (the full grid), or :class:`Random` /
    :class:`LatinHypercube`. ``metrics``: metric texts (``range:theta_fe_deg``,
    ``peak_abs:torque_fe_n_m``, ``segment_end:p_fe_ext_bar_abs[1]``, ``paper:<row>[i]``, ...;
    docs/sweeps.md), default :func:`standard_metrics`. ``backend="threads"`` runs on
    ``n_jobs`` cores of this machine (all by default; -1 all, -2 all but one, as joblib); ``backend="ray"`` splits the points into
    chunks of ``chunk_size`` and runs each as a Ray task (call ``ray.init`` first to choose the
    cluster). Rows come in point order with the same values on any backend or core count.
    """
    base = _scenario(base)
    keys, points = _native.design_points(_design_json(design))
    metric_list = None if metrics is None else list(metrics)
    if backend == "threads":
        cols, status = _native.sweep_points(base, keys, points, metric_list, _threads(n_jobs), 0)
        return _table(cols, status, keys, isinstance(design, Mapping))
    if backend != "ray":
        raise ValueError(f"backend {backend!r}: expected 'threads' or 'ray'")
    import ray

    if not ray.is_initialized():
        ray.init()
    # check the whole design here, where an error is easiest to read
    _native.check_sweep(base, keys, points, metric_list)
    size = chunk_size or max(1, -(-len(points) // (4 * int(ray.available_resources().get("CPU", 1)))))
    task = ray.remote(_ray_chunk)
    text = base.to_toml()
    futures = [
        task.remote(text, keys, points[i : i + size], metric_list, i)
        for i in range(0, len(points), size)
    ]
    parts = ray.get(futures)
    cols = {k: np.concatenate([p[0][k] for p in parts]) for k in parts[0][0]}
    status = [s for p in parts for s in p[1]]
    return _table(cols, status, keys, isinstance(design, Mapping))
