"""The Safe-Night VLA network: shared vision encoder over three views, frozen language token,
LayerNorm projector, and a DiT action head trained by flow matching (policy/flow.py).

Token layout of the vision-language context (identical for every variant; a disabled view is a
zero image, never a missing token group):

    [rgb patches | thermal patches | depth patches | prompt]   -> ctx.tokens: (B, 3 T + 1, D)

The DiT runs over [state token, horizon action tokens] and cross-attends to the context in every
block. Its norms (adaLN-Zero) are conditioned on the flow time and on the prompt:

    c = MLP_t(emb(t)) + W_p p,        p = LayerNorm-Linear(text embedding)   (the prompt token)

so the instruction ("hot" or "cold") modulates every block directly instead of only being one
key among 3 T + 1 in cross-attention: the choice of bottle is an interaction (an XOR) of the
prompt with where the thermal view is bright, which a multiplicative gate expresses at once.
(A FiLM of the vision tokens by the prompt was tried and did not help:
docs/experiments/2026-12-13-cpu-preset.md.) With `prompt_keypoints` (the cpu preset) the prompt
instead scales the channels the keypoint encoder's spatial softmax reads (policy/backbones.py):
a prompt-only shift cancels in the softmax, and the keypoints' coordinates say where the
*prompted* object is.
`velocity(..., need_weights=True)` returns those cross-attention weights for the attention
analysis.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812

from policy import flow
from policy.backbones import KeypointBackbone, build_vision_backbone
from policy.config import VIEW_KEYS, ModelConfig, PolicyError, view_mask


class Context(NamedTuple):
    """What the DiT conditions on: `tokens: (B, L, D)` vision-language, `state: (B, 1, D)`,
    `prompt: (B, D)` the projected prompt token (also the last of `tokens`) for the norms."""

    tokens: torch.Tensor
    state: torch.Tensor
    prompt: torch.Tensor | None = None


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding `(B,) -> (B, dim)` of the flow time scaled by flow.TIME_SCALE."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / half)
    args = (t.float() * flow.TIME_SCALE)[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    return F.pad(emb, (0, dim % 2))


class Attention(nn.Module):
    """Multi-head attention of `x: (B, N, D)` over `ctx: (B, M, D)` (self-attention if None)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.q, self.kv, self.out = (
            nn.Linear(dim, dim),
            nn.Linear(dim, 2 * dim),
            nn.Linear(dim, dim),
        )

    def forward(
        self, x: torch.Tensor, ctx: torch.Tensor | None = None, need_weights: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        ctx = x if ctx is None else ctx
        (B, N, D), M, h = x.shape, ctx.shape[1], self.heads
        q = self.q(x).view(B, N, h, D // h).transpose(1, 2)
        k, v = self.kv(ctx).view(B, M, 2, h, D // h).permute(2, 0, 3, 1, 4)
        weights = None
        if need_weights:  # explicit softmax so the weights can be returned: (B, heads, N, M)
            weights = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(D // h), dim=-1)
            y = weights @ v
        else:
            y = F.scaled_dot_product_attention(q, k, v)
        return self.out(y.transpose(1, 2).reshape(B, N, D)), weights


def _modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1.0 + scale[:, None]) + shift[:, None]


class DiTBlock(nn.Module):
    """adaLN-Zero block: self-attention, cross-attention to the context, MLP."""

    def __init__(self, dim: int, heads: int, mlp_ratio: int) -> None:
        super().__init__()
        self.norms = nn.ModuleList(nn.LayerNorm(dim, elementwise_affine=False) for _ in range(3))
        self.self_attn, self.cross_attn = Attention(dim, heads), Attention(dim, heads)
        self.mlp = nn.Sequential(
            nn.Linear(dim, dim * mlp_ratio), nn.GELU(), nn.Linear(dim * mlp_ratio, dim)
        )
        ada = nn.Linear(dim, 9 * dim)
        nn.init.zeros_(ada.weight)  # adaLN-Zero: every block starts as the identity
        nn.init.zeros_(ada.bias)
        self.ada = nn.Sequential(nn.SiLU(), ada)

    def forward(
        self, x: torch.Tensor, ctx: torch.Tensor, cond: torch.Tensor, need_weights: bool
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        mods = self.ada(cond).chunk(9, dim=-1)
        y, _ = self.self_attn(_modulate(self.norms[0](x), mods[0], mods[1]))
        x = x + mods[2][:, None] * y
        y, weights = self.cross_attn(
            _modulate(self.norms[1](x), mods[3], mods[4]), ctx, need_weights
        )
        x = x + mods[5][:, None] * y
        x = x + mods[8][:, None] * self.mlp(_modulate(self.norms[2](x), mods[6], mods[7]))
        return x, weights


class VLAModel(nn.Module):
    """Vision-language encoder + DiT flow-matching action head for one modality variant."""

    view_mask: torch.Tensor
    text_mean: torch.Tensor  # with prompt_center only

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg, D = cfg, cfg.dit_dim
        self.backbone = build_vision_backbone(cfg)
        Dv = self.backbone.out_dim
        self.view_embed = nn.Parameter(torch.randn(len(VIEW_KEYS), 1, Dv) * 0.02)
        self.vision_proj = nn.Sequential(nn.LayerNorm(Dv), nn.Linear(Dv, D))
        self.text_proj = nn.Sequential(nn.LayerNorm(cfg.text_dim), nn.Linear(cfg.text_dim, D))
        self.state_enc = nn.Sequential(nn.Linear(cfg.state_dim, D), nn.GELU(), nn.Linear(D, D))
        self.action_in = nn.Linear(cfg.action_dim, D)
        self.pos = nn.Parameter(torch.randn(1, cfg.horizon + 1, D) * 0.02)
        self.time_mlp = nn.Sequential(nn.Linear(D, D), nn.SiLU(), nn.Linear(D, D))
        self.prompt_cond = nn.Linear(D, D)  # W_p: the prompt token into the adaLN condition
        self.keypoint_gain: nn.Sequential | None = None
        if cfg.prompt_keypoints:  # gamma(p): the prompt's gain on the keypoint encoder's channels
            if not isinstance(self.backbone, KeypointBackbone):
                raise PolicyError(
                    f"prompt_keypoints needs backbone 'keypoints', got {cfg.backbone!r}"
                )
            gain = nn.Linear(D, self.backbone.channels)
            nn.init.normal_(gain.weight, std=D**-0.5)
            nn.init.zeros_(gain.bias)
            self.keypoint_gain = nn.Sequential(nn.LayerNorm(D, elementwise_affine=False), gain)
        if cfg.prompt_center:  # the training prompts' mean embedding (policy/train.py sets it)
            self.register_buffer("text_mean", torch.zeros(cfg.text_dim))
        self.blocks = nn.ModuleList(
            DiTBlock(D, cfg.dit_heads, cfg.mlp_ratio) for _ in range(cfg.dit_depth)
        )
        self.final_norm = nn.LayerNorm(D, elementwise_affine=False)
        final_ada = nn.Linear(D, 2 * D)
        self.final_ada = nn.Sequential(nn.SiLU(), final_ada)
        self.action_out = nn.Linear(D, cfg.action_dim)
        for layer in (final_ada, self.action_out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)
        mask = torch.tensor(view_mask(cfg.variant), dtype=torch.float32).view(1, -1, 1, 1, 1)
        self.register_buffer("view_mask", mask, persistent=False)

    @property
    def token_layout(self) -> dict[str, slice]:
        """Where each view's patch tokens and the prompt token sit along ctx.tokens' axis 1."""
        T = self.backbone.num_tokens
        layout = {key: slice(i * T, (i + 1) * T) for i, key in enumerate(VIEW_KEYS)}
        layout["prompt"] = slice(len(VIEW_KEYS) * T, len(VIEW_KEYS) * T + 1)
        return layout

    def trainable_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def encode(self, images: torch.Tensor, text: torch.Tensor, state: torch.Tensor) -> Context:
        """images: (B, 3 views, 3, S, S) uint8 in VIEW_KEYS order; text: (B, text_dim);
        state: (B, state_dim) normalised. Disabled views are zeroed here, in training and
        inference alike."""
        B, S = images.shape[0], self.cfg.image_size
        if images.dim() != 5 or tuple(images.shape[1:]) != (len(VIEW_KEYS), 3, S, S):
            raise PolicyError(
                f"images must be (B, {len(VIEW_KEYS)}, 3, {S}, {S}), got {tuple(images.shape)}"
            )
        pixels = images.float().div(255.0) * self.view_mask
        tokens = self.vision_tokens(pixels.flatten(0, 1), text)  # (B * 3, T, Dv)
        tokens = tokens.view(B, len(VIEW_KEYS), tokens.shape[1], -1) + self.view_embed
        return self.context(self.vision_proj(tokens.flatten(1, 2)), text, state)

    def prompt_token(self, text: torch.Tensor) -> torch.Tensor:
        """The projected prompt token `(B, D)` of text embeddings `(B, text_dim)`."""
        text = text.float()
        if self.cfg.prompt_center:
            text = text - self.text_mean
        return self.text_proj(text)

    def vision_tokens(self, pixels: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """The backbone's tokens `(B * 3, T, Dv)` of `pixels: (B * 3, 3, S, S)` in [0, 1] (the
        views of each sample in a row); with `prompt_keypoints`, where the keypoints look
        depends on the sample's prompt `text: (B, text_dim)`."""
        if self.keypoint_gain is None:
            return self.backbone(pixels)
        gain = self.keypoint_gain(self.prompt_token(text))
        return self.backbone(pixels, gain.repeat_interleave(pixels.shape[0] // len(text), dim=0))

    def context(self, vision: torch.Tensor, text: torch.Tensor, state: torch.Tensor) -> Context:
        """The context from projected vision tokens `(B, 3 T, D)`, text `(B, text_dim)` and the
        normalised state `(B, state_dim)`."""
        prompt = self.prompt_token(text)  # (B, D)
        return Context(
            torch.cat([vision, prompt[:, None]], dim=1),
            self.state_enc(state.float())[:, None],
            prompt,
        )

    def velocity(
        self, ctx: Context, x_t: torch.Tensor, t: torch.Tensor, need_weights: bool = False
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """v_theta: x_t (B, horizon, 7), t (B,) -> (B, horizon, 7) and, if asked, the
        cross-attention weights of each block, (B, heads, 1 + horizon, L) each (query 0 is the
        state token)."""
        cond = self.time_mlp(timestep_embedding(t, self.cfg.dit_dim))
        if ctx.prompt is not None:
            cond = cond + self.prompt_cond(ctx.prompt)
        x = torch.cat([ctx.state, self.action_in(x_t)], dim=1) + self.pos
        weights: list[torch.Tensor] = []
        for block in self.blocks:
            x, w = block(x, ctx.tokens, cond, need_weights)
            if w is not None:
                weights.append(w)
        shift, scale = self.final_ada(cond).chunk(2, dim=-1)
        return self.action_out(_modulate(self.final_norm(x[:, 1:]), shift, scale)), weights

    def loss(
        self,
        images: torch.Tensor,
        text: torch.Tensor,
        state: torch.Tensor,
        actions: torch.Tensor,
        mask: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Flow-matching loss of normalised `actions: (B, horizon, 7)`; `mask: (B, horizon)`."""
        ctx = self.encode(images, text, state)
        return flow.flow_matching_loss(
            lambda x, t: self.velocity(ctx, x, t)[0], actions, mask=mask, generator=generator
        )

    forward = loss  # so DDP wraps the training computation

    @torch.no_grad()
    def sample(
        self, ctx: Context, *, generator: torch.Generator | None = None, steps: int | None = None
    ) -> torch.Tensor:
        """Normalised action chunks `(B, horizon, 7)` by Euler integration from noise."""
        B = ctx.tokens.shape[0]
        noise = torch.randn(
            (B, self.cfg.horizon, self.cfg.action_dim),
            generator=generator,
            device=ctx.tokens.device,
        )
        return flow.euler_sample(
            lambda x, t: self.velocity(ctx, x, t)[0], noise, steps or self.cfg.flow_steps
        )
