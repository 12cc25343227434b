"""astsmc-gym: the 3-DOF arm of Tran et al. (2020) as a Gymnasium benchmark.

Importing the package registers ``ThreeDofArm-v0`` (also reachable without an import as
``gymnasium.make("astsmc_gym:ThreeDofArm-v0")``).
"""

from __future__ import annotations

import os

# numba must not swap libm's sin for SVML's vector version in loops: an episode's bits would
# then depend on where it sits in a batch. Set before numba is first imported.
os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")

from gymnasium.envs.registration import register, registry

from astsmc_gym.params import B_NOMINAL, B_PERTURBED, DT, U_MAX, A, C
from astsmc_gym.params_dist import Param
from astsmc_gym.references import ReferenceSpec
from astsmc_gym.scenarios import PRESETS, Scenario, get_scenario, load_scenario

__all__ = [
    "B_NOMINAL",
    "B_PERTURBED",
    "DT",
    "ENV_ID",
    "PRESETS",
    "RESIDUAL_ENV_ID",
    "U_MAX",
    "A",
    "C",
    "Param",
    "ReferenceSpec",
    "Scenario",
    "get_scenario",
    "load_scenario",
]

__version__ = "0.1.0"

ENV_ID = "ThreeDofArm-v0"
MAX_EPISODE_STEPS = 10_000  #: 10 s at the default 1 kHz

RESIDUAL_ENV_ID = "ThreeDofArmResidual-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="astsmc_gym.env:ThreeDofArmEnv",
        vector_entry_point="astsmc_gym.vector_env:ThreeDofArmVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        # gymnasium's PassiveEnvChecker marks reset as checked before calling it: after a first
        # reset that fails (bad options) every later step raises a TypeError inside the checker.
        # The envs pass gymnasium's full check_env in the tests instead (tests/test_env.py).
        disable_env_checker=True,
    )
if RESIDUAL_ENV_ID not in registry:
    register(
        id=RESIDUAL_ENV_ID,
        # the paper's ASTSMC underneath, injected from the baselines package (this one holds
        # no controller): gymnasium imports it only when the env is made
        entry_point="astsmc_baselines.residual:make_residual_env",
        vector_entry_point="astsmc_baselines.residual:make_residual_vector_env",
        # no registered step limit: the env ends each episode at its scenario's duration
        # (10 s for every preset) whatever the decision period, so gym.make, make_vec and
        # outside tools (SB3, rl_zoo3) get 10 s episodes with 5 ms decisions as with 10 ms ones
        max_episode_steps=None,
        disable_env_checker=True,  # as above
    )
