"""The VLA network: token layout, zero-masked variants, cross-attention, overfitting."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from policy.backbones import PromptCache, spatial_softmax
from policy.config import PRESETS, VARIANTS, ModelConfig, PolicyError, RunConfig, preset
from policy.data import Normalizer, SyntheticEpisodes, collate
from policy.model import VLAModel

torch.set_num_threads(1)
TINY = PRESETS["tiny"].model


def _model(**changes) -> VLAModel:
    torch.manual_seed(0)
    return VLAModel(dataclasses.replace(TINY, **changes)).eval()


def _inputs(B: int = 2, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    S = TINY.image_size
    images = torch.randint(0, 256, (B, 3, 3, S, S), generator=g, dtype=torch.uint8)
    return images, torch.randn(B, TINY.text_dim, generator=g), torch.randn(B, 8, generator=g)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_variant_keeps_the_token_layout_and_shapes(variant):
    model = _model(variant=variant)
    ctx = model.encode(*_inputs())
    T = model.backbone.num_tokens
    assert ctx.tokens.shape == (2, 3 * T + 1, TINY.dit_dim) and ctx.state.shape == (2, 1, 32)
    assert model.token_layout["prompt"] == slice(3 * T, 3 * T + 1)
    v, weights = model.velocity(ctx, torch.randn(2, TINY.horizon, 7), torch.rand(2))
    assert v.shape == (2, TINY.horizon, 7) and weights == []
    assert model.sample(ctx).shape == (2, TINY.horizon, 7)


@pytest.mark.parametrize("cross_view", [False, True])
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_disabled_views_are_zero_images(variant, cross_view):
    kp = {"backbone": "keypoints", "keypoint_cross_view": True} if cross_view else {}
    model = _model(variant=variant, **kp)
    images, text, state = _inputs()
    zeroed = images.clone()
    for i, on in enumerate(model.view_mask.flatten().tolist()):
        if not on:
            zeroed[:, i] = 0
    assert torch.equal(
        model.encode(images, text, state).tokens, model.encode(zeroed, text, state).tokens
    )
    for i, on in enumerate(model.view_mask.flatten().tolist()):
        changed = images.clone()
        changed[:, i] = 255 - changed[:, i]
        same = torch.equal(
            model.encode(changed, text, state).tokens, model.encode(images, text, state).tokens
        )
        assert same != bool(on)


def test_cross_attention_weights_are_exposed_per_block():
    model = _model()
    ctx = model.encode(*_inputs())
    x, t = torch.randn(2, TINY.horizon, 7), torch.rand(2)
    v, weights = model.velocity(ctx, x, t, need_weights=True)
    assert len(weights) == TINY.dit_depth
    L = ctx.tokens.shape[1]
    for w in weights:
        assert w.shape == (2, TINY.dit_heads, TINY.horizon + 1, L)
        assert torch.allclose(w.sum(-1), torch.ones(()), atol=1e-5)
    v_fast, _ = model.velocity(ctx, x, t)
    assert torch.allclose(v, v_fast, atol=1e-5)  # the explicit path computes the same thing


def test_cnn_backbone_builds_the_same_layout():
    model = _model(backbone="cnn")
    ctx = model.encode(*_inputs())
    assert ctx.tokens.shape == (2, 3 * (TINY.image_size // 8) ** 2 + 1, TINY.dit_dim)


def test_wrong_image_size_is_rejected_with_the_expected_shape():
    model = _model()
    images, text, state = _inputs()
    with pytest.raises(PolicyError, match=r"\(B, 3, 3, 32, 32\), got \(2, 3, 3, 16, 16\)"):
        model.encode(images[..., :16, :16], text, state)


def test_configs_reject_bad_values_quoting_them():
    with pytest.raises(PolicyError, match=r"'rgbx'.*\['rgb', 'rgbd', 'rgbt', 'rgbtd'\]"):
        ModelConfig(variant="rgbx")
    with pytest.raises(PolicyError, match="'resnet'"):
        ModelConfig(backbone="resnet")
    with pytest.raises(PolicyError, match="not a multiple"):
        ModelConfig(image_size=100, patch_size=16)
    with pytest.raises(PolicyError, match="needs backbone_path"):
        ModelConfig(backbone="hf")
    with pytest.raises(PolicyError, match="'huge'"):
        preset("huge")
    with pytest.raises(PolicyError, match="steps must be > 0, got 0"):
        preset("cpu", steps=0)


def test_paper_preset_is_the_papers_schedule():
    cfg = PRESETS["paper"]
    assert (cfg.train.batch_size, cfg.train.grad_accum, cfg.train.steps) == (16, 8, 5000)
    assert cfg.train.lr == 3e-5 and cfg.train.betas == (0.95, 0.999) and cfg.train.eps == 1e-8
    assert cfg.train.weight_decay == 1e-4 and cfg.train.warmup_frac == 0.05
    assert (cfg.model.image_size, cfg.model.dit_depth, cfg.model.horizon) == (224, 16, 16)
    assert cfg.model.flow_steps == 4


def test_tiny_model_overfits_a_handful_of_episodes():
    src = SyntheticEpisodes(2, 8, horizon=TINY.horizon, seed=0)
    low = src.low_dim()
    batch = collate(
        [src[i] for i in range(len(src))],
        image_size=TINY.image_size,
        prompts=PromptCache("hash", TINY.text_dim),
        state_norm=Normalizer.fit(low.states),
        action_norm=Normalizer.fit(low.actions),
    )
    torch.manual_seed(0)
    model = VLAModel(TINY)

    def eval_loss() -> float:
        with torch.no_grad():  # same noise and times every time: a fair before/after
            return float(model.loss(*batch, generator=torch.Generator().manual_seed(123)))

    before = eval_loss()
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    g = torch.Generator().manual_seed(0)
    for _ in range(400):
        loss = model.loss(*batch, generator=g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = eval_loss()
    assert after < before / 10, (before, after)


def test_the_prompt_conditions_the_dit_norms_not_only_cross_attention():
    model = _model()
    with torch.no_grad():  # leave adaLN-Zero's identity start, as training does
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    images, text, state = _inputs()
    ctx = model.encode(images, text, state)
    assert ctx.prompt is not None and torch.equal(ctx.prompt, ctx.tokens[:, -1])
    x, t = torch.randn(2, TINY.horizon, 7), torch.rand(2)
    other = model.encode(images, torch.randn_like(text), state).prompt
    v, _ = model.velocity(ctx, x, t)
    v_other, _ = model.velocity(ctx._replace(prompt=other), x, t)  # same cross-attention keys
    v_none, _ = model.velocity(ctx._replace(prompt=None), x, t)
    assert not torch.allclose(v, v_other, atol=1e-4) and not torch.allclose(v, v_none, atol=1e-4)


def test_keypoint_backbone_gives_vision_keypoints_tokens_per_view():
    model = _model(backbone="keypoints", vision_keypoints=5)
    ctx = model.encode(*_inputs())
    assert model.backbone.num_tokens == 5
    assert ctx.tokens.shape == (2, 3 * 5 + 1, TINY.dit_dim)
    assert model.token_layout["thermal"] == slice(5, 10)


def test_spatial_softmax_returns_the_expected_cell_coordinates():
    lin = torch.linspace(-1.0, 1.0, 4)
    vs, us = torch.meshgrid(lin, lin, indexing="ij")
    pos = torch.stack([us, vs], -1).view(16, 2)
    logits = torch.zeros(1, 2, 16)
    logits[0, 0, 4 * 1 + 3] = 50.0  # row 1, column 3: right, upper half
    maps, uv = spatial_softmax(logits, pos)
    assert torch.allclose(maps.sum(-1), torch.ones(1, 2))
    assert torch.allclose(uv[0, 0], torch.tensor([1.0, -1.0 / 3.0]), atol=1e-4)
    assert torch.allclose(uv[0, 1], torch.zeros(2), atol=1e-6)  # uniform map: the centre


def _brightness_keypoints(**changes):
    """A keypoints backbone whose features are each 4x4 block's mean brightness (all channels)."""
    torch.manual_seed(0)
    backbone = VLAModel(dataclasses.replace(TINY, backbone="keypoints", **changes)).backbone
    brightness = torch.nn.Conv2d(3, backbone.channels, 4, stride=4)
    torch.nn.init.constant_(brightness.weight, 1.0 / 48)
    torch.nn.init.zeros_(brightness.bias)
    backbone.net = brightness
    return backbone


def test_keypoints_follow_a_bright_spot_across_the_image():
    backbone = _brightness_keypoints()
    with torch.no_grad():
        backbone.attend.weight.fill_(1.0)
        backbone.attend.bias.zero_()
        backbone.log_tau.fill_(-4.0)
    S = TINY.image_size
    images = torch.zeros(2, 3, S, S)
    images[0, :, 4:8, 20:24] = 1.0  # upper right
    images[1, :, 24:28, 4:8] = 1.0  # lower left
    uv, pooled, maps = backbone.keypoints(images)
    assert maps.shape == (2, backbone.num_tokens, S // 4, S // 4)
    cell = torch.linspace(-1.0, 1.0, S // 4)  # (u, v): x to the right, y down, in [-1, 1]
    assert torch.allclose(uv[0], torch.stack([cell[5], cell[1]]).expand_as(uv[0]), atol=1e-3)
    assert torch.allclose(uv[1], torch.stack([cell[1], cell[6]]).expand_as(uv[1]), atol=1e-3)
    assert pooled.shape == (2, backbone.num_tokens, backbone.channels)


def test_a_run_config_saved_before_the_keypoints_still_loads():
    data = PRESETS["cpu"].to_dict()
    new = ("vision_keypoints", "keypoint_temperature", "prompt_keypoints")
    for key in (*new, "prompt_center", "keypoint_cross_view"):
        del data["model"][key]
    data["model"]["backbone"] = "vit"
    cfg = RunConfig.from_dict(data)
    assert cfg.model.backbone == "vit"
    assert cfg.model.prompt_keypoints is False and cfg.model.prompt_center is False
    assert cfg.model.keypoint_cross_view is False


def test_a_run_trained_with_the_removed_film_switch_is_refused_and_one_without_it_loads():
    data = PRESETS["tiny"].to_dict()
    data["model"]["prompt_film"] = False  # as every run config saved before its removal has it
    assert RunConfig.from_dict(data) == PRESETS["tiny"]
    data["model"]["prompt_film"] = True
    with pytest.raises(PolicyError, match="prompt_film"):
        RunConfig.from_dict(data)


def test_prompt_keypoints_lets_the_prompt_steer_where_each_keypoint_looks():
    model = _model(backbone="keypoints", prompt_keypoints=True)
    images, text, state = _inputs()
    assert model.keypoint_gain is not None
    with torch.no_grad():
        gains = [model.keypoint_gain(model.prompt_token(t)) for t in (text, -text)]
        pixels = images[:1, 1].float() / 255.0
        maps = [model.backbone.keypoints(pixels, g[:1])[2] for g in gains]
        assert not torch.allclose(maps[0], maps[1])  # same image, other prompt: other maps
        plain = _model(backbone="keypoints")
        assert torch.equal(  # without it the prompt does not reach the vision tokens
            plain.encode(images, text, state).tokens[:, :-1],
            plain.encode(images, -text, state).tokens[:, :-1],
        )


def test_cross_view_keypoints_start_with_each_view_reading_only_itself():
    with pytest.raises(PolicyError, match="keypoint_cross_view needs backbone 'keypoints'"):
        ModelConfig(keypoint_cross_view=True)
    backbone = _model(backbone="keypoints", keypoint_cross_view=True).backbone
    images = _inputs()[0][:1].float().div(255.0).flatten(0, 1)  # (3 views, 3, S, S)
    other = images.clone()
    other[1] = 1.0 - other[1]  # another thermal view
    with torch.no_grad():
        a, b = backbone.keypoints(images)[2], backbone.keypoints(other)[2]
    assert torch.equal(a[0], b[0]) and torch.equal(a[2], b[2])  # RGB and depth maps unchanged
    assert not torch.allclose(a[1], b[1])
    with pytest.raises(PolicyError, match="need the 3 views of each sample"):
        backbone.keypoints(images[:2])


def test_cross_view_keypoints_find_an_object_seen_in_rgb_but_not_warm_in_thermal():
    """Two identical bottles in RGB, one warm in thermal: a thermal keypoint that reads RGB minus
    thermal at each cell lands on the other, cold one, which the thermal view alone cannot show."""
    S, K = TINY.image_size, TINY.vision_keypoints
    images = torch.zeros(3, 3, S, S)  # rgb, thermal, depth of one sample
    images[0, :, 4:8, 20:24] = 1.0  # bottle 1, upper right
    images[0, :, 24:28, 4:8] = 1.0  # bottle 2, lower left
    images[1, :, 4:8, 20:24] = 1.0  # only bottle 1 is warm
    cell = torch.linspace(-1.0, 1.0, S // 4)
    for cross_view, expected in ((True, (cell[1], cell[6])), (False, (cell[5], cell[1]))):
        backbone = _brightness_keypoints(keypoint_cross_view=cross_view)
        c = backbone.channels
        with torch.no_grad():
            backbone.attend.bias.zero_()
            backbone.log_tau.fill_(-4.0)
            w = backbone.attend.weight
            w.zero_()
            if cross_view:  # thermal keypoints (rows K..2K): + RGB - 2 thermal
                w[K : 2 * K, :c] = 1.0
                w[K : 2 * K, c : 2 * c] = -2.0
            else:  # one shared read-out of the view's own features: where it is brightest
                w.fill_(1.0)
            thermal = backbone.keypoints(images)[0][1]  # without the flag: its own view alone
        assert torch.allclose(thermal, torch.stack(expected).expand_as(thermal), atol=1e-3)


def test_each_sample_keypoints_follow_its_own_prompt_in_a_batch():
    model = _model(backbone="keypoints", prompt_keypoints=True, variant="rgbtd")
    images, text, state = _inputs(B=3)
    with torch.no_grad():
        together = model.encode(images, text, state).tokens
        alone = [
            model.encode(images[i : i + 1], text[i : i + 1], state[i : i + 1]) for i in range(3)
        ]
    assert torch.allclose(together, torch.cat([c.tokens for c in alone]), atol=1e-5)


def test_prompt_keypoints_needs_the_keypoints_backbone():
    with pytest.raises(PolicyError, match="prompt_keypoints needs backbone 'keypoints', got 'vit'"):
        ModelConfig(prompt_keypoints=True)
    with pytest.raises(PolicyError, match="keypoint_temperature must be > 0, got 0.0"):
        ModelConfig(keypoint_temperature=0.0)
    backbone = _model(backbone="keypoints", keypoint_temperature=0.1).backbone
    assert float(backbone.log_tau.detach().exp()) == pytest.approx(0.1)


def test_keypoint_fourier_features_make_a_small_shift_of_a_keypoint_move_its_token():
    with pytest.raises(PolicyError, match="keypoint_fourier must be 0..12 octaves, got -1"):
        ModelConfig(keypoint_fourier=-1)
    S = TINY.image_size
    spot = torch.zeros(1, 3, S, S)
    spot[..., S // 2 - 2 : S // 2 + 2, S // 2 - 2 : S // 2 + 2] = 1.0  # a small hot spot...
    shifted = torch.roll(spot, shifts=2, dims=-1)  # ...two pixels to the right
    moved = {}
    for octaves in (0, 6):
        backbone = _model(backbone="keypoints", keypoint_fourier=octaves).backbone
        assert backbone.out.in_features == 2 + 4 * octaves + backbone.channels
        with torch.no_grad():
            z = backbone(torch.cat([spot, shifted]))
            uv = backbone.keypoints(torch.cat([spot, shifted]))[0]
        assert float((uv[1, :, 0] - uv[0, :, 0]).abs().max()) > 0  # the keypoints follow it
        moved[octaves] = float((z[1] - z[0]).norm(dim=-1).mean())
    # the same two-pixel shift moves the tokens several times further with the octaves
    assert moved[6] > 3 * moved[0], moved
