"""stable-baselines3's algorithms, started from "do no harm" for a residual agent.

* The actor's last layer is zeroed, so the initial policy's mean action is 0: the agent
  starts as ASTSMC alone. Its initial action std is ``initial_std``.
* During ``learning_starts`` SB3 fills the buffer with ``action_space.sample()``: uniform,
  full-scale residuals. :class:`DoNoHarmMixin` replaces them by small Gaussian actions of std
  ``warmup_std`` (clipped to the bounds) about the initial policy's mean.
* :func:`set_initial_mean` moves some entries of that initial mean away from 0 (the
  adaptation channel's ``initial_adaptation``, :mod:`astsmc_train.config`).
* After a teacher's warm start (:mod:`astsmc_train.teacher`) the warm-up actions are the
  cloned policy's own (``warm_started``), and :class:`ActorDelayMixin` holds the actor for
  ``actor_delay`` agent steps while the critic learns (SAC).

The subclasses keep SB3's file format: a saved model loads with ``SAC.load`` (or ours).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO, SAC, TD3

__all__ = [
    "ALGORITHMS",
    "ActorDelayMixin",
    "ResidualPPO",
    "ResidualSAC",
    "ResidualTD3",
    "TeacherAnchorMixin",
    "set_initial_mean",
    "zero_last_layer",
]


class RolloutStartMixin:
    """Keep torch's random state as each rollout begins (``_rollout_torch_rng``), before gSDE
    draws its noise: what a checkpoint at the rollout's start saves, so that the resumed
    rollout draws the same noise (:class:`astsmc_train.checkpoints.CheckpointCallback`).
    """

    def collect_rollouts(self, *args: Any, **kwargs: Any) -> Any:
        self._rollout_torch_rng = th.get_rng_state()
        return super().collect_rollouts(*args, **kwargs)  # type: ignore[misc]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_rollout_torch_rng"]  # type: ignore[misc]


class DoNoHarmMixin:
    """Small warm-up actions about ``warmup_mean`` (default 0) instead of uniform samples
    (off-policy algorithms).
    """

    warmup_std: float = 0.1
    warmup_mean: Any = 0.0  #: a number or an array of the action's shape, in [-1, 1]
    warm_started: bool = False  #: the actor was cloned from a teacher: it acts from the first step

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> Any:
        if self.warm_started:
            return super()._sample_action(0, action_noise, n_envs)  # type: ignore[misc]
        if self.num_timesteps < learning_starts:  # type: ignore[attr-defined]
            if getattr(self, "_warmup_rng", None) is None:
                self._warmup_rng = np.random.default_rng(getattr(self, "seed", None))
            rng = self._warmup_rng
            shape = (n_envs, *self.action_space.shape)  # type: ignore[attr-defined]
            scaled = np.clip(rng.normal(self.warmup_mean, self.warmup_std, shape), -1.0, 1.0).astype(np.float32)
            return self.policy.unscale_action(scaled), scaled  # type: ignore[attr-defined]
        return super()._sample_action(learning_starts, action_noise, n_envs)  # type: ignore[misc]


def zero_last_layer(model: Any, initial_std: float | None = None) -> None:
    """Zero the actor's output layer (mean action 0) and set the initial action std."""
    with th.no_grad():
        if isinstance(model, SAC):
            model.actor.mu.weight.zero_()
            model.actor.mu.bias.zero_()
            if initial_std is not None:
                model.actor.log_std.weight.zero_()
                model.actor.log_std.bias.fill_(math.log(initial_std))
        elif isinstance(model, TD3):
            for net in (model.actor, model.actor_target):
                last = [m for m in net.mu if isinstance(m, th.nn.Linear)][-1]
                last.weight.zero_()
                last.bias.zero_()
        elif isinstance(model, PPO):
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.zero_()
            if initial_std is not None:
                model.policy.log_std.fill_(math.log(initial_std))


def set_initial_mean(model: Any, entries: list[int], value: float) -> None:
    """After :func:`zero_last_layer`: the initial policy's mean action is ``value`` in (-1, 1)
    at ``entries`` of the action (the output layer's bias atanh(value): SAC and TD3 squash
    with tanh), 0 elsewhere unless an earlier call set them; the warm-up actions are drawn
    about the same mean.

    Raises:
        ValueError: for PPO (its actions are not squashed) or a value outside (-1, 1).
    """
    if not -1.0 < value < 1.0:
        raise ValueError(f"initial mean action: expected a number in (-1, 1), got {value!r}")
    with th.no_grad():
        if isinstance(model, SAC):
            model.actor.mu.bias[entries] = math.atanh(value)
        elif isinstance(model, TD3):
            for net in (model.actor, model.actor_target):
                [m for m in net.mu if isinstance(m, th.nn.Linear)][-1].bias[entries] = math.atanh(value)
        else:
            raise ValueError(f"initial mean action: for SAC and TD3, not {type(model).__name__}")
    mean = np.zeros(model.action_space.shape, dtype=np.float64) + getattr(model, "warmup_mean", 0.0)
    mean[entries] = value
    model.warmup_mean = mean


class ActorDelayMixin:
    """Hold the actor (no gradient step on its weights) while ``num_timesteps`` <
    ``actor_delay``: the critic, the target critic and the entropy coefficient learn as usual.
    After a warm start the critic knows nothing of the cloned actor's values; its first
    gradients would pull the actor anywhere.
    """

    actor_delay: int = 0  #: agent steps during which the actor is held

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3's gradient steps, with the actor's weights held during the delay."""
        if self.num_timesteps >= self.actor_delay:  # type: ignore[attr-defined]
            return super().train(gradient_steps, batch_size)  # type: ignore[misc]
        params = list(self.actor.parameters())  # type: ignore[attr-defined]
        for p in params:
            p.requires_grad_(False)
        try:
            return super().train(gradient_steps, batch_size)  # type: ignore[misc]
        finally:
            for p in params:
                p.requires_grad_(True)


def clone_loss(
    actor: Any,
    x: th.Tensor,
    y: th.Tensor,
    rng: np.random.Generator,
    smoothing: float = 0.0,
    x_next: th.Tensor | None = None,
    temporal: float = 0.0,
) -> th.Tensor:
    """The teacher fit's loss on a minibatch, mean |pi(x) - y|^2 with pi the actor's deterministic action.

    Two optional terms of CAPS (Mysore et al., 2021) keep it from chattering:

    * ``smoothing`` sigma > 0, the spatial term mean |pi(x + eps) - pi(x)|^2, eps ~ N(0, sigma^2)
      on every (scaled) entry, drawn from ``rng``;
    * ``temporal`` w > 0 with ``x_next`` (the same episode's observation at the next decision,
      row by row): w mean |pi(x_next) - pi(x)|^2.

    ``x`` (m, entries), ``y`` (m, actions), float32 tensors.
    """
    a = actor(x, deterministic=True)
    loss = th.mean((a - y) ** 2)
    if smoothing > 0:
        eps = th.as_tensor(rng.normal(0.0, smoothing, tuple(x.shape)), dtype=th.float32)
        loss = loss + th.mean((actor(x + eps, deterministic=True) - a) ** 2)
    if x_next is not None and temporal > 0:
        loss = loss + temporal * th.mean((actor(x_next, deterministic=True) - a) ** 2)
    return loss


class TeacherAnchorMixin:
    """After each of SAC's training rounds, ``gradient_steps`` steps of the actor's optimiser on
    ``bc_weight`` times the fit's loss (:func:`clone_loss`) on the teacher's labels
    (``set_anchor``; minibatches drawn from a generator seeded by the seed and the step count,
    so that a resumed run draws the same ones), once the actor delay is over: the clone stays
    near its teacher while SAC improves on it. Without smoothness terms the loss is the
    squared error to the labels alone, which pulls the actor back to a fit without them, the
    chattering one, however smooth the warm start was.
    """

    bc_weight: float = 0.0
    _anchor: Any = None
    _anchor_terms: tuple[float, float] = (0.0, 0.0)

    def set_anchor(
        self,
        obs: np.ndarray,
        labels: np.ndarray,
        weight: float,
        next_obs: np.ndarray | None = None,
        smoothing: float = 0.0,
        temporal: float = 0.0,
    ) -> None:
        """The teacher's labelled samples (per-joint with a per-joint agent), the weight, and
        the optional smoothness terms of :func:`clone_loss` (``next_obs`` row by row with ``obs``,
        needed for ``temporal`` > 0).
        """
        if temporal > 0 and (next_obs is None or np.shape(next_obs) != np.shape(obs)):
            raise ValueError(
                f"temporal: {temporal!r} needs next_obs of the shape of obs {np.shape(obs)}, "
                f"got {None if next_obs is None else np.shape(next_obs)}"
            )
        nxt = None if temporal <= 0 else th.as_tensor(next_obs, dtype=th.float32)
        self._anchor = (th.as_tensor(obs, dtype=th.float32), th.as_tensor(labels, dtype=th.float32), nxt)
        self.bc_weight = float(weight)
        self._anchor_terms = (float(smoothing), float(temporal))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_anchor"]  # type: ignore[misc]

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3's gradient steps, then as many on the anchor (class docstring)."""
        super().train(gradient_steps, batch_size)  # type: ignore[misc]
        if self._anchor is None or self.bc_weight <= 0 or self.num_timesteps < getattr(self, "actor_delay", 0):  # type: ignore[attr-defined]
            return
        x, y, x_next = self._anchor
        smoothing, temporal = self._anchor_terms
        rng = np.random.default_rng([int(getattr(self, "seed", None) or 0), int(self.num_timesteps)])  # type: ignore[attr-defined]
        actor = self.actor  # type: ignore[attr-defined]
        for _ in range(gradient_steps):
            idx = th.as_tensor(rng.integers(0, len(x), batch_size))
            following = None if x_next is None else x_next[idx]
            loss = self.bc_weight * clone_loss(actor, x[idx], y[idx], rng, smoothing, following, temporal)
            actor.optimizer.zero_grad()
            loss.backward()
            actor.optimizer.step()


class ResidualSAC(RolloutStartMixin, TeacherAnchorMixin, ActorDelayMixin, DoNoHarmMixin, SAC):
    """SAC with small warm-up actions, and the actor held after a warm start."""


class ResidualTD3(RolloutStartMixin, DoNoHarmMixin, TD3):
    """TD3 with small warm-up actions."""


class ResidualPPO(RolloutStartMixin, PPO):
    """PPO (on-policy: no warm-up buffer; the zeroed last layer does the "no harm")."""


ALGORITHMS: dict[str, type] = {"sac": ResidualSAC, "td3": ResidualTD3, "ppo": ResidualPPO}
