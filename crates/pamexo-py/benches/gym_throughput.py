"""Environment steps per second of pamexo.gym's vector environment against a Python loop over
``Plant.step``, both with 1 ms steps of the wrist-paper plant under the passive profile.

    python crates/pamexo-py/benches/gym_throughput.py [--rounds 7] [--envs 64] [--seconds 1.0]

Rounds are interleaved (vector, loop, vector, loop, ...) so that the machine's load falls on
both alike; each kind reports its median and its spread (min to max) over the rounds, and the
ratio of the medians. The target: at least 200,000 environment steps per second on 2 cores.
"""

import argparse
import os
import statistics
import time

import numpy as np

import pamexo
import pamexo.gym as pg


def vector_rate(venv, actions, seconds):
    venv.reset(seed=1)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(10):
            venv.step(actions)
        steps += 10 * venv.num_envs
    return steps / (time.perf_counter() - start)


def loop_rate(plants, command, seconds):
    for p in plants:
        p.reset()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for p in plants:
            p.step(command, 0.001)
        steps += len(plants)
    return steps / (time.perf_counter() - start)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=1.0)
    a = ap.parse_args()
    # long episodes: no autoreset inside a round (an episode of 1 ms steps lasts 60 s)
    venv = pg.WristVectorEnv(a.envs, step_ms=1.0, time_limit_s=60.0)
    # block every valve: the plant stays inside the limits, so neither side trips
    actions = np.ones((a.envs, 4))
    plants = [pamexo.Plant("wrist-paper") for _ in range(8)]
    command = ["block"] * 4
    vec, loop = [], []
    for _ in range(a.rounds):
        vec.append(vector_rate(venv, actions, a.seconds))
        loop.append(loop_rate(plants, command, a.seconds))
    print(f"cores: {os.cpu_count()}, envs: {a.envs}, rounds: {a.rounds}, {a.seconds} s each")
    for name, r in (("vector env (one Rust call per step of all envs)", vec), ("Python loop over Plant.step", loop)):
        print(f"{name}: median {statistics.median(r):,.0f} steps/s (min {min(r):,.0f}, max {max(r):,.0f})")
    print(f"ratio of the medians: {statistics.median(vec) / statistics.median(loop):.1f}x")
    print(f"target 200,000 steps/s: {'met' if statistics.median(vec) >= 200_000 else 'NOT met'}")


if __name__ == "__main__":
    main()
