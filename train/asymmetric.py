"""An asymmetric actor-critic for SAC: the critic reads the episode's privileged features,
the actor never does, and the evaluated model is the actor alone.

With ``privileged_critic: true`` (:mod:`astsmc_train.config`) the training env appends each
episode's true parameters and time (:mod:`astsmc_gym.privileged`) after the observation
(``astsmc_train.vec_env``, ``privileged=True``): a per-joint sub-env's observation is then its
14 (or 16) entries followed by its joint's 14 privileged ones. :class:`AsymmetricSACPolicy`
builds SAC's networks on that space:

* the critics Q(o, p, a) (and their targets) read all of it;
* the actor reads the first ``actor_entries`` entries only, through :class:`LeadingEntries`,
  a features extractor that slices them off: its output, and so its gradient, does not depend
  on the privileged entries at all.

Every model the run hands out (``best_model.zip``, ``final_model.zip``, what validation
scores) is :func:`actor_only`'s export: a plain SB3 ``SAC`` with the ``MlpPolicy`` whose
observation space is the actor's ``actor_entries``, holding the trained actor's weights.
It cannot be given privileged entries (its input has no room for them), it loads through
``astsmc_eval.models`` like any model, and the leaderboard scores it unchanged. Its critics are
freshly initialised for the smaller input: they are not the trained ones, so the export is
for prediction, not for training on; a run resumes from its checkpoints, which keep the
whole model.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv
from stable_baselines3.sac.policies import Actor, SACPolicy

__all__ = ["AsymmetricSACPolicy", "LeadingEntries", "actor_only", "evaluated_model", "is_asymmetric"]


class LeadingEntries(BaseFeaturesExtractor):
    """The first ``entries`` entries of a flat observation ``(batch, size)`` -> ``(batch, entries)``."""

    def __init__(self, observation_space: spaces.Box, entries: int) -> None:
        size = int(observation_space.shape[0])
        if not 1 <= entries <= size:
            raise ValueError(f"actor_entries: expected 1 to {size} (the observation's entries), got {entries!r}")
        super().__init__(observation_space, entries)
        self.entries = int(entries)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """The leading entries, as a new tensor of shape ``(batch, entries)``."""
        return th.flatten(observations, start_dim=1)[:, : self.entries]


class AsymmetricSACPolicy(SACPolicy):
    """SAC's policy whose actor reads the first ``actor_entries`` observation entries and
    whose critics read them all (module docstring). The other arguments are ``SACPolicy``'s;
    the critics keep their own features extractor (``share_features_extractor`` is False).
    """

    def __init__(self, *args: Any, actor_entries: int, **kwargs: Any) -> None:
        if kwargs.get("share_features_extractor"):
            raise ValueError("privileged_critic: the actor and the critics cannot share a features extractor")
        kwargs["share_features_extractor"] = False
        self.actor_entries = int(actor_entries)
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        """The actor on :class:`LeadingEntries` of the observation (never a shared extractor)."""
        extractor = LeadingEntries(self.observation_space, self.actor_entries)
        return Actor(**self._update_features_extractor(self.actor_kwargs, extractor)).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "actor_entries": self.actor_entries}


def is_asymmetric(model: Any) -> bool:
    """Whether ``model`` trains with :class:`AsymmetricSACPolicy`."""
    return isinstance(getattr(model, "policy", None), AsymmetricSACPolicy)


class _Spaces(VecEnv):
    """A VecEnv of one sub-env that only states its spaces: what SB3 needs to build a model
    for prediction. Stepping it is a programming error.
    """

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box) -> None:
        super().__init__(1, observation_space, action_space)

    def _none(self, *_: Any, **__: Any) -> Any:
        raise RuntimeError("an exported actor's model has no env to step")

    reset = step_async = step_wait = set_attr = env_method = _none  # type: ignore[assignment]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """Nothing is set (SB3 asks for ``render_mode``)."""
        return [None]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """Never wrapped."""
        return [False]

    def close(self) -> None:
        """Nothing to close."""


def actor_only(model: Any) -> SAC:
    """The trained actor of an asymmetric ``model`` as a plain ``SAC`` (``MlpPolicy``) whose
    observation is the actor's leading entries (module docstring): the same actions, from the
    same entries, bit for bit. Its replay buffer holds one transition (it is not trained on);
    building it leaves torch's global random state as it was (a run's validation must not
    change what it trains on).

    Raises:
        ValueError: ``model`` is not an asymmetric SAC.
    """
    if not is_asymmetric(model):
        raise ValueError(f"actor_only: expected a SAC with AsymmetricSACPolicy, got {type(model).__name__}")
    policy = model.policy
    full = policy.observation_space
    entries = policy.actor_entries
    obs_space = spaces.Box(full.low[:entries], full.high[:entries], (entries,), full.dtype)
    made = policy._get_constructor_parameters()
    if made["activation_fn"] is not th.nn.ReLU:  # the export's policy_kwargs must be plain JSON
        raise ValueError(f"actor_only: expected SAC's default ReLU activation, got {made['activation_fn']!r}")
    keys = ("net_arch", "use_sde", "log_std_init", "use_expln", "clip_mean", "n_critics")
    kwargs = {k: made[k] for k in keys}
    with th.random.fork_rng(devices=[]):  # the training run's torch random state stays as it was
        th.manual_seed(0)  # the export's (unused) critics: the same weights every time
        export = SAC(
            "MlpPolicy",
            _Spaces(obs_space, model.action_space),
            learning_rate=0.0,
            buffer_size=1,
            gamma=model.gamma,
            seed=None,
            device="cpu",
            policy_kwargs=kwargs,
        )
    export.policy.actor.load_state_dict(policy.actor.state_dict())
    export.num_timesteps = model.num_timesteps
    return export


def evaluated_model(model: Any) -> Any:
    """What a run hands out and validation scores: :func:`actor_only`'s export of an
    asymmetric model, any other model itself.
    """
    return actor_only(model) if is_asymmetric(model) else model
