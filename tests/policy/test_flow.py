"""Flow matching (policy/flow.py): GR00T's time schedule, the path, and sampling a known law."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from policy import flow

torch.set_num_threads(1)


def test_time_schedule_is_groot_beta():
    g = torch.Generator().manual_seed(0)
    t = flow.sample_time(200_000, generator=g)
    # u ~ Beta(1.5, 1): E[u] = 0.6, so E[t] = (0.999 - 0.6) / 0.999; mass sits at the noisy end.
    assert t.mean().item() == pytest.approx((0.999 - 0.6) / 0.999, abs=0.005)
    assert t.max().item() <= 1.0
    u = 0.999 - 0.999 * t  # back to u: CDF u^1.5
    assert (u < 0.5).float().mean().item() == pytest.approx(0.5**1.5, abs=0.005)


def test_path_goes_from_noise_to_actions():
    noise, actions = torch.randn(3, 16, 7), torch.randn(3, 16, 7)
    assert torch.equal(flow.interpolate(noise, actions, torch.zeros(3)), noise)
    assert torch.allclose(flow.interpolate(noise, actions, torch.ones(3)), actions)


def test_euler_with_the_exact_velocity_transports_noise_onto_a_gaussian():
    m, s = 2.0, 0.5  # target N(m, s^2); for independent endpoints v = E[a - eps | x_t]

    def velocity(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        t = t.view(-1, 1, 1)
        var = (1 - t) ** 2 + (t * s) ** 2
        return m + (t * s**2 - (1 - t)) / var * (x - t * m)

    noise = torch.randn(50_000, 1, 1, generator=torch.Generator().manual_seed(1))
    x = flow.euler_sample(velocity, noise, steps=64)
    assert x.mean().item() == pytest.approx(m, abs=0.02)
    assert x.std().item() == pytest.approx(s, abs=0.02)


class _Velocity(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(9, 128), nn.SiLU(), nn.Linear(128, 128), nn.SiLU())
        self.out = nn.Linear(128, 1)

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        freqs = torch.arange(1, 5, dtype=torch.float32) * math.pi
        tf = torch.cat([torch.sin(t[:, None] * freqs), torch.cos(t[:, None] * freqs)], dim=-1)
        return self.out(self.net(torch.cat([x[:, :, 0], tf], dim=-1)))[:, :, None]


def test_learned_flow_reproduces_a_bimodal_1d_distribution():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    model = _Velocity()
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)

    def target(n: int) -> torch.Tensor:  # 0.5 N(-1.5, 0.2^2) + 0.5 N(1.5, 0.2^2)
        sign = torch.randint(0, 2, (n, 1, 1), generator=g) * 2.0 - 1.0
        return 1.5 * sign + 0.2 * torch.randn(n, 1, 1, generator=g)

    for _ in range(1500):
        loss = flow.flow_matching_loss(model, target(256), generator=g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    x = flow.euler_sample(model, torch.randn(4000, 1, 1, generator=g), steps=16).flatten()
    right, left = x[x > 0], x[x <= 0]
    assert len(right) / len(x) == pytest.approx(0.5, abs=0.07)
    assert right.mean().item() == pytest.approx(1.5, abs=0.2)
    assert left.mean().item() == pytest.approx(-1.5, abs=0.2)
    assert right.std().item() < 0.45 and left.std().item() < 0.45
    assert (x.abs() < 0.5).float().mean().item() < 0.1  # little mass between the modes


def test_loss_ignores_masked_steps():
    actions = torch.zeros(2, 4, 7)
    mask = torch.tensor([[True, True, False, False]] * 2)

    # a velocity that is perfect on valid steps and garbage on padded ones
    def velocity(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        v = actions - (x - t.view(-1, 1, 1) * actions) / (1 - t.view(-1, 1, 1))
        v[:, 2:] = 1e3
        return v

    loss = flow.flow_matching_loss(velocity, actions, mask=mask, generator=torch.Generator())
    assert loss.item() < 1e-6


def test_euler_rejects_zero_steps():
    with pytest.raises(ValueError, match="steps"):
        flow.euler_sample(lambda x, t: x, torch.zeros(1, 1, 1), 0)
