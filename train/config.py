"""The training configuration's schema: every key of ``train/hyperparams/ALGO.yml`` and of a
``--config`` file, typed strictly (pydantic v2, :mod:`astsmc_gym.schema`'s conventions: a
string is not a bool or a number, a bool is not a number, unknown keys are refused with the
valid ones listed), checked in full before a run's folder is created.

Keys are of three kinds:

* rl-baselines3-zoo's own: ``n_timesteps``, ``n_envs``, ``policy``;
* stable-baselines3's constructor arguments (``learning_rate``, ``buffer_size``, ...), typed
  here for the ones this project's files use; a key that is not an argument of the chosen
  algorithm is refused;
* this project's (:data:`PROJECT_KEYS`): ``env_kwargs`` (the residual env's settings, see
  :mod:`astsmc_gym.residual_env`), ``warmup_std``, ``initial_std``, ``eval_freq``,
  ``eval_episodes``, ``checkpoint_freq``, ``noise_type``, ``noise_std``, ``per_joint``,
  ``joint_weights``, ``scenario`` (the training episodes' scenario preset, default
  ``randomized``), ``eval_suite`` (the validation suite the checkpoints are scored on, default
  ``randomized-validation``; validation seeds only) and ``initial_adaptation`` (b0 in (-1, 1):
  the actor's initial mean of the env's adaptation channel, so the agent starts from a slowed
  adaptation, kappa R^b0, while a zero action stays Table 1's ASTSMC; SAC and TD3),
  ``initial_gain`` (g0 in (-1, 1): the same for the env's gain channel, the agent starting
  from the gains G^g0 times Table 1's; SAC and TD3),
  ``privileged_critic`` (SAC's critics also read each episode's true parameters and time,
  :mod:`astsmc_gym.privileged`, while the actor and every model the run hands out read the
  observation alone: :mod:`astsmc_train.asymmetric`; default false) and
  ``privileged_entries`` (which of those entries the critics read, names from
  :data:`astsmc_gym.privileged.PRIVILEGED_NAMES`; default all 14; needs ``privileged_critic``),
  ``best_within_budget`` (``best_model.zip`` is the lowest validation RMS among the
  checkpoints within the validation suite's TV(u) budget, while one is; default false: the
  lowest RMS; :class:`~astsmc_train.callbacks.ValidationCallback`), and a
  teacher's warm start (:mod:`astsmc_train.teacher`, SAC only): ``teacher`` (a built-in
  policy's name, e.g. ``pid-tuned``; its per-suite gains are those of ``eval_suite``'s test
  twin), ``teacher_episodes`` (training episodes per round, default 32), ``bc_epochs``
  (passes of the fit, default 20), ``dagger_rounds`` (default 1), ``actor_delay`` (agent
  steps during which the actor is held while the critic learns, default 0) and ``bc_weight``
  (the teacher anchor's weight, default 0: none; :class:`~astsmc_train.algorithms.TeacherAnchorMixin`),
  ``bc_smoothing`` and ``bc_temporal`` (sigma and weight of the fit's spatial and temporal
  smoothness terms, default 0: none; :func:`~astsmc_train.teacher.fit_actor`) and
  ``anchor_smoothness`` (the anchor keeps those terms too, default false: the squared error
  to the labels alone; needs ``bc_weight`` > 0).

Limits (every integer that sizes an allocation or a loop has one, checked before the run's
folder is created; the error names the key, the limit and the value):

* ``n_timesteps`` <= 1e9 agent steps, ``n_envs`` <= :data:`MAX_TRAIN_ENVS`,
  ``eval_episodes`` <= 100 (the validation suite's size);
* ``buffer_size`` <= :data:`MAX_BUFFER_SIZE` transitions (a 33-entry observation buffer of 1e7
  transitions is about 3 GB);
* ``batch_size`` <= :data:`MAX_BATCH_SIZE` samples, and for SAC and TD3 at most
  ``buffer_size``;
* ``learning_starts`` <= 1e9 agent steps (the largest budget);
* ``train_freq`` <= :data:`MAX_TRAIN_FREQ` steps (SB3 collects that many per sub-env before
  it checks the budget), ``gradient_steps`` from -1 to :data:`MAX_GRADIENT_STEPS` per rollout;
* ``n_steps`` <= :data:`MAX_N_STEPS` per sub-env and ``n_steps * n_envs`` <=
  :data:`MAX_ROLLOUT_STEPS` (PPO's rollout buffer), ``n_epochs`` <= 1000;
* ``policy_delay`` <= 1000, ``target_update_interval`` <= 1e6, ``sde_sample_freq`` from -1
  to 1e6, ``stats_window_size`` <= 10 000 episodes;
* ``policy_kwargs``: layers of at most 4096 units, ``n_critics`` <= 10;
* ``teacher_episodes`` <= 1024, ``bc_epochs`` <= 1000, ``dagger_rounds`` <= 10,
  ``actor_delay`` <= 1e9 agent steps, ``bc_weight`` <= 1e6, ``bc_smoothing`` <= 10, ``bc_temporal`` <= 1e6.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from astsmc_gym.privileged import check_privileged_names
from astsmc_gym.scenarios import PRESETS
from astsmc_gym.schema import NonNegative, Number, Positive, StrictModel, check

__all__ = [
    "MAX_BATCH_SIZE",
    "MAX_BUDGET",
    "MAX_BUFFER_SIZE",
    "MAX_GRADIENT_STEPS",
    "MAX_N_STEPS",
    "MAX_ROLLOUT_STEPS",
    "MAX_TRAIN_ENVS",
    "MAX_TRAIN_FREQ",
    "PROJECT_KEYS",
    "PROJECT_ONLY_KEYS",
    "ResidualEnvKwargs",
    "TrainConfig",
    "check_config",
    "setting",
]

MAX_TRAIN_ENVS = 1024  #: sub-envs of one training run
MAX_BUFFER_SIZE = 10_000_000  #: transitions of an off-policy replay buffer
MAX_BATCH_SIZE = 100_000  #: samples of one gradient step (SAC and TD3: at most buffer_size too)
MAX_TRAIN_FREQ = 100_000  #: steps per sub-env between two trainings (off-policy)
MAX_GRADIENT_STEPS = 1000  #: gradient steps after each rollout (off-policy; -1: as many as steps)
MAX_N_STEPS = 100_000  #: steps per sub-env of one PPO rollout
MAX_ROLLOUT_STEPS = 10_000_000  #: n_steps * n_envs, PPO's rollout buffer
MAX_BUDGET = 1_000_000_000  #: agent steps of one run (n_timesteps, learning_starts)
#: the warm start's keys: they mean something only with a teacher
TEACHER_KEYS = (
    "teacher_episodes",
    "bc_epochs",
    "dagger_rounds",
    "actor_delay",
    "bc_weight",
    "anchor_smoothness",
    "bc_smoothing",
    "bc_temporal",
)
#: keys of this project beside the zoo's and SB3's (the zoo would pass them to the algorithm)
PROJECT_KEYS = (
    "env_kwargs",
    "warmup_std",
    "initial_std",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "noise_type",
    "noise_std",
    "per_joint",
    "joint_weights",
    "scenario",
    "eval_suite",
    "initial_adaptation",
    "initial_gain",
    "best_within_budget",
    "privileged_critic",
    "privileged_entries",
    "teacher",
    *TEACHER_KEYS,
)
#: this project's keys rl-baselines3-zoo does not know (it handles env_kwargs and the action noise)
PROJECT_ONLY_KEYS = tuple(k for k in PROJECT_KEYS if k not in ("env_kwargs", "noise_type", "noise_std"))
#: keys the command line sets, refused in a config file with the flag that sets them
COMMAND_LINE_KEYS = {"seed": "--seed", "device": "(always the CPU)", "tensorboard_log": "--out", "verbose": "(fixed)"}

PositiveInt = Annotated[int, Field(ge=1)]

Fraction = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
#: rl-baselines3-zoo's linear schedule, "lin_X": from X at the start to 0 at the end
Schedule = Positive | Annotated[str, Field(pattern=r"^lin_([0-9]*\.?[0-9]+([eE][-+]?[0-9]+)?)$")]


class ResidualEnvKwargs(StrictModel):
    """``env_kwargs``: the residual env's own arguments (:func:`~astsmc_gym.residual_env.residual_settings`)."""

    decision_period: Annotated[int, Field(ge=1, le=1000)] = 10
    residual_limit: NonNegative | None = None
    base: bool = True
    rate_penalty: NonNegative = 0.0
    base_kappa: NonNegative | None = None
    residual_power: Annotated[float, Field(ge=1, allow_inf_nan=False)] = 1.0
    observer: bool = False
    error_l1_weight: NonNegative = 0.0
    adaptation_range: Annotated[float, Field(ge=1, allow_inf_nan=False)] = 1.0
    command_rate_penalty: NonNegative = 0.0
    error_leak_s: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] = 1.0
    gain_range: Annotated[float, Field(ge=1, le=1e3, allow_inf_nan=False)] = 1.0


class NetArch(StrictModel):
    """``net_arch`` as separate actor and critic layers (``pi`` with ``qf`` or ``vf``)."""

    pi: list[PositiveInt]
    qf: list[PositiveInt] | None = None
    vf: list[PositiveInt] | None = None


class PolicyKwargs(StrictModel):
    """``policy_kwargs``: plain values only (the zoo writes Python source here; we never eval)."""

    net_arch: list[Annotated[int, Field(ge=1, le=4096)]] | NetArch | None = None
    log_std_init: Number | None = None
    n_critics: Annotated[int, Field(ge=1, le=10)] | None = None
    share_features_extractor: bool | None = None


class TrainConfig(StrictModel):
    """One run's hyperparameters (module docstring); fields left out keep SB3's defaults."""

    # rl-baselines3-zoo's
    n_timesteps: Annotated[int, Field(ge=1, le=MAX_BUDGET)]
    n_envs: Annotated[int, Field(ge=1, le=MAX_TRAIN_ENVS)] = 1
    policy: Literal["MlpPolicy"] = "MlpPolicy"
    # this project's
    env_kwargs: ResidualEnvKwargs | None = None
    warmup_std: Positive | None = None
    initial_std: Positive | None = None
    eval_freq: PositiveInt
    eval_episodes: Annotated[int, Field(ge=1, le=100)] = 16
    checkpoint_freq: PositiveInt
    noise_type: Literal["normal"] | None = None
    noise_std: NonNegative | None = None
    per_joint: bool = False
    joint_weights: Annotated[list[Positive], Field(min_length=3, max_length=3)] | None = None
    scenario: Annotated[str, Field(min_length=1, max_length=64)] = "randomized"
    eval_suite: Annotated[str, Field(min_length=1, max_length=64)] = "randomized-validation"
    initial_adaptation: Annotated[float, Field(gt=-1, lt=1, allow_inf_nan=False)] | None = None
    initial_gain: Annotated[float, Field(gt=-1, lt=1, allow_inf_nan=False)] | None = None
    teacher: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    teacher_episodes: Annotated[int, Field(ge=1, le=1024)] = 32
    bc_epochs: Annotated[int, Field(ge=1, le=1000)] = 20
    dagger_rounds: Annotated[int, Field(ge=0, le=10)] = 1
    actor_delay: Annotated[int, Field(ge=0, le=MAX_BUDGET)] = 0
    bc_weight: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.0
    anchor_smoothness: bool = False
    bc_smoothing: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)] = 0.0
    bc_temporal: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.0
    best_within_budget: bool = False
    privileged_critic: bool = False
    privileged_entries: Annotated[list[Annotated[str, Field(max_length=64)]], Field(max_length=64)] | None = None
    # stable-baselines3's (SAC, TD3, PPO)
    learning_rate: Schedule | None = None
    buffer_size: Annotated[int, Field(ge=1, le=MAX_BUFFER_SIZE)] | None = None
    batch_size: Annotated[int, Field(ge=1, le=MAX_BATCH_SIZE)] | None = None
    learning_starts: Annotated[int, Field(ge=0, le=MAX_BUDGET)] | None = None
    train_freq: Annotated[int, Field(ge=1, le=MAX_TRAIN_FREQ)] | None = None
    gradient_steps: Annotated[int, Field(ge=-1, le=MAX_GRADIENT_STEPS)] | None = None
    gamma: Fraction | None = None
    tau: Fraction | None = None
    ent_coef: NonNegative | Annotated[str, Field(pattern=r"^auto(_[0-9]*\.?[0-9]+)?$")] | None = None
    target_entropy: Number | Literal["auto"] | None = None
    target_update_interval: Annotated[int, Field(ge=1, le=1_000_000)] | None = None
    use_sde: bool | None = None
    sde_sample_freq: Annotated[int, Field(ge=-1, le=1_000_000)] | None = None
    policy_kwargs: PolicyKwargs | None = None
    n_steps: Annotated[int, Field(ge=1, le=MAX_N_STEPS)] | None = None
    n_epochs: Annotated[int, Field(ge=1, le=1000)] | None = None
    gae_lambda: Fraction | None = None
    clip_range: Schedule | None = None
    vf_coef: NonNegative | None = None
    max_grad_norm: Positive | None = None
    normalize_advantage: bool | None = None
    target_kl: Positive | None = None
    policy_delay: Annotated[int, Field(ge=1, le=1000)] | None = None
    target_policy_noise: NonNegative | None = None
    target_noise_clip: NonNegative | None = None
    stats_window_size: Annotated[int, Field(ge=1, le=10_000)] | None = None


def check_config(params: dict[str, Any], algo: str, sb3_arguments: list[str], where: str) -> dict[str, Any]:
    """``params`` checked by :class:`TrainConfig` and against ``algo``'s constructor
    arguments ``sb3_arguments``; returns them as plain values (keys left out stay out).

    Raises:
        ValueError: one line naming the key, what was expected and the value.
    """
    for key, flag in COMMAND_LINE_KEYS.items():
        if key in params:
            raise ValueError(f"{where}: {key!r} is set by astsmc-train {flag}, not in a config file")
    ours = {"n_timesteps", "n_envs", "policy", *PROJECT_KEYS}
    foreign = sorted(k for k in map(str, params) if k not in ours and k not in sb3_arguments)
    if foreign:
        valid = sorted(ours | set(sb3_arguments))
        raise ValueError(f"{where}: unknown key(s) {foreign} for {algo.upper()}; valid keys are {valid}")
    unchecked = sorted(k for k in map(str, params) if k not in TrainConfig.model_fields)
    if unchecked:  # an SB3 argument this schema does not type: refuse rather than pass it unchecked
        raise ValueError(f"{where}: key(s) {unchecked} are arguments of {algo.upper()} that astsmc-train does not set")
    config = check(TrainConfig, params, where)
    if config.joint_weights is not None and not config.per_joint:
        raise ValueError(f"{where}: joint_weights: only a per-joint run (per_joint: true) weighs the joints' rewards")
    if config.scenario not in PRESETS:
        raise ValueError(f"{where}: scenario: expected one of the presets {sorted(PRESETS)}, got {config.scenario!r}")
    env = config.env_kwargs or ResidualEnvKwargs()
    for key, value, range_key, channel in (
        ("initial_adaptation", config.initial_adaptation, "adaptation_range", "adaptation"),
        ("initial_gain", config.initial_gain, "gain_range", "gain"),
    ):
        if value is None:
            continue
        if getattr(env, range_key) <= 1:
            raise ValueError(f"{where}: {key}: {value!r} needs the {channel} channel (env_kwargs: {range_key} > 1)")
        if algo == "ppo":
            raise ValueError(f"{where}: {key}: for SAC and TD3 (squashed actions), not PPO")
    _check_teacher(config, params, algo, where)
    if config.privileged_entries is not None:
        if not config.privileged_critic:
            raise ValueError(f"{where}: privileged_entries: the critic's entries need privileged_critic: true")
        check_privileged_names(config.privileged_entries, f"{where}: privileged_entries")
    if config.privileged_critic:
        if algo != "sac":
            raise ValueError(f"{where}: privileged_critic: the asymmetric critic is for SAC, not {algo.upper()}")
        if config.policy_kwargs is not None and config.policy_kwargs.share_features_extractor:
            raise ValueError(
                f"{where}: privileged_critic: the actor cannot share the critics' features extractor "
                "(policy_kwargs: share_features_extractor must not be true)"
            )
    if config.noise_type is not None and config.noise_std is None:
        raise ValueError(f"{where}: noise_type: 'normal' needs noise_std, the std of the action noise")
    if config.batch_size is not None and config.buffer_size is not None and config.batch_size > config.buffer_size:
        raise ValueError(
            f"{where}: batch_size: expected at most buffer_size ({config.buffer_size}), got {config.batch_size}"
        )
    if config.n_steps is not None and config.n_steps * config.n_envs > MAX_ROLLOUT_STEPS:
        raise ValueError(
            f"{where}: n_steps: n_steps * n_envs should be at most {MAX_ROLLOUT_STEPS} (PPO's rollout buffer), "
            f"got {config.n_steps} * {config.n_envs}"
        )
    return config.model_dump(exclude_unset=True)


def setting(params: dict[str, Any], key: str) -> Any:
    """``params[key]``, or :class:`TrainConfig`'s default for a key the config left out
    (:func:`check_config` keeps only the keys that were set).
    """
    return params[key] if key in params else TrainConfig.model_fields[key].default


def _check_teacher(config: TrainConfig, params: dict[str, Any], algo: str, where: str) -> None:
    """The warm start's keys: a built-in teacher, SAC, a voltage residual on the ASTSMC."""
    if config.teacher is None:
        stray = [k for k in TEACHER_KEYS if k in params]
        if stray:
            raise ValueError(f"{where}: {stray[0]}: a warm-start setting, it needs a teacher (teacher: pid-tuned, say)")
        return
    from astsmc_eval.policies import BUILTIN

    if config.teacher not in BUILTIN:
        raise ValueError(
            f"{where}: teacher: expected a built-in policy, one of {sorted(BUILTIN)}, got {config.teacher!r}"
        )
    if algo != "sac":
        raise ValueError(f"{where}: teacher: the warm start is for SAC, not {algo.upper()}")
    env = config.env_kwargs or ResidualEnvKwargs()
    if env.gain_range > 1:
        raise ValueError(
            f"{where}: teacher: the warm start labels the voltage and adaptation channels only, "
            f"not the gain channel (env_kwargs: gain_range {env.gain_range!r}; expected 1)"
        )
    if not env.base or env.residual_power != 1:
        raise ValueError(
            f"{where}: teacher: needs a residual on the ASTSMC (base: true) with residual_power 1, "
            f"got base={env.base}, residual_power={env.residual_power}"
        )
    if config.anchor_smoothness and config.bc_weight <= 0:
        raise ValueError(f"{where}: anchor_smoothness: true keeps the fit's terms in the anchor, but bc_weight is 0")
