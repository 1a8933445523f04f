"""The node graph's policy and trainer nodes, each alone against a test peer that plays the rest of the graph.

ROS-free parts first (the trainer's tick joiner, weight holding, the YAML defaults), then each node as a
child process: skill_selector, ll_policy and trainer over the real topic contract, with malformed,
stale and unmatched messages on every input topic, SIGINT (exit 0) and bad parameters (exit 2).
Every wait has a deadline; nothing sleeps.
"""
from __future__ import annotations

import signal

import numpy as np
import pytest
import rclpy
import torch
from std_msgs.msg import UInt8MultiArray

from graph_helpers import H, LL_POLICY, NZ, SELECTOR, TASK, TRAINER, Peer, node_cmd, wait_matched, write_tiny_skills
from msgs_py import action as action_msg
from msgs_py import qos, topics
from msgs_py import skill as skill_msg
from msgs_py import state as state_msg
from msgs_py import weights as weights_msg
from ros_helpers import Child
from sim_bridge import make_env
from sim_bridge.env_api import episode_seed
from skill_critic_ros import config
from skill_critic_ros.core.algo import TRAINER_SCHEMA, AlgoConfig, Agent
from skill_critic_ros.core.skills import load_skill_checkpoint
from skill_critic_ros.nodes import ll_policy, skill_selector
from skill_critic_ros.nodes.policy_common import APPLIED, MISMATCHED, STALE, HeldWeights
from skill_critic_ros.nodes.tick_join import DUPLICATE, OK, NewEpisode, Start, Step, TickJoiner
from skill_critic_ros.nodes.tick_join import STALE as J_STALE

MAX_STEPS = 12


# ------------------------------------------------------------------------------------ ROS-free parts ---
class S:  # minimal stand-ins for the decoded messages (the joiner only reads these fields)
    def __init__(self, tick, episode, step, done=False, action_tick=None):
        self.tick, self.episode, self.step, self.done = tick, episode, step, done
        # default: the lockstep case, the previous tick's own action drove the step into this state
        self.action_tick = (tick - 1 if step > 0 else -1) if action_tick is None else action_tick


class A:
    def __init__(self, tick, episode):
        self.tick, self.episode = tick, episode


class Z:
    def __init__(self, tick, episode, horizon=2):
        self.tick, self.episode, self.horizon = tick, episode, horizon


def test_joiner_emits_steps_in_tick_order_whatever_the_arrival_order():
    # episode 0: ticks 0..3, tick 3 terminal; episode 1 starts at tick 4. Pieces arrive shuffled.
    j2 = TickJoiner(H=2, hierarchical=True, join_timeout=1.0)
    for piece in (S(2, 0, 2), A(1, 0), Z(2, 0), S(0, 0, 0), A(0, 0), S(1, 0, 1), Z(0, 0), A(2, 0),
                  S(3, 0, 3, done=True), S(4, 1, 0)):
        add = j2.add_state if isinstance(piece, S) else j2.add_action if isinstance(piece, A) else j2.add_skill
        assert add(piece) == OK
    events = j2.pop(0.0)
    assert [type(e).__name__ for e in events] == ["Start", "Step", "Step", "Step", "NewEpisode"]
    steps = [e for e in events if isinstance(e, Step)]
    assert [(e.prev.tick, e.k, e.action.tick, e.skill.tick, e.missing) for e in steps] == \
        [(0, 0, 0, 0, None), (1, 1, 1, 0, None), (2, 0, 2, 2, None)]
    assert events[-1].abandoned is False
    assert j2.add_action(A(1, 0)) == J_STALE and j2.add_state(S(4, 1, 0)) == J_STALE


def test_joiner_drops_a_transition_with_a_missing_or_foreign_piece_never_mis_joins():
    j = TickJoiner(H=1, hierarchical=False, join_timeout=0.5)
    for p in (S(0, 0, 0), A(0, 0), S(1, 0, 1), S(2, 0, 2), S(3, 0, 3)):
        (j.add_state if isinstance(p, S) else j.add_action)(p)
    assert [type(e) for e in j.pop(0.0)] == [Start, Step]  # waits for the action of tick 1
    assert j.pop(0.4) == []
    (late,) = j.pop(0.6)  # 0.5 s after it started waiting: tick 1's transition is dropped, not joined
    assert (late.prev.tick, late.missing) == (1, "action") and j.counts["missing_action"] == 1
    assert j.add_action(A(2, 0)) == OK
    assert [(e.prev.tick, e.missing) for e in j.pop(0.6)] == [(2, None)]
    assert j.add_action(A(3, 7)) == OK  # answers tick 3 of another episode: first come ...
    assert j.add_action(A(3, 0)) == DUPLICATE  # ... and the real one is a duplicate
    j.add_state(S(4, 0, 4))
    assert j.pop(1.0) == []
    (e,) = j.pop(2.0)
    assert (e.prev.tick, e.action, e.missing) == (3, None, "action")  # never joined across episodes
    assert j.counts["missing_action"] == 2


def test_joiner_drops_a_step_the_simulation_did_not_drive_with_that_ticks_action():
    """state.action_tick names the action the sim applied: the safe action after a timeout (-1) or an older
    held one (free-running). The policy's action for that tick did not make the step: never joined."""
    j = TickJoiner(H=2, hierarchical=True, join_timeout=10.0)
    for p in (S(0, 0, 0), Z(0, 0), A(0, 0), S(1, 0, 1), A(1, 0), S(2, 0, 2, action_tick=-1),
              Z(2, 0), A(2, 0), S(3, 0, 3, action_tick=1), S(4, 0, 4)):
        (j.add_state if isinstance(p, S) else j.add_action if isinstance(p, A) else j.add_skill)(p)
    ev = j.pop(0.0)  # at once: nothing to wait for, the state says which action was applied
    assert [type(e) for e in ev] == [Start, Step, Step, Step] and j.waiting == (3, 0.0)
    assert [(e.prev.tick, e.missing) for e in ev[1:]] == [(0, None), (1, "applied"), (2, "applied")]
    assert ev[2].action is None and ev[3].action is None
    assert j.counts["action_not_applied"] == 2 and j.counts["missing_action"] == 0
    j.add_action(A(3, 0))  # the step into tick 4 was driven by tick 3's own action: joined
    (e,) = j.pop(0.0)
    assert (e.prev.tick, e.action.tick, e.missing) == (3, 3, None)
    assert j.counts["unmatched_action"] == 0 and j.counts["unmatched_skill"] == 0  # nothing left dangling
    assert j.add_action(A(2, 0)) == J_STALE  # a late action for a decided step


def test_joiner_never_waits_for_a_piece_a_later_one_of_its_kind_has_overtaken():
    """One publisher per topic, delivered in order: a missing action or skill is lost once a later one came."""
    j = TickJoiner(H=2, hierarchical=True, join_timeout=10.0)
    for p in (S(0, 0, 0), A(0, 0), S(1, 0, 1), S(2, 0, 2), S(3, 0, 3), S(4, 0, 4)):
        (j.add_state if isinstance(p, S) else j.add_action)(p)
    assert [type(e) for e in j.pop(0.0)] == [Start]  # the skill of tick 0 may still come: waits
    assert j.waiting == (0, 0.0)
    for p in (A(1, 0), A(2, 0), Z(2, 0), A(3, 0)):  # the skill of tick 0 never does, the next one did
        (j.add_action if isinstance(p, A) else j.add_skill)(p)
    steps = j.pop(0.0)
    assert [(e.prev.tick, e.missing) for e in steps] == [(0, "skill"), (1, "skill"), (2, None), (3, None)]
    assert j.counts["missing_skill"] == 2 and j.counts["missing_action"] == 0
    j.add_state(S(5, 0, 5))
    j.add_state(S(6, 0, 6))
    j.add_action(A(5, 0))  # the action of tick 4 was lost
    assert [(e.prev.tick, e.action, e.missing) for e in j.pop(0.0)] == [(4, None, "action")]
    assert j.counts["missing_action"] == 1


def test_joiner_resyncs_after_a_gap_of_any_size():
    """A trainer that fell far behind (restarted, stalled) joins again at the next state: a Start, counted."""
    j = TickJoiner(H=1, hierarchical=False, join_timeout=10.0, max_ahead=64)
    for t in range(3):
        j.add_state(S(t, 0, t))
        j.add_action(A(t, 0))
    assert [type(e) for e in j.pop(0.0)] == [Start, Step, Step]
    far = 2 + 1000  # far beyond max_ahead of the newest state
    assert j.add_action(A(far, 0)) == "mismatched"  # an answer to a state that does not exist (yet)
    assert j.add_state(S(far, 0, far)) == OK  # the simulation's tick is authoritative
    assert j.add_action(A(far, 0)) == OK and j.add_state(S(far + 1, 0, far + 1)) == OK
    ev = j.pop(0.0)  # at once: the states in between never come
    assert [type(e) for e in ev] == [Start, Step] and (ev[0].state.tick, ev[0].lost) == (far, far - 3)
    assert ev[1].missing is None and j.counts["lost_states"] == far - 3
    assert j.counts["unmatched_action"] == 1  # the action of tick 2, whose next state was lost


def test_joiner_reports_abandoned_episodes_lost_states_and_unmatched_pieces():
    j = TickJoiner(H=2, hierarchical=True, join_timeout=0.5)
    for p in (S(0, 0, 0), Z(0, 0), A(0, 0), S(1, 0, 1), A(1, 0), S(2, 1, 0), Z(2, 1), A(2, 1)):
        (j.add_state if isinstance(p, S) else j.add_action if isinstance(p, A) else j.add_skill)(p)
    ev = j.pop(0.0)
    assert [type(e) for e in ev] == [Start, Step, NewEpisode] and ev[-1].abandoned  # tick 1 was never answered
    assert j.counts["unmatched_action"] == 1  # the action for the abandoned tick 1
    j.add_state(S(5, 1, 3))
    (gap,) = j.pop(0.0)  # ticks 3 and 4 are lost: tick 5 came after them on the same topic
    assert isinstance(gap, Start) and gap.state.tick == 5 and gap.lost == 2 and j.counts["lost_states"] == 2
    assert j.add_skill(Z(6, 1, horizon=3)) == "mismatched"
    assert j.add_action(A(500, 1)) == "mismatched"  # far beyond anything the gate can have granted


def test_held_weights_refuse_old_versions_and_never_half_load():
    net = torch.nn.Linear(2, 2)
    loaded = []
    held = HeldWeights("ll", lambda: dict(net.state_dict()), lambda sd: (net.load_state_dict(sd), loaded.append(sd)))

    def msg(version, sd, until=None):
        return weights_msg.Weights("ll", version, weights_msg.state_dict_to_bytes(sd), until)

    good = {"weight": torch.ones(2, 2), "bias": torch.zeros(2)}
    assert held.offer(msg(3, good, until=10))[0] == APPLIED and held.version == 3
    assert held.ready_for(9, wait_for_weights=True) and not held.ready_for(10, wait_for_weights=True)
    assert held.offer(msg(3, good))[0] == STALE
    bad = {"weight": torch.full((2, 2), 5.0), "bias": torch.zeros(3)}
    verdict, detail = held.offer(msg(4, bad))
    assert verdict == MISMATCHED and "bias" in detail
    assert torch.equal(net.weight, torch.ones(2, 2)) and held.version == 3 and len(loaded) == 1


def test_held_weights_adopt_a_restarted_trainers_weights_at_once():
    """A restarted trainer continues its version count from its checkpoint, below the held version: its
    weights (another session) are adopted at once, and from then on only its newer versions."""
    net = torch.nn.Linear(2, 2)
    held = HeldWeights("ll", lambda: dict(net.state_dict()), net.load_state_dict)

    def msg(version, until, session, value):
        sd = {"weight": torch.full((2, 2), value), "bias": torch.zeros(2)}
        return weights_msg.Weights("ll", version, weights_msg.state_dict_to_bytes(sd), until, session)

    assert held.offer(msg(13, 700, session=1, value=1.0))[0] == APPLIED
    assert held.offer(msg(7, 420, session=2, value=2.0))[0] == APPLIED  # the restarted trainer
    assert (held.version, held.session, held.valid_until) == (7, 2, 420)
    assert torch.equal(net.weight, torch.full((2, 2), 2.0))
    assert held.ready_for(419, wait_for_weights=True) and not held.ready_for(420, wait_for_weights=True)
    assert held.offer(msg(7, 460, session=2, value=3.0))[0] == STALE  # within a session: newer only
    assert held.offer(msg(8, 460, session=2, value=3.0))[0] == APPLIED and held.valid_until == 460


def test_policy_yaml_defaults_agree_with_the_trainer():
    """The parameters that must match the trainer have the trainer's defaults (no drift between files)."""
    trainer = config.defaults("trainer", TRAINER_SCHEMA)
    for node, schema in (("skill_selector", skill_selector.SCHEMA), ("ll_policy", ll_policy.SCHEMA)):
        mine = config.defaults(node, schema)
        shared = {"algo", "seed", "skill_checkpoint", "log_sigma_a", "actor_hidden", "reskill_residual_weight",
                  "hl_policy_obs", "ll_policy_obs"}
        for k in shared & set(mine):
            assert mine[k] == trainer[k], (node, k)


# ---------------------------------------------------------------------------------- node processes ---
@pytest.fixture(scope="module")
def maze():
    """(spec, Stage 1 checkpoint path, loaded skill model) for the maze with short episodes."""
    import tempfile
    from pathlib import Path

    spec = make_env(TASK, max_episode_steps=MAX_STEPS).spec
    d = Path(tempfile.mkdtemp(prefix="graph_nodes_"))
    path = write_tiny_skills(d / "skills.pt", spec)
    return spec, path, load_skill_checkpoint(path, spec)[0]


@pytest.fixture
def peer():
    """``peer(name, child)``: once the child is waiting for env_spec, a Peer in a fresh rclpy context."""
    made = []

    def make(name: str, child: Child, ready_text: str = "waiting for the environment description") -> Peer:
        child.wait_for_output(ready_text, 90)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        made.append((Peer(name, ctx), ctx))
        return made[-1][0]

    yield make
    for p, ctx in made:
        p.close()
        rclpy.try_shutdown(context=ctx)


def local_agent(spec, sm, algo="skill_critic", seed=0) -> Agent:
    """The Agent a policy node builds: the expected outputs are computed with it."""
    return Agent.build(AlgoConfig.resolve(overrides={"algo": algo, "seed": seed}), spec, sm, seed)


def _perturbed(sd: dict, scale: float) -> dict:
    return {k: (v * scale if v.is_floating_point() else v) for k, v in sd.items()}


def test_policy_nodes_load_trainer_and_stage1_checkpoints_for_inference(maze, tmp_path):
    """checkpoint = a Stage 2 run checkpoint: the learner's newest weights; = skills.pt: the prior."""
    from skill_critic_ros.core.runner import run_training
    from skill_critic_ros.nodes.policy_common import build_agent, load_checkpoint_param

    spec, skills_path, sm = maze
    cfg = AlgoConfig.resolve(overrides=dict(
        task=TASK, max_episode_steps=MAX_STEPS, skill_checkpoint=str(skills_path), total_steps=48,
        learning_starts=8, hl_warmup_steps=24, batch_size_hl=8, batch_size_ll=8, critic_hidden=[16],
        replay_size_hl=100, replay_size_ll=100, eval_interval=0, eval_episodes=0, checkpoint_interval=0,
        progress_interval_s=0.0, tensorboard=False, run_dir=str(tmp_path / "run")))
    learner = run_training(cfg, write=lambda line: None)["learner"]
    params = dict(config.defaults("ll_policy", ll_policy.SCHEMA), skill_checkpoint=str(skills_path),
                  checkpoint=str(tmp_path / "run" / "checkpoint.pt"), wait_for_weights=False)
    agent = build_agent("ll_policy", params, spec, load_checkpoint_param("ll_policy", params))
    for mine, theirs in ((agent.hl_state_dict(), learner.agent.hl_state_dict()),
                         (agent.ll_state_dict(), learner.agent.ll_state_dict())):
        assert mine.keys() == theirs.keys() and all(torch.equal(mine[k], theirs[k]) for k in mine)
    assert agent.ll_finetune  # the warm-up had ended: the trained LL acts
    prior = build_agent("ll_policy", {**params, "checkpoint": str(skills_path)}, spec,
                        load_checkpoint_param("ll_policy", {**params, "checkpoint": str(skills_path)}))
    assert all(torch.equal(v, local_agent(spec, sm).hl_state_dict()[k]) for k, v in prior.hl_state_dict().items())
    with pytest.raises(config.ParamError, match=r"'ll_policy.checkpoint' = .*trained with algo 'skill_critic'"):
        load_checkpoint_param("ll_policy", {**params, "algo": "spirl"})
    with pytest.raises(config.ParamError, match=r"'ll_policy.wait_for_weights' = false"):
        load_checkpoint_param("ll_policy", {**params, "wait_for_weights": True})
    # a checkpoint whose HL policy reads other inputs than this node's is refused by name, before any loading
    with pytest.raises(config.ParamError, match=r"'ll_policy.hl_policy_obs' = 'prior': .*trained with hl_policy_obs 'all'"):
        load_checkpoint_param("ll_policy", {**params, "hl_policy_obs": "prior"})
    # ... and a node with hl_policy_obs = prior builds the trainer's narrower HL policy (the prior's inputs)
    narrow = build_agent("skill_selector", {**params, "checkpoint": "", "hl_policy_obs": "prior"}, spec, None)
    assert narrow.hl.net.feature_idx.tolist() == sm.prior.feature_idx.tolist() != list(range(spec.obs_dim))
    # the same for the LL policy's inputs (ll_policy_obs = decoder: the decoder's own inputs)
    with pytest.raises(config.ParamError, match=r"'ll_policy.ll_policy_obs' = 'decoder': .*trained with ll_policy_obs 'all'"):
        load_checkpoint_param("ll_policy", {**params, "ll_policy_obs": "decoder"})
    narrow = build_agent("ll_policy", {**params, "checkpoint": "", "ll_policy_obs": "decoder"}, spec, None)
    assert narrow.ll.net.feature_idx.tolist() == sm.decoder.feature_idx.tolist() != list(range(spec.obs_dim))


def test_skill_selector_skills_only_at_boundaries_with_versioned_weights(maze, peer, tmp_path):
    spec, skills_path, sm = maze
    child = Child(node_cmd(SELECTOR, f"skill_checkpoint:={skills_path}", "wait_for_subscribers:=1",
                           "metrics_period:=0.1"), tmp_path / "selector.log")
    p = peer("selector_peer", child)
    try:
        p.listen("skill")
        p.send_spec(spec)
        wait_matched(p, "state", 1, child)  # subscribes to state once our skill subscription is matched
        ref = local_agent(spec, sm)
        env = make_env(TASK, max_episode_steps=MAX_STEPS)
        obs = [env.reset(seed=1)[0]] + [env.step(np.array([0.5, -0.3], np.float32))[0] for _ in range(MAX_STEPS)]
        v0 = ref.hl_state_dict()
        p.pub["hl"].publish(weights_msg.encode("hl", 0, weights_msg.state_dict_to_bytes(v0), valid_until=6))
        p.spin_until(lambda: p.latest("skill_selector/weights_version") == 0, 60, "weights version 0", child)
        for t in range(9):  # ticks 0..8 of episode 0; skills at steps 0, 4, 8, but 8 needs newer weights
            p.send_state(spec, t, 0, t, obs[t], seed=1)
        p.spin_until(lambda: len(p.skills) == 2 and p.latest("skill_selector/waits/weights") >= 1, 60,
                     "skills of ticks 0 and 4, tick 8 waiting for weights", child)
        expected = [ref.select_skill(obs[0]), ref.select_skill(obs[4])]
        v1 = _perturbed(v0, 0.5)
        ref.load_hl_state_dict(v1)
        expected.append(ref.select_skill(obs[8]))
        p.pub["hl"].publish(weights_msg.encode("hl", 1, weights_msg.state_dict_to_bytes(v1)))
        p.spin_until(lambda: len(p.skills) == 3, 60, "the skill of tick 8 after the new weights", child)
        # the rest of the episode, its terminal state and the next episode's first state
        p.send_state(spec, 9, 0, 9, obs[9])
        p.send_state(spec, 10, 0, 10, obs[10], truncated=True)
        p.send_state(spec, 11, 1, 0, obs[0], seed=2)
        expected.append(ref.select_skill(obs[0]))
        p.spin_until(lambda: len(p.skills) == 4, 60, "the skill of episode 1", child)

        # bad input on both input topics: dropped and counted, no crash
        bad = state_msg.encode(12, 1, 1, obs[1], spec.obs_labels)
        bad.position[9] = float("nan")
        p.pub["state"].publish(bad)
        p.send_state(spec, 5, 0, 5, obs[5])  # an old tick
        prefix = "skill_selector/dropped/"
        p.spin_until(lambda: p.latest(prefix + "state/malformed") == 1 and p.latest(prefix + "state/stale") == 1,
                     60, "state drop counters", child)
        # latched depth-1 topic: one message at a time (a newer sample replaces an undelivered one)
        for msg, reason, count in (
            (weights_msg.encode("hl", 1, weights_msg.state_dict_to_bytes(v1)), "stale", 1),  # not newer
            (weights_msg.encode("hl", 2, weights_msg.state_dict_to_bytes({"hl.x": torch.ones(1)})), "mismatched", 1),
            (weights_msg.encode("hl", 3, b"not a state dict"), "malformed", 1),
            (weights_msg.encode("ll", 4, weights_msg.state_dict_to_bytes(v1)), "malformed", 2),  # miswired
        ):
            p.pub["hl"].publish(msg)
            label = prefix + "policy_weights/hl/" + reason
            p.spin_until(lambda: p.latest(label) == count, 60, f"{label} = {count}", child)
        assert p.latest("skill_selector/weights_version") == 1.0
    finally:
        child.proc.send_signal(signal.SIGINT)
        rc = child.wait(timeout=30)
    assert rc == 0, child.log
    assert [(s.tick, s.episode, s.horizon) for s in p.skills] == [(0, 0, H), (4, 0, H), (8, 0, H), (11, 1, H)]
    for got, want in zip(p.skills, expected):  # the same hl_gen stream as the runner's Agent
        assert np.array_equal(got.z, want)
    assert "/skill_selector up, mode=lockstep" in child.log


def test_ll_policy_acts_on_every_tick_with_its_own_skill_only(maze, peer, tmp_path):
    spec, skills_path, sm = maze
    child = Child(node_cmd(LL_POLICY, f"skill_checkpoint:={skills_path}", "wait_for_subscribers:=1",
                           "metrics_period:=0.1"), tmp_path / "ll.log")
    p = peer("ll_peer", child)
    try:
        p.listen("action")
        p.send_spec(spec)
        wait_matched(p, "state", 1, child)
        wait_matched(p, "skill", 1, child)
        ref = local_agent(spec, sm)
        ll = ref.ll_state_dict()
        ll["ll_finetune"] = torch.tensor(True)  # sampled actions: the ll_gen stream is exercised
        ref.load_ll_state_dict(ll)
        p.pub["ll"].publish(weights_msg.encode("ll", 0, weights_msg.state_dict_to_bytes(ll), valid_until=1000))
        p.spin_until(lambda: p.latest("ll_policy/weights_version") == 0, 60, "weights version 0", child)
        rng = np.random.default_rng(0)
        obs = [(spec.obs_low + (spec.obs_high - spec.obs_low) * rng.uniform(0.2, 0.8, spec.obs_dim)).astype(np.float32)
               for _ in range(10)]
        z0, z4, z6 = (rng.uniform(-1, 1, NZ).astype(np.float32) for _ in range(3))
        expected = []
        # tick 0 arrives before its skill: it waits (lockstep) and is answered when the skill comes
        p.send_state(spec, 0, 0, 0, obs[0])
        p.spin_until(lambda: p.latest("ll_policy/waits/skill") >= 1, 60, "tick 0 waiting for its skill", child)
        assert p.actions == []
        p.pub["skill"].publish(skill_msg.encode(0, 0, H, z0))
        expected.append(ref.act(obs[0], z0, 0))
        p.spin_until(lambda: len(p.actions) == 1, 60, "action of tick 0", child)
        for t in (1, 2, 3):
            p.send_state(spec, t, 0, t, obs[t])
            expected.append(ref.act(obs[t], z0, t))
        p.spin_until(lambda: len(p.actions) == 4, 60, "actions of ticks 1-3", child)
        p.pub["skill"].publish(skill_msg.encode(0, 0, H, z0))  # not newer than the held skill
        p.pub["skill"].publish(skill_msg.encode(4, 0, H + 1, z4))  # wrong horizon
        p.pub["skill"].publish(skill_msg.encode(4, 0, H, np.zeros(NZ + 1)))  # wrong size
        p.pub["skill"].publish(skill_msg.encode(4, 0, H, z4))
        p.send_state(spec, 4, 0, 4, obs[4])
        expected.append(ref.act(obs[4], z4, 0))
        p.send_state(spec, 5, 0, 5, obs[5], truncated=True)  # terminal: nobody acts on it
        p.pub["skill"].publish(skill_msg.encode(6, 1, H, z6))
        p.send_state(spec, 6, 1, 0, obs[6])
        expected.append(ref.act(obs[6], z6, 0))
        p.spin_until(lambda: len(p.actions) == 6, 60, "actions of ticks 4 and 6", child)
        # a state older than the held skill: dropped, never acted on with the newer skill
        p.pub["skill"].publish(skill_msg.encode(10, 1, H, z6))
        p.spin_until(lambda: p.latest("ll_policy/skills") == 4, 60, "the skill of tick 10", child)
        p.send_state(spec, 7, 1, 1, obs[7])
        bad = state_msg.encode(8, 1, 2, obs[8], spec.obs_labels)
        bad.position[0] = float("inf")
        p.pub["state"].publish(bad)
        prefix = "ll_policy/dropped/"
        p.spin_until(lambda: p.latest(prefix + "state/stale") == 1 and p.latest(prefix + "state/malformed") == 1
                     and p.latest(prefix + "skill/stale") == 1 and p.latest(prefix + "skill/mismatched") == 1
                     and p.latest(prefix + "skill/malformed") == 1, 60, "drop counters", child)
        assert p.latest("ll_policy/actions_published") == 6
    finally:
        child.proc.send_signal(signal.SIGINT)
        rc = child.wait(timeout=30)
    assert rc == 0, child.log
    assert [(a.tick, a.episode) for a in p.actions] == [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (6, 1)]
    for got, want in zip(p.actions, expected):
        assert np.array_equal(got.action, want)


def test_ll_policy_free_run_holds_the_skill_and_counts_it(maze, peer, tmp_path):
    """free_run, no trainer: acts at once with the initial weights and the held skill (counted)."""
    spec, skills_path, sm = maze
    child = Child(node_cmd(LL_POLICY, f"skill_checkpoint:={skills_path}", "wait_for_subscribers:=1", "mode:=free_run",
                           "wait_for_weights:=false", "metrics_period:=0.1"), tmp_path / "ll.log")
    p = peer("ll_free_peer", child)
    try:
        p.listen("action")
        p.send_spec(spec)
        wait_matched(p, "state", 1, child)
        wait_matched(p, "skill", 1, child)
        ref = local_agent(spec, sm)
        obs = make_env(TASK, max_episode_steps=MAX_STEPS).reset(seed=0)[0]
        z0 = np.full(NZ, 0.5, np.float32)
        p.send_state(spec, 0, 0, 0, obs)  # no skill held at all: cannot act
        p.spin_until(lambda: p.latest("ll_policy/no_skill") == 1, 60, "no_skill", child)
        p.pub["skill"].publish(skill_msg.encode(1, 0, H, z0))
        p.spin_until(lambda: p.latest("ll_policy/skills") == 1, 60, "the skill", child)
        p.send_state(spec, 5, 0, 5, obs)  # needs the skill of tick 4: acts with the held one (k = 1)
        p.spin_until(lambda: len(p.actions) == 1 and p.latest("ll_policy/held_skill") == 1, 60, "held skill", child)
    finally:
        child.proc.send_signal(signal.SIGINT)
        rc = child.wait(timeout=30)
    assert rc == 0, child.log
    assert (p.actions[0].tick, p.actions[0].episode) == (5, 0)
    assert np.array_equal(p.actions[0].action, ref.act(obs, z0, 1))


def error_lines(log: str) -> list[str]:
    """Log lines of error severity or above, and tracebacks (none belongs in a clean shutdown)."""
    return [line for line in log.splitlines() if line.startswith(("[FATAL]", "[ERROR]", "Traceback"))]


@pytest.mark.parametrize("module,output", [(LL_POLICY, "action"), (SELECTOR, "skill")])
def test_sigint_while_answering_a_flood_of_states_exits_zero_without_error_lines(maze, peer, tmp_path, module,
                                                                                 output):
    """SIGINT lands while the node is inside its state callback (it is kept busy): exit 0, promptly, with
    its shutdown summary and no FATAL/ERROR line (the EventsExecutor logs an exception that escapes a
    callback as FATAL, e.g. a KeyboardInterrupt or a publish on the context that SIGINT shut down)."""
    spec, skills_path, _sm = maze
    child = Child(node_cmd(module, f"skill_checkpoint:={skills_path}", "wait_for_subscribers:=1", "mode:=free_run",
                           "wait_for_weights:=false"), tmp_path / "node.log")
    p = peer("flood_peer", child)
    answers = p.actions if output == "action" else p.skills
    obs = make_env(TASK).reset(seed=0)[0]
    ticks = iter(range(10**9))

    def flooding(cond):
        """``cond``, checked after publishing 20 more states (faster than the node answers them)."""
        def check() -> bool:
            for _ in range(20):
                t = next(ticks)
                p.send_state(spec, t, 0, t, obs)
            return cond()
        return check

    try:
        p.listen(output)
        p.send_spec(spec)
        wait_matched(p, "state", 1, child)
        if output == "action":
            wait_matched(p, "skill", 1, child)
            p.pub["skill"].publish(skill_msg.encode(0, 0, H, np.full(NZ, 0.5, np.float32)))
        p.spin_until(flooding(lambda: len(answers) >= 50), 90, f"50 messages on {output}", child)
    finally:
        child.proc.send_signal(signal.SIGINT)
        p.spin_until(flooding(lambda: child.proc.poll() is not None), 30, "the node's exit after SIGINT")
        rc = child.wait(timeout=30)
    assert rc == 0, child.log
    assert "shutting down: " in child.log
    assert error_lines(child.log) == [], child.log


def test_sigint_while_waiting_for_the_simulation_exits_zero(tmp_path):
    child = Child(node_cmd(SELECTOR), tmp_path / "selector.log")
    child.wait_for_output("waiting for the environment description", 90)
    child.proc.send_signal(signal.SIGINT)
    assert child.wait(timeout=30) == 0, child.log
    assert error_lines(child.log) == [], child.log


@pytest.mark.parametrize("module,param,expected", [
    (SELECTOR, "mode:=fast", "skill_selector.mode' = 'fast': allowed one of 'lockstep', 'free_run'"),
    (SELECTOR, "algo:=sac", "skill_selector.algo' = 'sac': a flat algorithm has no high level"),
    (SELECTOR, "hl_policy_obs:=position", "skill_selector.hl_policy_obs' = 'position': allowed one of 'all', 'prior'"),
    (LL_POLICY, "actor_hidden:=[]", "ll_policy.actor_hidden' = []"),
    (LL_POLICY, "ll_policy_obs:=prior", "ll_policy.ll_policy_obs' = 'prior': allowed one of 'all', 'decoder'"),
    (LL_POLICY, "checkpoint:=/no/such/file.pt", "ll_policy.checkpoint' = '/no/such/file.pt'"),
    (TRAINER, "batch_size_ll:=0", "trainer.batch_size_ll' = 0: allowed int in [1, 65536]"),
    (TRAINER, "hl_critic_obs:=pos_x,,vel_x", "trainer.hl_critic_obs' = 'pos_x,,vel_x': expected 'all', 'agent_centric'"),
    (TRAINER, "ll_critic_obs:=all,pos_x", "trainer.ll_critic_obs' = 'all,pos_x': 'all' and 'agent_centric' stand alone"),
    (TRAINER, "skill_checkpoint:=/no/such/skills.pt", "trainer.skill_checkpoint' = '/no/such/skills.pt'"),
])
def test_bad_parameter_fails_at_startup_naming_it(tmp_path, module, param, expected):
    extra = ["wait_for_weights:=false"] if "checkpoint:=/no" in param and module != TRAINER else []
    child = Child(node_cmd(module, param, *extra), tmp_path / "node.log")
    rc = child.wait(timeout=90)
    assert rc == 2 and expected in child.log, child.log


def test_trainer_joins_by_tick_drops_unmatched_pieces_and_counts_bad_input(maze, peer, tmp_path):
    spec, skills_path, _sm = maze
    env = make_env(TASK, max_episode_steps=MAX_STEPS)
    child = Child(node_cmd(TRAINER, f"task:={TASK}", f"max_episode_steps:={MAX_STEPS}",
                           f"skill_checkpoint:={skills_path}", f"run_dir:={tmp_path / 'run'}",
                           "learning_starts:=1000", "total_steps:=100000", "join_timeout:=0.3",
                           "metrics_period:=0.1", "tensorboard:=false", "eval_interval:=0",
                           "checkpoint_interval:=0", "critic_hidden:=[16]", "policy_sync_interval:=50"),
                  tmp_path / "trainer.log")
    p = peer("trainer_peer", child, ready_text="up, mode=")
    weights = []
    p.node.create_subscription(UInt8MultiArray, topics.policy_weights("ll"),
                               lambda m: weights.append(weights_msg.decode(m, "ll")), qos.POLICY_WEIGHTS)
    try:
        for key in ("state", "action", "skill"):
            wait_matched(p, key, 1, child)
        p.spin_until(lambda: weights, 60, "the initial LL weights", child)
        assert (weights[0].version, weights[0].valid_until) == (0, 50)
        assert p.permits == []  # no permit before the simulation's env_spec matched the task
        # nothing comes: after IDLE_LOG_S (10 s) the node says what it has and what it waits for
        child.wait_for_output("s: env_spec not received, step_request none latched, permit -1, env step 0", 60)
        assert "] [trainer]: no state for 1" in child.log
        p.send_spec(spec)
        p.spin_until(lambda: p.permits and p.permits[-1] >= 0, 60, "the first step permit", child)
        obs = [env.reset(seed=episode_seed(0, 0))[0]]
        obs += [env.step(np.array([0.4, 0.4], np.float32))[0] for _ in range(6)]
        z = np.full(NZ, 0.25, np.float32)
        for t in range(7):  # ticks 0..6; the action of tick 2 never comes, tick 3's is another episode's
            p.send_state(spec, t, 0, t, obs[t], reward=0.0, seed=episode_seed(0, 0) if t == 0 else None)
            if t % H == 0:
                p.pub["skill"].publish(skill_msg.encode(t, 0, H, z))
            if t == 3:
                p.pub["action"].publish(action_msg.encode(3, 4, [0.4, 0.4]))
            if t != 2:
                p.pub["action"].publish(action_msg.encode(t, 0, [0.4, 0.4]))
        # bad input on every input topic
        bad = state_msg.encode(7, 0, 7, obs[0], spec.obs_labels)
        bad.position[3] = 0.5  # the seed field must be an integer
        p.pub["state"].publish(bad)
        p.pub["action"].publish(action_msg.encode(6, 0, [0.1, 0.2, 0.3]))
        p.pub["skill"].publish(skill_msg.encode(4, 0, H, np.zeros(NZ + 2)))
        p.spin_until(lambda: p.latest("train/join/missing_action") == 2 and p.latest("train/transitions/ll") == 4
                     and p.latest("train/dropped/state/malformed") == 1
                     and p.latest("train/dropped/action/malformed") == 1
                     and p.latest("train/dropped/action/duplicate") == 1
                     and p.latest("train/dropped/skill/malformed") == 1, 60, "trainer counters", child)
        p.pub["skill"].publish(skill_msg.encode(0, 0, H, z))  # every tick it serves is decided now: stale
        p.spin_until(lambda: p.latest("train/dropped/skill/stale") == 1, 60, "stale skill counter", child)
        # tick 2 and 3 lost their transitions: the skill of tick 0 is broken (its HL transition dropped)
        assert p.latest("train/transitions/hl_dropped") == 1 and p.latest("train/env_steps") == 6
        assert p.permits[-1] >= 5 and p.latest("train/foreign_episode_seeds") == 0
    finally:
        child.proc.send_signal(signal.SIGINT)
        rc = child.wait(timeout=30)
    assert rc == 0, child.log
    assert "/trainer up, mode=skill_critic" in child.log


def test_resumed_trainer_weights_act_on_any_state_until_the_first_state_anchors_them(maze, peer, tmp_path):
    """A resumed trainer cannot know where the simulation stands until it sees a state, and the first one
    it is sent can be lost while its subscription is matched. Its first weights must therefore let the
    policies act on whatever state the simulation holds (no ``valid_until``; a limit from a guessed anchor
    lay below it, and the policies waited for weights that only a seen state would bring: one action
    timeout). The first state it sees re-anchors them to the next sync point in the simulation's index."""
    steps = 100
    env = make_env(TASK, max_episode_steps=steps)
    spec, skills_path = env.spec, maze[1]
    common = (f"task:={TASK}", f"max_episode_steps:={steps}", f"skill_checkpoint:={skills_path}",
              f"run_dir:={tmp_path / 'run'}", "learning_starts:=1000", "join_timeout:=0.3", "metrics_period:=0.1",
              "tensorboard:=false", "eval_interval:=0", "eval_episodes:=1", "checkpoint_interval:=0",
              "critic_hidden:=[16]", "policy_sync_interval:=50", "resume:=true")
    z = np.full(NZ, 0.25, np.float32)

    def weights_of(p: Peer) -> list:
        got = []
        p.node.create_subscription(UInt8MultiArray, topics.policy_weights("ll"),
                                   lambda m: got.append(weights_msg.decode(m, "ll")), qos.POLICY_WEIGHTS)
        return got

    # a first trainer runs 20 env steps from a fresh simulation and exits with its checkpoint
    first = Child(node_cmd(TRAINER, *common, "total_steps:=20"), tmp_path / "first.log")
    try:
        p = peer("first_peer", first, ready_text="up, mode=")
        w1 = weights_of(p)
        for key in ("state", "action", "skill"):
            wait_matched(p, key, 1, first)
        p.spin_until(lambda: w1, 60, "the first trainer's weights", first)
        assert (w1[0].version, w1[0].valid_until) == (0, 50)  # a new run presumes a fresh simulation: exact
        p.send_spec(spec)
        obs, _ = env.reset(seed=episode_seed(0, 0))
        for t in range(21):
            p.send_state(spec, t, 0, t, obs, seed=episode_seed(0, 0) if t == 0 else None)
            if t % H == 0:
                p.pub["skill"].publish(skill_msg.encode(t, 0, H, z))
            p.pub["action"].publish(action_msg.encode(t, 0, [0.4, 0.4]))
            obs = env.step(np.array([0.4, 0.4], np.float32))[0]
            if 0 < t < 20:  # paced like a simulation: an unpaced burst can overwrite undelivered samples
                p.spin_until(lambda: p.latest("train/env_steps") >= t, 60, f"the trainer at env step {t}", first)
        assert first.wait(timeout=60) == 0, first.log
    finally:
        first.stop()  # a trainer left running would grant permits to the next tests' simulations
    assert "done: 20 env steps" in first.log, first.log

    # the restarted trainer: its simulation went on to tick 200 of episode 3 (env-step index 197)
    second = Child(node_cmd(TRAINER, *common, "total_steps:=1000"), tmp_path / "second.log")
    p2 = peer("second_peer", second, ready_text="up, mode=")
    w2 = weights_of(p2)
    try:
        for key in ("state", "action", "skill"):
            wait_matched(p2, key, 1, second)
        p2.spin_until(lambda: w2, 60, "the resumed trainer's weights", second)
        assert w2[0].version == 1 and w2[0].valid_until is None, w2[0]
        held = HeldWeights("ll", lambda: weights_msg.bytes_to_state_dict(w2[0].payload), lambda sd: None)
        assert held.offer(w2[0])[0] == APPLIED and held.ready_for(197, wait_for_weights=True)
        p2.send_spec(spec)
        p2.send_state(spec, 200, 3, 5, obs)  # mid-episode: no episode statistics, no transition
        p2.spin_until(lambda: len(w2) >= 2, 60, "the weights re-anchored at the first state", second)
        # valid up to the next sync point (env step 50 of the trainer's count, 30 after its 20)
        assert (w2[1].version, w2[1].valid_until) == (2, 197 + 30), w2[1]
        assert w2[1].session == w2[0].session != w1[0].session
    finally:
        second.proc.send_signal(signal.SIGINT)
        rc = second.wait(timeout=30)
    assert rc == 0, second.log
    assert "resuming at tick 200 (env-step index 197)" in second.log, second.log
    assert "not a fresh simulation" not in second.log
