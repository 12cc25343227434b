"""A short demo: one episode of each preset scenario under two trivial policies.

This stands in for the leaderboard until the baselines exist. For each preset it runs one
10 s episode (10 000 periods at 1 kHz) on the native vector env with

* ``zero``: u = 0 V (the floor), and
* ``p-control``: u = K_p (theta_ref - theta) with K_p = 0.5 V/deg, saturated at 10 V,

and prints the RMS tracking error per joint [deg] from the true state (``info["error"]``).

Run: ``astsmc-demo`` or ``python -m eval.demo [--seed S]``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import astsmc_gym

KP = 0.5  #: proportional gain of the demo controller [V/deg]


def run(scenario: str, policy: str, seed: int) -> tuple[np.ndarray, bool]:
    """RMS error per joint [deg] of one episode, and whether it failed."""
    env = gym.make_vec(astsmc_gym.ENV_ID, num_envs=1, scenario=scenario)
    obs, info = env.reset(seed=seed)
    sq = np.zeros(3)
    steps, failed = 0, False
    while True:
        err = info["error"][0]
        sq += err**2
        steps += 1
        action = np.zeros((1, 3)) if policy == "zero" else KP * (obs[:, 0:3] - obs[:, 9:12])
        obs, _, term, trunc, info = env.step(action.astype(np.float32))
        if term[0] or trunc[0]:
            failed = bool(term[0])
            break
    return np.sqrt(sq / steps), failed


def main(argv: list[str] | None = None) -> None:
    """Print the demo table."""
    p = argparse.ArgumentParser(description="One episode per preset under two trivial policies.")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    print(f"{'scenario':<16} {'policy':<10} {'RMS joint 1':>12} {'joint 2':>9} {'joint 3':>9}  [deg]")
    for scenario in astsmc_gym.PRESETS:
        for policy in ("zero", "p-control"):
            rms, failed = run(scenario, policy, args.seed)
            flag = "  (failed)" if failed else ""
            print(f"{scenario:<16} {policy:<10} {rms[0]:12.4f} {rms[1]:9.4f} {rms[2]:9.4f}{flag}")
    print(f"seed {args.seed}; 10 s episodes at 1 kHz; wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
