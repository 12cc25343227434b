"""Speed of the ASTSMC baseline driving the native vector env of ThreeDofArm-v0.

Prints env-steps/s (one env-step = one control period of one episode) for:

* ASTSMC at N = 1 and at N envs (default 1000): ``policy.predict`` + ``env.step`` together,
  the policy batched over the N episodes (``gymnasium.make_vec("ThreeDofArm-v0", num_envs=N)``,
  the randomized scenario, autoreset with the policy's ``episode_start`` tracking it);
* the env alone at N envs (zero action), for reference;

each the best of several rounds (the machine is shared and noisy), and the ratio of ASTSMC at
N envs against the target of 2 million env-steps/s (target >= 1.0).

Run: ``python benchmarks/bench_baselines.py [--num-envs 1000] [--rounds 3]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import astsmc_gym  # noqa: F401  (registers ThreeDofArm-v0)
from astsmc_baselines.smc import ASTSMC

TARGET = 2e6  #: env-steps/s of ASTSMC + env at N = 1000


def policy_loop(num_envs: int, steps: int, with_policy: bool = True) -> Callable[[], float]:
    """A timed loop of ``steps`` vector steps, ASTSMC in the loop or a zero action.

    Returns a callable that runs the loop and gives env-steps per second.
    """
    env = gym.make_vec("ThreeDofArm-v0", num_envs=num_envs)
    policy = ASTSMC()
    obs, _ = env.reset(seed=0)
    zero = np.zeros((num_envs, 3), dtype=np.float32)
    carry: dict[str, object] = {
        "obs": obs,
        "state": None,
        "start": np.ones(num_envs, dtype=bool),
        "done": np.zeros(num_envs, dtype=bool),
    }

    def run_steps(k: int) -> None:
        obs, state, start, done = carry["obs"], carry["state"], carry["start"], carry["done"]
        for _ in range(k):
            if with_policy:
                action, state = policy.predict(obs, state=state, episode_start=start)
            else:
                action = zero
            obs, _, term, trunc, _ = env.step(action)
            # NEXT_STEP autoreset: the step after a done returns the new episode's first obs
            start, done = done, term | trunc
        carry.update(obs=obs, state=state, start=start, done=done)

    run_steps(20)  # warm-up (compilation, caches)

    def run() -> float:
        t0 = time.perf_counter()
        run_steps(steps)
        return steps * num_envs / (time.perf_counter() - t0)

    return run


def main() -> None:
    """Measure and print the rates and the ratio against the target."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-envs", type=int, default=1000)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--single-steps", type=int, default=5_000)
    p.add_argument("--vector-steps", type=int, default=300)
    args = p.parse_args()

    one = policy_loop(1, args.single_steps)
    many = policy_loop(args.num_envs, args.vector_steps)
    bare = policy_loop(args.num_envs, args.vector_steps, with_policy=False)
    r_one, r_many, r_bare = [], [], []
    for _ in range(args.rounds):  # interleaved, so that drifts in machine speed hit all three
        r_one.append(one())
        r_many.append(many())
        r_bare.append(bare())
    best_one, best_many, best_bare = max(r_one), max(r_many), max(r_bare)
    n = args.num_envs
    print(f"ASTSMC + env  N=1:    {best_one / 1e6:7.3f} M env-steps/s  ({1e6 / best_one:6.1f} us/step)")
    print(
        f"ASTSMC + env  N={n}: {best_many / 1e6:7.3f} M env-steps/s  "
        f"ratio {best_many / TARGET:.2f} against the target of {TARGET / 1e6:.0f} M env-steps/s (target >= 1.0)"
    )
    print(
        f"env alone     N={n}: {best_bare / 1e6:7.3f} M env-steps/s  (zero action; the policy takes "
        f"{100 * (1 - best_many / best_bare):.0f} % of the loop's time)"
    )
    print(f"(best of {args.rounds} interleaved rounds; numpy {np.__version__}, gymnasium {gym.__version__})")


if __name__ == "__main__":
    main()
