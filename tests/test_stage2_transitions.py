"""TransitionAssembler + replay storage: what is stored for every tick (NOTES defects 1-4)."""
import numpy as np
import pytest
import torch

from skill_critic_ros.core.algo import Learner
from skill_critic_ros.core.targets import arrival_mask
from skill_critic_ros.core.transitions import TransitionAssembler, TransitionSequenceError
from stage2_helpers import ToyPointEnv, tiny_cfg, tiny_skill_model

H = 4


def _ticks(n_steps, H=H, episode_len=None, terminate_at=None, seed=0):
    """Ticks of consecutive episodes with k = t mod H restarted at every episode; distinct rewards."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=3).astype(np.float32)
    t_ep, z = 0, None
    for t in range(n_steps):
        k = t_ep % H
        if k == 0:
            z = rng.normal(size=2).astype(np.float32)
        nxt = rng.normal(size=3).astype(np.float32)
        terminated = terminate_at is not None and t == terminate_at
        truncated = episode_len is not None and t_ep + 1 == episode_len and not terminated
        yield dict(obs=obs, z=z, k=k, action=rng.uniform(-1, 1, 2).astype(np.float32), reward=float(t + 1),
                   next_obs=nxt, terminated=terminated, truncated=truncated)
        t_ep += 1
        obs = nxt
        if terminated or truncated:
            t_ep, obs = 0, rng.normal(size=3).astype(np.float32)


def _assemble(ticks, **kw):
    asm = TransitionAssembler(H, **kw)
    lls, hls = [], []
    for tick in ticks:
        ll, hl = asm.add_tick(**tick)
        lls.append(ll)
        if hl is not None:
            hls.append(hl)
    return asm, lls, hls


def test_every_tick_stored_with_the_acted_k():
    ticks = list(_ticks(11, episode_len=7))
    _, lls, _ = _assemble(ticks)
    assert len(lls) == len(ticks)  # every step, k = 0 included (defect 2)
    assert [ll.k for ll in lls] == [t["k"] for t in ticks]  # the acted k, not (k+1) mod H (defect 1)
    assert [ll.k for ll in lls] == [0, 1, 2, 3, 0, 1, 2, 0, 1, 2, 3]
    for ll, t in zip(lls, ticks):
        np.testing.assert_array_equal(ll.obs, t["obs"])
        np.testing.assert_array_equal(ll.next_obs, t["next_obs"])
        assert ll.reward == t["reward"]


def test_beta_is_one_exactly_where_the_acted_k_is_h_minus_1():
    ticks = list(_ticks(13, episode_len=6))
    _, lls, _ = _assemble(ticks)
    k = torch.tensor([ll.k for ll in lls])
    beta = arrival_mask(k, H, "skill_critic")
    expected = [t["k"] == H - 1 for t in ticks]
    assert beta.tolist() == expected
    assert [t for t, e in enumerate(expected) if e] == [3, 9]  # episodes of 6 steps: k = 0 1 2 3 0 1
    assert not arrival_mask(k, H, "independent").any()


def test_hl_reward_is_the_sum_of_the_skill_rewards_and_partial_skills_keep_their_length():
    ticks = list(_ticks(10, episode_len=6))  # episode 1: t = 0..5 (skills of 4 and 2), episode 2: t = 6..9
    _, lls, hls = _assemble(ticks)
    assert [h.length for h in hls] == [4, 2, 4]
    assert [h.reward for h in hls] == [1 + 2 + 3 + 4, 5 + 6, 7 + 8 + 9 + 10]
    np.testing.assert_array_equal(hls[0].obs, ticks[0]["obs"])
    np.testing.assert_array_equal(hls[0].next_obs, ticks[3]["next_obs"])  # s_{t+H}
    np.testing.assert_array_equal(hls[1].next_obs, ticks[5]["next_obs"])  # truncation state
    np.testing.assert_array_equal(hls[1].z, ticks[4]["z"])
    assert not any(h.terminated for h in hls)  # truncation is not termination


def test_termination_is_stored_truncation_is_not():
    _, lls, hls = _assemble(_ticks(6, terminate_at=5))
    assert [ll.terminated for ll in lls] == [False] * 5 + [True]
    assert [h.terminated for h in hls] == [False, True] and hls[1].length == 2
    _, lls, hls = _assemble(_ticks(6, episode_len=6))
    assert not any(ll.terminated for ll in lls) and not any(h.terminated for h in hls)


def test_replay_stores_every_step_as_float32():
    env = ToyPointEnv(max_episode_steps=10)
    learner = Learner(tiny_cfg("skill_critic"), env.spec, tiny_skill_model(env.spec, H=H))
    asm = learner.make_assembler()
    obs, _ = env.reset(seed=0)
    k, n = 0, 25
    for _ in range(n):
        if k == 0:
            z = learner.agent.select_skill(obs)
        a = learner.agent.act(obs, z, k)
        nxt, r, term, trunc, _ = env.step(a)
        learner.add(asm.add_tick(obs.astype(np.float64), z, k, a, r, nxt, term, trunc))  # float64 in
        k = (k + 1) % H
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
            k = 0
    assert len(learner.replay_ll) == n
    assert learner.replay_ll.column("k").tolist() == [t % 10 % H for t in range(n)]
    assert len(learner.replay_hl) == 3 * 2 + 1  # per 10-step episode: skills of 4, 4, 2; then one of 4
    for buf in (learner.replay_ll, learner.replay_hl):
        for name in ("obs", "next_obs", "z", "reward", "terminated"):
            assert buf.column(name).dtype == np.float32, name
    assert learner.replay_ll.column("action").dtype == np.float32


def test_strict_assembler_rejects_broken_sequences():
    ticks = list(_ticks(6))
    asm = TransitionAssembler(H)
    asm.add_tick(**ticks[0])
    with pytest.raises(TransitionSequenceError, match="k jumped"):
        asm.add_tick(**ticks[2])
    asm = TransitionAssembler(H)
    asm.add_tick(**ticks[0])
    bad = dict(ticks[1], z=ticks[1]["z"] + 1)
    with pytest.raises(TransitionSequenceError, match="z changed"):
        asm.add_tick(**bad)
    with pytest.raises(TransitionSequenceError, match="outside"):
        TransitionAssembler(H).add_tick(**dict(ticks[0], k=H))


def test_lenient_assembler_drops_only_the_broken_skill():
    ticks = list(_ticks(12))
    asm = TransitionAssembler(H, strict=False)
    lls, hls = [], []
    for i, tick in enumerate(ticks):
        if i == 5:  # lose one tick inside the second skill
            continue
        ll, hl = asm.add_tick(**tick)
        lls.append(ll)
        hls += [hl] if hl is not None else []
    assert len(lls) == 11  # every received tick is still an LL transition
    assert [h.reward for h in hls] == [1 + 2 + 3 + 4, 9 + 10 + 11 + 12]
    assert asm.hl_dropped == 1


def test_assembler_state_round_trip_mid_skill():
    ticks = list(_ticks(8))
    a, _, _ = _assemble(ticks[:6])
    b = TransitionAssembler(H)
    b.load_state_dict(a.state_dict())
    out_a = [a.add_tick(**t)[1] for t in ticks[6:]]
    out_b = [b.add_tick(**t)[1] for t in ticks[6:]]
    assert out_a[-1] is not None and out_a[-1].reward == out_b[-1].reward == 5 + 6 + 7 + 8
    np.testing.assert_array_equal(out_a[-1].obs, out_b[-1].obs)
