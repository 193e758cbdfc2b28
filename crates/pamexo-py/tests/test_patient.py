"""The realistic patient from Python: a scenario with a profile's wrist, the passive wrist's
keys, and the moment it puts on the joint. Run with ``pytest crates/pamexo-py/tests``."""

import numpy as np
import pytest

import pamexo


def test_with_patient_puts_the_profiles_wrist_into_the_scenario():
    s = pamexo.Scenario.preset("wrist-paper")
    healthy = s.with_patient("healthy")
    assert healthy.get("passive.extension.moment_n_m") == pytest.approx(1.2)
    assert healthy.get("passive.coupling_n_m_per_rad") == pytest.approx(0.12)
    assert healthy.get("joints.fe.wrist_stiffness_n_m_per_rad") == 0.0
    assert healthy.get("joints.fe.wrist_damping_n_m_s_per_rad") == pytest.approx(0.06)
    # the original is unchanged, and a linear profile gives Eq. (11)'s terms and no passive wrist
    assert s.get("passive.extension.moment_n_m") == 0.0
    linear = s.with_patient("passive")
    assert linear.get("joints.fe.wrist_stiffness_n_m_per_rad") == pytest.approx(3.0)
    assert linear.get("passive.flexion.slope_n_m_per_rad") == 0.0
    # a second passive wrist is refused rather than replaced
    with pytest.raises(ValueError, match=r"\[passive\]"):
        healthy.with_patient("healthy")
    with pytest.raises(ValueError, match="profile"):
        s.with_patient("no-such-profile")


def test_the_passive_wrist_pulls_a_vented_joint_back_towards_neutral():
    # every muscle vented from an extended wrist: the passive moment alone moves it
    def final_angle(s):
        s.set("initial.angles_deg.fe", 15.0)
        s.set("initial.pressure_bar_abs", 1.0)
        s.set("schedule.actuation_time_s", 0.5)
        r = pamexo.simulate(s, columns=["theta_fe_deg"])
        return r.trace["theta_fe_deg"][-1]

    none = final_angle(pamexo.Scenario.preset("wrist-paper"))
    healthy = final_angle(pamexo.Scenario.preset("wrist-paper").with_patient("healthy"))
    assert np.isfinite(healthy)
    # without a patient only the vented muscles' passive tension acts; the patient's wrist
    # (0.065 N m at 15 degrees of extension) adds its pull towards neutral
    assert healthy < none - 0.01, (none, healthy)


def test_passive_keys_are_checked_with_their_key():
    s = pamexo.Scenario.preset("wrist-paper")
    with pytest.raises(ValueError, match="passive.ulnar.slope_n_m_per_rad"):
        s.set("passive.ulnar.slope_n_m_per_rad", -1.0)
    s.set_many({"passive.flexion.slope_n_m_per_rad": 0.2, "passive.radial.slope_n_m_per_rad": 0.5})
    assert s.get("passive.flexion.slope_n_m_per_rad") == pytest.approx(0.2)


def test_the_gym_runs_the_realistic_patient_and_draws_its_keys():
    from gymnasium.utils.env_checker import check_env

    import pamexo.gym

    scenario = pamexo.Scenario.preset("wrist-paper").with_patient("healthy")
    env = pamexo.gym.WristEnv(scenario=scenario, profile="healthy")
    check_env(env, skip_render_check=True)
    opts = {"passive.extension.moment_n_m": (0.8, 1.6)}
    a, _ = env.reset(seed=3, options=opts)
    b, _ = env.reset(seed=3, options=opts)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="passive.flexion.slope_n_m_per_rad"):
        env.reset(seed=1, options={"passive.flexion.slope_n_m_per_rad": (-2.0, -1.0)})
    with pytest.raises(ValueError, match="options"):
        env.reset(seed=1, options={"nope": (0, 1)})
