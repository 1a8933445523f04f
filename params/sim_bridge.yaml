# sim_bridge: serves one environment on the topic contract (docs/TOPICS.md). Schema, descriptions and
# allowed ranges: sim_bridge/node.py (SCHEMA); `sim_bridge --help` lists them.
sim_bridge:
  ros__parameters:
    task: diagonal_maze          # registered task name or a layout .txt path
    mode: lockstep               # lockstep | free_run
    dt: 0.01                     # simulated s per tick: the maze's MuJoCo timestep, one physics step per tick
    max_episode_steps: 0         # 0 = the env's own limit (2000 for the mazes)
    seed: 0                      # seed of the first reset (-1 = unseeded)
    episode_seeds: first         # first | derived (every episode seeded as the trainer's runner: training graph)
    action_timeout: 1.0          # lockstep: s to wait for an action before applying zeros
    free_run_rate: 100.0         # free_run: ticks per wall second (100 = real time at dt 0.01)
    step_gate: false             # clock gate through the step_permit topic (the trainer's, later)
    wait_for_subscribers: 1      # subscribers on 'state' needed before tick 0
    metrics_period: 1.0          # s between counter messages on 'metrics' (0 = off)
    publish_clock: true          # publish /clock
