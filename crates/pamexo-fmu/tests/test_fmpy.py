"""The FMU checked by FMPy: it validates, and FMPy's co-simulation of it under a mode-1 and a
mode-2 valve schedule matches `pamexo simulate` of the same scenario to 1e-6 (relative to each
signal's largest magnitude).

Needs the `pamexo` binary and `libpamexo_fmu.so` (`cargo build --release -p pamexo -p
pamexo-fmu`); PAMEXO_BIN names the binary (default: target/release/pamexo).
"""

import csv
import os
import pathlib
import subprocess

import fmpy
import fmpy.util
import numpy as np
import pytest
from fmpy.validation import validate_fmu

ROOT = pathlib.Path(__file__).resolve().parents[3]
PAMEXO = pathlib.Path(os.environ.get("PAMEXO_BIN", ROOT / "target" / "release" / "pamexo"))
RTOL = 1e-12
# both sides integrate to tight tolerances (the preset's absolute ones, 1e-6 rad/s on a rate,
# would by themselves allow differences of 1e-6 of the range); the comparison asks for 1e-6
SETS = [
    f"solver.rtol={RTOL}",
    "solver.atol_angle_rad=1e-12",
    "solver.atol_rate_rad_per_s=1e-10",
    "solver.atol_pressure_pa=1e-6",
]


def pamexo(*args, cwd):
    r = subprocess.run([str(PAMEXO), *args], cwd=cwd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


def args(extra):
    return [a for s in SETS + extra for a in ("--set", s)]


def reference(preset, tmp, extra):
    """`pamexo simulate` of the preset: time, states and valve columns."""
    sets = args(extra)
    pamexo("simulate", preset, *sets, "--out", "ref.csv", "--force", cwd=tmp)
    with open(tmp / "ref.csv") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def export(preset, tmp, extra=()):
    sets = args(list(extra))
    pamexo("fmu", preset, *sets, "--out", "wrist.fmu", "--force", cwd=tmp)
    return str(tmp / "wrist.fmu")


def schedule(ref, muscles):
    """The valve inputs as FMPy signals: one row at t = 0 and one at every switch."""
    t = ref["time_s"]
    codes = np.stack([ref[f"valve_{m}_state"] for m in muscles])
    change = np.flatnonzero(np.any(np.diff(codes, axis=1) != 0, axis=0)) + 1
    rows = [0, *change]
    dtype = [("time", np.float64)] + [(f"valve_{m}", np.int32) for m in muscles]
    # a trace row at a switch already holds the new states: the switch is at that row's time
    return np.array([(t[i], *codes[:, i].astype(int)) for i in rows], dtype=dtype)


MUSCLES = ["fe_ext", "fe_flex", "ru_uln", "ru_rad"]


def test_the_fmu_validates(tmp_path):
    fmu = export("wrist-paper", tmp_path)
    assert validate_fmu(fmu) == []
    md = fmpy.read_model_description(fmu)
    names = {v.name: v for v in md.modelVariables}
    assert names["valve_fe_ext"].causality == "input"
    assert names["theta_fe"].unit == "rad"
    assert names["joints.fe.inertia_kg_m2"].causality == "parameter"
    # parameters carry the unit of their key and the scenario's range; counts are Integer
    inertia = names["joints.fe.inertia_kg_m2"]
    assert inertia.unit == "kg.m2" and float(inertia.min) == 1e-7 and float(inertia.max) == 10.0
    assert names["environment.supply_bar_abs"].unit == "bar"
    assert names["plant.muscles_per_side"].type == "Integer"
    assert names["passive.ulnar.moment_n_m"].unit == "N.m"
    units = {u.name: u for u in md.unitDefinitions}
    assert float(units["bar"].baseUnit.factor) == 1e5


# every switch on the 1 ms output grid, so that the trace's valve columns give the schedule
# exactly (mode 1's calibrated hold of 2.0625 s would put two switches between grid points)
CASES = [
    ("wrist-paper", ["schedule.hold_time_s=2.0"]),
    ("wrist-paper-mode2-0.5hz", []),
]


@pytest.mark.parametrize("preset,extra", CASES)
def test_fmpy_matches_pamexo_simulate(tmp_path, preset, extra):
    ref = reference(preset, tmp_path, extra)
    fmu = export(preset, tmp_path, extra)
    t = ref["time_s"]
    h = t[1] - t[0]
    signals = schedule(ref, MUSCLES)
    assert len(signals) > 2, "the schedule switches"
    outputs = ["theta_fe", "omega_fe", "torque_fe", "theta_ru", "omega_ru", "torque_ru"]
    outputs += [f"p_{m}" for m in MUSCLES] + [f"force_{m}" for m in MUSCLES]
    res = fmpy.simulate_fmu(
        fmu,
        fmi_type="CoSimulation",
        start_time=0.0,
        stop_time=float(t[-1]),
        output_interval=float(h),
        relative_tolerance=RTOL,
        input=signals,
        output=outputs,
    )
    # the result holds the regular grid and, once more, each switch time: keep the grid points
    rt = res["time"]
    idx = np.searchsorted(rt, t - 1e-12)
    idx = np.minimum(idx, len(rt) - 1)
    assert np.allclose(rt[idx], t, rtol=0, atol=1e-9)
    deg, bar = np.pi / 180.0, 1e5
    pairs = {
        "theta_fe": ref["theta_fe_deg"] * deg,
        "omega_fe": ref["omega_fe_deg_per_s"] * deg,
        "torque_fe": ref["torque_fe_n_m"],
        "theta_ru": ref["theta_ru_deg"] * deg,
        "omega_ru": ref["omega_ru_deg_per_s"] * deg,
        "torque_ru": ref["torque_ru_n_m"],
    }
    for m in MUSCLES:
        pairs[f"p_{m}"] = ref[f"p_{m}_bar_abs"] * bar
        pairs[f"force_{m}"] = ref[f"force_{m}_n"]
    worst = {}
    for name, want in pairs.items():
        got = res[name][idx]
        scale = max(np.max(np.abs(want)), 1e-12)
        worst[name] = float(np.max(np.abs(got - want)) / scale)
    print(preset, {k: f"{v:.1e}" for k, v in worst.items()})
    bad = {k: v for k, v in worst.items() if v > 1e-6}
    assert not bad, f"outputs beyond 1e-6 of their range: {bad}"
    # the FMU's output, as FMPy writes it, is a trace `pamexo plot` draws (SI units and FMU
    # names read as pamexo's), here over the simulation it matches
    fmpy.util.write_csv(str(tmp_path / "fmu.csv"), res)
    pamexo("plot", "fmu.csv", "--compare", "ref.csv", "--out", "figures", cwd=tmp_path)
    page = (tmp_path / "figures" / "index.html").read_text()
    assert "angle-difference" in page and "fig-pressures" in page
