"""Tests of the Python package: scenarios and their keys, simulation, identification, sweeps
and the supervised plant. Run with ``pytest crates/pamexo-py/tests``."""

import math
import os

import numpy as np
import pandas as pd
import pytest

import pamexo


def test_presets_are_listed_and_load():
    names = pamexo.presets()
    assert "wrist-paper" in names and len(names) >= 9
    s = pamexo.Scenario.preset("wrist-paper")
    assert s.name == "wrist-paper"
    with pytest.raises(ValueError, match="no preset named"):
        pamexo.Scenario.preset("nope")


def test_set_and_get_any_key_and_the_text_keeps_its_comments():
    s = pamexo.Scenario.preset("wrist-paper")
    s.set("joints.fe.wrist_stiffness_n_m_per_rad", 3.0)
    assert s.get("joints.fe.wrist_stiffness_n_m_per_rad") == 3.0
    # a key inside an inline table
    s.set("initial.angles_deg.fe", 2.5)
    assert s.get("initial.angles_deg")["fe"] == 2.5
    # a key left at its default, and one the text leaves out with its table
    assert s.get("solver.max_steps") == 1_000_000
    assert s.get("safety.relief_pressure_bar_abs") is None
    s.set("safety.relief_pressure_bar_abs", 6.2)
    assert s.get("safety.relief_pressure_bar_abs") == 6.2
    text = s.to_toml()
    assert "# paper: Eq. (5)" in text
    again = pamexo.Scenario.from_toml(text)
    assert again.get("joints.fe.wrist_stiffness_n_m_per_rad") == 3.0


def test_bad_keys_and_values_raise_with_the_key_path_and_leave_the_scenario_alone():
    s = pamexo.Scenario.preset("wrist-paper")
    before = s.to_toml()
    with pytest.raises(ValueError, match="muscle.colour"):
        s.set("muscle.colour", 1.0)
    with pytest.raises(TypeError, match="joints.fe.inertia_kg_m2"):
        s.set("joints.fe.inertia_kg_m2", "heavy")
    with pytest.raises(ValueError, match=r"joints.fe.inertia_kg_m2 = -1.*1e-7"):
        s.set("joints.fe.inertia_kg_m2", -1.0)
    with pytest.raises(ValueError, match="finite"):
        s.set("joints.fe.inertia_kg_m2", math.nan)
    with pytest.raises(TypeError):
        s.set("joints.fe.inertia_kg_m2", object())
    with pytest.raises(ValueError, match="joints.fe.nothing"):
        s.get("joints.fe.nothing")
    assert s.to_toml() == before
    with pytest.raises(TypeError, match=r"mine.toml: scenario.name(.|\n)*line 2"):
        pamexo.Scenario.from_toml("[scenario]\nname = 3\n", "mine.toml")


def test_simulate_returns_numpy_columns_with_units_and_a_summary(tmp_path):
    r = pamexo.simulate("wrist-paper")
    t = r.trace
    assert isinstance(t["theta_fe_deg"], np.ndarray)
    assert len(t["time_s"]) == len(t["p_fe_ext_bar_abs"]) > 1000
    assert t["theta_fe_deg"].min() < -5.0
    assert r.summary["integrator"]["rhs_evaluations"] > 0
    assert r.summary["scenario"] == "wrist-paper"
    df = r.to_pandas()
    assert list(df.columns) == list(t)
    pl = r.to_polars()
    assert pl.columns == list(t) and pl.height == len(t["time_s"])
    # the same run as the command line's trace, column for column
    s = pamexo.Scenario.preset("wrist-paper")
    only = pamexo.simulate(s, columns=["theta_fe_deg", "torque_fe_n_m"])
    assert set(only.trace) == {"time_s", "theta_fe_deg", "torque_fe_n_m"}
    np.testing.assert_array_equal(only.trace["torque_fe_n_m"], t["torque_fe_n_m"])
    with pytest.raises(ValueError, match="no column"):
        pamexo.simulate(s, columns=["theta_xx_deg"])
    # a file path works too
    p = tmp_path / "s.toml"
    p.write_text(s.to_toml())
    np.testing.assert_array_equal(pamexo.simulate(str(p)).trace["theta_fe_deg"], t["theta_fe_deg"])


def test_identify_the_builtin_map_and_a_dataframe():
    fit = pamexo.identify(law="sarosi")
    assert fit.law == "sarosi"
    assert fit.statistics["r2"] >= 0.999
    a = fit.coefficients["a"]
    assert a.standard_error is not None and a.ci95[0] < a.value < a.ci95[1]
    all_fits = pamexo.identify(law="all")
    assert set(all_fits) == {"sarosi", "chou-hannaford", "tondu-lopez"}
    import io

    df = pd.read_csv(io.StringIO(pamexo._native.builtin_force_map()), comment="#")
    # a DataFrame has no comment lines: the nominal length is passed instead
    again = pamexo.identify(df, law="sarosi", nominal_length_m=0.25)
    assert again.values() == pytest.approx(fit.values(), rel=1e-9)
    with pytest.raises(ValueError, match="law"):
        pamexo.identify(law="hooke")


def test_a_grid_sweep_is_the_same_on_one_and_two_threads_and_matches_single_runs():
    design = {
        "joints.fe.wrist_stiffness_n_m_per_rad": [0.0, 3.0],
        "joints.fe.bearing_damping_n_m_s_per_rad": [0.5, 2.0],
    }
    metrics = ["range:theta_fe_deg", "peak_abs:torque_fe_n_m"]
    one = pamexo.sweep("wrist-paper-ta0.3", design, metrics=metrics, n_jobs=1)
    two = pamexo.sweep("wrist-paper-ta0.3", design, metrics=metrics, n_jobs=2)
    pd.testing.assert_frame_equal(one, two)
    assert len(one) == 4 and (one["status"] == "ok").all()
    # row 3 is stiffness 3, damping 2: the same as one simulate call with those keys
    s = pamexo.Scenario.preset("wrist-paper-ta0.3")
    s.set("joints.fe.wrist_stiffness_n_m_per_rad", 3.0)
    s.set("joints.fe.bearing_damping_n_m_s_per_rad", 2.0)
    theta = pamexo.simulate(s).trace["theta_fe_deg"]
    assert one["range:theta_fe_deg"][3] == theta.max() - theta.min()
    assert one["range:theta_fe_deg"][2] < one["range:theta_fe_deg"][0]


def test_random_and_latin_hypercube_designs_and_their_errors():
    lhs = pamexo.LatinHypercube(
        20,
        {
            "joints.fe.wrist_stiffness_n_m_per_rad": pamexo.LogUniform(0.1, 5.0),
            "muscle.force_scale": pamexo.Normal(0.25, 0.02, low=0.1),
        },
        seed=3,
    )
    t = pamexo.sweep("wrist-paper-ta0.3", lhs)
    k = t["joints.fe.wrist_stiffness_n_m_per_rad"]
    assert len(t) == 20 and k.min() >= 0.1 and k.max() <= 5.0
    strata = np.sort(np.floor(np.log(k / 0.1) / np.log(50.0) * 20)).astype(int)
    assert list(strata) == list(range(20))
    assert "peak_abs:torque_fe_n_m" in t.columns  # the standard metrics
    r = pamexo.sweep("wrist-paper-ta0.3", pamexo.Random(5, {"muscle.force_scale": pamexo.Uniform(0.2, 0.3)}, seed=1))
    assert len(r) == 5
    with pytest.raises(ValueError, match="no trace column"):
        pamexo.sweep("wrist-paper-ta0.3", {"muscle.force_scale": [0.2]}, metrics=["max:nothing"])
    with pytest.raises(ValueError, match=r"point 1.*bearing_damping"):
        pamexo.sweep("wrist-paper-ta0.3", {"joints.fe.bearing_damping_n_m_s_per_rad": [1.0, -1.0]})
    with pytest.raises(ValueError, match="low"):
        pamexo.sweep("wrist-paper-ta0.3", pamexo.Random(5, {"muscle.force_scale": pamexo.Uniform(1.0, 0.5)}))
    with pytest.raises(TypeError):
        pamexo.sweep("wrist-paper-ta0.3", [1, 2])


def test_paper_rows_as_sweep_metrics():
    t = pamexo.sweep(
        "wrist-paper",
        {"schedule.hold_time_s": [0.7814899]},
        metrics=["paper:mode1.fe.angle_end_discharge[0]", "trend:torque_range"],
    )
    assert t["paper:mode1.fe.angle_end_discharge[0]"][0] == pytest.approx(-9.24, abs=0.01)
    assert t["trend:torque_range"][0] in (0.0, 1.0)


def test_the_plant_steps_through_the_supervisor():
    plant = pamexo.Plant("wrist-paper", profile="passive", period_ms=1.0)
    obs = plant.reset()
    assert obs["time_s"] == 0.0 and obs["angle_deg"].shape == (2,)
    assert plant.muscles == ["fe_ext", "fe_flex", "ru_uln", "ru_rad"]
    obs, info = plant.step(["exhaust", "block", "block", "block"], 0.2)
    assert obs["time_s"] == pytest.approx(0.2)
    assert obs["angle_deg"][0] < -1.0
    assert info["applied"] == ["exhaust", "block", "block", "block"]
    assert info["reaction"] is None and info["events"] == []
    obs2, _ = plant.step({"fe_ext": 0, "fe_flex": 0, "ru_uln": 0, "ru_rad": 0}, 0.01)
    assert obs2["time_s"] == pytest.approx(0.21)
    with pytest.raises(ValueError, match="whole number"):
        plant.step([0, 0, 0, 0], 0.0015)
    with pytest.raises(ValueError, match="fe_ext"):
        plant.step(["open", 0, 0, 0], 0.01)
    with pytest.raises(ValueError, match="unknown muscle"):
        plant.step({"elbow": 0}, 0.01)
    assert plant.reset()["time_s"] == 0.0


def test_a_fitted_law_draws_through_its_data():
    import io

    import pandas as pd

    fit = pamexo.identify(law="sarosi")
    data = pd.read_csv(io.StringIO(pamexo.builtin_force_map()), comment="#")
    eps = 1 - data["length_m"].to_numpy() / fit.statistics["nominal_length_m"]
    predicted = np.maximum(0, fit.force(data["pressure_kpa"].to_numpy(), eps))
    rms = np.sqrt(np.mean((predicted - data["force_n"].to_numpy()) ** 2))
    assert rms < 1.5 * fit.statistics["rmse"], (rms, fit.statistics["rmse"])
    # broadcasting: one pressure over many contractions
    assert fit.force(400.0, np.linspace(0, 0.2, 7)).shape == (7,)
    # more force at more pressure, less at more contraction
    assert fit.force(500.0, 0.05) > fit.force(300.0, 0.05) > fit.force(300.0, 0.15)


def test_plot_sweep_writes_the_report_of_a_sweep(tmp_path):
    design = {
        "joints.fe.wrist_stiffness_n_m_per_rad": [0.0, 2.0, 5.0],
        "valves.discharge_effective_area_mm2": [0.1, 0.34],
    }
    table = pamexo.sweep("wrist-paper", design, metrics=["range:theta_fe_deg", "peak_abs:torque_fe_n_m"])
    page = pamexo.plot_sweep(table, tmp_path / "report")
    assert os.path.isfile(page)
    influence = (tmp_path / "report" / "influence.csv").read_text().splitlines()
    assert len(influence) == 1 + 2 * 2
    # a full grid: the Sobol index is given, and the opening moves the range most
    row = [l for l in influence if l.startswith('"range:theta_fe_deg","valves')][0]
    assert float(row.split(",")[3]) > 0.5, influence
    with pytest.raises(ValueError, match="not empty"):
        pamexo.plot_sweep(table, tmp_path / "report")
