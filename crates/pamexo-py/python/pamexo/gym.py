"""Gymnasium environments over the supervised plant (needs ``gymnasium``).

``import pamexo.gym`` registers ``pamexo/Wrist-v0``::

    import gymnasium as gym
    import pamexo.gym

    env = gym.make("pamexo/Wrist-v0", target_deg=(10.0, 0.0))
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    venv = pamexo.gym.WristVectorEnv(64)          # 64 plants stepped in one Rust call

Both step the simulated plant of a scenario through the same safety supervisor as a session:
every period it checks the sensors against the patient profile's limits and passes the
command or replaces it with its reaction. A supervisor trip *terminates* the episode; the time
limit *truncates* it.

Observation (a ``Box`` of float64, in this order): per DOF the angle (deg), per DOF the rate
(deg/s), per muscle the pressure (bar abs), the supply pressure (bar abs), and the supervisor's
state (0 armed, 1 tripped). :attr:`WristEnv.observation_names` names each entry.

Actions: ``action="valves"`` (default) is ``MultiDiscrete([3] * muscles)``, per muscle 0 exhaust,
1 block, 2 charge, held for the whole step; ``action="pressure"`` is a ``Box`` of pressure
set-points (bar abs, 1 to ``max_pressure_bar``), held every period by charging below and
exhausting above each set-point by more than ``pressure_band_bar``.

Reward: by default the negative tracking error, ``-|angle - target|`` summed over the DOFs, in
degrees, after the step. ``reward=f`` replaces it: ``f(observation, target_deg, info) -> float``
(for the vector environment, arrays with one row per plant, returning one reward per plant).

``reset(seed=..., options=...)`` is deterministic for a seed. ``options`` may give ranges
``(low, high)`` drawn uniformly at every reset: ``stiffness_n_m_per_rad`` and
``damping_n_m_s_per_rad`` (the patient's wrist, every DOF), ``initial_angle_deg`` (every DOF),
and ``target_deg`` (every DOF) for a new target. Any key of the passive wrist's ``[passive]``
table (``"passive.extension.moment_n_m": (0.8, 1.6)``) is drawn the same way. For the realistic
patient, pass ``scenario=Scenario.preset("wrist-paper").with_patient("healthy")`` and
``profile="healthy"``: its joints' linear stiffness is then 0, and ``stiffness_n_m_per_rad`` is
refused with the key.
"""

from __future__ import annotations

import inspect
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native
from . import _scenario as _as_scenario
from ._native import Scenario

__all__ = ["WristEnv", "WristVectorEnv", "tracking_reward"]

RANGE_KEYS = {
    "stiffness_n_m_per_rad": "joints.{dof}.wrist_stiffness_n_m_per_rad",
    "damping_n_m_s_per_rad": "joints.{dof}.wrist_damping_n_m_s_per_rad",
    "initial_angle_deg": "initial.angles_deg.{dof}",
}


def tracking_reward(observation: np.ndarray, target_deg: np.ndarray, info: Dict[str, Any]) -> Any:
    """The default reward: minus the sum over DOFs of |angle - target|, degrees. Works on one
    observation or on rows of them."""
    dofs = target_deg.shape[-1]
    return -np.abs(observation[..., :dofs] - target_deg).sum(axis=-1)


def _dofs(scenario: Scenario) -> List[str]:
    """The scenario's DOF names, from its angle columns (``theta_<dof>_deg``)."""
    return [c[len("theta_") : -len("_deg")] for c in scenario.columns() if c.startswith("theta_") and c.endswith("_deg")]


def _check_range(name: str, r: Any) -> Tuple[float, float]:
    try:
        low, high = (float(r[0]), float(r[1]))
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"options[{name!r}]: expected (low, high), got {r!r}") from None
    if not (np.isfinite(low) and np.isfinite(high) and low <= high):
        raise ValueError(f"options[{name!r}] = {r!r}: expected finite low <= high")
    return low, high


class _Common:
    """What the single and the vector environment share: the spaces, the randomised scenario
    and the reward."""

    def _setup(self, scenario, profile, period_ms, step_ms, time_limit_s, action, max_pressure_bar,
               pressure_band_bar, target_deg, reward):
        self._base = _as_scenario(scenario)
        self._base_text = self._base.to_toml()
        self.dofs = _dofs(self._base)
        if not (step_ms > 0 and time_limit_s > 0):
            raise ValueError(f"step_ms = {step_ms}, time_limit_s = {time_limit_s}: expected positive")
        self._dt = step_ms * 1e-3
        self._steps = max(1, int(round(time_limit_s / self._dt)))
        if action not in ("valves", "pressure"):
            raise ValueError(f"action {action!r}: expected 'valves' or 'pressure'")
        self._action = action
        self._band = float(pressure_band_bar)
        self._profile, self._period_ms = profile, period_ms
        self._target0 = self._target_array(target_deg)
        self._reward = reward or tracking_reward
        self._max_pressure = float(max_pressure_bar)

    def _target_array(self, target: Any) -> np.ndarray:
        t = np.broadcast_to(np.asarray(target, dtype=float), (len(self.dofs),)).copy()
        if not np.all(np.isfinite(t)):
            raise ValueError(f"target_deg = {target!r}: expected finite angles, one per DOF ({self.dofs})")
        return t

    def _spaces(self, batch: "_native.PlantBatch"):
        muscles = batch.muscles()
        self.muscles = muscles
        nd, nm = len(self.dofs), len(muscles)
        self.observation_names = (
            [f"angle_{d}_deg" for d in self.dofs]
            + [f"rate_{d}_deg_per_s" for d in self.dofs]
            + [f"pressure_{m}_bar_abs" for m in muscles]
            + ["supply_bar_abs", "tripped"]
        )
        low = np.array([-90.0] * nd + [-np.inf] * nd + [0.0] * (nm + 1) + [0.0])
        high = np.array([90.0] * nd + [np.inf] * nd + [np.inf] * (nm + 1) + [1.0])
        obs = spaces.Box(low, high, dtype=np.float64)
        if self._action == "valves":
            act = spaces.MultiDiscrete([3] * nm)
        else:
            act = spaces.Box(1.0, self._max_pressure, shape=(nm,), dtype=np.float64)
        return obs, act

    def _draw(self, rng: np.random.Generator, options: Optional[Dict[str, Any]]) -> Tuple[Scenario, np.ndarray]:
        """The scenario of one episode and its target, drawn from ``options``' ranges."""
        options = dict(options or {})
        passive = sorted(k for k in options if k.startswith("passive."))
        unknown = set(options) - set(RANGE_KEYS) - {"target_deg"} - set(passive)
        if unknown:
            raise ValueError(
                f"options {sorted(unknown)}: expected {sorted(RANGE_KEYS) + ['target_deg']} or keys of the scenario's [passive] table"
            )
        values = {k: float(rng.uniform(*_check_range(k, options[k]))) for k in passive}
        for name, pattern in RANGE_KEYS.items():
            if name in options:
                low, high = _check_range(name, options[name])
                for d in self.dofs:
                    values[pattern.format(dof=d)] = float(rng.uniform(low, high))
        target = self._target0
        if "target_deg" in options:
            low, high = _check_range("target_deg", options["target_deg"])
            target = rng.uniform(low, high, size=len(self.dofs))
        if not values:
            return self._base, target
        s = Scenario.from_toml(self._base_text, "pamexo.gym scenario")
        s.set_many(values)
        return s, target

    def _actions(self, action: Any, n: int) -> np.ndarray:
        return np.asarray(action, dtype=float).reshape(n, len(self.muscles))

    def _band_arg(self) -> Optional[float]:
        return self._band if self._action == "pressure" else None


class WristEnv(_Common, gym.Env):
    """One supervised plant as a Gymnasium environment (registered as ``pamexo/Wrist-v0``).

    ``WristEnv(scenario="wrist-paper", profile="passive", period_ms=1.0, step_ms=10.0,
    time_limit_s=5.0, action="valves", max_pressure_bar=7.0, pressure_band_bar=0.05,
    target_deg=(10.0, 0.0), reward=None)``; see the module's documentation.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: Union[Scenario, str] = "wrist-paper",
        profile: str = "passive",
        period_ms: float = 1.0,
        step_ms: float = 10.0,
        time_limit_s: float = 5.0,
        action: str = "valves",
        max_pressure_bar: float = 7.0,
        pressure_band_bar: float = 0.05,
        target_deg: Any = (10.0, 0.0),
        reward: Optional[Callable[..., float]] = None,
    ):
        self._setup(scenario, profile, period_ms, step_ms, time_limit_s, action, max_pressure_bar,
                    pressure_band_bar, target_deg, reward)
        self._batch = _native.PlantBatch([self._base], profile, period_ms)
        self.observation_space, self.action_space = self._spaces(self._batch)
        self._target = self._target0
        self._t = 0
        self._done = True

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        super().reset(seed=seed)
        scenario, self._target = self._draw(self.np_random, options)
        obs = self._batch.reset(0, scenario)
        self._t, self._done = 0, False
        return obs, {"target_deg": self._target.copy(), "time_s": 0.0}

    def step(self, action: Any):
        if self._done:
            raise RuntimeError("step after the episode ended: call reset()")
        obs, tripped, breaches, times = self._batch.step(self._actions(action, 1), self._dt, self._band_arg())
        self._t += 1
        info = {"time_s": float(times[0]), "tripped": bool(tripped[0]), "breaches": int(breaches[0]),
                "target_deg": self._target.copy()}
        reward = float(self._reward(obs[0], self._target, info))
        terminated = bool(tripped[0])
        truncated = not terminated and self._t >= self._steps
        self._done = terminated or truncated
        return obs[0], reward, terminated, truncated, info


class WristVectorEnv(_Common, VectorEnv):
    """``num_envs`` supervised plants stepped together in one Rust call, in parallel and
    without the GIL (Gymnasium's ``VectorEnv``; autoreset on the next step). Takes the
    arguments of :class:`WristEnv`. ``infos`` holds per plant ``time_s``, ``tripped`` and
    ``breaches`` (arrays)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 8, scenario: Union[Scenario, str] = "wrist-paper", **kwargs: Any):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs = {num_envs}: expected at least 1")
        # WristEnv's arguments and defaults, but the scenario
        args = {k: p.default for k, p in inspect.signature(WristEnv.__init__).parameters.items()
                if k not in ("self", "scenario")}
        unknown = set(kwargs) - set(args)
        if unknown:
            raise TypeError(f"unexpected arguments {sorted(unknown)}")
        args.update(kwargs)
        self._setup(scenario, **args)
        self.num_envs = int(num_envs)
        self._batch = _native.PlantBatch([self._base] * self.num_envs, args["profile"], args["period_ms"])
        self.single_observation_space, self.single_action_space = self._spaces(self._batch)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._targets = np.tile(self._target0, (self.num_envs, 1))
        self._t = np.zeros(self.num_envs, dtype=np.int64)
        self._ended = np.zeros(self.num_envs, dtype=bool)
        self._rng = np.random.default_rng()
        self._options: Optional[Dict[str, Any]] = None

    def _reset_one(self, i: int) -> np.ndarray:
        scenario, self._targets[i] = self._draw(self._rng, self._options)
        self._t[i] = 0
        return self._batch.reset(i, scenario)

    def reset(self, *, seed: Optional[Union[int, Sequence[int]]] = None, options: Optional[Dict[str, Any]] = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._options = options
        obs = np.stack([self._reset_one(i) for i in range(self.num_envs)])
        self._ended[:] = False
        return obs, {"target_deg": self._targets.copy()}

    def step(self, actions: Any):
        obs, tripped, breaches, times = self._batch.step(self._actions(actions, self.num_envs), self._dt,
                                                          self._band_arg())
        self._t += 1
        info = {"time_s": times, "tripped": tripped, "breaches": breaches.astype(np.int64)}
        rewards = np.asarray(self._reward(obs, self._targets, info), dtype=float)
        terminated = tripped.copy()
        truncated = ~terminated & (self._t >= self._steps)
        # the plants whose episode ended at the last step start again now (NEXT_STEP)
        for i in np.flatnonzero(self._ended):
            obs[i] = self._reset_one(i)
            rewards[i], terminated[i], truncated[i] = 0.0, False, False
        self._ended = terminated | truncated
        info["target_deg"] = self._targets.copy()
        return obs, rewards, terminated, truncated, info


gym.register(id="pamexo/Wrist-v0", entry_point="pamexo.gym:WristEnv")
