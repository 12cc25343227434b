"""Speed of ThreeDofArm-v0 against gymnasium's own envs, measured in the same run.

Prints two ratios (the machine is shared and noisy, so absolute times are not comparable
between runs; each figure is the best of several interleaved rounds):

* time per step of ``gymnasium.make("ThreeDofArm-v0")`` / that of ``Pendulum-v1``
  (target <= 1.0; both with gymnasium's default wrappers, random actions, autoreset);
* env-steps/s of the native vector env at N envs / that of ``CartPoleVectorEnv`` at N
  (target >= 1.0; one env-step = one control period of one episode).

Run: ``python benchmarks/bench_env.py [--num-envs 4096] [--rounds 5]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import astsmc_gym  # noqa: F401  (registers ThreeDofArm-v0)


def scalar_loop(env_id: str, steps: int) -> Callable[[], float]:
    """A timed loop of ``steps`` env steps with pre-drawn actions; returns seconds per step."""
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1024)]
    for a in actions[:200]:  # warm-up (compilation, caches)
        env.step(a)

    def run() -> float:
        t0 = time.perf_counter()
        for k in range(steps):
            _, _, term, trunc, _ = env.step(actions[k & 1023])
            if term or trunc:
                env.reset()
        return (time.perf_counter() - t0) / steps

    return run


def vector_loop(make: Callable[[], gym.vector.VectorEnv], steps: int) -> Callable[[], float]:
    """A timed loop of ``steps`` vector steps; returns env-steps per second."""
    env = make()
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(16)]
    for a in actions * 2:
        env.step(a)

    def run() -> float:
        t0 = time.perf_counter()
        for k in range(steps):
            env.step(actions[k & 15])
        return steps * env.num_envs / (time.perf_counter() - t0)

    return run


def main() -> None:
    """Measure and print the two ratios."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--scalar-steps", type=int, default=20_000)
    p.add_argument("--vector-steps", type=int, default=300)
    args = p.parse_args()

    arm = scalar_loop("ThreeDofArm-v0", args.scalar_steps)
    pend = scalar_loop("Pendulum-v1", args.scalar_steps)
    varm = vector_loop(lambda: gym.make_vec("ThreeDofArm-v0", num_envs=args.num_envs), args.vector_steps)
    vcart = vector_loop(lambda: CartPoleVectorEnv(num_envs=args.num_envs), args.vector_steps)

    t_arm, t_pend, r_arm, r_cart = [], [], [], []
    for _ in range(args.rounds):  # interleaved, so that drifts in machine speed hit both sides
        t_arm.append(arm())
        t_pend.append(pend())
        r_arm.append(varm())
        r_cart.append(vcart())
    best_arm, best_pend = min(t_arm), min(t_pend)
    best_varm, best_vcart = max(r_arm), max(r_cart)
    print(
        f"scalar  ThreeDofArm-v0 {best_arm * 1e6:7.2f} us/step   Pendulum-v1 {best_pend * 1e6:7.2f} us/step"
        f"   ratio {best_arm / best_pend:.2f} (target <= 1.0)"
    )
    print(
        f"vector  N={args.num_envs}: ThreeDofArm-v0 {best_varm / 1e6:6.2f} M env-steps/s   "
        f"CartPoleVectorEnv {best_vcart / 1e6:6.2f} M env-steps/s   ratio {best_varm / best_vcart:.2f} (target >= 1.0)"
    )
    print(f"(best of {args.rounds} interleaved rounds; numpy {np.__version__}, gymnasium {gym.__version__})")


if __name__ == "__main__":
    main()
