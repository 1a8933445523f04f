# Stage 1 (skill embedding, skill prior, action prior) -- defaults of `ros2 run skill_critic_ros pretrain`
# and `python -m skill_critic_ros.pretrain_main`. Schema with ranges: skill_critic_ros/core/pretrain.py.
pretrain:
  ros__parameters:
    dataset: data/demos.h5            # demonstrations (sim_bridge.dataset HDF5)
    output_dir: runs/pretrain         # skills.pt, metrics.csv, TensorBoard events
    seed: 0
    H: 10                             # skill horizon (actions per skill)
    nz: 10                            # skill latent size
    z_bound: 2.0                      # z = z_bound * tanh(u / z_bound); 0 disables the squash
    log_sigma_a: -3.0                 # action prior N(g(s, z, k), exp(log_sigma_a)), pre-tanh space
    beta: 0.01                        # weight of KL(q(u | a) || N(0, I)) (maze value of the reference)
    prior_loss: kl                    # kl: KL(q_detached || p); nll: -log p(u_detached)
    prior_weight: 1.0
    encoder_units: 128                # one LSTM layer
    encoder_uses_states: true         # q(u | s_0..H-1, a_0..H-1) as in the paper (SkiLD); false = actions only (SPiRL)
    decoder_layers: 4
    decoder_units: 128
    prior_layers: 6
    prior_units: 128
    activation: leaky_relu            # LeakyReLU(0.2) as the reference
    features: agent_centric           # decoder and prior read velocity + ranges, never the position
    optimizer: radam
    lr: 0.001
    batch_size: 128
    epochs: 10
    steps_per_epoch: 0                # 0 = one full pass over the training windows
    val_fraction: 0.1                 # held-out EPISODES
    val_windows: 4096
    num_threads: 1
    progress: true
