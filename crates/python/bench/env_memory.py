"""Resident memory over random `Env.step`s (issue 22): flat within 10% over
the last half?

    python crates/python/bench/env_memory.py [--steps 20000] [SCENARIO]

Random twists in the Gymnasium action space; an episode that stops is reset
with the next seed. Prints the resident set size (Linux /proc) every tenth
of the steps and the growth over the last half.
"""

from __future__ import annotations

import argparse

import numpy as np

import servo25d.gym


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario", nargs="?", default="default")
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    env = servo25d.gym.ServoEnv(args.scenario, set={"duration_s": 20.0})
    env.action_space.seed(0)
    seed = 0
    env.reset(seed=seed)
    samples = []
    for step in range(1, args.steps + 1):
        action = env.action_space.sample() * 0.05
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            seed += 1
            env.reset(seed=seed)
        if step % (args.steps // 10) == 0:
            samples.append(rss_mb())
            print(f"step {step}: {samples[-1]:.1f} MB resident, {seed + 1} episodes")
    half = samples[len(samples) // 2 - 1]
    print(f"last half: {half:.1f} -> {samples[-1]:.1f} MB ({(samples[-1] / half - 1) * 100:+.1f}%)")


if __name__ == "__main__":
    main()
