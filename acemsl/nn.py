"""Networks of the paper's "Network Architecture", with ML-Agents' exact layer semantics.

* Image encoder: ML-Agents' ``nature_cnn``: Conv(3->32, 8, stride 4), Conv(32->64, 4, stride 2),
  Conv(64->64, 3, stride 1), each with LeakyReLU, flatten, Linear(-> 512) + LeakyReLU
  (224x224 -> 55 -> 26 -> 24; the minimum input is 36x36).
* The encoding is concatenated with the running-mean-normalised vector observation
  (512 + 17 = 529 for swarms), then 2 dense layers of 512 with Swish (x * sigmoid(x), which
  ML-Agents exports as Sigmoid then Mul: the paper's "Sigmoid"), then an LSTM memory of
  ``memory_size`` 256 = hidden 128 + cell 128 (forget-gate bias 1).
* Policy head: mean from a Linear layer with small init (gain 0.2) and a state-independent
  log sigma parameter starting at 0. Actions sent to the environment are
  ``clamp(sample, -3, 3) / 3`` (ML-Agents); log-probabilities use the unclipped sample.
* Critic: by default a separate network of the same shape (own encoder, MLP and LSTM: ML-Agents'
  separate critic); ``shared_encoder=True`` lets the critic reuse the policy's CNN (for speed).
  With ``critic_extra > 0`` (an extension: an asymmetric critic) the critic's dense layers also
  read that many privileged inputs (``privileged=`` ``[T, B, critic_extra]``, e.g. where the
  target is) after the vector; the policy never sees them.

Shapes: images ``[T, B, 3, H, W]`` uint8 (scaled to [0, 1] inside), vectors ``[T, B, V]``,
recurrent state a tuple of tensors ``[B, hidden]`` (policy h, c; critic h, c).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
from torch import nn

from acemsl.config import NetworkConfig

__all__ = ["NetConfig", "NatureCNN", "standardise_channels", "INPUT_NORMS", "Normalizer", "Trunk", "ActorCritic", "squash_action",
           "cloning_error", "gaussian_log_prob", "gaussian_log_prob_per_dim", "gaussian_entropy", "copy_leading_columns"]

LOG_2PI = math.log(2 * math.pi)


_NET = NetworkConfig()  # the paper's architecture: NetConfig's defaults


@dataclass(frozen=True)
class NetConfig:
    """The shape of a built network: the architecture of a :class:`~acemsl.config.NetworkConfig`
    (its fields, with its defaults: :meth:`of` copies them) and what the environment and the losses
    fix (image and vector sizes, the auxiliary head, the critic's privileged inputs)."""

    image_size: int = 64
    vector_size: int = 17
    action_dim: int = 4
    hidden_units: int = _NET.hidden_units
    num_layers: int = _NET.num_layers
    memory_size: int = _NET.memory_size  # LSTM hidden + cell
    use_lstm: bool = _NET.use_lstm
    shared_encoder: bool = _NET.shared_encoder
    normalize: bool = _NET.normalize
    input_norm: str = _NET.input_norm
    aux_dim: int = 0  # outputs of the auxiliary head on the policy trunk (0: none; PPOConfig.aux_target)
    critic_extra: int = 0  # privileged inputs of the critic only (0: none; NetworkConfig.critic_target)

    @classmethod
    def of(cls, net: NetworkConfig, **shape) -> "NetConfig":
        """The network of ``net``'s architecture with the sizes ``shape`` (image_size, vector_size, ...)."""
        arch = {f.name: getattr(net, f.name) for f in fields(cls) if f.name in NetworkConfig.model_fields}
        return cls(**arch, **shape)

    @property
    def lstm_hidden(self) -> int:
        return self.memory_size // 2


#: ``NetworkConfig.input_norm="channel"``: the floor of a frame's per-channel standard deviation
#: (images in [0, 1]), so that a plain wall filling the frame is not blown up into its noise
INPUT_NORM_FLOOR = 0.05


def standardise_channels(x: torch.Tensor, floor: float = INPUT_NORM_FLOOR) -> torch.Tensor:
    """Each image's channels to mean 0 and standard deviation 1 over its pixels (``x`` ``[..., C, H, W]``
    float): ``(x - mean) / sqrt(var + floor^2)``. A camera's exposure, white-balance gains and
    brightness offset change a channel by ``a x + b``, which this undoes (up to clipping)."""
    mean = x.mean(dim=(-2, -1), keepdim=True)
    d = x - mean
    return d / torch.sqrt((d * d).mean(dim=(-2, -1), keepdim=True) + floor * floor)


#: NetworkConfig.input_norm's values
INPUT_NORMS = ("none", "channel", "both")


class NatureCNN(nn.Module):
    """ML-Agents' ``nature_cnn``. With ``input_norm="channel"`` (an extension, not in the paper:
    ``NetworkConfig.input_norm``) each frame's channels are first standardised
    (:func:`standardise_channels`), a parameter-free step that the exported graph holds too; with
    ``"both"`` the first layer reads the frame as it is and standardised (6 channels)."""

    def __init__(self, size: int, out: int = 512, input_norm: str = "none"):
        super().__init__()
        if input_norm not in INPUT_NORMS:
            raise ValueError(f"input_norm: expected one of {INPUT_NORMS}, got {input_norm!r}")
        self.input_norm = input_norm
        if size < 36:
            raise ValueError(f"nature_cnn needs images of at least 36x36, got {size}x{size}")
        self.conv = nn.Sequential(
            nn.Conv2d(6 if input_norm == "both" else 3, 32, 8, 4), nn.LeakyReLU(),
            nn.Conv2d(32, 64, 4, 2), nn.LeakyReLU(),
            nn.Conv2d(64, 64, 3, 1), nn.LeakyReLU(),
            nn.Flatten(),
        )
        s = ((size - 8) // 4 + 1 - 4) // 2 + 1 - 2
        self.flat = 64 * s * s
        self.dense = nn.Sequential(nn.Linear(self.flat, out), nn.LeakyReLU())

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        x = img.float() * (1.0 / 255.0) if img.dtype == torch.uint8 else img
        if self.input_norm == "channel":
            x = standardise_channels(x)
        elif self.input_norm == "both":
            x = torch.cat([x, standardise_channels(x)], dim=-3)
        return self.dense(self.conv(x))

    def widen_to_both(self) -> None:
        """Turn this CNN, trained on raw frames, into one that also reads them standardised
        (``input_norm="both"``) and gives the same output: the standardised channels' weights start at 0."""
        if self.input_norm != "none":
            raise ValueError(f"widen_to_both: the CNN's input_norm is {self.input_norm!r}, expected 'none'")
        old = self.conv[0]
        new = nn.Conv2d(6, old.out_channels, old.kernel_size, old.stride)
        with torch.no_grad():
            new.weight.zero_()
            new.weight[:, :3] = old.weight
            new.bias.copy_(old.bias)
        self.conv[0] = new
        self.input_norm = "both"

    def fold_standardisation(self, mean, std) -> None:
        """Turn this CNN's first layer, trained on raw frames, into one for standardised frames that gives
        the same output on a frame whose channels have ``mean`` and ``std`` (per channel, [0, 1] scale,
        e.g. the averages over a data set): ``W' = W std``, ``b' = b + sum W mean``; sets
        ``input_norm="channel"``."""
        conv = self.conv[0]
        m = torch.as_tensor(mean, dtype=conv.weight.dtype).view(1, -1, 1, 1)
        s = torch.as_tensor(std, dtype=conv.weight.dtype).view(1, -1, 1, 1)
        with torch.no_grad():
            conv.bias += (conv.weight * m).sum(dim=(1, 2, 3))
            conv.weight *= s
        self.input_norm = "channel"


class Normalizer(nn.Module):
    """Running mean and variance of the vector observation; output clamped to [-5, 5] (ML-Agents)."""

    def __init__(self, size: int):
        super().__init__()
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).to(torch.float64)
        if x.shape[0] == 0:
            return
        n = x.shape[0]
        bm, bv = x.mean(0), x.var(0, unbiased=False)
        tot = self.count + n
        delta = bm - self.mean
        self.mean += delta * n / tot
        self.var.copy_((self.var * self.count + bv * n + delta**2 * self.count * n / tot) / tot)
        self.count.copy_(tot)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.clamp((x - self.mean.float()) / torch.sqrt(self.var.float() + 1e-8), -5.0, 5.0)


class Trunk(nn.Module):
    """Encoder (optional) + dense layers + LSTM: features ``[T, B, lstm_hidden]``."""

    def __init__(self, cfg: NetConfig, encoder: NatureCNN | None, extra: int = 0):
        super().__init__()
        self.cfg = cfg
        self.encoder = encoder
        layers, width = [], cfg.hidden_units + cfg.vector_size + extra
        for _ in range(cfg.num_layers):
            layers += [nn.Linear(width, cfg.hidden_units), nn.SiLU()]
            width = cfg.hidden_units
        self.mlp = nn.Sequential(*layers)
        self.out = cfg.lstm_hidden if cfg.use_lstm else cfg.hidden_units
        if cfg.use_lstm:
            self.lstm = nn.LSTM(cfg.hidden_units, cfg.lstm_hidden)
            with torch.no_grad():  # forget-gate bias 1 (gates ordered i, f, g, o)
                h = cfg.lstm_hidden
                self.lstm.bias_ih_l0[h:2 * h].fill_(1.0)
                self.lstm.bias_hh_l0[h:2 * h].zero_()

    def forward(self, enc: torch.Tensor, vec: torch.Tensor | None, state):
        x = enc if vec is None else torch.cat([enc, vec], -1)
        x = self.mlp(x)
        if not self.cfg.use_lstm:
            return x, state
        y, (h, c) = self.lstm(x, (state[0][None], state[1][None]))
        return y, (h[0], c[0])


class ActorCritic(nn.Module):
    """Policy (Gaussian, LSTM) and value networks; see the module docstring."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        self.normalizer = Normalizer(cfg.vector_size) if (cfg.normalize and cfg.vector_size) else None
        self.pi_encoder = NatureCNN(cfg.image_size, cfg.hidden_units, cfg.input_norm)
        self.v_encoder = None if cfg.shared_encoder else NatureCNN(cfg.image_size, cfg.hidden_units, cfg.input_norm)
        self.pi = Trunk(cfg, self.pi_encoder)
        self.v = Trunk(cfg, self.v_encoder, cfg.critic_extra)
        self.mu = nn.Linear(self.pi.out, cfg.action_dim)
        nn.init.orthogonal_(self.mu.weight, gain=0.2)
        nn.init.zeros_(self.mu.bias)
        self.log_std = nn.Parameter(torch.zeros(cfg.action_dim))
        self.value_head = nn.Linear(self.v.out, 1)
        # training-only auxiliary prediction from the policy's features (not exported)
        self.aux_head = nn.Linear(self.pi.out, cfg.aux_dim) if cfg.aux_dim else None

    def encoders(self) -> list[NatureCNN]:
        """The image encoders: the policy's, and the critic's unless it shares the policy's."""
        return [e for e in (self.pi_encoder, self.v_encoder) if e is not None]

    # -- recurrent state
    def initial_state(self, batch: int, device=None) -> tuple[torch.Tensor, ...]:
        h = self.cfg.lstm_hidden
        return tuple(torch.zeros(batch, h, device=device) for _ in range(4))

    def _vec(self, vector):
        if vector is None or not self.cfg.vector_size:
            return None
        return self.normalizer(vector) if self.normalizer is not None else vector

    def _encode(self, image):
        T, B = image.shape[:2]
        flat = image.reshape(T * B, *image.shape[2:])
        e_pi = self.pi_encoder(flat).reshape(T, B, -1)
        e_v = e_pi if self.v_encoder is None else self.v_encoder(flat).reshape(T, B, -1)
        return e_pi, e_v

    def forward(self, image, vector, state, with_value: bool = True, privileged=None, encoded=None):
        """-> (mu [T,B,A], log_std [A], value [T,B] or None, new state). ``privileged`` feeds the
        critic only (``NetConfig.critic_extra``). ``encoded`` (the output of :meth:`encode`)
        replaces the image encoders: ``image`` is then ignored (PPO's fast path with a frozen encoder)."""
        return self.forward_features(image, vector, state, with_value, privileged, encoded)[:4]

    def forward_aux(self, image, vector, state, privileged=None, encoded=None):
        """:meth:`forward` with the value, plus the auxiliary head's prediction ``[T, B, aux_dim]``."""
        if self.aux_head is None:
            raise ValueError("forward_aux: this network has no auxiliary head (NetConfig.aux_dim = 0)")
        mu, log_std, v, st, f_pi = self.forward_features(image, vector, state, True, privileged, encoded)
        return mu, log_std, v, st, self.aux_head(f_pi)

    def encode(self, image) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The image encoders' outputs ``(policy [T, B, H], critic [T, B, H] or None when the critic
        shares the policy's encoder)``, for :meth:`forward`'s ``encoded``."""
        e_pi, e_v = self._encode(image)
        return e_pi, (None if self.v_encoder is None else e_v)

    def encoders_frozen(self) -> bool:
        """Whether no image encoder trains (``NetworkConfig.encoder.freeze``): PPO then stores
        encoded frames instead of images and never runs the CNN in its update."""
        return not any(p.requires_grad for e in self.encoders() for p in e.parameters())

    def forward_features(self, image, vector, state, with_value: bool = True, privileged=None, encoded=None):
        """:meth:`forward` plus the policy trunk's output ``[T, B, F]``, the features the action head
        (and the auxiliary head) read."""
        vec = self._vec(vector)
        if encoded is not None:
            e_pi, e_v = encoded[0], (encoded[0] if encoded[1] is None else encoded[1])
        else:
            e_pi, e_v = self._encode(image) if with_value else (self._encode_pi(image), None)
        f_pi, (ph, pc) = self.pi(e_pi, vec, state[:2])
        mu = self.mu(f_pi)
        if not with_value:
            return mu, self.log_std, None, (ph, pc, state[2], state[3]), f_pi
        f_v, (vh, vc) = self.v(e_v, self._critic_vec(vec, privileged), state[2:])
        return mu, self.log_std, self.value_head(f_v).squeeze(-1), (ph, pc, vh, vc), f_pi

    def _critic_vec(self, vec, privileged):
        """The critic's vector input: the (normalised) observation vector, then the privileged inputs."""
        k = self.cfg.critic_extra
        if not k:
            if privileged is not None:
                raise ValueError("privileged inputs given to a critic without them (NetConfig.critic_extra = 0)")
            return vec
        if privileged is None or privileged.shape[-1] != k:
            got = None if privileged is None else tuple(privileged.shape)
            raise ValueError(f"the critic needs privileged inputs [..., {k}] (NetConfig.critic_extra), got {got}")
        privileged = privileged.to(torch.float32)
        return privileged if vec is None else torch.cat([vec, privileged], -1)

    def _encode_pi(self, image):
        T, B = image.shape[:2]
        return self.pi_encoder(image.reshape(T * B, *image.shape[2:])).reshape(T, B, -1)

    def value(self, image, vector, state, privileged=None):
        """Critic only: -> (value [T,B], new critic state (h, c))."""
        vec = self._vec(vector)
        T, B = image.shape[:2]
        enc = self.pi_encoder if self.v_encoder is None else self.v_encoder
        e = enc(image.reshape(T * B, *image.shape[2:])).reshape(T, B, -1)
        f, st = self.v(e, self._critic_vec(vec, privileged), state[2:])
        return self.value_head(f).squeeze(-1), st


@torch.no_grad()
def copy_leading_columns(dst: torch.Tensor, src) -> torch.Tensor:
    """``dst[:, :n] = src[:, :n]`` for the ``n`` input columns both weights have, the rest of ``dst``
    zero: a layer whose input gained (or lost) trailing inputs, e.g. an asymmetric critic's first
    layer (``NetConfig.critic_extra``) started from a critic without them. Returns ``dst``."""
    src = torch.as_tensor(src)
    n = min(dst.shape[1], src.shape[1])
    dst.zero_()
    dst[:, :n] = src[:, :n]
    return dst


def gaussian_log_prob_per_dim(x: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(x_i; mu_i, exp(log_std_i)^2) per action dimension, ``[..., A]`` (what ML-Agents' PPO
    stores and takes its probability ratios of)."""
    return -0.5 * ((x - mu) / log_std.exp()) ** 2 - log_std - 0.5 * LOG_2PI


def gaussian_log_prob(x: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """Sum over action dimensions of log N(x; mu, exp(log_std)^2)."""
    return gaussian_log_prob_per_dim(x, mu, log_std).sum(-1)


def gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """The Gaussian policy's entropy as ML-Agents' PPO takes it: the mean over action dimensions of
    0.5 log(2 pi e) + log sigma_i (a scalar: log sigma does not depend on the state)."""
    return (0.5 + 0.5 * LOG_2PI + log_std).mean()


def squash_action(sample: torch.Tensor) -> torch.Tensor:
    """ML-Agents' clip of sampled continuous actions: clamp to [-3, 3], divide by 3."""
    return torch.clamp(sample, -3.0, 3.0) / 3.0


def cloning_error(mu: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Squared error per action dimension between a policy's mean and an expert's action in env
    units (``[-1, 1]``), compared before the clip: ``squash_action`` maps ``3 a`` back to ``a``.
    The loss of behaviour cloning (``acemsl.imitate``) and of ``ppo.teacher``."""
    return (mu - 3.0 * action) ** 2
