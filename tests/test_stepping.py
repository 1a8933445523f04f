"""sim_bridge.stepping (ROS-free): the lockstep and free-running protocols on a deterministic toy env."""
from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.stepping import APPLIED, DUPLICATE, MISMATCHED, STALE, EpisodeRunner, FreeRun, Lockstep
from toy_env import LineEnv

A = np.array([0.5], np.float32)


def lockstep(max_steps=5, timeout=1.0, seed=3, gate=False):
    return Lockstep(EpisodeRunner(LineEnv(max_episode_steps=max_steps)), timeout, seed, gate)


def test_lockstep_waits_for_start_then_for_each_action():
    ls = lockstep()
    assert ls.advance(0.0, may_start=False) == []
    (s0,) = ls.advance(0.0)
    assert (s0.tick, s0.episode, s0.step, s0.seed, s0.obs[0]) == (0, 0, 0, 3, 3.0)  # x0 = seed % 7
    assert ls.advance(0.5) == []  # no action yet, timeout not reached
    assert ls.offer_action(0, 0, A) == APPLIED
    (s1,) = ls.advance(0.6)
    assert (s1.tick, s1.step, s1.obs[0], s1.reward) == (1, 1, 3.5, 3.5)
    assert (s0.action_tick, s1.action_tick) == (-1, 0)  # the step into s1 was made with tick 0's action
    assert ls.counts["actions_applied"] == 1 and ls.counts["action_timeouts"] == 0


def test_lockstep_classifies_wrong_actions():
    ls = lockstep()
    assert ls.offer_action(0, 0, A) == MISMATCHED  # nothing published yet
    ls.advance(0.0)
    assert ls.offer_action(1, 0, A) == MISMATCHED  # a tick that does not exist yet
    assert ls.offer_action(0, 1, A) == MISMATCHED  # an episode that does not exist yet
    assert ls.offer_action(0, 0, A) == APPLIED
    assert ls.offer_action(0, 0, A) == DUPLICATE
    ls.advance(0.0)
    assert ls.offer_action(0, 0, A) == STALE  # answers a state that is already past
    assert ls.runner.current.tick == 1


def test_lockstep_timeout_applies_safe_action():
    ls = lockstep(timeout=0.2)
    ls.advance(10.0)
    assert ls.timed_out(10.25) and not ls.timed_out(10.1)
    (s1,) = ls.advance(10.25)
    assert s1.tick == 1 and s1.obs[0] == 3.0 and s1.obs[1] == 0.0  # zeros applied
    assert s1.action_tick == -1  # ... and the state says so: no policy action made this step
    assert ls.counts["action_timeouts"] == 1
    assert ls.offer_action(0, 0, A) == STALE  # the late action is dropped


def test_lockstep_truncation_then_immediate_reset_with_consecutive_ticks():
    ls = lockstep(max_steps=3, seed=None)
    records = ls.advance(0.0)
    while len(records) < 10:
        cur = ls.runner.current
        assert ls.offer_action(cur.tick, cur.episode, A) == APPLIED
        records += ls.advance(0.0)
    ticks = [r.tick for r in records]
    assert ticks == list(range(len(records)))  # no gaps, no duplicates
    assert [(r.episode, r.step, r.truncated) for r in records[:5]] == [
        (0, 0, False), (0, 1, False), (0, 2, False), (0, 3, True), (1, 0, False)]
    assert records[4].obs[0] == 0.0  # unseeded reset of the toy env starts at 0


def test_lockstep_external_reset_and_gate():
    ls = lockstep(gate=True)
    assert ls.advance(0.0) == []  # gate closed: not even tick 0
    ls.grant(1)
    (s0,) = ls.advance(0.0)
    ls.offer_action(0, 0, A)
    (s1,) = ls.advance(0.0)
    ls.offer_action(1, 0, A)
    assert ls.advance(5.0) == []  # tick 2 not permitted; no timeout counted while gated
    ls.request_reset(12)
    ls.grant(2)
    (s2,) = ls.advance(5.0)
    assert (s2.tick, s2.episode, s2.step, s2.seed, s2.obs[0]) == (2, 1, 0, 12, 5.0)  # 12 % 7
    assert ls.offer_action(1, 0, A) == STALE  # the pending action of the abandoned episode is gone
    ls.grant(1)  # permits are a high-water mark: a lower one changes nothing
    assert ls.permit == 2 and ls.counts["action_timeouts"] == 0


def test_the_action_wait_of_a_held_step_starts_when_the_gate_opens():
    """The time the gate held a step does not count toward its action timeout (docs/TOPICS.md, clock gate).
    E.g. a trainer died at a sync point, so the policy waits for weights; its successor's first permit may
    reach the simulation before its weights reach the policy, which then still has the full timeout."""
    ls = lockstep(timeout=0.2, gate=True)
    ls.grant(0)
    (s0,) = ls.advance(10.0)  # tick 0 published, its action not in; tick 1 not permitted
    assert ls.advance(15.0) == [] and not ls.timed_out(15.0)  # held for 5 s: no timeout
    ls.grant(1)
    assert ls.advance(15.0) == []  # the gate opened at 15.0: the wait for tick 0's action starts now
    assert ls.advance(15.1) == [] and not ls.timed_out(15.1)
    (s1,) = ls.advance(15.25)  # a full timeout after the opening: the safe action
    assert s1.action_tick == -1 and ls.counts["action_timeouts"] == 1
    ls.grant(2)
    assert ls.offer_action(1, 0, A) == APPLIED
    (s2,) = ls.advance(15.25)  # an action in time is applied as before
    assert s2.action_tick == 1 and ls.counts["actions_applied"] == 1


def test_gate_announces_each_tick_it_holds_back_once():
    """newly_held() is what sim_bridge latches on step_request: where a late permit giver must permit from."""
    ls = lockstep(gate=True)
    assert ls.newly_held() == 0 and ls.newly_held() is None  # once per tick
    ls.grant(1)
    ls.advance(0.0)
    assert ls.newly_held() is None  # tick 1 is permitted: the gate holds nothing back
    ls.offer_action(0, 0, A)
    ls.advance(0.0)
    assert ls.newly_held() == 2 and ls.newly_held() is None
    ls.grant(1)  # a permit below the held one (a restarted trainer that knows no tick) changes nothing
    assert ls.advance(9.0) == [] and ls.newly_held() is None
    ls.grant(3)
    ls.offer_action(1, 0, A)
    (s2,) = ls.advance(9.0)
    assert s2.tick == 2 and ls.newly_held() is None  # waits for the action of tick 2, not for the gate
    ls.offer_action(2, 0, A)
    ls.advance(9.0)
    assert ls.newly_held() == 4
    fr = FreeRun(EpisodeRunner(LineEnv(max_episode_steps=100)), initial_seed=0, gate=True)
    assert fr.tick() == [] and fr.newly_held() == 0
    assert lockstep(gate=False).newly_held() is None  # no gate: nothing is ever held


def test_free_run_holds_latest_action():
    fr = FreeRun(EpisodeRunner(LineEnv(max_episode_steps=100)), initial_seed=0)
    (s0,) = fr.tick()
    (s1,) = fr.tick()
    assert s1.obs[0] == 0.0 and fr.counts["safe_actions"] == 1  # zeros until an action arrives
    assert s1.action_tick == -1
    assert fr.offer_action(1, 0, A) == APPLIED
    assert fr.offer_action(0, 0, np.array([-1.0], np.float32)) == STALE  # older than the held one
    assert fr.offer_action(5, 0, A) == MISMATCHED
    recs = [fr.tick()[0] for _ in range(3)]
    assert [r.obs[0] for r in recs] == [0.5, 1.0, 1.5] and fr.counts["actions_applied"] == 3
    # the held action answers tick 1: only the step 1 -> 2 was made with its own tick's action
    assert [(r.tick, r.action_tick) for r in recs] == [(2, 1), (3, 1), (4, 1)]


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_lockstep_rejects_non_positive_timeout(bad):
    with pytest.raises(ValueError):
        lockstep(timeout=bad)


def test_derived_episode_seeds_seed_every_reset_without_an_explicit_seed():
    """episode_seeds: every natural or unseeded reset uses seeds(episode); an explicit seed still wins."""
    from sim_bridge.env_api import episode_seed

    seeds = lambda e: episode_seed(2, e)  # noqa: E731
    ls = Lockstep(EpisodeRunner(LineEnv(max_episode_steps=2)), 1.0, initial_seed=99, episode_seeds=seeds)
    records = ls.advance(0.0)
    for _ in range(2):
        ls.offer_action(records[-1].tick, records[-1].episode, A)
        records += ls.advance(0.0)
    assert [(r.episode, r.step, r.seed) for r in records] == [(0, 0, 2_000_006), (0, 1, 2_000_006),
                                                              (0, 2, 2_000_006), (1, 0, 2_000_007)]
    ls.request_reset(None)  # unseeded request: the derived seed of the next episode
    (r,) = ls.advance(0.0)
    assert (r.episode, r.seed) == (2, 2_000_008)
    ls.request_reset(5)  # explicit seed
    (r,) = ls.advance(0.0)
    assert (r.episode, r.seed, r.obs[0]) == (3, 5, 5.0)
