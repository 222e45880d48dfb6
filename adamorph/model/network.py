"""The AdaMorph network (paper, Method B-D): one transformer for every robot.

    betas (N, nb) --MLP--> P_h (N, Lh, d)                              dynamic human prompt
    x (N, T, 135) --Linear--> (N, T, d)
    encoder over [P_h ; proj(x)], prompt outputs dropped  -> Z (N, T, d)  morphology-agnostic intent
    decoder per robot k, every layer:
        AdaLN -> self-attention over Z's time axis
        AdaLN -> cross-attention, keys/values = robot prompt bank P_r^(k) (Lp, d)
        AdaLN -> feed-forward
      AdaLN_l(h) = (1 + gamma_l(c_k)) * LN(h) + beta_l(c_k),  c_k = mean_tokens(P_r^(k)),
      LN without affine parameters, the last linear of every modulation head zero-initialised
    psi_k (MLP) -> y_hat (N, T, 9 + N_k) = [v, w, g, q] in the standardised space (g raw)

Time: attention uses ALiBi distance biases (no absolute positions) inside a band of ``context``
frames. With ``causal`` a frame sees only itself and the ``context - 1`` frames before it (and
the human prompt), so the same weights serve whole clips and one-frame-at-a-time streaming: a
``StreamState`` keeps each layer's keys/values of the last ``context - 1`` frames, and decoding
a clip in chunks equals decoding it frame by frame. The human prompt tokens attend only to each
other, so they are computed once per subject.

Several robots decode in one pass: the encoder runs once, its output is repeated per robot,
and every decoder row carries its robot's prompt bank and modulation.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, fields
from importlib import resources

import torch
import torch.nn.functional as F
from torch import nn

INPUT_DIM = 9 + 6 * 21  # [v, w, g, J6d] of the 21 SMPL body joints (motion.features)
ROOT_DIM = 9  # [v, w, g] at the start of every robot output


@dataclass(frozen=True)
class ModelConfig:
    d_model: int = 128
    heads: int = 4
    encoder_layers: int = 4
    decoder_layers: int = 4
    ff_mult: int = 4
    dropout: float = 0.1
    robot_prompt_len: int = 16  # L_p, tokens in each robot's prompt bank
    human_prompt_len: int = 4  # L_h, soft tokens from the betas
    betas_dim: int = 16
    input_dim: int = INPUT_DIM
    context: int = 60  # frames a token attends to (the paper's past window W)
    causal: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> ModelConfig:
        return config_from_dict(cls, values, "model")


def config_from_dict(cls, values: dict, what: str):
    """``cls(**values)`` for a config dataclass, refusing fields it does not have."""
    unknown = sorted(set(values) - {f.name for f in fields(cls)})
    if unknown:
        raise ValueError(f"unknown {what} config field(s): {', '.join(unknown)}")
    return cls(**values)


CONFIG_NAMES = ("small", "paper")


def read_config_file(name_or_path: str) -> dict:
    """The [model] and [train] tables of a shipped config (``small``, ``paper``) or a TOML file."""
    if name_or_path in CONFIG_NAMES:
        text = resources.files("adamorph.model").joinpath(f"configs/{name_or_path}.toml").read_text()
    else:
        with open(name_or_path, encoding="utf-8") as handle:
            text = handle.read()
    return tomllib.loads(text)


def load_config(name_or_path: str) -> ModelConfig:
    """The ModelConfig of a shipped config by name or of a TOML file."""
    return ModelConfig.from_dict(read_config_file(name_or_path).get("model", {}))


def alibi_slopes(heads: int) -> torch.Tensor:
    """Per-head distance penalties 2^(-8 h / H) (Press et al., ALiBi)."""
    return torch.tensor([2.0 ** (-8.0 * (h + 1) / heads) for h in range(heads)])


def attention_bias(slopes: torch.Tensor, query_pos: torch.Tensor, key_pos: torch.Tensor, prefix: int,
                   context: int, causal: bool) -> torch.Tensor:
    """(H, Tq, prefix + Tk) additive bias: 0 on prefix keys, -slope * distance on motion keys in
    the band, -inf outside it (and on future keys when causal)."""
    dist = query_pos[:, None] - key_pos[None, :]  # (Tq, Tk) frames from key to query
    allowed = (dist >= 0) & (dist < context) if causal else dist.abs() < context
    bias = -slopes[:, None, None] * dist.abs()[None].to(slopes.dtype)
    bias = bias.masked_fill(~allowed[None], float("-inf"))
    if prefix:
        bias = torch.cat([bias.new_zeros(bias.shape[0], bias.shape[1], prefix), bias], dim=-1)
    return bias


class Attention(nn.Module):
    """Multi-head attention; keys/values from ``memory`` (cross) or the input itself (self)."""

    def __init__(self, d_model: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(d_model, d_model)
        self.k = nn.Linear(d_model, d_model, bias=False)  # a key bias cannot change the softmax
        self.v = nn.Linear(d_model, d_model)
        self.out = nn.Linear(d_model, d_model)

    def split(self, x: torch.Tensor) -> torch.Tensor:  # (N, T, d) -> (N, H, T, d/H)
        return x.unflatten(-1, (self.heads, -1)).transpose(1, 2)

    def keys_values(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.split(self.k(x)), self.split(self.v(x))

    def forward(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor,
                bias: torch.Tensor | None = None) -> torch.Tensor:
        q = self.split(self.q(x))
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=bias,
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.out(y.transpose(1, 2).flatten(2))


def feed_forward(d_model: int, mult: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_model, mult * d_model), nn.GELU(), nn.Dropout(dropout),
                         nn.Linear(mult * d_model, d_model))


class EncoderLayer(nn.Module):
    """Pre-LN transformer layer; ``past`` holds (prefix + earlier frames') keys and values."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(cfg.d_model), nn.LayerNorm(cfg.d_model)
        self.attn = Attention(cfg.d_model, cfg.heads, cfg.dropout)
        self.ff = feed_forward(cfg.d_model, cfg.ff_mult, cfg.dropout)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, h: torch.Tensor, past: tuple[torch.Tensor, torch.Tensor] | None,
                bias: torch.Tensor | None) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        normed = self.norm1(h)
        k_new, v_new = self.attn.keys_values(normed)
        k, v = (torch.cat([past[0], k_new], 2), torch.cat([past[1], v_new], 2)) if past else (k_new, v_new)
        h = h + self.drop(self.attn(normed, k, v, bias))
        h = h + self.drop(self.ff(self.norm2(h)))
        return h, (k_new, v_new)


class Modulation(nn.Module):
    """gamma, beta of a layer's AdaLNs from the pooled robot prompt c; zero at initialisation."""

    def __init__(self, d_model: int, norms: int) -> None:
        super().__init__()
        self.norms = norms
        self.net = nn.Sequential(nn.Linear(d_model, d_model), nn.SiLU(), nn.Linear(d_model, 2 * norms * d_model))
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, c: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """c (N, d) -> per norm (gamma, beta), each (N, 1, d)."""
        parts = self.net(c)[:, None].chunk(2 * self.norms, dim=-1)
        return [(parts[2 * i], parts[2 * i + 1]) for i in range(self.norms)]


def ada_ln(h: torch.Tensor, gamma_beta: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
    """(1 + gamma) * LN(h) + beta, LN without affine parameters (paper, AdaLN)."""
    gamma, beta = gamma_beta
    return (1.0 + gamma) * F.layer_norm(h, h.shape[-1:]) + beta


class DecoderLayer(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.modulation = Modulation(cfg.d_model, norms=3)
        self.self_attn = Attention(cfg.d_model, cfg.heads, cfg.dropout)
        self.cross_attn = Attention(cfg.d_model, cfg.heads, cfg.dropout)
        self.ff = feed_forward(cfg.d_model, cfg.ff_mult, cfg.dropout)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, h: torch.Tensor, modulations: list[tuple[torch.Tensor, torch.Tensor]],
                prompt_kv: tuple[torch.Tensor, torch.Tensor], past: tuple[torch.Tensor, torch.Tensor] | None,
                bias: torch.Tensor | None) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """``modulations``: this layer's ``Modulation`` of the pooled prompts (see ``RobotTerms``)."""
        mod_self, mod_cross, mod_ff = modulations
        normed = ada_ln(h, mod_self)
        k_new, v_new = self.self_attn.keys_values(normed)
        k, v = (torch.cat([past[0], k_new], 2), torch.cat([past[1], v_new], 2)) if past else (k_new, v_new)
        h = h + self.drop(self.self_attn(normed, k, v, bias))
        h = h + self.drop(self.cross_attn(ada_ln(h, mod_cross), *prompt_kv))
        h = h + self.drop(self.ff(ada_ln(h, mod_ff)))
        return h, (k_new, v_new)


@dataclass
class RobotTerms:
    """What the decoder needs of the robots' prompts, the same for every frame: per layer the
    AdaLN (gamma, beta) and the cross-attention keys/values of the prompt tokens, rows
    robot-major (R*N). Computed once per stream instead of once per decoded chunk."""

    modulations: list[list[tuple[torch.Tensor, torch.Tensor]]]
    prompt_kv: list[tuple[torch.Tensor, torch.Tensor]]
    final_modulation: tuple[torch.Tensor, torch.Tensor]
    # Inference only: the robots' output heads stacked (W1^T, b1, W2^T, b2; outputs padded to the
    # widest), so that all heads run as two batched matmuls instead of two linears per robot.
    stacked_heads: tuple[torch.Tensor, ...] | None = None


@dataclass
class StreamState:
    """What a causal model keeps between calls: per layer the keys/values of the human prompt
    and of the last ``context - 1`` frames (encoder, then decoder rows robot-major), and the
    number of frames seen."""

    prefix_kv: list[tuple[torch.Tensor, torch.Tensor]]
    encoder_kv: list[tuple[torch.Tensor, torch.Tensor] | None]
    decoder_kv: list[tuple[torch.Tensor, torch.Tensor] | None]
    robots: list[int]
    terms: RobotTerms | None = None
    frames: int = 0


class AdaMorph(nn.Module):
    """The unified model for the robots ``robot_dofs`` (name -> number of joints), in order."""

    def __init__(self, cfg: ModelConfig, robot_dofs: dict[str, int]) -> None:
        super().__init__()
        if cfg.d_model % cfg.heads:
            raise ValueError(f"d_model {cfg.d_model} is not a multiple of heads {cfg.heads}")
        self.cfg = cfg
        self.robot_names = list(robot_dofs)
        self.robot_dofs = dict(robot_dofs)
        d = cfg.d_model
        self.human_prompt = nn.Sequential(nn.Linear(cfg.betas_dim, d), nn.GELU(),
                                          nn.Linear(d, cfg.human_prompt_len * d))
        self.input_proj = nn.Linear(cfg.input_dim, d)
        self.encoder = nn.ModuleList(EncoderLayer(cfg) for _ in range(cfg.encoder_layers))
        self.encoder_norm = nn.LayerNorm(d)
        self.robot_prompts = nn.ParameterList(nn.Parameter(torch.randn(cfg.robot_prompt_len, d) * 0.02)
                                              for _ in self.robot_names)
        self.decoder = nn.ModuleList(DecoderLayer(cfg) for _ in range(cfg.decoder_layers))
        self.final_modulation = Modulation(d, norms=1)
        self.heads = nn.ModuleList(nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, ROOT_DIM + n))
                                   for n in robot_dofs.values())
        self.register_buffer("slopes", alibi_slopes(cfg.heads), persistent=False)

    def add_robot(self, name: str, dof: int) -> int:
        """A new prompt bank and output head (for adaptation); the other robots are untouched."""
        if name in self.robot_dofs:
            raise ValueError(f"robot {name!r} is already in the model")
        d = self.cfg.d_model
        self.robot_names.append(name)
        self.robot_dofs[name] = dof
        self.robot_prompts.append(nn.Parameter(torch.randn(self.cfg.robot_prompt_len, d) * 0.02))
        self.heads.append(nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, ROOT_DIM + dof)))
        return len(self.robot_names) - 1

    def robot_index(self, robots: list[str | int]) -> list[int]:
        return [r if isinstance(r, int) else self.robot_names.index(r) for r in robots]

    def new_state(self, betas: torch.Tensor, robots: list[str | int]) -> StreamState:
        """An empty stream for N subjects (betas (N, nb)) decoded onto ``robots``."""
        cfg = self.cfg
        prefix = self.human_prompt(betas).unflatten(-1, (cfg.human_prompt_len, cfg.d_model))
        prefix_kv = []
        for layer in self.encoder:  # prompt tokens attend to each other only: motion-independent
            prefix, kv = layer(prefix, None, None)
            prefix_kv.append(kv)
        robots = self.robot_index(robots)
        return StreamState(prefix_kv=prefix_kv, encoder_kv=[None] * len(self.encoder),
                           decoder_kv=[None] * len(self.decoder), robots=robots,
                           terms=self.robot_terms(robots, betas.shape[0]))

    def robot_terms(self, robots: list[int], n: int) -> RobotTerms:
        """The prompt-derived constants of ``robots`` for N subjects (rows robot-major)."""
        prompts = torch.stack([self.robot_prompts[k] for k in robots])  # (R, Lp, d)
        c = prompts.mean(dim=1).repeat_interleave(n, dim=0)  # (R*N, d): the pooled prompt c_k
        prompt_kv = []
        for layer in self.decoder:
            pk, pv = layer.cross_attn.keys_values(prompts)  # (R, H, Lp, dh)
            prompt_kv.append((pk.repeat_interleave(n, dim=0), pv.repeat_interleave(n, dim=0)))
        return RobotTerms(modulations=[layer.modulation(c) for layer in self.decoder], prompt_kv=prompt_kv,
                          final_modulation=self.final_modulation(c)[0])

    def _bias(self, start: int, new: int, past: int, prefix: int) -> torch.Tensor:
        query = torch.arange(start, start + new, device=self.slopes.device)
        keys = torch.arange(start - past, start + new, device=self.slopes.device)
        return attention_bias(self.slopes, query, keys, prefix, self.cfg.context, self.cfg.causal)

    def step(self, x: torch.Tensor, state: StreamState) -> list[torch.Tensor]:
        """Decode the next T frames x (N, T, input_dim) (standardised) of a stream; returns, per
        robot of the state, (N, T, 9 + N_k) standardised outputs, and advances ``state``."""
        cfg = self.cfg
        n, t = x.shape[:2]
        keep = cfg.context - 1 if cfg.causal else 0  # full-window models see one window per call
        past = 0 if state.encoder_kv[0] is None else state.encoder_kv[0][0].shape[2]
        bias = self._bias(state.frames, t, past, cfg.human_prompt_len)
        h = self.input_proj(x)
        for i, layer in enumerate(self.encoder):
            pk, pv = state.prefix_kv[i]
            cached = state.encoder_kv[i]
            memory = (torch.cat([pk, cached[0]], 2), torch.cat([pv, cached[1]], 2)) if cached else (pk, pv)
            h, kv = layer(h, memory, bias)
            state.encoder_kv[i] = _trim(cached, kv, keep)
        z = self.encoder_norm(h)  # (N, T, d); the prompt positions were never part of h

        robots = state.robots
        terms = state.terms or self.robot_terms(robots, n)
        h = z.repeat(len(robots), 1, 1)
        bias = self._bias(state.frames, t, past, 0)
        for i, layer in enumerate(self.decoder):
            cached = state.decoder_kv[i]
            h, kv = layer(h, terms.modulations[i], terms.prompt_kv[i], cached, bias)
            state.decoder_kv[i] = _trim(cached, kv, keep)
        h = ada_ln(h, terms.final_modulation)
        state.frames += t
        if torch.is_grad_enabled() or len(robots) == 1:
            return [self.heads[k](h[j * n:(j + 1) * n]) for j, k in enumerate(robots)]
        if terms.stacked_heads is None:
            terms.stacked_heads = self._stack_heads(robots)
        w1, b1, w2, b2 = terms.stacked_heads
        y = torch.baddbmm(b2, F.gelu(torch.baddbmm(b1, h.reshape(len(robots), n * t, -1), w1)), w2)
        return [y[j, :, :ROOT_DIM + self.robot_dofs[self.robot_names[k]]].reshape(n, t, -1)
                for j, k in enumerate(robots)]

    def _stack_heads(self, robots: list[int]) -> tuple[torch.Tensor, ...]:
        widest = max(self.heads[k][2].out_features for k in robots)

        def padded(t: torch.Tensor) -> torch.Tensor:  # (out, ...) -> (widest, ...)
            return F.pad(t, (0, 0) * (t.dim() - 1) + (0, widest - t.shape[0]))

        w1 = torch.stack([self.heads[k][0].weight.T for k in robots])
        b1 = torch.stack([self.heads[k][0].bias[None] for k in robots])
        w2 = torch.stack([padded(self.heads[k][2].weight).T for k in robots])
        b2 = torch.stack([padded(self.heads[k][2].bias)[None] for k in robots])
        return w1, b1, w2, b2

    def forward(self, x: torch.Tensor, betas: torch.Tensor, robots: list[str | int]) -> list[torch.Tensor]:
        """Whole windows: x (N, T, input_dim), betas (N, nb) -> per robot (N, T, 9 + N_k)."""
        return self.step(x, self.new_state(betas, robots))


def _trim(cached: tuple[torch.Tensor, torch.Tensor] | None, new: tuple[torch.Tensor, torch.Tensor],
          keep: int) -> tuple[torch.Tensor, torch.Tensor] | None:
    """The last ``keep`` frames of (cached ++ new) keys/values."""
    if keep == 0:
        return None
    k, v = (torch.cat([cached[0], new[0]], 2), torch.cat([cached[1], new[1]], 2)) if cached else new
    return k[:, :, -keep:], v[:, :, -keep:]


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
