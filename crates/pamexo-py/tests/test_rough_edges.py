"""The Python package as a new user tries it: NumPy values, integer keys, n_jobs, pickling, data
frames and dicts for identify, set_many, and the real-time options of a device plant."""

import copy
import io
import pickle

import numpy as np
import pandas as pd
import pytest

import pamexo


def test_numpy_scalars_set_any_key_and_an_integer_key_takes_a_numpy_integer():
    s = pamexo.Scenario.preset("wrist-paper")
    s.set("solver.max_steps", np.int64(5000))
    assert s.get("solver.max_steps") == 5000
    s.set("joints.fe.wrist_stiffness_n_m_per_rad", np.float32(2.5))
    assert s.get("joints.fe.wrist_stiffness_n_m_per_rad") == pytest.approx(2.5)
    s.set("solver.max_steps", np.uint16(700))
    assert s.get("solver.max_steps") == 700
    with pytest.raises(ValueError, match="solver.max_steps.*64-bit"):
        s.set("solver.max_steps", 10**30)
    with pytest.raises(TypeError, match="solver.max_steps"):
        s.set("solver.max_steps", 12.5)
    assert s.get("solver.max_steps") == 700
    # a whole float (what a sweep or NumPy hands out) sets an integer key
    s.set("solver.max_steps", np.float64(800.0))
    assert s.get("solver.max_steps") == 800


def test_an_integer_key_is_swept():
    table = pamexo.sweep("wrist-paper", {"solver.max_steps": [200000, 500000]}, metrics=["final:theta_fe_deg"])
    assert list(table["solver.max_steps"]) == [200000, 500000]
    assert list(table["status"]) == ["ok", "ok"]


def test_a_nan_or_a_non_number_in_a_design_names_the_key():
    key = "joints.fe.wrist_stiffness_n_m_per_rad"
    with pytest.raises(ValueError, match=f"design\\['{key}'\\].*nan.*finite"):
        pamexo.sweep("wrist-paper", {key: [1.0, float("nan")]})
    with pytest.raises(ValueError, match=f"{key}.*low.*finite"):
        pamexo.sweep("wrist-paper", pamexo.Random(4, {key: pamexo.LogUniform(float("nan"), 2.0)}))
    with pytest.raises(TypeError, match=f"{key}.*'a'"):
        pamexo.sweep("wrist-paper", {key: [1.0, "a"]})


def test_n_jobs_counts_as_joblib_does():
    design = {"joints.fe.wrist_stiffness_n_m_per_rad": [0.0, 3.0]}
    every = pamexo.sweep("wrist-paper", design, n_jobs=-1)
    one = pamexo.sweep("wrist-paper", design, n_jobs=1)
    pd.testing.assert_frame_equal(every, one)
    with pytest.raises(ValueError, match="n_jobs = 0"):
        pamexo.sweep("wrist-paper", design, n_jobs=0)
    with pytest.raises(ValueError, match="n_jobs"):
        pamexo.sweep("wrist-paper", design, n_jobs=-10_000)
    with pytest.raises(TypeError, match="n_jobs"):
        pamexo.sweep("wrist-paper", design, n_jobs=1.5)


def test_scenarios_results_and_fits_pickle_and_deep_copy():
    s = pamexo.Scenario.preset("wrist-paper")
    s.set("joints.fe.wrist_stiffness_n_m_per_rad", 3.0)
    for t in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s), copy.copy(s)):
        assert t.to_toml() == s.to_toml() and t.name == s.name
        assert t.get("joints.fe.wrist_stiffness_n_m_per_rad") == 3.0
    d = copy.deepcopy(s)
    d.set("joints.fe.wrist_stiffness_n_m_per_rad", 1.0)
    assert s.get("joints.fe.wrist_stiffness_n_m_per_rad") == 3.0

    r = pamexo.simulate(s, columns=["theta_fe_deg"])
    back = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(back.trace["theta_fe_deg"], r.trace["theta_fe_deg"])
    assert back.summary == r.summary and back.solve_seconds == r.solve_seconds
    assert copy.deepcopy(r).summary == r.summary

    fit = pamexo.identify(law="sarosi", starts=2)
    again = pickle.loads(pickle.dumps(fit))
    assert again.values() == fit.values() and again.statistics == fit.statistics


def _force_map() -> pd.DataFrame:
    return pd.read_csv(io.StringIO(pamexo.builtin_force_map()), comment="#")


def test_identify_takes_pandas_polars_and_a_dict_alike():
    import polars as pl

    data = _force_map()
    length = 0.25
    a = pamexo.identify(data, starts=2, nominal_length_m=length)
    b = pamexo.identify(pl.from_pandas(data), starts=2, nominal_length_m=length)
    c = pamexo.identify({k: data[k].to_numpy() for k in data.columns}, starts=2, nominal_length_m=length)
    assert a.values() == pytest.approx(b.values()) and a.values() == pytest.approx(c.values())


def test_identify_names_the_argument_and_the_row():
    data = _force_map()
    with pytest.raises(ValueError, match="nominal_length_m=") as e:
        pamexo.identify(data, starts=1)
    assert "--nominal-length-m" not in str(e.value)
    bad = data.copy()
    bad.loc[3, "force_n"] = -5.0
    with pytest.raises(ValueError, match="data row 3") as e:
        pamexo.identify(bad, starts=1, nominal_length_m=0.25)
    assert "force_n" in str(e.value)
    with pytest.raises(ValueError, match="differ in length"):
        pamexo.identify({"pressure_kpa": [1, 2], "length_m": [0.2], "force_n": [1, 2]})
    with pytest.raises(TypeError, match="dict of arrays"):
        pamexo.identify(42)


def test_set_many_sets_all_or_nothing():
    s = pamexo.Scenario.preset("wrist-paper")
    s.set_many({"joints.fe.wrist_stiffness_n_m_per_rad": 2.0, "joints.ru.wrist_stiffness_n_m_per_rad": 4.0})
    assert s.get("joints.ru.wrist_stiffness_n_m_per_rad") == 4.0
    s.set_many([("solver.max_steps", np.int32(900))])
    assert s.get("solver.max_steps") == 900
    before = s.to_toml()
    with pytest.raises(ValueError, match="joints.fe.inertia_kg_m2"):
        s.set_many({"joints.fe.wrist_stiffness_n_m_per_rad": 1.0, "joints.fe.inertia_kg_m2": -1.0})
    assert s.to_toml() == before


def test_real_time_options_of_a_device_plant_are_checked_and_reported():
    with pytest.raises(ValueError, match="fifo = 0"):
        pamexo.Plant.over_device("wrist-paper", address="127.0.0.1:9", fifo=0)
    with pamexo.DeviceSim("wrist-paper") as sim:
        plant = pamexo.Plant.over_device("wrist-paper", address=sim.address, cpu=0)
        assert len(plant.realtime_notes) == 1 and "CPU 0" in plant.realtime_notes[0]
    assert pamexo.Plant("wrist-paper").realtime_notes == []


def test_a_link_that_cannot_connect_is_a_link_error():
    with pytest.raises(pamexo.LinkError, match="cannot connect") as e:
        pamexo.Plant.over_device("wrist-paper", address="127.0.0.1:9")
    assert e.value.tripped is False and e.value.safe_state_confirmed is None


def test_the_text_and_the_compiled_scenario_agree_after_sets():
    # set edits the compiled spec and the commented text separately: both must say the same
    s = pamexo.Scenario.preset("wrist-paper-ta0.3")
    s.set("joints.fe.inertia_kg_m2", 0.021)
    s.set("initial.angles_deg.fe", 1.5)
    s.set("safety.relief_pressure_bar_abs", 6.2)
    s.set("solver.max_steps", 5000.0)
    s.set_many({"muscle.force_scale": 0.9, "schedule.actuation_time_s": 0.25})
    again = pamexo.Scenario.from_toml(s.to_toml())
    for key in ["joints.fe.inertia_kg_m2", "initial.angles_deg", "safety.relief_pressure_bar_abs",
                "solver.max_steps", "muscle.force_scale", "schedule.actuation_time_s"]:
        assert again.get(key) == s.get(key), key
    a = pamexo.simulate(s, columns=["theta_fe_deg"]).trace["theta_fe_deg"]
    b = pamexo.simulate(again, columns=["theta_fe_deg"]).trace["theta_fe_deg"]
    assert a.shape == b.shape and (a == b).all()
    assert "# paper: Eq. (5)" in s.to_toml()
