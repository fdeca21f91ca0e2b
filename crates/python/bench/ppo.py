"""A PPO training run (stable-baselines3) on `servo25d.gym.ServoEnv`: that the
environment carries a learning loop of its size, not that PPO learns to servo
in it (issue 22's learning item; not a CI test).

    python crates/python/bench/ppo.py --steps 20000 default

Needs `torch` and `stable-baselines3` besides the package's `gym` extra.
Reports the episodes' mean reward per tenth of the training, the wall time
and steps per second, then evaluates the trained policy and the zero twist on
the same held-out seeds: the true pose error at the end of each episode, read
from `info` (evaluation only; the policy never sees it).
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any, Callable, Dict, List

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import servo25d.gym

EVALUATION_SEEDS = range(1000, 1005)


def make_env(scenario: str, duration_s: float, max_twist: float) -> servo25d.gym.ServoEnv:
    v, w = max_twist, 5.0 * max_twist
    return servo25d.gym.ServoEnv(
        scenario, set={"duration_s": duration_s}, max_twist=(v, v, v, w, w, w)
    )


def final_errors(
    env: servo25d.gym.ServoEnv, act: Callable[[Dict[str, np.ndarray]], np.ndarray]
) -> List[Dict[str, Any]]:
    """The return, true error and stop reason at the end of one episode per seed."""
    ends = []
    for seed in EVALUATION_SEEDS:
        observation, _ = env.reset(seed=seed)
        total = 0.0
        while True:
            observation, reward, terminated, truncated, info = env.step(act(observation))
            total += reward
            if terminated or truncated:
                ends.append({"reason": info["stop_reason"], "return": total, **info["true_error"]})
                break
    return ends


def describe(name: str, ends: List[Dict[str, Any]]) -> None:
    t = [e["translation_m"] * 1e3 for e in ends]
    r = [e["rotation_deg"] for e in ends]
    reasons = sorted({e["reason"] for e in ends})
    returns = statistics.median(e["return"] for e in ends)
    print(
        f"{name:>12}: return median {returns:.2f}, final true error median {statistics.median(t):.1f} mm "
        f"/ {statistics.median(r):.2f} deg over {len(ends)} seeds (stops: {', '.join(reasons)})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="default")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--duration", type=float, default=5.0, help="episode length, s")
    parser.add_argument("--max-twist", type=float, default=0.05, help="m/s (rad/s: 5x)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    monitored = Monitor(make_env(args.scenario, args.duration, args.max_twist))
    vector = VecNormalize(DummyVecEnv([lambda: monitored]), norm_obs=True, norm_reward=True)
    model = PPO("MultiInputPolicy", vector, seed=args.seed, device="cpu", verbose=0)
    began = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    wall = time.perf_counter() - began
    print(f"PPO, {args.steps} steps on {args.scenario!r}: {wall:.1f} s, {args.steps / wall:.0f} steps/s")

    rewards, lengths = monitored.get_episode_rewards(), monitored.get_episode_lengths()
    ends = np.cumsum(lengths)
    print(f"{len(rewards)} episodes; mean episode reward by tenth of the training:")
    for tenth in range(10):
        low, high = tenth * args.steps / 10, (tenth + 1) * args.steps / 10
        chunk = [r for r, end in zip(rewards, ends) if low < end <= high]
        if chunk:
            print(f"  steps {int(low):>6}-{int(high):<6} {statistics.mean(chunk):9.2f}  ({len(chunk)} episodes)")

    vector.training = False
    evaluation = make_env(args.scenario, args.duration, args.max_twist)

    def policy(observation: Dict[str, np.ndarray]) -> np.ndarray:
        batched = {k: v[None] for k, v in observation.items()}
        action, _ = model.predict(vector.normalize_obs(batched), deterministic=True)
        return action[0]

    describe("trained", final_errors(evaluation, policy))
    describe("zero twist", final_errors(evaluation, lambda _: np.zeros(6)))


if __name__ == "__main__":
    main()
