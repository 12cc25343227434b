"""Probe what a residual can do on top of ASTSMC, with hand-written (not learned) agents.

Two agents, each on ASTSMC as specified (kappa = 2), with the slow adaptation of the same law
in radians (kappa = 2 (pi/180)^2 = 6.09e-4, :data:`~astsmc_baselines.smc.KAPPA_RAD`), with the
adaptation the residual env's adaptation channel gives at b = -1 (kappa = 2 / R, R =
``--adaptation-range``) and with its adaptation switched off (kappa = 0), scored with the
shared metric (RMS [deg], TV(u) [V/s]) on the first ``--episodes`` episodes of a validation
suite (``--suite``, with its sensing and actuation, as the leaderboard scores):

- bang-off: a = sign(e + lead * e_d) while that predicted error exceeds ``off`` deg, else 0
  (per joint; e, e_d read from the agent's observation), through
  :class:`~astsmc_gym.residual.ResidualAgentPolicy`, exactly as a trained agent acts;
- oracle: the residual that would turn ASTSMC's command into a better controller's (PID by
  default), r = clip(u_target - u_ASTSMC, -limit, limit) volts, computed at each decision and
  held for the decision period like an agent's action. It knows what no agent can: the
  target's command. If even it does not improve ASTSMC, no residual of that limit and decision
  period will by imitating the target.

Why the oracle fails with the adaptation on: near the sliding surface the adaptation closes a
loop ds/dt ~ (b_hat - b) theta_d, db_hat/dt = -kappa theta_d s, a harmonic oscillator of
angular frequency |theta_d| sqrt(kappa) [rad/s with theta_d in deg/s]. ASTSMC alone moves
slowly (e decays as exp(-n t), n = 2 /s); a residual that moves the arm faster raises theta_d
to hundreds of deg/s, and the loop's period (15 ms at 300 deg/s) falls to the decision period.

Run: ``astsmc-analysis residual-probe [--suite randomized-validation] [--episodes 16]
[--limit 3] [--off 3] [--lead 0.05] [--target pid-conservative] [--adaptation-range 1e4]``
(a tuned target, such as ``pid-tuned``, takes the gains shipped for the suite's test twin).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from astsmc_baselines.residual import astsmc_base
from astsmc_baselines.smc import ASTSMC, KAPPA_RAD
from astsmc_eval.cli import Parser, bounded_float, positive_int, run
from astsmc_eval.policies import make_policy
from astsmc_eval.tune import load_suites
from astsmc_gym import metrics
from astsmc_gym.evaluation import rollout
from astsmc_gym.policy import BatchedPolicy, Observation
from astsmc_gym.residual import DECISION_PERIOD, ResidualAgentPolicy, base_command
from astsmc_gym.suites import VALIDATION_SUITE, VALIDATION_TWINS

__all__ = ["BangOff", "OracleResidual", "main"]


class BangOff:
    """a = sign(e + lead e_d) where |e + lead e_d| > off [deg], else 0."""

    def __init__(self, off: float, lead: float) -> None:
        self.off, self.lead = off, lead

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        """Action from the residual env's observation (e at 0-2 in 10 deg, e_d at 3-5 in 100 deg/s)."""
        predicted = obs[:, 0:3] * 10.0 + obs[:, 3:6] * 100.0 * self.lead
        return np.where(np.abs(predicted) > self.off, np.sign(predicted), 0.0).astype(np.float32), None


class OracleResidual(BatchedPolicy):
    """ASTSMC plus the residual that would make its command ``target``'s (see the module docstring).

    Args:
        target: a batched policy of the base env (its state runs every period).
        residual_limit: the residual's bound [V].
        decision_period: control periods the residual is held.
        kappa: ASTSMC's adaptation gain (Table 1: 2).
    """

    name = "oracle-residual"

    def __init__(
        self, target: BatchedPolicy, residual_limit: float, decision_period: int = DECISION_PERIOD, kappa: float = 2.0
    ) -> None:
        super().__init__(dt=target.dt)
        self.target, self.limit_v, self.period = target, float(residual_limit), int(decision_period)
        self.controller = ASTSMC(kappa=kappa, dt=target.dt)

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """ASTSMC's (z, b_hat), the held residual [V], the period counter, then the target's state."""
        z, b_hat = self.controller.initial_state(n)
        return z, b_hat, np.zeros((n, 3)), np.zeros((n, 1)), *self.target.initial_state(n)

    def control(self, obs: Observation, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One control period: u = u_ASTSMC + r_held [V]."""
        z, b_hat, held, count, *target_state = state
        u_base, (z, b_hat) = base_command(self.controller, obs, (z, b_hat))
        u_target, target_state = self.target.control(obs, tuple(target_state))
        decide = count[:, 0] % self.period == 0
        held = np.where(decide[:, None], np.clip(u_target - u_base, -self.limit_v, self.limit_v), held)
        self.last = {"u_base": u_base, "residual": held}
        return u_base + held, (z, b_hat, held, count + 1, *target_state)


PROG = "astsmc-analysis residual-probe"


_non_negative = bounded_float(0.0)  #: volts, degrees or seconds


def parser() -> Parser:
    """The tool's command line."""
    p = Parser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument(
        "--suite",
        default=VALIDATION_SUITE.stem,
        help=f"a validation suite, name or YAML/JSON path (default {VALIDATION_SUITE.stem})",
    )
    p.add_argument("--episodes", type=positive_int, default=16, help="validation episodes (default 16)")
    p.add_argument("--limit", type=_non_negative, default=3.0, help="bang-off residual limit [V]")
    p.add_argument(
        "--off", type=_non_negative, default=3.0, help="error below which the bang-off residual is off [deg]"
    )
    p.add_argument("--lead", type=_non_negative, default=0.05, help="bang-off prediction horizon of the error [s]")
    p.add_argument("--target", default="pid-conservative", help="the oracle's target controller (a policy name)")
    p.add_argument(
        "--adaptation-range",
        type=bounded_float(1.0),
        default=1e4,
        help="R of the residual env's adaptation channel: rows with kappa = 2 / R, its b = -1 (default 1e4)",
    )
    return p


def body(args: Any) -> int:
    """Print the probe's table."""
    (suite,) = load_suites([args.suite], args.episodes)
    twin = {p.stem: test for test, p in VALIDATION_TWINS.items()}.get(suite.name)

    def score(policy: Any) -> tuple[float, float]:
        r = rollout(policy, suite.scenario, suite.seeds, **suite.env_settings)
        return float(metrics.rms_score(r.error).mean()), float(metrics.tv_rate(r.u, r.dt).mean())

    def target() -> Any:
        return make_policy(args.target, suite=twin)

    rows = [(f"{args.target} (the oracle's target)", "", "", *score(target()))]
    for kappa in (2.0, KAPPA_RAD, 2.0 / args.adaptation_range, 0.0):
        rows.append((f"ASTSMC (kappa {kappa:.3g})", "", "", *score(ASTSMC(kappa=kappa))))
        bang = ResidualAgentPolicy(
            BangOff(args.off, args.lead), residual_limit=args.limit, base_kappa=kappa, base_factory=astsmc_base
        )
        rows.append(("  + bang-off residual", DECISION_PERIOD, args.limit, *score(bang)))
        for period, limit in (
            (DECISION_PERIOD, 3.0),
            (DECISION_PERIOD, 10.0),
            (DECISION_PERIOD, 20.0),
            (5, 10.0),
            (1, 3.0),
            (1, 20.0),
        ):
            oracle = OracleResidual(target(), limit, period, kappa=kappa)
            rows.append(("  + oracle residual", period, limit, *score(oracle)))
    print(f"{suite.name}, {suite.episodes} episodes; bang-off: off {args.off} deg, lead {args.lead} s")
    print(f"  {'policy':<34} {'decision [ms]':>13} {'limit [V]':>9} {'RMS [deg]':>10} {'TV(u) [V/s]':>12}")
    for name, period, limit, rms, tv in rows:
        print(f"  {name:<34} {period!s:>13} {limit!s:>9} {rms:10.3f} {tv:12.1f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``astsmc-analysis residual-probe``; returns the exit status (:mod:`astsmc_eval.cli`)."""
    return run(PROG, parser(), body, argv)


if __name__ == "__main__":
    raise SystemExit(main())
