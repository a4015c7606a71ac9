"""Static configuration of the trainer: everything that decides shapes and budgets (no JAX)."""

from __future__ import annotations

from dataclasses import dataclass

ADV_NORMS = ("batch", "minibatch", "off")
LR_SCHEDULES = ("iteration", "update", "constant")
ACTIVATIONS = ("relu", "silu", "tanh")
KERNEL_INITS = ("orthogonal", "lecun_normal")
BIAS_INITS = ("zeros", "uniform")
OPTIMIZERS = ("separate", "joint")


@dataclass(frozen=True)
class StaticConfig:
    """Everything that decides shapes: one compiled program per distinct value.

    Budget rounding: iterations = max(1, floor(total_timesteps / (num_envs * rollout_length))),
    split into ``evals = min(num_evals, iterations)`` equal segments of
    floor(iterations / evals) iterations; the transitions actually used are ``used_timesteps``.
    Minibatches: each epoch shuffles the num_envs * rollout_length transitions and splits the first
    num_minibatches * floor(batch / num_minibatches) of them; the remainder (fewer than
    num_minibatches transitions) is left out of that epoch, a different one each epoch. When
    num_minibatches exceeds the batch, minibatches have one transition each.

    Trainer options (``studies.hparams`` says where each default comes from):
    adv_norm: 'batch' standardises the advantages once per rollout batch, (A - mean) / sqrt(var +
      1e-5) over its T x N values (the paper's library); 'minibatch' each minibatch's, (A - mean) /
      (std + 1e-8); 'off' leaves them as GAE gives them.
    lr_schedule: 'iteration' anneals the learning rates as lr * (1 - k / trained_iterations)
      through the updates of iteration k (k = 0, 1, ...; the paper's library); 'update' as
      lr * (1 - u / total_updates) at update u; 'constant' keeps them at lr (gymnax-blines, rejax).
    activation, kernel_init, bias_init: the MLPs' nonlinearity and initialisation
      (``agents.networks``).
    optimizer: 'separate' gives the actor and the critic an Adam each, each clipping its own
      gradient's global norm at max_grad_norm (the paper's library); 'joint' is one optimizer over
      both networks (gymnax-blines, PureJaxRL): the gradient of actor loss + vf_coef x value loss,
      clipped by the global norm over both networks, then Adam. Adam is per coordinate, so the two
      differ only in the clipping and in vf_coef's scale (under 'separate', vf_coef scales the
      critic's gradient alone, which moves only its clipping and Adam's eps).
    tanh_log_prob, tanh_entropy: how a continuous (tanh-squashed Gaussian) policy's log-probability
      and entropy bonus are computed (``agents.distributions.TanhGaussianHead``); discrete tasks
      ignore them.
    """

    num_envs: int
    rollout_length: int
    num_epochs: int
    num_minibatches: int
    total_timesteps: int
    num_evals: int
    eval_episodes: int
    final_eval_episodes: int
    num_layers: int
    hidden_size: int
    adv_norm: str = "batch"
    lr_schedule: str = "iteration"
    tanh_log_prob: str = "exact"
    tanh_entropy: str = "gaussian"
    activation: str = "relu"
    kernel_init: str = "orthogonal"
    bias_init: str = "zeros"
    optimizer: str = "separate"

    def __post_init__(self) -> None:
        for name, allowed in (
            ("adv_norm", ADV_NORMS),
            ("lr_schedule", LR_SCHEDULES),
            ("activation", ACTIVATIONS),
            ("kernel_init", KERNEL_INITS),
            ("bias_init", BIAS_INITS),
            ("optimizer", OPTIMIZERS),
        ):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"{name} {value!r} is not allowed; allowed: {', '.join(allowed)}")

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.rollout_length

    @property
    def iterations(self) -> int:
        return max(1, self.total_timesteps // self.batch_size)

    @property
    def evals(self) -> int:
        return min(self.num_evals, self.iterations)

    @property
    def iters_per_eval(self) -> int:
        return self.iterations // self.evals

    @property
    def used_timesteps(self) -> int:
        return self.evals * self.iters_per_eval * self.batch_size

    @property
    def minibatches(self) -> int:
        return min(self.num_minibatches, self.batch_size)

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.minibatches

    @property
    def trained_iterations(self) -> int:
        """Iterations actually trained: evals x iters_per_eval (<= iterations)."""
        return self.evals * self.iters_per_eval

    @property
    def total_updates(self) -> int:
        return self.evals * self.iters_per_eval * self.num_epochs * self.minibatches

    @property
    def hidden(self) -> tuple[int, ...]:
        return (self.hidden_size,) * self.num_layers
