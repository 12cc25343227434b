"""A classical teacher's start for the residual agent: behaviour cloning, then SAC.

The teacher is a built-in policy of the base env (``pid-tuned``, say). On the residual env its
command u_T [V] is a residual over the ASTSMC inside,

    r = clip(u_T - u_ASTSMC, -limit, limit) [V],    a = r / limit,    b = b_T,

decided every decision period and held, with the ASTSMC's adaptation slowed to kappa R^b_T by
the adaptation channel (b_T: the run's ``initial_adaptation``; no channel: the action is a
alone). It is the residual probe's oracle residual (``astsmc-analysis residual-probe``) as an
agent's action; ``astsmc-analysis residual-probe --suite realistic-validation --target
pid-tuned`` measures how close it comes to the teacher itself.

:func:`warm_start` rolls the teacher out on training episodes, records at each decision the
agent's observation (as :class:`~astsmc_gym.residual.ResidualAgentPolicy` builds it, the
residual env's, split per joint for a per-joint agent) and the teacher's action, and fits the
SAC actor's deterministic action tanh(mu(o)) to it by least squares; then, for each of
``dagger_rounds``, it rolls out the fitted actor, labels the states it visits with the
teacher's action (DAgger: the teacher's command is computed on the agent's trajectory) and
fits again on everything recorded. The actor's log-std layer is reset to the run's initial
std. The critic is untouched: SAC learns it from the agent's own transitions while the actor
is held for ``actor_delay`` agent steps (:class:`~astsmc_train.algorithms.ActorDelayMixin`).
With an asymmetric critic (``privileged_critic``, :mod:`astsmc_train.asymmetric`) the fit and
the rollouts use the actor's entries of the observation alone, as always.

A privileged teacher (``oracle``, which knows each episode's plant) is a teacher of the
privileged-teacher, blind-student kind: the episode's parameters reach its labels, never the
agent's observation, and the trained agent acts on its observation alone.

The teacher is named, never loaded from a path: a config names one of the built-in policies
(:data:`TEACHERS`), so a config file cannot run code.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th

from astsmc_baselines.residual import astsmc_base
from astsmc_eval.policies import BUILTIN, joint_agent, make_policy
from astsmc_gym.evaluation import rollout
from astsmc_gym.params import DT, N_JOINTS
from astsmc_gym.per_joint import split_joints
from astsmc_gym.policy import BatchedPolicy
from astsmc_gym.residual import ResidualAgentPolicy, adaptation_scale, base_command
from astsmc_gym.residual_env import ResidualSettings
from astsmc_gym.suites import TRAIN_SEEDS, check_training_seeds
from astsmc_train.algorithms import clone_loss
from astsmc_train.asymmetric import evaluated_model

__all__ = ["TEACHERS", "TEACHER_SEEDS", "TeacherLabels", "WarmStart", "fit_actor", "teacher_rollout", "warm_start"]

#: the teachers a config may name: the base env's built-in policies, no model file or module
TEACHERS = tuple(sorted(BUILTIN))
#: training seeds of the teacher's episodes: the top of the training block, member m's from
#: TEACHER_SEEDS.start + m * episodes * (dagger_rounds + 2) (far from the members' own
#: streams, seed * n_envs + i)
TEACHER_SEEDS = range(800_000, TRAIN_SEEDS.stop)
TARGET_CLIP = 0.99  #: the fit's targets are clipped to +-0.99: tanh reaches +-1 only at infinity
BATCH = 1024  #: samples per gradient step of the fit


class _Labeller:
    """The agent inside a :class:`TeacherResidualPolicy`: records the observation it is given
    and the teacher's action for the same rows; acts as the teacher or as ``agent``.
    """

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.pending = np.zeros((0, 0))
        self.decide = np.zeros(0, dtype=bool)
        self.obs: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def predict(
        self, feats: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> Any:
        """Record ``feats`` and the teacher's action of the deciding rows; return the actor's."""
        label = self.pending[self.decide]
        self.obs.append(np.asarray(feats, dtype=np.float32).copy())
        self.labels.append(label.copy())
        if self.agent is None:
            return label, None
        return self.agent.predict(feats, deterministic=True)


class _ZeroAgent:
    """The zero action of the arm: the residual env's base, Table 1's ASTSMC, bit for bit."""

    def __init__(self, size: int) -> None:
        self.size = size

    def predict(
        self, feats: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> Any:
        """Zeros ``(m, size)``."""
        return np.zeros((len(feats), self.size), dtype=np.float32), None


class TeacherResidualPolicy(ResidualAgentPolicy):
    """ASTSMC plus the teacher's residual (module docstring), as a policy of the base env.

    With ``agent`` it acts as ``agent`` (through :class:`ResidualAgentPolicy`, exactly as a
    trained agent acts) and still labels each decision with the teacher's action.

    Args:
        teacher: a batched policy of the base env (its state runs every control period).
        settings: the residual env's settings (voltage limit, decision period, channel).
        teacher_adaptation: b_T in [-1, 0] (with the adaptation channel), else ignored.
        agent: None (the teacher acts) or anything with SB3's ``predict`` on the residual
            observation.
    """

    name = "teacher-residual"

    def __init__(
        self, teacher: BatchedPolicy, settings: ResidualSettings, teacher_adaptation: float = 0.0, agent: Any = None
    ) -> None:
        if settings.gain_range > 1.0:
            raise ValueError(
                f"teacher: labels the voltage and adaptation channels only, not the gain channel "
                f"(gain_range {settings.gain_range!r}; expected 1)"
            )
        if settings.residual_power != 1.0 or not settings.base:
            raise ValueError(
                f"teacher: needs a residual on the ASTSMC with residual_power 1, got base={settings.base}, "
                f"residual_power={settings.residual_power}"
            )
        super().__init__(_Labeller(agent), dt=teacher.dt, base_factory=astsmc_base, **self.settings_kwargs(settings))
        self.teacher = teacher
        self.b_teacher = float(teacher_adaptation)
        self._own = len(super().initial_state(1))

    @property
    def privileged(self) -> bool:
        """A privileged teacher (the oracle) asks for the episodes' true parameters; they reach
        the teacher's labels only, never the agent's observation.
        """
        return bool(getattr(self.teacher, "privileged", False))

    def set_episode_params(self, rows: np.ndarray, params: dict[str, np.ndarray]) -> None:
        """Hand the episodes' true parameters to a privileged teacher."""
        self.teacher.set_episode_params(rows, params)

    @property
    def labeller(self) -> _Labeller:
        """The recording agent."""
        return self.agent  # type: ignore[no-any-return]

    def initial_state(self, n: int) -> tuple[np.ndarray, ...]:
        """:class:`ResidualAgentPolicy`'s state, then the teacher's."""
        return (*super().initial_state(n), *self.teacher.initial_state(n))

    def control(self, obs: Any, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """One control period: the teacher's command and its action, then the residual policy's."""
        own, teacher_state = state[: self._own], state[self._own :]
        u_teacher, teacher_state = self.teacher.control(obs, tuple(teacher_state))
        z, b_hat, count = own[0], own[1], own[4]
        b = np.full((len(u_teacher), N_JOINTS), self.b_teacher)
        adapting = self.adaptation_range > 1.0
        scale = adaptation_scale(b, self.adaptation_range) if adapting else None
        u_base, _ = base_command(self.controller, obs, (z, b_hat), scale)  # the command at b_T, not applied
        a = np.clip((u_teacher - u_base) / self.limit_v, -1.0, 1.0)
        self.labeller.pending = np.concatenate((a, b), axis=1) if adapting else a
        self.labeller.decide = count[:, 0] % self.period == 0
        u, own = super().control(obs, own)
        return u, (*own, *teacher_state)


class TeacherLabels(NamedTuple):
    """What a teacher rollout recorded: ``obs`` (m, 33 or 39) at each decision, the same
    episode's observation at its next decision ``next_obs`` (its own at the episode's last),
    the teacher's action ``labels`` (m, 3 or 6); and the rollout's mean RMS [deg] and TV(u)
    [V/s].
    """

    obs: np.ndarray
    next_obs: np.ndarray
    labels: np.ndarray
    rms: float
    tv: float


def teacher_rollout(
    teacher: str,
    settings: ResidualSettings,
    scenario: str,
    seeds: Sequence[int],
    teacher_adaptation: float = 0.0,
    agent: Any = None,
    suite: str | None = None,
) -> TeacherLabels:
    """Roll the teacher (or ``agent``, labelled by the teacher) out on one episode per seed of
    ``scenario`` (training seeds only) and return its labelled decisions.

    Raises:
        ValueError: a teacher that is not a built-in policy, or a seed outside the training block.
    """
    from astsmc_gym import metrics

    if teacher not in TEACHERS:
        raise ValueError(f"teacher: expected a built-in policy, one of {list(TEACHERS)}, got {teacher!r}")
    check_training_seeds(list(seeds), "teacher seeds")
    policy = TeacherResidualPolicy(make_policy(teacher, DT, suite), settings, teacher_adaptation, agent)
    r = rollout(policy, scenario, list(seeds), dt=DT)  # the training env's actuator and sensing
    rec = policy.labeller
    rms, tv = float(metrics.rms_score(r.error).mean()), float(metrics.tv_rate(r.u, r.dt).mean())
    # every episode decides at the same periods: the rows of call k + 1 are call k's episodes, in order
    obs = np.stack(rec.obs)  # (decisions, episodes, entries)
    following = np.concatenate((obs[1:], obs[-1:]))
    flat = obs.reshape(-1, obs.shape[-1])
    return TeacherLabels(flat, following.reshape(flat.shape), np.concatenate(rec.labels), rms, tv)


def fit_actor(
    model: Any,
    obs: np.ndarray,
    target: np.ndarray,
    epochs: int,
    seed: int,
    lr: float = 1e-3,
    smoothing: float = 0.0,
    next_obs: np.ndarray | None = None,
    temporal: float = 0.0,
) -> float:
    """Fit the SAC actor's deterministic action to ``target`` (m, actions) from ``obs``
    (m, entries) by least squares (Adam, ``epochs`` passes over the data in a seeded order,
    minibatches of :data:`BATCH`), with the optional smoothness terms of
    :func:`~astsmc_train.algorithms.clone_loss` (``smoothing`` sigma; ``temporal`` w with
    ``next_obs`` (m, entries), the same episode's observation at the next decision), which keep
    the clone from chattering where its fit error would change from one decision to the next;
    returns the final mean squared error over all samples.
    """
    actor = model.actor
    params = [p for name, p in actor.named_parameters() if not name.startswith("log_std")]
    opt = th.optim.Adam(params, lr=lr)
    x = th.as_tensor(obs, dtype=th.float32)
    x_next = None if next_obs is None or temporal <= 0 else th.as_tensor(next_obs, dtype=th.float32)
    y = th.as_tensor(np.clip(target, -TARGET_CLIP, TARGET_CLIP), dtype=th.float32)
    rng = np.random.default_rng(seed)
    for _ in range(epochs):
        order = th.as_tensor(rng.permutation(len(x)))
        for start in range(0, len(x), BATCH):
            idx = order[start : start + BATCH]
            following = None if x_next is None else x_next[idx]
            loss = clone_loss(actor, x[idx], y[idx], rng, smoothing, following, temporal)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with th.no_grad():
        return float(th.mean((actor(x, deterministic=True) - y) ** 2))


class WarmStart(NamedTuple):
    """One :func:`warm_start`: the teacher's, the clone's and the base's (Table 1's ASTSMC,
    the zero action) RMS [deg] and TV(u) [V/s] on the same held-out training episodes, the
    clone's RMS [deg] on each DAgger round's episodes, the fit's final mean squared error, the
    labelled samples and the wall time [s].
    """

    teacher_rms: float
    clone_rms: float
    teacher_tv: float
    clone_tv: float
    base_rms: float
    base_tv: float
    rounds_rms: list[float]
    mse: float
    samples: int
    seconds: float


def warm_start(
    model: Any,
    teacher: str,
    settings: ResidualSettings,
    scenario: str,
    member: int,
    episodes: int,
    epochs: int,
    dagger_rounds: int,
    per_joint: bool,
    teacher_adaptation: float = 0.0,
    suite: str | None = None,
    initial_std: float | None = None,
    smoothing: float = 0.0,
    temporal: float = 0.0,
) -> tuple[WarmStart, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Clone the teacher into ``model``'s actor (module docstring); member ``member``'s
    episodes are its own (:data:`TEACHER_SEEDS`). Returns the summary and the labelled
    samples the last fit saw, (observations, actions, the next decision's observations) as
    float32 arrays, per joint with ``per_joint`` (an anchor's data:
    :class:`~astsmc_train.algorithms.TeacherAnchorMixin`).
    """
    t0 = time.perf_counter()
    channels = settings.action_size // N_JOINTS
    span = episodes * (dagger_rounds + 2)  # the first rollout, the rounds' and the last check's
    start = TEACHER_SEEDS.start + member * span
    if start + span > TEACHER_SEEDS.stop:
        raise ValueError(
            f"teacher seeds: member {member} with {episodes} episodes a round and {dagger_rounds} rounds needs seeds "
            f"up to {start + span - 1}, beyond the teacher's block {TEACHER_SEEDS.start}-{TEACHER_SEEDS.stop - 1}"
        )
    common = {"suite": suite, "teacher_adaptation": teacher_adaptation}

    def block(k: int) -> range:  # the k-th block of the member's episodes
        return range(start + k * episodes, start + (k + 1) * episodes)

    first = teacher_rollout(teacher, settings, scenario, block(0), **common)
    obs, following, labels = [first.obs], [first.next_obs], [first.labels]
    rounds: list[float] = []
    mse = float("nan")
    for k in range(dagger_rounds + 1):
        x, x_next, y = np.concatenate(obs), np.concatenate(following), np.concatenate(labels)
        if per_joint:
            x, x_next = split_joints(x), split_joints(x_next)
            y = y.reshape(-1, channels, N_JOINTS).transpose(0, 2, 1).reshape(-1, channels)
        mse = fit_actor(model, x, y, epochs, seed=member + k, smoothing=smoothing, next_obs=x_next, temporal=temporal)
        agent = joint_agent(evaluated_model(model), settings, per_joint)  # the fitted actor, on the observation
        if k < dagger_rounds:  # the clone's own states, labelled by the teacher
            run = teacher_rollout(teacher, settings, scenario, block(k + 1), agent=agent, **common)
            rounds.append(run.rms)
            obs.append(run.obs)
            following.append(run.next_obs)
            labels.append(run.labels)
    held = block(dagger_rounds + 1)  # episodes no fit saw: the teacher and the clone on the same ones
    alone = teacher_rollout(teacher, settings, scenario, held, **common)
    clone = teacher_rollout(teacher, settings, scenario, held, agent=agent, **common)
    zero = _ZeroAgent(N_JOINTS * channels)
    base = teacher_rollout(teacher, settings, scenario, held, agent=zero, **common)
    if initial_std is not None:
        with th.no_grad():
            model.actor.log_std.weight.zero_()
            model.actor.log_std.bias.fill_(float(np.log(initial_std)))
    data = tuple(np.asarray(v, dtype=np.float32) for v in (x, y, x_next))
    summary = WarmStart(
        alone.rms, clone.rms, alone.tv, clone.tv, base.rms, base.tv, rounds, mse, len(x), time.perf_counter() - t0
    )
    return summary, data
