# gym_bridge: serves one Gymnasium environment (Box action space) on the topic contract (docs/TOPICS.md).
# Schema, descriptions and allowed ranges: sim_bridge/gym_node.py (SCHEMA); `gym_bridge --help` lists them.
gym_bridge:
  ros__parameters:
    env_id: Pendulum-v1          # any registered Gymnasium id with a Box action space
    make_kwargs: "{}"            # JSON object of extra gymnasium.make arguments
    dt: 0.0                      # 0 = the env's own step time (Pendulum-v1: 0.05 s)
    max_episode_steps: 0         # 0 = the env's registered time limit (Pendulum-v1: 200)
    seed: 0                      # seed of the first reset (-1 = unseeded)
    episode_seeds: first         # first | derived (every episode seeded as the trainer's runner: training graph)
    action_timeout: 1.0          # s to wait for an action before applying zeros
    step_gate: false             # clock gate through the step_permit topic (the trainer's)
    wait_for_subscribers: 1      # subscribers on 'state' needed before tick 0
    metrics_period: 1.0          # s between counter messages on 'metrics' (0 = off)
    publish_clock: true          # publish /clock
    obs_labels: ""               # comma-separated; "" = obs_00, obs_01, ...
    agent_centric: ""            # comma-separated labels the skill priors read; "" = all of them
    obs_bound: 10.0              # bound used for unbounded observation elements
    action_scaling: true         # serve [-1, 1]^A (the policies' tanh range), mapped onto the env's box
