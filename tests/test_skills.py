"""Stage 1 skill model: shapes, windows, KL, prior/encoder gradient isolation, checkpoints, repeatability."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from _skill_data import LABELS, as_dataset, synthetic_episodes, synthetic_spec
from skill_critic_ros import config
from skill_critic_ros.core.io import CheckpointError, CheckpointMismatchError, atomic_torch_save
from skill_critic_ros.core.pretrain import SCHEMA, pretrain
from skill_critic_ros.core.skills import (
    SkillLossWeights,
    SkillModel,
    SkillModelConfig,
    load_skill_checkpoint,
    one_hot_k,
    posterior_kl_to_unit,
    prior_kl_loss,
    save_skill_checkpoint,
)
from skill_critic_ros.core.windows import WindowSampler, split_episodes, valid_window_starts

SPEC = synthetic_spec()
SMALL = dict(H=5, nz=3, decoder_hidden=(16, 16), prior_hidden=(16, 16), encoder_hidden=16)


def _model(seed=0, **kw) -> SkillModel:
    torch.manual_seed(seed)
    return SkillModel(SkillModelConfig.from_spec(SPEC, **{**SMALL, **kw}))


def _windows(B=7, H=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.rand(B, H, SPEC.obs_dim, generator=g) * 4
    act = torch.rand(B, H, SPEC.act_dim, generator=g) * 2 - 1
    return obs, act


# --- shapes and conventions ------------------------------------------------------------------------
def test_shapes_and_latent_convention():
    m = _model()
    obs, act = _windows()
    mu, log_std = m.encode(act, obs)
    assert mu.shape == log_std.shape == (7, 3)
    pm, pls = m.prior_dist(obs[:, 0])
    assert pm.shape == pls.shape == (7, 3)
    z = m.squash_z(torch.tensor([[-100.0, 0.0, 100.0]]))
    torch.testing.assert_close(z, torch.tensor([[-2.0, 0.0, 2.0]]))
    assert torch.all(m.squash_z(torch.randn(100, 3) * 10).abs() <= 2.0)
    u = torch.randn(4, 3)
    assert torch.equal(_model(z_bound=None).squash_z(u), u)
    assert _model(z_bound=0.0).cfg.z_bound is None  # 0 disables as well
    out = m.decode(obs[:, 0], torch.zeros(7, 3), torch.arange(7) % 5)
    assert out.shape == (7, SPEC.act_dim)
    # the decoder and prior read the agent-centric features only: the position never matters
    assert m.decoder.feature_idx.tolist() == list(SPEC.agent_centric_idx)
    obs2 = obs.clone()
    obs2[..., :2] += 7.0
    torch.testing.assert_close(m.decode(obs2[:, 0], torch.zeros(7, 3), torch.zeros(7, dtype=torch.long)),
                               m.decode(obs[:, 0], torch.zeros(7, 3), torch.zeros(7, dtype=torch.long)))


def test_one_hot_k_and_range_check():
    oh = one_hot_k(torch.tensor([0, 4, 2]), 5)
    assert oh.dtype == torch.float32
    assert oh.tolist() == [[1, 0, 0, 0, 0], [0, 0, 0, 0, 1], [0, 0, 1, 0, 0]]
    with pytest.raises(ValueError, match=r"\[0, 5\)"):
        one_hot_k(torch.tensor([5]), 5)
    with pytest.raises(ValueError):
        one_hot_k(torch.tensor([-1]), 5)


def test_decode_window_uses_time_index():
    m = _model()
    obs, _ = _windows()
    z = torch.randn(7, 3)
    win = m.decode_window(obs, z)
    for t in range(5):
        torch.testing.assert_close(win[:, t], m.decode(obs[:, t], z, torch.full((7,), t)))
    # the time index changes the output (one_hot(k) is really an input)
    assert not torch.allclose(win[:, 0], m.decode(obs[:, 0], z, torch.full((7,), 3)))


def test_action_prior_is_decoder_mean_with_fixed_sigma():
    m = _model(log_sigma_a=-3.0)
    obs, _ = _windows()
    z, k = torch.randn(7, 3), torch.zeros(7, dtype=torch.long)
    mean, log_sigma = m.action_prior(obs[:, 0], z, k)
    torch.testing.assert_close(mean, m.decode(obs[:, 0], z, k))
    assert torch.all(log_sigma == -3.0)
    assert m.decoder.out_dim == SPEC.act_dim  # no log-std head
    torch.testing.assert_close(m.action_mean(obs[:, 0], z, k), torch.tanh(mean))


# --- windows ---------------------------------------------------------------------------------------
def _indexed_dataset(lengths):
    """Observation column 0 = episode id, column 1 = time within the episode."""
    obs, act = [], []
    for e, L in enumerate(lengths):
        o = np.zeros((L, SPEC.obs_dim), np.float32)
        o[:, 0], o[:, 1] = e, np.arange(L)
        obs.append(o)
        act.append(np.full((L, 2), e, np.float32))
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return SimpleNamespace(observations=np.concatenate(obs), actions=np.concatenate(act),
                           episode_starts=starts, episode_lengths=np.array(lengths))


def test_window_starts_exclude_short_episodes_and_boundaries():
    lengths = [4, 12, 5, 3, 7]
    starts = valid_window_starts(np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths, 5)
    # ep 0 (len 4) and ep 3 (len 3) contribute none; ep 1: 8 windows from 4; ep 2: 1 from 16; ep 4: 3 from 24
    assert starts.tolist() == list(range(4, 12)) + [16] + [24, 25, 26]
    assert valid_window_starts([0], [4], 5).size == 0


def test_sampled_windows_never_cross_episodes():
    ds = _indexed_dataset([4, 12, 5, 3, 7, 30])
    sampler = WindowSampler(ds, 5, seed=1)
    obs, act = sampler.sample(500)
    assert obs.shape == (500, 5, SPEC.obs_dim) and act.shape == (500, 5, 2)
    assert obs.dtype == torch.float32 and act.dtype == torch.float32
    ep, t = obs[..., 0], obs[..., 1]
    assert torch.all(ep == ep[:, :1])  # one episode per window
    assert torch.all(t[:, 1:] - t[:, :-1] == 1)  # consecutive steps
    assert set(ep[:, 0].tolist()) == {1, 2, 4, 5}  # short episodes 0 and 3 excluded
    # an epoch visits every window exactly once
    seen = torch.cat([o[:, 0, 1] + 100 * o[:, 0, 0] for o, _ in sampler.epoch(8)])
    assert len(seen) == len(sampler) == len(set(seen.tolist()))
    # restricted to some episodes
    only = WindowSampler(ds, 5, episodes=[2, 5], seed=0)
    assert set(only.sample(100)[0][:, 0, 0].tolist()) == {2, 5}
    with pytest.raises(ValueError, match="no episode"):
        WindowSampler(ds, 50).sample(1)


def test_sampler_is_seeded():
    ds = _indexed_dataset([30, 40])
    a = WindowSampler(ds, 5, seed=3).sample(20)[0]
    b = WindowSampler(ds, 5, seed=3).sample(20)[0]
    c = WindowSampler(ds, 5, seed=4).sample(20)[0]
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_episode_split_is_disjoint_and_complete():
    tr, va = split_episodes(50, 0.1, seed=0)
    assert len(va) == 5 and len(tr) == 45
    assert set(tr) | set(va) == set(range(50)) and not set(tr) & set(va)
    tr2, va2 = split_episodes(50, 0.1, seed=0)
    assert np.array_equal(va, va2)
    assert len(split_episodes(3, 0.1, 0)[1]) == 1  # at least one validation episode


# --- KL --------------------------------------------------------------------------------------------
def test_kl_matches_closed_form_and_torch_distributions():
    # hand-computed: KL(N(1, 2^2) || N(0, 1)) = -log 2 + (4 + 1) / 2 - 1/2 = 2 - log 2
    kl = posterior_kl_to_unit(torch.tensor([[1.0]]), torch.tensor([[math.log(2.0)]]))
    assert kl.item() == pytest.approx(2.0 - math.log(2.0), rel=1e-6)
    g = torch.Generator().manual_seed(0)
    mu_q, ls_q, mu_p, ls_p = (torch.randn(16, 4, generator=g) for _ in range(4))
    ref = torch.distributions.kl_divergence(torch.distributions.Normal(mu_q, ls_q.exp()),
                                            torch.distributions.Normal(mu_p, ls_p.exp()))
    # our losses average over batch and latent dims (as the reference)
    assert prior_kl_loss(mu_q, ls_q, mu_p, ls_p).item() == pytest.approx(ref.mean().item(), rel=1e-5)
    ref_unit = torch.distributions.kl_divergence(torch.distributions.Normal(mu_q, ls_q.exp()),
                                                 torch.distributions.Normal(0.0, 1.0))
    assert posterior_kl_to_unit(mu_q, ls_q).item() == pytest.approx(ref_unit.mean().item(), rel=1e-5)


# --- the prior never shapes the encoder ------------------------------------------------------------
@pytest.mark.parametrize("prior_loss", ["kl", "nll"])
def test_prior_gradient_does_not_reach_encoder(prior_loss):
    m = _model()
    obs, act = _windows(B=16)
    w = SkillLossWeights(beta=0.01, prior_loss=prior_loss)
    out = m.losses(obs, act, w, torch.Generator().manual_seed(0))
    out["prior"].backward()
    enc = [p.grad for p in m.encoder.parameters()]
    assert all(g is None or torch.count_nonzero(g) == 0 for g in enc)
    assert all(p.grad is None for p in m.decoder.parameters())
    assert sum(float(p.grad.abs().sum()) for p in m.prior.parameters()) > 0
    # and the encoder gradient of the total loss equals that of the VAE terms alone
    m.zero_grad()
    out = m.losses(obs, act, w, torch.Generator().manual_seed(0))
    out["total"].backward()
    g_total = [p.grad.clone() for p in m.encoder.parameters()]
    m.zero_grad()
    out = m.losses(obs, act, w, torch.Generator().manual_seed(0))
    (out["rec"] + w.beta * out["kl"]).backward()
    for a, b in zip(g_total, [p.grad for p in m.encoder.parameters()]):
        torch.testing.assert_close(a, b)


# --- checkpoints -----------------------------------------------------------------------------------
def test_checkpoint_round_trip(tmp_path):
    m = _model(seed=3, encoder_uses_states=True)
    path = save_skill_checkpoint(tmp_path / "s.pt", m, {"dataset_fingerprint": "abc", "env_spec": SPEC.to_dict()})
    m2, meta = load_skill_checkpoint(path, spec=SPEC)
    assert meta["dataset_fingerprint"] == "abc" and meta["obs_labels"] == list(LABELS)
    assert m2.cfg == m.cfg
    obs, act = _windows()
    z = torch.randn(7, 3)
    k = torch.arange(7) % 5
    with torch.no_grad():
        assert torch.equal(m2.decode(obs[:, 0], z, k), m.decode(obs[:, 0], z, k))
        for a, b in zip(m2.prior_dist(obs[:, 0]), m.prior_dist(obs[:, 0])):
            assert torch.equal(a, b)
        for a, b in zip(m2.encode(act, obs), m.encode(act, obs)):
            assert torch.equal(a, b)
    # plain types only: loads with weights_only=True (safe_torch_load) -- and no temp file is left behind
    assert [p.name for p in tmp_path.iterdir()] == ["s.pt"]


def test_checkpoint_refused_for_other_observations(tmp_path):
    path = save_skill_checkpoint(tmp_path / "s.pt", _model(), {})
    renamed = list(LABELS)
    renamed[5] = "lidar_01"
    with pytest.raises(CheckpointMismatchError, match=r"only in checkpoint: \['range_01'\]; only in env: \['lidar_01'\]"):
        load_skill_checkpoint(path, spec=synthetic_spec(labels=tuple(renamed)))
    swapped = list(LABELS)
    swapped[2], swapped[3] = swapped[3], swapped[2]
    with pytest.raises(CheckpointMismatchError, match="order differs"):
        load_skill_checkpoint(path, spec=synthetic_spec(labels=tuple(swapped)))
    longer = synthetic_spec(labels=LABELS + ("range_04",))
    with pytest.raises(CheckpointMismatchError, match="only in env: \\['range_04'\\]"):
        load_skill_checkpoint(path, spec=longer)
    s = SPEC.to_dict()
    s["obs_high"][2] = 9.0
    from sim_bridge.env_api import EnvSpec

    with pytest.raises(CheckpointMismatchError, match="bounds.*vel_x"):
        load_skill_checkpoint(path, spec=EnvSpec.from_dict(s))


def test_not_a_skill_checkpoint(tmp_path):
    atomic_torch_save({"format": "something/else"}, tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="not a skill checkpoint"):
        load_skill_checkpoint(tmp_path / "x.pt")
    (tmp_path / "broken.pt").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError):
        load_skill_checkpoint(tmp_path / "broken.pt")


# --- repeatability ---------------------------------------------------------------------------------
def _tiny_params(tmp_path, seed):
    return config.resolve("pretrain", SCHEMA, [], {
        "seed": seed, "H": 5, "nz": 3, "epochs": 2, "steps_per_epoch": 15, "batch_size": 16,
        "decoder_layers": 2, "decoder_units": 32, "prior_layers": 2, "prior_units": 32, "encoder_units": 16,
        "val_windows": 64, "output_dir": str(tmp_path / f"run{seed}"), "progress": False, "num_threads": 1,
    })


def test_seeded_runs_are_bit_identical(tmp_path):
    ds = as_dataset(synthetic_episodes(12, seed=0))
    a = pretrain(_tiny_params(tmp_path, 7), dataset=ds, spec=SPEC, log=False)
    b = pretrain(_tiny_params(tmp_path, 7), dataset=ds, spec=SPEC, log=False)
    c = pretrain(_tiny_params(tmp_path, 8), dataset=ds, spec=SPEC, log=False)
    assert len(a.step_losses) == 30
    assert a.step_losses == b.step_losses  # exact float equality
    assert [h.get("val/total") for h in a.history] == [h.get("val/total") for h in b.history]
    assert a.step_losses != c.step_losses
    for x, y in zip(a.model.state_dict().values(), b.model.state_dict().values()):
        assert torch.equal(x, y)


def test_checkpoint_rebased_on_a_maze_with_other_position_bounds(tmp_path):
    """Position (not read by the model) may have other bounds in the target maze: accepted, same outputs,
    and the target's bounds are adopted so that widened copies normalise the position for that maze."""
    m = _model(seed=1)
    path = save_skill_checkpoint(tmp_path / "s.pt", m, {})
    s = SPEC.to_dict()
    s["obs_low"][:2], s["obs_high"][:2] = [-0.5, -0.5], [40.5, 40.5]
    from sim_bridge.env_api import EnvSpec

    big = EnvSpec.from_dict(s)
    m2, _ = load_skill_checkpoint(path, spec=big)
    obs, _ = _windows()
    z, k = torch.randn(7, 3), torch.zeros(7, dtype=torch.long)
    with torch.no_grad():
        assert torch.equal(m2.decode(obs[:, 0], z, k), m.decode(obs[:, 0], z, k))
    assert m2.cfg.obs_high[0] == 40.5 and m2.decoder.obs_high[0].item() == 40.5
    wide = m2.decoder.widened([0, 1])
    x = torch.zeros(1, SPEC.obs_dim)
    x[0, :2] = 40.5
    assert wide.features(x)[0, -2:].tolist() == [1.0, 1.0]
