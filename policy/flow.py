r"""Flow matching for the action head, as in GR00T-N1.5.

With an action chunk $a$ (normalised, `(B, horizon, 7)`), noise $\epsilon \sim \mathcal N(0, I)$
and a time $t \in [0, 1]$ ($t = 0$ pure noise, $t = 1$ data):

    x_t = (1 - t) \epsilon + t a                       (linear probability path)
    v^*(x_t, t) = a - \epsilon                         (its conditional velocity)
    L(\theta) = E_{t, \epsilon, a} \| v_\theta(x_t, t \mid o, \ell) - (a - \epsilon) \|^2

Training time follows GR00T: $u \sim \mathrm{Beta}(1.5, 1)$ and $t = (s - u) / s$ with $s = 0.999$,
which puts more samples at the noisy end ($t$ near 0). $\mathrm{Beta}(1.5, 1)$ has CDF $u^{1.5}$,
so it is drawn exactly by inverse CDF, $u = U^{2/3}$ with $U$ uniform, which takes a generator.

Inference integrates $dx/dt = v_\theta(x, t)$ from $x_0 = \epsilon$ with $K$ Euler steps
($K = 4$ in GR00T): $x_{k+1} = x_k + \tfrac1K v_\theta(x_k, k / K)$, and returns $x_K \approx a$.
The velocity network sees $t$ scaled by 1000 (GR00T's timestep buckets).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from policy.config import PolicyError

VelocityFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""`velocity(x_t: (B, horizon, D), t: (B,)) -> (B, horizon, D)`."""

BETA_ALPHA = 1.5  # Beta(alpha, 1) time distribution
NOISE_S = 0.999
TIME_SCALE = 1000.0  # what the network's timestep embedding sees: t * TIME_SCALE


def sample_time(
    batch: int, *, generator: torch.Generator | None = None, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """`t: (batch,)` from GR00T's schedule, t = (s - u) / s with u ~ Beta(1.5, 1)."""
    uniform = torch.rand(batch, generator=generator, device=device)
    u = uniform.pow(1.0 / BETA_ALPHA)
    return (NOISE_S - u) / NOISE_S


def interpolate(noise: torch.Tensor, actions: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """x_t = (1 - t) eps + t a, broadcasting `t: (B,)` over `(B, ...)`."""
    t = t.view(-1, *([1] * (actions.dim() - 1)))
    return (1.0 - t) * noise + t * actions


def flow_matching_loss(
    velocity: VelocityFn,
    actions: torch.Tensor,
    *,
    mask: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Mean squared velocity error over valid steps.

    actions: (B, horizon, D) normalised targets; mask: (B, horizon) bool, True where the chunk
    holds a real action (chunks are padded past an episode's end).
    """
    noise = torch.randn(actions.shape, generator=generator, device=actions.device)
    t = sample_time(actions.shape[0], generator=generator, device=actions.device)
    x_t = interpolate(noise, actions, t)
    err = (velocity(x_t, t).float() - (actions - noise)).pow(2).mean(dim=-1)  # (B, horizon)
    if mask is None:
        return err.mean()
    weights = mask.to(err.dtype)
    return (err * weights).sum() / weights.sum().clamp_min(1.0)


@torch.no_grad()
def euler_sample(velocity: VelocityFn, noise: torch.Tensor, steps: int) -> torch.Tensor:
    """Integrate from `noise: (B, horizon, D)` at t = 0 to t = 1 in `steps` Euler steps."""
    if steps < 1:
        raise PolicyError(f"steps must be >= 1, got {steps!r}")
    x, dt = noise, 1.0 / steps
    for k in range(steps):
        t = torch.full((x.shape[0],), k * dt, device=x.device)
        x = x + dt * velocity(x, t).float()
    return x
