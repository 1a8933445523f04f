# Experiment "paired": the main comparison of issue 6 on Diagonal Maze, Skill-Critic against SPiRL, with
# both methods continuing ONE warm-up per seed. Skill-Critic's warm-up is SPiRL's bit for bit (BENCHMARKS.md,
# "Paired runs"), so SPiRL forks from Skill-Critic's warm-up checkpoint (train_main --fork-from; the fork
# continues with the HL alone and the LL at the decoder mean, exactly as a SPiRL run from step 0 does,
# tests/test_stage2_runner.py) and the two differ only in what follows the warm-up.
#
#   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --workers 2
#   .venv/bin/python benchmarks/report.py --experiment paired --budget xlong
name: paired
budgets_file: budgets.yaml
seeds: [0, 1, 2]
variants:
  - {name: skill_critic, task: diagonal_maze, algo: skill_critic, set: {warmup_checkpoint: true}}
  - {name: spirl, task: diagonal_maze, algo: spirl, fork_from: skill_critic}
  # Diagnostic of the alpha_z cause (BENCHMARKS.md, "Results: paired"): the same pair with the HL's target
  # divergence delta_z = 10 nats from step 0 (default 1, the reference's maze value). Before the first reward
  # alpha_z collapses and the HL finds the route far from the skill prior (KL_z 4-50); dual descent back to
  # delta_z = 1 then takes the route away. Here both methods may stay 10 nats from the prior, warm-up included.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --variants skill_critic_dz10 spirl_dz10
  - {name: skill_critic_dz10, task: diagonal_maze, algo: skill_critic, set: {warmup_checkpoint: true, delta_z: 10.0}}
  - {name: spirl_dz10, task: diagonal_maze, algo: spirl, fork_from: skill_critic_dz10, set: {delta_z: 10.0}}
  # The HL critic's divergence on seeds 3 and 4 at delta_z = 10 (Q^z up to 37,000 and 4,000 in the warm-up;
  # the largest return is 1,000): the same pair with every Bellman target clipped at the largest achievable
  # return (max_step_reward: 1, as in clip.yaml; a diagnostic, not the paper). On seeds 0-2 of the *_dz10
  # pair the mean Q^z stays below the bound, so the clip can bind there only on single targets.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --seeds 3 4 --variants skill_critic_dz10_clip spirl_dz10_clip
  # Seeds 0, 1, 2 and 4 ran later on an AMD EPYC, from another Stage 1 build
  # (report with --out benchmarks/results/paired-xlong-amd --no-md). Seeds 0-2 of the Intel build ran on
  # 2026-12-19 from a bit-identical rebuild, archived: add
  #   --stage1-skills benchmarks/results/stage1-medium-4bcfd96f/skills.pt
  # to continue that build without pretraining.
  - {name: skill_critic_dz10_clip, task: diagonal_maze, algo: skill_critic,
     set: {warmup_checkpoint: true, delta_z: 10.0, max_step_reward: 1.0}}
  - {name: spirl_dz10_clip, task: diagonal_maze, algo: spirl, fork_from: skill_critic_dz10_clip,
     set: {delta_z: 10.0, max_step_reward: 1.0}}
  # Diagnostic of the co-adaptation seen on seed 4 of the Intel build (BENCHMARKS.md, the part on seed 4):
  # Skill-Critic from the same warm-up checkpoint with the LL held closer to the action prior (delta_a 40
  # instead of the reference 80; the LL sat 67-94 nats from the prior). One fork of the clipped pair's warm-up.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --seeds 4 --variants skill_critic_dz10_clip_da40 --stage1-skills benchmarks/results/stage1-medium-4bcfd96f/skills.pt
  # delta_z = 3 (between the reference's 1 and the diagnostic 10), targets clipped: is 10 needed?
  - {name: skill_critic_dz3_clip, task: diagonal_maze, algo: skill_critic,
     set: {warmup_checkpoint: true, delta_z: 3.0, max_step_reward: 1.0}}
  - {name: spirl_dz3_clip, task: diagonal_maze, algo: spirl, fork_from: skill_critic_dz3_clip,
     set: {delta_z: 3.0, max_step_reward: 1.0}}
  # delta_z = 1 (the reference's) with the targets clipped: the other half of the two diagnostic settings.
  # On seeds 0 and 1 of the unclipped pair the mean Q^z stays near 110-120 (bound 1,000); on seeds 2 and 3
  # it diverges (2,000 and 45,000), so there the clip alone is tested against delta_z = 1.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --seeds 2 3 4 --variants skill_critic_dz1_clip spirl_dz1_clip --stage1-skills benchmarks/results/stage1-medium-4bcfd96f/skills.pt
  # Result (BENCHMARKS.md, "Results: delta_z = 1 with clipped targets"): no divergence, but at 1M Skill-Critic is
  # below SPiRL on seeds 2-4; continued with --set total_steps=1500000 in a copy of the runs. Seeds 0 and 1 ran
  # later (AMD EPYC) with --seeds 0 1: 0 against 0 at 1M on both, above SPiRL at 1.5M, as seeds 2-4.
  - {name: skill_critic_dz1_clip, task: diagonal_maze, algo: skill_critic,
     set: {warmup_checkpoint: true, delta_z: 1.0, max_step_reward: 1.0}}
  - {name: spirl_dz1_clip, task: diagonal_maze, algo: spirl, fork_from: skill_critic_dz1_clip,
     set: {delta_z: 1.0, max_step_reward: 1.0}}
  - {name: skill_critic_dz10_clip_da40, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_dz10_clip,
     set: {delta_z: 10.0, max_step_reward: 1.0, delta_a: 40.0}}
  # The paper's LL ablations of Fig. 7 (Diagonal Maze, after the HL warm-up) at the budget where Skill-Critic
  # reaches the goal here: forks of the clipped pair's warm-up with one LL setting changed each (the default is
  # skill_critic_dz10_clip: action prior, log sigma_a -3, delta_a 80; the second delta_a is the da40 variant
  # above). Same diagnostic HL settings as their source, so these compare LL settings, not the reference's HL.
  # (The Q^a-target ablation, Fig. 6, is the paper's on Curvy Tunnel: ablations.yaml.)
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --seeds 0 1 2 --variants skill_critic_dz10_clip_uniform skill_critic_dz10_clip_lsa_m1 skill_critic_dz10_clip_lsa_m5 skill_critic_dz10_clip_da40 --stage1-skills benchmarks/results/stage1-medium-4bcfd96f/skills.pt
  - {name: skill_critic_dz10_clip_qa_indep, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_dz10_clip,
     set: {delta_z: 10.0, max_step_reward: 1.0, qa_target: independent}}
  - {name: skill_critic_dz10_clip_uniform, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_dz10_clip,
     set: {delta_z: 10.0, max_step_reward: 1.0, ll_prior: uniform}}
  - {name: skill_critic_dz10_clip_lsa_m1, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_dz10_clip,
     set: {delta_z: 10.0, max_step_reward: 1.0, log_sigma_a: -1.0}}
  - {name: skill_critic_dz10_clip_lsa_m5, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_dz10_clip,
     set: {delta_z: 10.0, max_step_reward: 1.0, log_sigma_a: -5.0}}
  # What the HL reads, as in the reference code (BENCHMARKS.md, "Results: what the HL reads"): there pi_z reads only
  # the skill prior's agent-centric input (the image) and Q^z only the state (position and velocity); here by
  # default both read every observation. The reference's other HL settings (delta_z = 1, no target clip).
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --seeds 2 3 --variants skill_critic_refobs spirl_refobs --stage1-skills benchmarks/results/stage1-medium-4bcfd96f/skills.pt
  # (the warm-up diagnostic: --variants skill_critic skill_critic_refobs skill_critic_refcritic --set total_steps=400000)
  # refobs: both as the reference; refcritic: only Q^z as the reference (pi_z reads everything).
  # Result (seeds 2 and 3): the warm-up divergence mostly goes (seed 3: mean Q^z 24,562 -> 73 at 400k, most of it
  # through the critic's inputs), but neither warm-up finds the route: 0 against 0 at 1M on both seeds.
  # Seeds 0, 1 and 4 (--seeds 0 / --seeds 1 4): 772 against 0 on seed 0, 0 against 0 on seeds 1 and 4.
  - {name: skill_critic_refobs, task: diagonal_maze, algo: skill_critic,
     set: &refobs_src {warmup_checkpoint: true, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y"}}
  - {name: spirl_refobs, task: diagonal_maze, algo: spirl, fork_from: skill_critic_refobs,
     set: {hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y"}}
  # ... with the paper's 1M + 1M schedule: the warm-up of skill_critic_refobs (500k) extended to 1M (a fork that
  # continues it with the longer hl_warmup_steps: bit for bit the run with a 1M warm-up from step 0), then 1M
  # joint steps; SPiRL continues that 1M warm-up (a fork of the fork). skill_critic_refobs, left out of --variants,
  # runs to its 500k fork point only:
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --seeds 1 4 --variants skill_critic_refobs_w1m spirl_refobs_w1m --stage1-skills benchmarks/results/stage1-medium-4bcfd96f/skills.pt --workers 4
  # Result (BENCHMARKS.md, "Results: the reference settings with the paper's 1M + 1M"): seeds 0 and 1, Skill-Critic
  # 886 and 972 against SPiRL's 0 (20 of 20 episodes at the goal); seeds 2, 3 and 4, 0 against 0.
  # On the 85k Stage 1 build (--budget xlong_data85k --stage1-skills benchmarks/results/stage1-data85k-f16cb97d/skills.pt
  # --stage1-demos <its 85k demos.h5>): all five seeds hold, 904 / 918 / 1,033 / 916 / 894 against 0 on each.
  - {name: skill_critic_refobs_w1m, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs,
     set: &refobs_w1m_src {warmup_checkpoint: true, hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior,
           hl_critic_obs: "pos_x,pos_y,vel_x,vel_y"}}
  - {name: spirl_refobs_w1m, task: diagonal_maze, algo: spirl, fork_from: skill_critic_refobs_w1m,
     set: &refobs_w1m {hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y"}}
  # The paper's LL ablations of Fig. 7 as the paper runs them: forks of the 1M warm-up of skill_critic_refobs_w1m
  # (the reference's HL settings), then 1M joint steps with one LL setting changed (default: action prior,
  # log sigma_a -3, delta_a 80). On the 85k Stage 1 build, where that warm-up meets the goal 35-39 times and the
  # default holds on all five seeds; the xlong forks above start from a 500k warm-up with diagnostic HL settings.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong_data85k --seeds 0 1 --root runs/h85k --variants skill_critic_refobs_w1m_uniform skill_critic_refobs_w1m_lsa_m1 --stage1-skills benchmarks/results/stage1-data85k-f16cb97d/skills.pt --stage1-demos <its 85k demos.h5>
  # Result on seed 0 (BENCHMARKS.md, "Results: the paper's LL ablations as the paper runs them"): uniform 0, lsa_m1 0,
  # lsa_m5 0, da40 934, qa_indep 0, against the default's 904 (final deterministic policy, 20 episodes); seed 1:
  # uniform 0, lsa_m1 192 (sampled: 1,223, 20 of 20), lsa_m5 0, da40 905, qa_indep 0, against 918; seed 2: uniform 0,
  # lsa_m1 0, lsa_m5 0, da40 976, qa_indep 0, against 1,033; seed 3: uniform 0, lsa_m1 0, da40 962, qa_indep 0, against 916.
  - {name: skill_critic_refobs_w1m_uniform, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs_w1m,
     set: {hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y",
           ll_prior: uniform}}
  - {name: skill_critic_refobs_w1m_lsa_m1, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs_w1m,
     set: {hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y",
           log_sigma_a: -1.0}}
  - {name: skill_critic_refobs_w1m_lsa_m5, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs_w1m,
     set: {hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y",
           log_sigma_a: -5.0}}
  - {name: skill_critic_refobs_w1m_da40, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs_w1m,
     set: {hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y",
           delta_a: 40.0}}
  # ... and the Q^a-target ablation of Fig. 6 the same way (the paper runs it on Curvy Tunnel: ablations.yaml):
  # eq. Qatau (bootstrap from Q^a) at every step instead of eq. Qat (from Q^z) upon arrival at a new skill.
  - {name: skill_critic_refobs_w1m_qa_indep, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs_w1m,
     set: &refobs_w1m_qa_indep {hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y",
           qa_target: independent}}
  # Control (fork.yaml's sc_fork_ll_frozen at this scale): the same fork, but the LL policy is never trained in the
  # 1M joint steps (ll_policy_delay_steps = the joint phase: Q^a learns, pi_a stays the decoder and acts with its
  # sigma_a noise, alpha_a held). It separates what the LL learns from what its exploration noise alone does to the
  # HL's data; SPiRL continues the same warm-up with the decoder mean.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong_data85k --seeds 0 1 2 --workers 3 --root runs/h85k --variants skill_critic_refobs_w1m_ll_frozen --stage1-skills benchmarks/results/stage1-data85k-f16cb97d/skills.pt --archive benchmarks/results/paired-ref-1m1m-data85k-ll-ablations
  # (and --seeds 3 4 the same.) Result on seeds 0-4: 0 on every seed (0 of 20 fixed episodes), SPiRL's result and route,
  # against the default's 904 / 918 / 1,033 / 916 / 894 (BENCHMARKS.md, "The control").
  - {name: skill_critic_refobs_w1m_ll_frozen, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs_w1m,
     set: {hl_warmup_steps: 1000000, total_steps: 2000000, hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y",
           ll_policy_delay_steps: 1000000}}
  # The paper's other baselines at the same 1M + 1M schedule on the same build (Fig. 3 of the paper: SAC and BC+SAC
  # never reach the goal; ReSkill reaches it and then loses it). SAC and BC+SAC are flat, with no HL and no warm-up:
  # 2M env steps from step 0 (BC+SAC first clones the budget's demonstrations). ReSkill continues the same 1M HL
  # warm-up as the two above (its warm-up is Skill-Critic's bit for bit: the HL alone, the LL at the decoder mean;
  # tests/test_stage2_runner.py), then trains its residual LL policy for 1M steps with the HL.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong_data85k --seeds 4 --root runs/h85k --variants reskill_refobs_w1m sac_2m bc_sac_2m --stage1-skills benchmarks/results/stage1-data85k-f16cb97d/skills.pt
  # Result on seeds 2, 3 and 4 (BENCHMARKS.md, "Results: ReSkill, SAC and BC+SAC at 1M + 1M"): ReSkill reaches the goal
  # in the joint phase (evaluations up to 173, 371 and 313) and loses it, 0 of 20 fixed episodes at 2M on all three; SAC
  # and BC+SAC never reach it in 2M steps.
  - {name: reskill_refobs_w1m, task: diagonal_maze, algo: reskill, fork_from: skill_critic_refobs_w1m, set: *refobs_w1m}
  - {name: sac_2m, task: diagonal_maze, algo: sac, set: &flat_2m {total_steps: 2000000}}
  - {name: bc_sac_2m, task: diagonal_maze, algo: bc_sac, set: *flat_2m}
  # All five at the same 1M + 1M schedule on Curvy Tunnel (the paper's maze results, Fig. 3, show both tasks), from the same shared Stage 1
  # build: the five variants above (and the 500k source) with the same settings (the YAML anchors), task
  # curvy_tunnel, named tunnel_<the maze variant> so that every command above keeps planning what it did. The
  # tunnel's own warm-up: tunnel_skill_critic_refobs to its 500k fork point, extended to 1M, then the forks.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong_data85k --seeds 0 1 2 --root runs/h85k --variants tunnel_skill_critic_refobs_w1m tunnel_spirl_refobs_w1m tunnel_reskill_refobs_w1m tunnel_sac_2m tunnel_bc_sac_2m --stage1-skills benchmarks/results/stage1-data85k-f16cb97d/skills.pt
  # Result on seeds 0 and 1 (BENCHMARKS.md, "Results: Curvy Tunnel at 1M + 1M"): Skill-Critic and SPiRL both reach the
  # goal in 20 of 20 fixed episodes, Skill-Critic at step 848 and 885, SPiRL at 1,401 and 1,469 (1,410 and 1,467 at the
  # 1M fork point); returns 1,153 and 1,116 against 600 and 482. Skill-Critic seed 2: step 972 (1,466 at the fork).
  # ReSkill seed 0: 20 of 20 at the goal, at step 1,343, on SPiRL's route (it does not lose the goal as on the maze).
  - {name: tunnel_skill_critic_refobs, task: curvy_tunnel, algo: skill_critic, set: *refobs_src}
  - {name: tunnel_skill_critic_refobs_w1m, task: curvy_tunnel, algo: skill_critic, fork_from: tunnel_skill_critic_refobs,
     set: *refobs_w1m_src}
  - {name: tunnel_spirl_refobs_w1m, task: curvy_tunnel, algo: spirl, fork_from: tunnel_skill_critic_refobs_w1m,
     set: *refobs_w1m}
  - {name: tunnel_reskill_refobs_w1m, task: curvy_tunnel, algo: reskill, fork_from: tunnel_skill_critic_refobs_w1m,
     set: *refobs_w1m}
  - {name: tunnel_sac_2m, task: curvy_tunnel, algo: sac, set: *flat_2m}
  - {name: tunnel_bc_sac_2m, task: curvy_tunnel, algo: bc_sac, set: *flat_2m}
  # The paper's Fig. 6, the Q^a-target ablation, is on Curvy Tunnel after a 1M warm-up (3 seeds): the maze's
  # skill_critic_refobs_w1m_qa_indep the same way, a fork of the tunnel's 1M warm-up (compare tunnel_skill_critic_refobs_w1m).
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong_data85k --seeds 0 1 2 --root runs/h85k --variants tunnel_skill_critic_refobs_w1m_qa_indep --stage1-skills benchmarks/results/stage1-data85k-f16cb97d/skills.pt
  - {name: tunnel_skill_critic_refobs_w1m_qa_indep, task: curvy_tunnel, algo: skill_critic,
     fork_from: tunnel_skill_critic_refobs_w1m, set: *refobs_w1m_qa_indep}
  - {name: skill_critic_refcritic, task: diagonal_maze, algo: skill_critic,
     set: {warmup_checkpoint: true, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y"}}
  - {name: spirl_refcritic, task: diagonal_maze, algo: spirl, fork_from: skill_critic_refcritic,
     set: {hl_critic_obs: "pos_x,pos_y,vel_x,vel_y"}}
  # ... and what the LL reads, as in the reference code: its pi_a is the decoder on the decoder's own
  # (agent-centric) inputs, its Q^a reads the state (position and velocity) with z, k and a; here by default
  # both read every observation. A fork of skill_critic_refobs's warm-up (the LL does nothing in the warm-up),
  # so with skill_critic_refobs and spirl_refobs it shows what the LL inputs change after the same warm-up.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --seeds 2 3 --variants skill_critic_refall --stage1-skills benchmarks/results/stage1-medium-4bcfd96f/skills.pt
  # Result (seeds 2 and 3, BENCHMARKS.md, "Results: what the LL reads"): no route either; 0 of 20 at 1M on both.
  # Seeds 0, 1 and 4: 0 of 20 on each (seed 1 met the goal in 6 training episodes after 800k).
  - {name: skill_critic_refall, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_refobs,
     set: {hl_policy_obs: prior, hl_critic_obs: "pos_x,pos_y,vel_x,vel_y", ll_policy_obs: decoder,
           ll_critic_obs: "pos_x,pos_y,vel_x,vel_y"}}
