"""pamexo.gym: the Gymnasium environment over the supervised plant and its vector form."""

import pathlib

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pamexo
import pamexo.gym as pg

CHARGE, BLOCK, EXHAUST = 2, 1, 0
ROOT = pathlib.Path(__file__).resolve().parents[3]
PASSIVE = (ROOT / "crates" / "pamexo-therapy" / "profiles" / "passive.toml").read_text()


def test_check_env_passes_on_both_action_kinds():
    check_env(pg.WristEnv(time_limit_s=0.5), skip_render_check=True)
    check_env(pg.WristEnv(action="pressure", time_limit_s=0.5), skip_render_check=True)


def test_it_is_registered_and_its_observation_is_documented():
    env = gym.make("pamexo/Wrist-v0", time_limit_s=0.2)
    obs, info = env.reset(seed=3)
    names = env.unwrapped.observation_names
    assert names[:2] == ["angle_fe_deg", "angle_ru_deg"]
    assert names[-2:] == ["supply_bar_abs", "tripped"]
    assert obs.shape == (len(names),) and env.observation_space.contains(obs)
    assert env.action_space == gym.spaces.MultiDiscrete([3, 3, 3, 3])
    # the scenario's initial pressures (6 bar in wrist-paper)
    assert obs[names.index("pressure_fe_ext_bar_abs")] == pytest.approx(6.0, abs=0.01)


def test_a_valve_action_moves_the_wrist_and_the_time_limit_truncates():
    env = pg.WristEnv(step_ms=10.0, time_limit_s=0.3, target_deg=(-5.0, 0.0))
    obs, _ = env.reset(seed=1)
    first_reward = None
    for k in range(30):
        # exhaust the extensor: the wrist flexes (negative fe)
        obs, reward, terminated, truncated, info = env.step([EXHAUST, BLOCK, BLOCK, BLOCK])
        first_reward = reward if first_reward is None else first_reward
        assert not terminated
        assert truncated == (k == 29)
    assert obs[0] < -1.0 and info["time_s"] == pytest.approx(0.3)
    # the default reward is minus the tracking error, degrees
    assert reward == pytest.approx(-(abs(obs[0] + 5.0) + abs(obs[1])))
    assert reward > first_reward
    with pytest.raises(RuntimeError, match="reset"):
        env.step([BLOCK] * 4)


def narrow_profile(tmp_path):
    """The passive profile with 5 degrees of flexion permitted."""
    path = tmp_path / "narrow.toml"
    path.write_text(PASSIVE.replace("flexion = 60.0", "flexion = 5.0"))
    return str(path)


def test_a_supervisor_trip_terminates_the_episode(tmp_path):
    # exhausting the extensor and charging the flexor flexes the wrist past 5 degrees: the
    # supervisor trips before the limit, and the episode ends there
    env = pg.WristEnv(profile=narrow_profile(tmp_path), step_ms=50.0, time_limit_s=20.0)
    env.reset(seed=0)
    for _ in range(400):
        obs, reward, terminated, truncated, info = env.step([EXHAUST, CHARGE, BLOCK, BLOCK])
        if terminated:
            break
    assert terminated and not truncated and info["tripped"]
    assert obs[env.observation_names.index("tripped")] == 1.0
    assert obs[0] > -5.0 and info["breaches"] == 0, (obs, info)


def test_reset_is_deterministic_for_a_seed_and_draws_within_the_options():
    env = pg.WristEnv(time_limit_s=1.0)
    options = {"initial_angle_deg": (-8.0, 8.0), "stiffness_n_m_per_rad": (1.0, 4.0), "target_deg": (-10.0, 10.0)}
    a, ia = env.reset(seed=42, options=options)
    b, ib = env.reset(seed=42, options=options)
    c, ic = env.reset(seed=43, options=options)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ia["target_deg"], ib["target_deg"])
    assert not np.array_equal(a, c)
    assert np.all(np.abs(a[:2]) <= 8.0) and np.all(np.abs(ia["target_deg"]) <= 10.0)
    assert 0.0 < np.abs(a[:2]).min()
    # the same actions from the same seed give the same episode (a patient drawn, at rest)
    options = {"stiffness_n_m_per_rad": (1.0, 4.0), "damping_n_m_s_per_rad": (0.02, 0.1), "target_deg": (-10.0, 10.0)}
    runs = []
    for _ in range(2):
        env.reset(seed=7, options=options)
        runs.append([env.step([EXHAUST, CHARGE, BLOCK, BLOCK])[0] for _ in range(5)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
    env.reset(seed=8, options=options)
    other = [env.step([EXHAUST, CHARGE, BLOCK, BLOCK])[0] for _ in range(5)]
    assert not np.array_equal(np.array(other), np.array(runs[0]))
    with pytest.raises(ValueError, match="stiffnes"):
        env.reset(options={"stiffnes": (1, 2)})
    with pytest.raises(ValueError, match="initial_angle_deg"):
        env.reset(options={"initial_angle_deg": (5, 1)})


def test_a_pressure_set_point_is_held():
    env = pg.WristEnv(action="pressure", step_ms=20.0, time_limit_s=2.0)
    obs, _ = env.reset(seed=1)
    names = env.observation_names
    target = np.array([3.0, 3.0, 5.0, 5.0])
    for _ in range(50):
        obs, *_ = env.step(target)
    p = obs[names.index("pressure_fe_ext_bar_abs") : names.index("supply_bar_abs")]
    np.testing.assert_allclose(p, target, atol=0.3)


def test_a_custom_reward_hook():
    env = pg.WristEnv(reward=lambda obs, target, info: 1.0 if not info["tripped"] else -100.0)
    env.reset(seed=1)
    assert env.step([BLOCK] * 4)[1] == 1.0


def test_the_vector_env_matches_single_envs_and_autoresets():
    n = 4
    venv = pg.WristVectorEnv(n, step_ms=10.0, time_limit_s=0.05)
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (n, len(venv.observation_names))
    assert venv.observation_space.contains(obs)
    single = pg.WristEnv(step_ms=10.0, time_limit_s=0.05)
    s_obs, _ = single.reset(seed=5)
    actions = np.array([[EXHAUST, CHARGE, BLOCK, BLOCK], [BLOCK] * 4, [CHARGE, EXHAUST, BLOCK, BLOCK], [BLOCK] * 4])
    for k in range(5):
        obs, rewards, terminated, truncated, info = venv.step(actions)
        s_obs, s_reward, *_ = single.step(actions[0])
        np.testing.assert_allclose(obs[0], s_obs, rtol=0, atol=1e-12)
        assert rewards[0] == pytest.approx(s_reward)
    assert truncated.all() and not terminated.any()
    # the next step starts every plant again
    obs, rewards, terminated, truncated, _ = venv.step(actions)
    assert np.all(rewards == 0.0) and not truncated.any()
    np.testing.assert_allclose(obs[:, 0], 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((n + 1, 4)))


def test_the_batch_refuses_bad_actions():
    batch = pamexo._native.PlantBatch([pamexo.Scenario.preset("wrist-paper")] * 2, "passive", 1.0)
    with pytest.raises(ValueError, match="finite"):
        batch.step(np.full((2, 4), np.nan), 0.001)
    with pytest.raises(ValueError, match="whole number"):
        batch.step(np.ones((2, 4)), 0.0015)
