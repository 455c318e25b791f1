"""Attention ablation (paper, "Exploratory Mechanism Analysis"): where does a thermal-equipped
policy look for "Pick the hot water bottle", with the thermal view and with it masked to zeros?

Per episode (hot_cold, seed k, the evaluation layout, the initial observation), for both inputs:
    cam_i  = ReLU(sum_d  mean_j(dy/dz_jd) z_id)    Grad-CAM of the shared vision encoder on the
                                                 thermal view's patch tokens z (T, D), y = |a_0[:3]|
                                                 the first predicted translation (normalised units)
    att_i  = mean over Euler steps, DiT blocks, heads and queries of the cross-attention to
             thermal token i
    p_i    = cam_i att_i / sum_j cam_j att_j     (att alone where Grad-CAM is all zero)
and on the thermal view's patch grid (T = g x g; for the `keypoints` backbone, whose T tokens are
spatial-softmax keypoints, on its S/4 grid as p = sum_k cam_k att_k A_k / sum(...), A_k the
k-th keypoint's attention map):
    E      = -sum_i p_i log p_i / log T          normalised entropy (lower: more concentrated)
    r      = Pearson(p, mean LWIR temperature per patch)
    mass   = sum of p over patches that overlap the hot bottle, next to the same patches' share
             of the grid (what uniform attention would put there).
Also the cross-attention's share per token group (rgb / thermal / depth / prompt). Overlays are
written per episode. The paper's numbers (real robot, 10 episodes): E 0.052 vs 0.228, r +0.081
vs -0.064, mass 53.5 % vs 16.8 % with vs without thermal.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from studio.errors import StudioError

log = logging.getLogger(__name__)
PROMPT = "Pick the hot water bottle"
PAPER = {
    "with_thermal": {"entropy": 0.052, "pearson_r": 0.081, "hot_mass": 0.535},
    "without_thermal": {"entropy": 0.228, "pearson_r": -0.064, "hot_mass": 0.168},
}


@dataclass(frozen=True)
class MapMetrics:
    entropy: float
    pearson_r: float
    hot_mass: float
    hot_area: float  # the hot patches' share of the grid (chance level of hot_mass)
    view_share: dict[str, float]


def normalised_entropy(p: np.ndarray) -> float:
    p = np.asarray(p, dtype=float).ravel()
    p = p / p.sum()
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum() / np.log(p.size))


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    a, b = a - a.mean(), b - b.mean()
    den = float(np.sqrt((a @ a) * (b @ b)))
    return float(a @ b / den) if den > 0 else 0.0


def map_metrics(
    p_grid: np.ndarray, thermal_c: np.ndarray, hot_mask: np.ndarray, view_share: dict[str, float]
) -> MapMetrics:
    """E, r and mass of a (g, g) map against the view's temperatures and hot-object mask."""
    g = p_grid.shape[0]
    temp = cv2.resize(thermal_c.astype(np.float32), (g, g), interpolation=cv2.INTER_AREA)
    cover = cv2.resize(hot_mask.astype(np.float32), (g, g), interpolation=cv2.INTER_AREA) > 0
    p = p_grid / p_grid.sum()
    return MapMetrics(
        entropy=normalised_entropy(p),
        pearson_r=pearson(p, temp),
        hot_mass=float(p[cover].sum()),
        hot_area=float(cover.mean()),
        view_share=view_share,
    )


def attention_map(
    policy: Any, observation: dict[str, Any], seed: int
) -> tuple[np.ndarray, dict[str, float]]:
    """The combined map p over the thermal view's patch grid (g, g), and the cross-attention
    share of each token group."""
    import torch

    model, cfg = policy.model, policy.config.model
    images, text, state = policy._inputs(observation)  # the policy's own resize / normalising
    T = model.backbone.num_tokens
    keypoints = getattr(model.backbone, "keypoints", None)  # tokens are keypoints, not patches
    g = int(round(T**0.5))
    if keypoints is None and g * g != T:
        raise StudioError(f"the vision encoder's {T} tokens are not a square patch grid")
    layout = model.token_layout
    thermal = list(layout).index("thermal")
    gen = torch.Generator(device=images.device).manual_seed(seed)
    noise = torch.randn((1, cfg.horizon, cfg.action_dim), generator=gen, device=images.device)
    with torch.enable_grad():
        pixels = images.float().div(255.0) * model.view_mask
        kp_maps = None
        if keypoints is not None:
            gain = None
            if model.keypoint_gain is not None:  # where it looks depends on the prompt
                gain = model.keypoint_gain(model.prompt_token(text)).repeat(images.shape[1], 1)
            # all views in (cross-view keypoints read them all), the thermal view's maps out
            kp_maps = keypoints(pixels.flatten(0, 1), gain)[2][thermal].detach()
        z = model.vision_tokens(pixels.flatten(0, 1), text).detach().requires_grad_(True)
        tokens = z.view(1, images.shape[1], T, -1) + model.view_embed
        vision = model.vision_proj(tokens.flatten(1, 2))
        ctx = model.context(vision, text, state)
        weights: list[torch.Tensor] = []

        def velocity(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            v, w = model.velocity(ctx, x, t, need_weights=True)
            weights.append(torch.stack([wi[0] for wi in w]))  # (blocks, heads, Q, L)
            return v

        # flow.euler_sample's integration, with gradients kept for Grad-CAM
        x, dt = noise, 1.0 / cfg.flow_steps
        for k in range(cfg.flow_steps):
            x = x + dt * velocity(x, torch.full((1,), k * dt, device=x.device)).float()
        chunk = x
        chunk[0, 0, :3].norm().backward()
    grad, act = z.grad[thermal], z[thermal].detach()  # (T, Dv)
    cam = torch.relu(act @ grad.mean(0)).numpy()
    att = torch.stack(weights).mean(dim=(0, 1, 2, 3)).detach().numpy()  # (L,)
    share = {k: float(att[s].sum()) for k, s in layout.items()}
    att_t = att[layout["thermal"]]
    p = cam * att_t
    if not p.sum() > 0:
        p = att_t
    if kp_maps is not None:  # (K, h, w): each keypoint's weight spread over where it looks
        p, g = np.tensordot(p, kp_maps.numpy(), axes=1).ravel(), kp_maps.shape[-1]
    return (p / p.sum()).reshape(g, g), share


def _overlay(view: np.ndarray, p_grid: np.ndarray, mask: np.ndarray) -> np.ndarray:
    h, w = view.shape[:2]
    heat = cv2.resize(
        (p_grid / p_grid.max() * 255).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST
    )
    out = cv2.addWeighted(view[..., ::-1], 0.5, cv2.applyColorMap(heat, cv2.COLORMAP_JET), 0.5, 0)
    contours, _ = cv2.findContours(
        mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    cv2.drawContours(out, contours, -1, (255, 255, 255), 1)
    return out


def _observe(
    seed: int, variant: str, thermal_gain: str
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """The initial observation of hot_cold seed `seed`, its LWIR temperatures and hot mask."""
    from studio.eval.rollout import policy_observation
    from studio.sim.scene import World, WorldConfig
    from studio.sim.sensors import SensorRig

    world = World(
        WorldConfig(
            "hot_cold", seed=seed, variant=variant, prompt=PROMPT, thermal_gain=thermal_gain
        )
    )
    rig = SensorRig(world)
    try:
        frames = rig.render(world.data, 0)
        ids = rig.geom_ids(world.data, "thermal")
    finally:
        rig.close()
    hot = [world.model.geom(n).id for n in ("hot_bottle_body", "hot_bottle_cap")]
    return policy_observation(world, frames), frames.thermal_c, np.isin(ids, hot)


def _mean(ms: list[MapMetrics]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k in ("entropy", "pearson_r", "hot_mass", "hot_area"):
        v = np.array([getattr(m, k) for m in ms])
        out[k] = round(float(v.mean()), 4)
        out[f"{k}_std"] = round(float(v.std()), 4)
    out["view_share"] = {
        k: round(float(np.mean([m.view_share[k] for m in ms])), 4) for k in ms[0].view_share
    }
    return out


def run_attention(
    checkpoint: str | Path,
    out_dir: str | Path,
    *,
    episodes: int = 10,
    seed: int = 0,
    variant: str = "opaque_distractor",
    on_episode: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """The ablation over `episodes` seeds; overlays in `out_dir`; returns the summary."""
    from policy.config import THERMAL, VARIANTS
    from policy.inference import Policy

    if episodes < 1:
        raise StudioError(f"--episodes must be at least 1, got {episodes}")
    policy = Policy.load(checkpoint)
    if THERMAL not in VARIANTS[policy.variant]:
        raise StudioError(
            f"the attention ablation needs a thermal-equipped policy (rgbt or rgbtd); "
            f"{str(checkpoint)!r} is {policy.variant!r}"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    per: dict[str, list[MapMetrics]] = {"with_thermal": [], "without_thermal": []}
    rows = []
    for k in range(episodes):
        obs, thermal_c, hot = _observe(seed + k, variant, policy.thermal_gain)
        masked = {**obs, "thermal": np.zeros_like(obs["thermal"])}
        panels = [obs["thermal"][..., ::-1].copy()]
        for name, o in (("with_thermal", obs), ("without_thermal", masked)):
            p, share = attention_map(policy, o, seed + k)
            m = map_metrics(p, thermal_c, hot, share)
            per[name].append(m)
            rows.append({"episode": seed + k, "input": name, **asdict(m)})
            panels.append(_overlay(obs["thermal"], p, hot))
        cv2.imwrite(str(out / f"overlay_{seed + k:03d}.png"), np.hstack(panels))
        if on_episode is not None:
            on_episode(k + 1, episodes)
    summary = {
        "checkpoint": str(checkpoint),
        "variant": policy.variant,
        "episodes": episodes,
        "layout": variant,
        "prompt": PROMPT,
        "with_thermal": _mean(per["with_thermal"]),
        "without_thermal": _mean(per["without_thermal"]),
        "paper": PAPER,
        "overlays": str(out),
    }
    import json

    (out / "attention.json").write_text(json.dumps({**summary, "episodes_detail": rows}, indent=1))
    return summary
