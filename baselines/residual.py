"""The paper's ASTSMC as the controller underneath a learned residual.

:mod:`astsmc_gym.residual` takes its base controller by injection (a
:class:`~astsmc_gym.residual.BaseController`); this module supplies ASTSMC with Table 1's
gains, and the entry points of the registered ``ThreeDofArmResidual-v0``, so that
``gymnasium.make("ThreeDofArmResidual-v0")`` and ``gymnasium.make_vec`` run it inside.
"""

from __future__ import annotations

from typing import Any

from astsmc_baselines.smc import ASTSMC
from astsmc_gym.residual_env import ThreeDofArmResidualEnv, ThreeDofArmResidualVectorEnv

__all__ = ["astsmc_base", "make_residual_env", "make_residual_vector_env"]


def astsmc_base(dt: float, kappa: float | None = None) -> ASTSMC:
    """ASTSMC with Table 1's gains at the control period ``dt`` [s], with the adaptation gain
    of db_hat/dt = -kappa theta_d s replaced when ``kappa`` [1/deg^2] is given.
    """
    return ASTSMC(dt=dt) if kappa is None else ASTSMC(dt=dt, kappa=kappa)


def make_residual_env(**kwargs: Any) -> ThreeDofArmResidualEnv:
    """``ThreeDofArmResidual-v0``'s entry point: the residual env over :func:`astsmc_base`
    (a ``base_factory`` in ``kwargs`` takes its place).
    """
    kwargs.setdefault("base_factory", astsmc_base)
    return ThreeDofArmResidualEnv(**kwargs)


def make_residual_vector_env(**kwargs: Any) -> ThreeDofArmResidualVectorEnv:
    """The vector entry point of ``ThreeDofArmResidual-v0`` (see :func:`make_residual_env`)."""
    kwargs.setdefault("base_factory", astsmc_base)
    return ThreeDofArmResidualVectorEnv(**kwargs)
