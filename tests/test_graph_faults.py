"""Faults in the running node graph (sim_bridge, skill_selector, ll_policy, trainer as separate processes).

- malformed, non-finite and stale messages on every input topic of every node: counted, no crash, the
  run is unaffected (``step_permit`` has no malformed form on the wire: every UInt64 is a valid permit);
- the simulation reset in the middle of a skill: the skill restarts with the episode;
- a policy node killed and restarted gets the newest weights at once (TRANSIENT_LOCAL);
- the trainer killed (SIGKILL) and restarted mid-run resumes from its last checkpoint, while the policy
  nodes keep acting (non-gated) / while the gate holds the simulation (gated).

The graph is started as ``skill_critic_bringup train`` starts it (bringup.make_plan), tiny networks.
"""
from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest
import rclpy
import torch
from sensor_msgs.msg import JointState
from std_msgs.msg import Int64, String, UInt8MultiArray

from graph_helpers import Peer, write_tiny_skills
from msgs_py import DecodeError
from msgs_py import action as action_msg
from msgs_py import qos, topics
from msgs_py import reset as reset_msg
from msgs_py import skill as skill_msg
from msgs_py import state as state_msg
from msgs_py import weights as weights_msg
from sim_bridge import make_env
from skill_critic_ros import bringup, config
from skill_critic_ros.core.io import safe_torch_load
from skill_critic_ros.procman import ProcessGroup

TASK = "diagonal_maze"
TINY = ("learning_starts:=50", "hl_warmup_steps:=150", "batch_size_hl:=16", "batch_size_ll:=16",
        "critic_hidden:=[32, 32]", "eval_interval:=0", "eval_episodes:=1", "tensorboard:=false",
        "max_episode_steps:=200", "progress_interval_s:=0.0", "metrics_period:=0.2")
NODES = ("sim_bridge", "skill_selector", "ll_policy", "trainer")


@pytest.fixture(scope="module")
def spec():
    return make_env(TASK).spec


@pytest.fixture(scope="module")
def skills(tmp_path_factory, spec):
    return write_tiny_skills(tmp_path_factory.mktemp("skills") / "skills.pt", spec)  # H = 4, nz = 3


@pytest.fixture(scope="module")
def skills_h10(tmp_path_factory, spec):
    """A tiny Stage 1 model with H = 10, so a reset lands inside a skill whatever the message timing."""
    from skill_critic_ros.core.skills import SkillModel, SkillModelConfig, save_skill_checkpoint

    torch.manual_seed(0)
    cfg = SkillModelConfig.from_spec(spec, H=10, nz=3, encoder_hidden=16, decoder_hidden=(32, 32),
                                     prior_hidden=(32, 32))
    path = tmp_path_factory.mktemp("skills10") / "skills.pt"
    save_skill_checkpoint(path, SkillModel(cfg).eval(), {"env_spec": spec.to_dict()})
    return path


class Graph:
    """The four nodes of ``skill_critic_bringup train`` as children of the test (their logs under tmp)."""

    def __init__(self, tmp_path, skills, *params: str, tweak=None) -> None:
        argv = ["train", "--task", TASK, "--log-dir", str(tmp_path / "logs"), "-p", f"skill_checkpoint:={skills}",
                "-p", f"run_dir:={tmp_path / 'run'}"]
        for p in (*TINY, *params):
            argv += ["-p", p]
        self.plan = bringup.make_plan(bringup.parse_args(argv))
        if tweak is not None:
            tweak(self.plan)
        self.run_dir = tmp_path / "run"
        self.group = ProcessGroup(out=None, keep_lines=20000)

    def start(self, *names: str) -> None:
        """Start the named nodes (default: every node)."""
        for n in self.plan.nodes:
            if not names or n.name in names:
                self.group.start(self.plan.proc_spec(n))

    def exit_report(self, name: str, rc: int) -> str:
        """A node's exit code with the tail of its output (the message of a failed check)."""
        return f"{name} exited with {rc}:\n{self.group.output(name)[-4000:]}"

    def check_alive(self, *names: str) -> bool:
        for n in names or tuple(self.group.procs):
            rc = self.group.procs[n].popen.poll()
            if rc is not None:
                raise AssertionError(self.exit_report(n, rc))
        return False

    def wait_trainer_done(self, peer: Peer, timeout: float) -> None:
        t = self.group.procs["trainer"].popen

        def done() -> bool:
            self.check_alive(*(n for n in self.group.procs if n != "trainer"))
            return t.poll() is not None

        try:
            peer.spin_until(done, timeout, "the trainer to finish")
        except AssertionError as e:  # a stalled graph: the trainer's shutdown counters (or, hung, its stacks)
            self.group.stop("trainer", timeout=5.0)  # and every node's last metrics and lines
            last = {p: next((m for m in reversed(peer.metrics) if any(k.startswith(p) for k in m)), None)
                    for p in ("sim/", "train/", "skill_selector/", "ll_policy/")}
            raise AssertionError(f"{e}\nlast metrics: {last}\n" + "\n".join(
                f"--- {n} (last lines) ---\n{self.group.output(n)[-3000:]}" for n in self.group.procs)) from None
        assert t.returncode == 0, self.group.output("trainer")[-4000:]

    def stop(self) -> dict[str, int]:
        return self.group.stop_all(timeout=20)

    def exit_logs(self, codes: dict[str, int]) -> str:
        """exit_report of every node that did not exit with 0 (the message of a failed exit-code check)."""
        return "\n".join(self.exit_report(n, c) for n, c in codes.items() if c != 0)

    def final(self, name: str) -> dict[str, float]:
        """The counters of the node's shutdown summary (its last 'shutting down:' line)."""
        line = next(ln for ln in reversed(self.group.output(name).splitlines()) if "shutting down: " in ln)
        return {k: float(v) for k, v in (kv.split("=") for kv in line.split("shutting down: ", 1)[1].split(", "))}


@pytest.fixture
def peer():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    p = Peer("fault_peer", ctx)
    p.reset_pub = p.node.create_publisher(Int64, topics.RESET, qos.RESET)
    yield p
    p.close()
    rclpy.try_shutdown(context=ctx)


# ------------------------------------------------------------------------------ bad messages ---
def _bad_joint_state(msg, index: int, value: float):
    """A copy of a labelled-vector message with one value replaced (e.g. NaN)."""
    out = JointState()
    out.header = msg.header
    out.name = list(msg.name)
    pos = list(msg.position)
    pos[index] = value
    out.position = pos
    return out


def test_malformed_non_finite_and_stale_messages_on_every_input_are_counted(tmp_path, skills, spec, peer):
    total = 3000
    # One sync point only (the warm-up's end, step 150, before any injection): the weights topics keep one
    # message (depth 1), so a sync of the trainer's landing between a bad weights message and the policy
    # node taking it would replace the bad one unseen.
    g = Graph(tmp_path, skills, f"total_steps:={total}", f"policy_sync_interval:={10**6}")
    injected: list[int] = []

    def on_state(m) -> None:  # the peer hears its own bad states too: only well-formed ones trigger it
        try:
            s = state_msg.decode(m)
        except DecodeError:
            return
        inject(s)

    peer.node.create_subscription(JointState, topics.STATE, on_state, qos.STATE)
    peer.pub["env_spec"].publish(String(data="{not json"))  # latched: every node that starts gets it too
    readers = ("skill_selector", "ll_policy", "trainer")
    g.start(*readers)  # they wait for env_spec: ours (malformed) reaches them before sim_bridge's exists
    for n in readers:
        assert g.group.wait_for_line(n, lambda ln: "dropped malformed message on '/env_spec'" in ln, 60), \
            g.group.output(n)[-3000:]
    g.start("sim_bridge")

    readers_of = {"state": 3, "action": 2, "skill": 2, "hl": 1, "ll": 1}  # matched subscribers needed first
    matched_since: list[float] = []
    before: dict[str, float] = {}  # every counter just before the injection (from the metrics topic)

    def ready() -> bool:
        """Our publishers matched for 1.5 s (the writer sees a reader before the reader has matched it)."""
        if not matched_since:
            if all(peer.pub[k].get_subscription_count() >= n for k, n in readers_of.items()) \
                    and peer.reset_pub.get_subscription_count() >= 1:
                matched_since.append(time.monotonic())
            return False
        return time.monotonic() - matched_since[0] >= 1.5

    weights_drops = ("skill_selector/dropped/policy_weights/hl/malformed", "ll_policy/dropped/policy_weights/ll/malformed")

    def first_weights_counted() -> bool:
        """Both policy nodes have counted the first bad weights message (their metrics topic says so)."""
        return all(peer.latest(k, 0.0) >= before.get(k, 0.0) + 1 for k in weights_drops)

    def inject(s) -> None:
        if s.done or s.tick < 300 or len(injected) == 2 or (injected and s.tick < injected[0] + 20):
            return
        if not injected:
            if not ready():
                return
            for m in peer.metrics:
                before.update(m)
        elif not first_weights_counted():
            return  # the weights topics keep one message (depth 1): the second kind only once the first is taken
        injected.append(s.tick)
        if len(injected) == 2:
            good_payload = weights_msg.state_dict_to_bytes({"x": torch.zeros(1)})
            for pol, other in (("hl", "ll"), ("ll", "hl")):
                peer.pub[pol].publish(weights_msg.encode(other, 10**6, good_payload))  # the other policy's label
            return
        good = state_msg.encode(s.tick, s.episode, s.step, s.obs, spec.obs_labels)
        wrong_tag = state_msg.encode(s.tick, s.episode, s.step, s.obs, spec.obs_labels)
        wrong_tag.header.frame_id = "skill_critic_ros.state/0"
        for m in (wrong_tag, _bad_joint_state(good, len(state_msg.HEADER) + 3, math.nan), _bad_joint_state(good, 4, math.inf),
                  state_msg.encode(5, 0, 5, s.obs, spec.obs_labels)):  # ..., a stale state (tick 5)
            peer.pub["state"].publish(m)
        act = action_msg.encode(s.tick, s.episode, [0.1, 0.2])
        for m in (action_msg.encode(s.tick, s.episode, [0.1, 0.2, 0.3]), _bad_joint_state(act, 2, math.nan),
                  action_msg.encode(5, 0, [0.1, 0.2])):  # wrong size, NaN, stale
            peer.pub["action"].publish(m)
        sk = skill_msg.encode(s.tick, s.episode, 4, [0.1, 0.2, 0.3])
        for m in (skill_msg.encode(s.tick, s.episode, 4, [0.1, 0.2]), _bad_joint_state(sk, 3, math.inf),
                  skill_msg.encode(4, 0, 4, [0.1, 0.2, 0.3])):  # wrong nz, inf, stale
            peer.pub["skill"].publish(m)
        for pol in ("hl", "ll"):
            peer.pub[pol].publish(weights_msg.encode(pol, 10**6, b"not a torch file"))  # undecodable payload
        peer.reset_pub.publish(Int64(data=-5))  # neither a seed nor -1

    try:
        g.wait_trainer_done(peer, 120)
    finally:
        codes = g.stop()
    assert len(injected) == 2 and codes == {n: 0 for n in NODES}, g.exit_logs(codes)
    sim, sel, ll, tr = (g.final(n) for n in NODES)

    def dropped(final: dict, key: str) -> float:
        """Drops since just before the injection (start-up drops are not this test's subject)."""
        return final[key] - before.get(key, 0.0)

    # sim_bridge: action and reset
    assert (dropped(sim, "sim/dropped/action/malformed"), dropped(sim, "sim/dropped/action/stale")) == (2, 1)
    assert dropped(sim, "sim/dropped/reset/malformed") == 1 and sim["sim/reset_requests"] == 0
    # skill_selector: state, policy_weights/hl, env_spec (ours, latched before the node started)
    p = "skill_selector/dropped/"
    assert (dropped(sel, p + "state/malformed"), dropped(sel, p + "state/stale")) == (3, 1)
    assert dropped(sel, p + "policy_weights/hl/malformed") == 2 and sel[p + "env_spec/malformed"] == 1
    # ll_policy: state, skill, policy_weights/ll, env_spec
    p = "ll_policy/dropped/"
    assert (dropped(ll, p + "state/malformed"), dropped(ll, p + "state/stale")) == (3, 1)
    assert (dropped(ll, p + "skill/malformed"), dropped(ll, p + "skill/stale")) == (2, 1)
    assert dropped(ll, p + "policy_weights/ll/malformed") == 2 and ll[p + "env_spec/malformed"] == 1
    # trainer: state, action, skill, env_spec
    for topic in ("state", "action", "skill"):
        assert dropped(tr, f"train/dropped/{topic}/malformed") == (3 if topic == "state" else 2), topic
        assert dropped(tr, f"train/dropped/{topic}/stale") == 1, topic
    assert tr["train/dropped/env_spec/malformed"] == 1
    # and nothing else changed after the injection: no action timeout, the trainer waited for no piece
    # (it logs every tick it waits for), it trained to the end
    assert dropped(sim, "sim/action_timeouts") == 0 and tr["train/env_steps"] == total
    waited = [int(ln.split("missing piece of tick ")[1].split()[0]) for ln in g.group.output("trainer").splitlines()
              if "missing piece of tick " in ln]
    assert all(t < injected[0] for t in waited), (waited, injected)


# ------------------------------------------------------------------------- reset mid-skill ---
def test_a_reset_inside_a_skill_restarts_the_skill_with_the_episode(tmp_path, skills_h10, peer):
    H, total = 10, 500

    def wait_for_the_peer(plan) -> None:
        """Tick 0 only once the peer's state and skill subscriptions are matched too (under load its
        discovery can take longer than the first skills of episode 0)."""
        sim = plan.node("sim_bridge").params
        sim["wait_for_subscribers"] += 1
        selector_default = config.load_yaml_section(config.params_dir() / "skill_selector.yaml", "skill_selector")
        plan.node("skill_selector").params["wait_for_subscribers"] = selector_default["wait_for_subscribers"] + 1

    g = Graph(tmp_path, skills_h10, f"total_steps:={total}", "checkpoint_replay:=true", tweak=wait_for_the_peer)
    peer.listen("state", "skill", deep=True)  # every state and skill around the reset
    sent = []

    def reset_mid_skill(s) -> None:
        # k = 3..6 of a skill from step 120 on (the peer is not in the lockstep: under load it may miss a state)
        if not sent and s.episode == 0 and s.step >= 123 and 3 <= s.step % H <= 6:
            sent.append(s.step)
            peer.reset_pub.publish(reset_msg.encode(7))

    peer.on_state = reset_mid_skill
    g.start()
    try:
        g.wait_trainer_done(peer, 120)
        peer.spin_for_messages()
    finally:
        codes = g.stop()
    assert sent and codes == {n: 0 for n in NODES}, g.exit_logs(codes)
    states = peer.states
    first = next(s for s in states if s.episode == 1)
    last = next(s for s in states if s.tick == first.tick - 1)
    assert first.step == 0 and first.seed == 7 and not last.done  # abandoned, no terminal state
    # The reset was sent inside a skill and takes effect at the next tick boundary sim_bridge reaches; how
    # many ticks that is depends on the machine's load, so the checks below are made against the skill that
    # was actually cut (the one holding the abandoned state).
    assert last.step >= sent[0]
    ep0_skills = [sk.tick for sk in peer.skills if sk.episode == 0]
    assert max(ep0_skills) == last.tick - last.step % H  # no skill of episode 0 after the cut one
    new = next(sk for sk in peer.skills if sk.episode == 1)
    assert new.tick == first.tick  # the next skill starts at step 0 of the new episode
    tr = g.final("trainer")
    assert tr["train/episodes_abandoned"] == 1
    # the stored LL transitions: none joins the abandoned state with the new episode; the new episode's first
    # transition acts with k = 0 on the new skill
    data = safe_torch_load(g.run_dir / "checkpoint.pt")["learner"]["replay_ll"]["data"]
    obs, nxt, z, k = (data[c].numpy() for c in ("obs", "next_obs", "z", "k"))
    assert not any(np.array_equal(o, last.obs) and np.array_equal(n, first.obs) for o, n in zip(obs, nxt))
    (i,) = [j for j in range(len(obs)) if np.array_equal(obs[j], first.obs)]
    assert k[i] == 0 and np.array_equal(z[i], new.z)
    waited = [int(ln.split("missing piece of tick ")[1].split()[0]) for ln in g.group.output("trainer").splitlines()
              if "missing piece of tick " in ln]
    assert all(t < last.tick - 50 for t in waited), waited  # no piece went missing around the reset


# ----------------------------------------------------------------------- policy node restart ---
def test_a_restarted_policy_node_gets_the_newest_weights_at_once(tmp_path, skills, peer):
    """ll_policy is killed right after a weight sync and restarted: it acts again before the trainer has
    published anything newer, so the weights it acts with came from the latched topic (it acts only with
    weights from the topic). Sync points at 150 (the warm-up's end), 1500 and 3000: killed after the one at
    1500, the next is 1500 env steps away, which a graph without its LL policy (a 0.3 s action timeout per
    tick) needs minutes for, so however slowly the node restarts, newer weights cannot come first. The gap
    also covers the steps the graph still runs at full speed between the sync and the kill (the weights
    message and the kill take a moment under load: once ~585 steps, when the gap was 600)."""
    g = Graph(tmp_path, skills, "total_steps:=3000", "policy_sync_interval:=1500", "sim_bridge.action_timeout:=0.3")
    got: list[tuple[float, weights_msg.Weights]] = []
    peer.node.create_subscription(UInt8MultiArray, topics.policy_weights("ll"),
                                  lambda m: got.append((time.monotonic(), weights_msg.decode(m, "ll"))),
                                  qos.POLICY_WEIGHTS)
    peer.listen("action")
    g.start()
    try:
        peer.spin_until(lambda: g.check_alive() or any(w.version >= 2 for _, w in got), 90, "weights version 2")
        version = max(w.version for _, w in got)
        g.group.kill("ll_policy")
        killed_at = time.monotonic()
        n_actions = len(peer.actions)
        mark = g.group.line_count("ll_policy")
        g.group.restart("ll_policy")
        assert g.group.wait_for_line("ll_policy", lambda ln: "/ll_policy up" in ln, 60, after=mark)
        peer.spin_until(lambda: g.check_alive() or len(peer.actions) > n_actions, 60, "an action of the new ll_policy")
        first_action_at = time.monotonic()
        newer = [t for t, w in got if w.version > version]
        g.wait_trainer_done(peer, 120)
    finally:
        codes = g.stop()
    assert codes == {n: 0 for n in NODES}, g.exit_logs(codes)
    # acted before any newer weights existed (or no newer ones came at all before that action)
    assert not newer or min(newer) > first_action_at, (version, newer, killed_at, first_action_at)
    ll = g.final("ll_policy")
    assert ll["ll_policy/weights_version"] == g.final("trainer")["train/weights_version"]
    assert ll["ll_policy/no_weights"] == 0 and ll["ll_policy/actions_published"] > 0


# ------------------------------------------------------------------------------ trainer restart ---
def _kill_and_restart_trainer(g: Graph, peer: Peer, while_dead, settle_actions: int) -> dict:
    """SIGKILL the trainer once it has published weights newer than its checkpoint's (so the restarted
    trainer's first versions are not above the ones the policies hold) and ``settle_actions`` actions have
    followed them; wait for ``while_dead()`` (the rest of the graph, meanwhile); restart it (resume: true)
    and wait until it reports resuming from that checkpoint. Returns what the tests check."""
    ckpt = g.run_dir / "checkpoint.pt"
    weights: list[weights_msg.Weights] = []
    peer.node.create_subscription(UInt8MultiArray, topics.policy_weights("ll"),
                                  lambda m: weights.append(weights_msg.decode(m, "ll")), qos.POLICY_WEIGHTS)
    seen = [-1, -1]  # newest version seen, the checkpoint's version then

    def newer_than_checkpoint() -> bool:
        g.check_alive()
        if weights and weights[-1].version != seen[0] and ckpt.is_file():
            seen[:] = [weights[-1].version, safe_torch_load(ckpt)["weights_version"]]
        return seen[0] > seen[1] >= 0

    trainer = g.group.procs["trainer"].popen.pid  # its own process group (start_new_session)
    deadline = time.monotonic() + 120.0
    while True:
        peer.spin_until(newer_than_checkpoint, 90, "weights newer than the checkpoint's")
        n_then = len(peer.actions)  # with the gate, the kill is then mid-run, not mid-delivery of those weights
        peer.spin_until(lambda: g.check_alive() or len(peer.actions) >= n_then + settle_actions, 60, "more actions")
        # Frozen, the trainer writes no checkpoint between this check and the kill; a checkpoint written during
        # the settling actions may have caught up with the newest weights: then let it run on and wait again.
        os.killpg(trainer, signal.SIGSTOP)
        peer.spin_for_messages()  # weights already on the wire
        if max(w.version for w in weights) > safe_torch_load(ckpt)["weights_version"]:
            break
        os.killpg(trainer, signal.SIGCONT)
        seen[:] = [-1, -1]
        assert time.monotonic() < deadline, "every kill point found a checkpoint as new as the weights"
    g.group.kill("trainer")
    peer.spin_for_messages()
    saved = safe_torch_load(ckpt)
    out = {"ckpt_env_steps": int(saved["env_steps"]), "ckpt_version": saved["weights_version"],
           "dead_version": max(w.version for w in weights), "n_actions": len(peer.actions),
           "n_metrics": len(peer.metrics), "timeouts_at_kill": peer.latest("sim/action_timeouts", 0.0)}
    peer.spin_until(lambda: g.check_alive(*(n for n in NODES if n != "trainer")) or while_dead(out), 60,
                    "the graph while the trainer is dead")
    out["during"] = len(peer.actions) - out["n_actions"]
    mark = g.group.line_count("trainer")
    g.group.restart("trainer")
    assert g.group.wait_for_line("trainer", lambda ln: f"resumed at env step {out['ckpt_env_steps']}," in ln, 60,
                                 after=mark), g.group.output("trainer")[-3000:]
    return out


def _check_restarted_run(g: Graph, out: dict, total: int, gated: bool) -> None:
    """The restarted trainer finished the run; the policies adopted its weights at once and end with its last.
    Non-gated, states the trainer could not keep up with are lost, and with them the exact end: it stops at
    the first state at or past ``total``."""
    assert 300 <= out["ckpt_env_steps"] < total  # (non-gated: a lost state can carry it past 300)
    assert out["dead_version"] > out["ckpt_version"]  # the restarted trainer's versions start below the held one
    tr, sel, ll = g.final("trainer"), g.final("skill_selector"), g.final("ll_policy")
    final = int(safe_torch_load(g.run_dir / "checkpoint.pt")["env_steps"])
    assert tr["train/env_steps"] == final and (final == total if gated else final >= total)
    assert sel["skill_selector/weights_version"] == ll["ll_policy/weights_version"] == tr["train/weights_version"]
    # none of the restarted trainer's weights was refused as not newer than those of the dead one
    stale = [ln for n in ("skill_selector", "ll_policy") for ln in g.group.output(n).splitlines()
             if "dropped stale message on '/policy_weights" in ln]
    assert sel["skill_selector/dropped/policy_weights/hl/stale"] == 0, stale
    assert ll["ll_policy/dropped/policy_weights/ll/stale"] == 0, stale


def test_trainer_restart_non_gated_resumes_while_the_policies_keep_acting(tmp_path, skills, peer):
    # The simulation free-runs at 100 ticks/s; the policies act with what they hold. The run (1500 ticks)
    # lasts 15 s, so the kill (after the first checkpoint, ~4 s in) comes before the trainer finishes
    # even when a loaded machine delays this process by seconds (at 200 ticks/s it once came too late).
    def non_gated(plan) -> None:
        plan.node("sim_bridge").params.update(step_gate=False, mode="free_run", free_run_rate=100.0)
        for n in ("skill_selector", "ll_policy"):
            plan.node(n).params["mode"] = "free_run"

    total = 1500
    g = Graph(tmp_path, skills, f"total_steps:={total}", "checkpoint_interval:=300", "resume:=true", tweak=non_gated)
    peer.listen("action")
    g.start()
    try:  # the policies keep acting while the trainer is dead: 200 new actions (2 s of simulation)
        out = _kill_and_restart_trainer(g, peer, lambda o: len(peer.actions) - o["n_actions"] >= 200, 0)
        g.wait_trainer_done(peer, 120)
    finally:
        codes = g.stop()
    assert out["during"] >= 200
    assert codes == {n: 0 for n in NODES}, g.exit_logs(codes)
    _check_restarted_run(g, out, total, gated=False)


def test_trainer_restart_gated_holds_the_sim_then_resumes(tmp_path, skills, peer):
    """With the gate, the simulation holds at the dead trainer's last permit (no ticks, no timeouts, the
    policies idle) until the restarted trainer, told by ``step_request`` where it stands, grants more.

    sim_bridge's action timeout is 3 s here, and the hold is watched for longer than that, so a gate that
    let the watchdog step a held simulation would show; a CPU stall of a second or two on a loaded
    2-core CI machine (a fresh-clone run once saw one, right after the restart) is not a timeout."""
    total, timeout = 1500, 3.0
    g = Graph(tmp_path, skills, f"total_steps:={total}", "checkpoint_interval:=300", "resume:=true",
              f"sim_bridge.action_timeout:={timeout}")
    peer.listen("action")
    g.start()
    n_held = math.ceil((timeout + 0.5) / 0.2) + 1  # metrics_period 0.2 s (TINY)

    def held(o) -> bool:
        """sim_bridge reported the same tick in its metrics messages of the last timeout + 0.5 s since the kill."""
        sims = [m for m in peer.metrics[o["n_metrics"]:] if "sim/tick" in m]
        if len(sims) < n_held or len({m["sim/tick"] for m in sims[-n_held:]}) != 1:
            return False
        o["held_tick"], o["timeouts_held"] = sims[-1]["sim/tick"], sims[-1]["sim/action_timeouts"]
        return True

    try:
        out = _kill_and_restart_trainer(g, peer, held, 20)
        g.wait_trainer_done(peer, 120)
    finally:
        codes = g.stop()
    assert out["during"] <= 8  # at most the permit window that was granted before the kill
    assert codes == {n: 0 for n in NODES}, g.exit_logs(codes)
    _check_restarted_run(g, out, total, gated=True)
    # no action timeout from the kill on (start-up may cost a few: README, known limitations)
    timeouts = [ln for ln in g.group.output("sim_bridge").splitlines() if "no action within" in ln]
    assert out["timeouts_held"] == out["timeouts_at_kill"], (out, timeouts)
    assert g.final("sim_bridge")["sim/action_timeouts"] == out["timeouts_held"], (out, timeouts)
