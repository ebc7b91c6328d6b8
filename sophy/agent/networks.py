"""Policy and quantile-critic networks for QR-SAC (docs/paper.md §5).

- :class:`SquashedGaussianPolicy`: an MLP with dropout 0.1 in its hidden layers, giving the mean
  and log-std of a diagonal Normal over the pre-tanh action ``u``; the action is ``tanh(u)``.
  The log-std is squashed smoothly into ``[LOG_STD_MIN, LOG_STD_MAX] = [-40, 4]`` with a tanh:
  ``log_std = min + (max - min) * (tanh(raw) + 1) / 2``, so gradients never die at a hard clip.
- :class:`QuantileCritics`: ``K`` critics ``Z_k(s, a)`` with ``M`` quantiles each, evaluated in
  one batched call: each layer holds the weights of all critics stacked, ``[K, in, out]``, and
  runs as one ``torch.baddbmm``. With ``layer_norm`` every hidden layer is Linear, LayerNorm
  (over the features, with a gain and bias per critic), ReLU: the critic regulariser of
  BRO / SimBa / RLPD, which keeps Q from running away on out-of-distribution actions and
  lets a small critic learn faster from few updates.

Speed on a CPU (measured with ``bench/learner_throughput.py``; docs/learning.md):
- in the policy's pass through the frozen critics the first layer is applied as
  ``obs @ W_obs + act @ W_act``, so the backward computes the action's input gradient only,
  never the large ``[K, B, obs_dim]`` one of the observations;
- :class:`MaskDropout` draws its masks from a numpy bit generator when one is attached (the
  learner attaches its own), 4-6x cheaper than torch's CPU ``bernoulli_``;
- ``compute_dtype = torch.bfloat16`` runs the hidden layers in bf16 for a CPU with bf16 matrix
  units (``sophy.agent.precision``): the matmuls, LayerNorms and ReLUs, with the weights read
  from the learner's bf16 shadow of them (``sophy.agent.flat``) or cast once a pass, not around
  every op as autocast does. The output layers, and so Q and the action distribution, stay
  float32: bf16 resolves steps of 0.25 at Q = 40.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from sophy.agent.flat import low_view

LOG_STD_MIN = -40.0
LOG_STD_MAX = 4.0
LOG2 = math.log(2.0)


class MaskDropout(nn.Module):
    """Inverted dropout (``nn.Dropout``'s semantics). With a numpy ``Generator`` in ``rng``, a
    mask is 16 random bits an element from that generator, kept where they reach
    ``round(p * 2^16)``: one bulk draw instead of torch's per-element CPU ``bernoulli_``. Without
    one it is ``nn.functional.dropout`` on torch's global generator."""

    def __init__(self, p: float):
        super().__init__()
        self.p = float(p)
        self.threshold = int(round(self.p * 65536))
        self.rng: np.random.Generator | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        if self.rng is None:
            return nn.functional.dropout(x, self.p, True)
        bits = np.frombuffer(self.rng.bytes(2 * x.numel()), np.uint16)
        keep = torch.from_numpy(bits >= self.threshold).reshape(x.shape)
        return x * (keep.to(x.dtype) * (1.0 / (1.0 - self.p)))

    def extra_repr(self) -> str:
        return f"p={self.p}"


def mlp(sizes: list[int], dropout: float = 0.0) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
            if dropout > 0:
                layers.append(MaskDropout(dropout))
    return nn.Sequential(*layers)


def squashed_log_prob(u: torch.Tensor, eps: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(tanh(u)) summed over action dims, shape ``[B, 1]``.

    The Gaussian density is computed from ``eps`` directly (``u = mu + sigma * eps``), because with
    a log-std near -40, ``mu + sigma * eps == mu`` in float32 and ``(u - mu) / sigma`` would be 0/0.
    The tanh Jacobian uses ``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))``, which stays
    finite where ``tanh(u)`` rounds to +-1 (docs/paper.md §9).
    """
    gauss = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
    jacobian = 2.0 * (LOG2 - u - nn.functional.softplus(-2.0 * u))
    return (gauss - jacobian).sum(dim=-1, keepdim=True)


class SquashedGaussianPolicy(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], dropout: float = 0.1):
        super().__init__()
        self.body = mlp([obs_dim, *hidden], dropout)
        self.body.append(nn.ReLU())
        if dropout > 0:
            self.body.append(MaskDropout(dropout))
        self.head = nn.Linear(hidden[-1], 2 * act_dim)
        self.act_dim = act_dim
        #: the hidden layers' matmul dtype (None: float32); the head is always float32
        self.compute_dtype: torch.dtype | None = None

    def attach_mask_rng(self, rng: np.random.Generator | None) -> None:
        """Draw this network's dropout masks from ``rng`` (see :class:`MaskDropout`)."""
        for m in self.modules():
            if isinstance(m, MaskDropout):
                m.rng = rng

    def distribution(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.body(obs) if self.compute_dtype is None else self._body_low(obs, self.compute_dtype)
        mean, raw = self.head(h.float()).chunk(2, dim=-1)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1.0)
        return mean, log_std

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action in [-1, 1] and its log-prob ``[B, 1]``."""
        return self.draw(*self.distribution(obs), generator=generator)

    @staticmethod
    def draw(mean: torch.Tensor, log_std: torch.Tensor,
             generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``tanh(mean + std * eps)`` and its log-prob, from :meth:`distribution`'s outputs (a
        caller that also needs the mean, such as the behaviour-cloning term, runs the net once)."""
        u, eps = SquashedGaussianPolicy.perturb(mean, log_std, generator)
        return torch.tanh(u), squashed_log_prob(u, eps, log_std)

    @staticmethod
    def perturb(mean: torch.Tensor, log_std: torch.Tensor,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The pre-tanh sample ``u = mean + std * eps`` and its noise ``eps`` (acting needs only
        ``tanh(u)``; :meth:`draw` adds the log-prob)."""
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        return mean + log_std.exp() * eps, eps

    def _body_low(self, obs: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
        """The hidden layers with their matmuls, ReLUs and dropout in ``dtype``: each weight cast
        once a pass (autocast would cast around every op, and back to float32 for some)."""
        x = obs.to(dtype)
        for layer in self.body:
            if isinstance(layer, nn.Linear):
                x = nn.functional.linear(x, low_view(self, layer.weight, dtype), low_view(self, layer.bias, dtype))
            else:
                x = layer(x)
        return x

    @torch.no_grad()
    def exploit(self, obs: torch.Tensor) -> torch.Tensor:
        """The evaluation action: the squashed mean, with dropout off."""
        if not self.training:
            return torch.tanh(self.distribution(obs)[0])
        self.eval()
        mean, _ = self.distribution(obs)
        self.train(True)
        return torch.tanh(mean)


class QuantileCritics(nn.Module):
    """``n_critics`` quantile critics in one module; ``forward`` returns ``[K, B, M]``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], n_quantiles: int = 32, n_critics: int = 2,
                 layer_norm: bool = False):
        super().__init__()
        if not hidden:
            raise ValueError("QuantileCritics needs at least one hidden layer")
        sizes = [obs_dim + act_dim, *hidden, n_quantiles]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default initialisation, per critic
            self.weights.append(nn.Parameter(torch.empty(n_critics, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n_critics, 1, fan_out).uniform_(-bound, bound)))
        # LayerNorm gain and bias per critic and hidden layer, [K, 1, width] (empty without it)
        self.norm_gains = nn.ParameterList([nn.Parameter(torch.ones(n_critics, 1, h)) for h in hidden] if layer_norm else [])
        self.norm_biases = nn.ParameterList([nn.Parameter(torch.zeros(n_critics, 1, h)) for h in hidden] if layer_norm else [])
        self.layer_norm = layer_norm
        self.n_critics = n_critics
        self.n_quantiles = n_quantiles
        self.obs_dim = obs_dim
        #: the hidden layers' matmul dtype (None: float32); the output layer is always float32
        self.compute_dtype: torch.dtype | None = None

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        k, d = self.n_critics, self.obs_dim
        dtype = self.compute_dtype or torch.float32
        low = (lambda t: t.to(dtype))  # noqa: E731
        par = (lambda p: low_view(self, p, dtype))  # noqa: E731  (a FlatParams shadow: no cast)
        # the hidden layers run in ``dtype`` throughout
        w0, b0 = par(self.weights[0]), par(self.biases[0])
        if act.requires_grad and not obs.requires_grad:
            # the policy's pass: obs @ W_obs + act @ W_act (row blocks of one weight), so the
            # backward computes the action's input gradient only, not the observations'
            x = torch.baddbmm(b0, low(obs).unsqueeze(0).expand(k, -1, -1), w0[:, :d])
            x = torch.baddbmm(x, low(act).unsqueeze(0).expand(k, -1, -1), w0[:, d:])
        else:  # one matmul; the weight's gradient in one piece
            x = torch.baddbmm(b0, torch.cat([low(obs), low(act)], dim=-1).unsqueeze(0).expand(k, -1, -1), w0)
        return self._layers(x, par)

    def candidates(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The quantiles of ``C`` candidate actions ``[C, B, A]`` at the same observations
        ``[B, D]``: ``[K, C, B, M]``, as :meth:`forward` of each candidate, with the first
        layer's observation part (``obs @ W_obs``, the large one) computed once for all of them."""
        k, d = self.n_critics, self.obs_dim
        c, b = actions.shape[0], actions.shape[1]
        dtype = self.compute_dtype or torch.float32
        par = (lambda p: low_view(self, p, dtype))  # noqa: E731
        w0, b0 = par(self.weights[0]), par(self.biases[0])
        x_obs = torch.baddbmm(b0, obs.to(dtype).unsqueeze(0).expand(k, -1, -1), w0[:, :d])  # [K, B, H]
        x_act = torch.matmul(actions.to(dtype).unsqueeze(1), w0[:, d:].unsqueeze(0))  # [C, K, B, H]
        x = (x_act + x_obs.unsqueeze(0)).transpose(0, 1).reshape(k, c * b, -1)
        return self._layers(x, par).reshape(k, c, b, -1)

    def _layers(self, x: torch.Tensor, par) -> torch.Tensor:
        """From the first layer's pre-activation ``[K, rows, H]`` on: the hidden layers (LayerNorm,
        ReLU) in the compute dtype, then the float32 output layer, ``[K, rows, M]``."""
        last = len(self.weights) - 1
        for i in range(last):
            if i > 0:
                x = torch.baddbmm(par(self.biases[i]), x, par(self.weights[i]))
            if self.layer_norm:
                x = torch.addcmul(par(self.norm_biases[i]), nn.functional.layer_norm(x, x.shape[-1:]),
                                  par(self.norm_gains[i]))
            x = torch.relu(x)
        return torch.baddbmm(self.biases[last], x.float(), self.weights[last])
