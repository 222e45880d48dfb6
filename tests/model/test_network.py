"""The AdaMorph network: shapes, batched robots, AdaLN at initialisation, streaming == batch."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from adamorph.model.network import AdaMorph, ModelConfig, ada_ln, load_config

ROBOTS = {"unitree_g1": 29, "berkeley_humanoid": 12, "unitree_g1_with_hands": 43, "robotis_op3": 20}
TINY = ModelConfig(d_model=32, heads=4, encoder_layers=2, decoder_layers=2, dropout=0.0, context=12)


@pytest.fixture(scope="module")
def model() -> AdaMorph:
    torch.manual_seed(0)
    net = AdaMorph(TINY, ROBOTS).eval()
    with torch.no_grad():  # non-zero modulation, so the AdaLN path is exercised
        for layer in net.decoder:
            layer.modulation.net[-1].weight.normal_(0, 0.05)
    return net


def inputs(batch: int = 2, frames: int = 30) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(1)
    return torch.randn(batch, frames, TINY.input_dim, generator=gen), torch.randn(batch, 16, generator=gen)


def test_output_shapes_for_every_robot(model) -> None:
    x, betas = inputs()
    outputs = model(x, betas, list(ROBOTS))
    assert [tuple(o.shape) for o in outputs] == [(2, 30, 9 + n) for n in ROBOTS.values()]


def test_shipped_configs_build() -> None:
    small, paper = load_config("small"), load_config("paper")
    assert (paper.d_model, paper.heads, paper.robot_prompt_len, paper.dropout) == (768, 12, 16, 0.1)
    assert paper.encoder_layers + paper.decoder_layers == 12
    assert small.d_model < paper.d_model


def test_several_robots_in_one_pass_equal_one_by_one(model) -> None:
    x, betas = inputs()
    together = model(x, betas, list(ROBOTS))
    for k, robot in enumerate(ROBOTS):
        alone = model(x, betas, [robot])[0]
        assert torch.allclose(together[k], alone, atol=1e-5)


def test_adaln_is_layernorm_at_initialisation() -> None:
    net = AdaMorph(TINY, ROBOTS)
    h = torch.randn(3, 7, TINY.d_model)
    c = torch.randn(3, TINY.d_model)
    for layer in net.decoder:
        for gamma_beta in layer.modulation(c):
            assert torch.equal(gamma_beta[0], torch.zeros_like(gamma_beta[0]))
            assert torch.allclose(ada_ln(h, gamma_beta), torch.nn.functional.layer_norm(h, h.shape[-1:]))
    # ...and the robots differ only through the cross-attention then: prompts are random.
    x, betas = inputs()
    a, b = net.eval()(x, betas, ["unitree_g1", "unitree_g1_with_hands"])
    assert not torch.allclose(a[..., :9], b[..., :9])


def test_streaming_equals_whole_clip(model) -> None:
    """Causal band attention with a key/value cache: frame-by-frame and chunked decoding give
    the whole-clip result (clip longer than the context, so the cache is trimmed)."""
    x, betas = inputs(frames=40)
    whole = model(x, betas, ["unitree_g1", "robotis_op3"])
    for chunk in (1, 7):
        state = model.new_state(betas, ["unitree_g1", "robotis_op3"])
        parts = [model.step(x[:, s:s + chunk], state) for s in range(0, 40, chunk)]
        for k in range(2):
            streamed = torch.cat([p[k] for p in parts], dim=1)
            assert torch.allclose(streamed, whole[k], atol=1e-5)
    assert state.encoder_kv[0][0].shape[2] == TINY.context - 1


def test_causal_output_ignores_the_future(model) -> None:
    x, betas = inputs()
    changed = x.clone()
    changed[:, 20:] += 5.0
    a, b = model(x, betas, ["unitree_g1"])[0], model(changed, betas, ["unitree_g1"])[0]
    assert torch.allclose(a[:, :20], b[:, :20], atol=1e-6) and not torch.allclose(a[:, 20:], b[:, 20:])


def test_full_window_model_sees_the_future() -> None:
    net = AdaMorph(replace(TINY, causal=False), ROBOTS).eval()
    x, betas = inputs()
    changed = x.clone()
    changed[:, 20:] += 5.0
    a, b = net(x, betas, ["unitree_g1"])[0], net(changed, betas, ["unitree_g1"])[0]
    assert not torch.allclose(a[:, 10:20], b[:, 10:20])


def test_paper_config_trains_one_step() -> None:
    """Shape and memory only: one optimizer step of the paper's 768-wide backbone."""
    cfg = replace(load_config("paper"), dropout=0.1)
    net = AdaMorph(cfg, ROBOTS)
    assert sum(p.numel() for p in net.parameters()) > 50e6
    optimizer = torch.optim.AdamW(net.parameters(), lr=5e-5)
    x, betas = inputs(batch=2, frames=16)
    out = net(x, betas, ["unitree_g1"])[0]
    loss = (out ** 2).mean()
    loss.backward()
    optimizer.step()
    assert out.shape == (2, 16, 38) and torch.isfinite(loss)
