# @package _global_
# Stage 3 (goal3d) recipe, beyond the paper: all four channels, random goals in a +-2 m box.
# PPO as it is (`quad-mj train algo=ppo task=goal3d profile=fast3d`), DDPG, TD3 and SAC through the
# per_algo block below; docs/results.md has what each reaches, with seeds and wall times. What it
# uses, and why:
# * a decision every 10 control periods (env.action_repeat, docs/tasks.md);
# * the rotor speeds in the observation (the motor-lag state);
# * the named reward variant crash_penalty, sized for 50 ms decisions (fast3d_sac.yaml says how);
# * network.action_limit: the policy commands at most 20 % of the full torque scale (the task
#   is unchanged; the baseline controller uses under 5 % of it 90 % of the time). Exploration
#   at full torque tumbles the drone;
# * env.position_error_clip 1 m (a named observation variant, docs/tasks.md): a far goal looks
#   like one 1 m away in its direction, so what is learnt near goals carries to far ones;
# * train.curriculum on goal distance, over env steps: goals start at 1/10 of their distance
#   from the start and would reach the task's own after 3M decisions; with lr 1e-3 the Stage 3
#   criterion is met after about 0.7M (goal scale about 0.3): the 1 m clip carries it to the
#   full goals;
# * PPO with 128 drones, 64 decisions each per iteration (8192 per batch), minibatches of 1024,
#   10 epochs, lr 1e-3, collected by one worker process while the trainer learns (async);
# * the Stage 3 criterion checked in training (100 goals of the eval seed, >= 90 % held, no
#   crash), stopping at the first evaluation that meets it.
# Tuning (Dec 2026, seeds 10-12 only, 2-core machine shared with other jobs):
# time to the criterion went from > 480 s (seed 10, not met; in-process, lr 3e-4, the recipe
# before) to 63-92 s (seeds 10-12, 0.69-0.71M decisions, held-out 96-100 %).
env:
  num_envs: 128        # 256 drones x 32 decisions (same 8192 batch): 0.70M decisions, as 128 x 64 (seed 10)
  crash_penalty: -10000.0
  rotor_speed_observation: true
  action_repeat: 10
  position_error_clip: 1.0
algo:
  steps_per_env: 64
  minibatch_size: 1024
  epochs: 10           # 5 epochs: 0.99M decisions instead of 0.70M (seed 10), as fast in wall time: kept 10
collector:
  frames_per_batch: 256
  init_random_frames: 16384
  # async: the env in one worker process collecting the next batch while this one learns (both
  # cores busy; not bit-reproducible). At lr 3e-4 it met the criterion at 1.20M / 1.38M / 1.47M
  # decisions (seeds 10 / 11 / 12, 187-254 s) where in-process needed > 4.9M (seed 10, not met in
  # 480 s) and 1.91M (seed 11, 323 s). Its speed-up shrinks when the other core is taken by other
  # jobs: 4.5-6k decisions/s at load average 3-4, 8-11k at 1-2.
  backend: async
optim:
  lr: 1.0e-3           # seeds 10/11/12 met the criterion after 1.20/1.38/1.47M decisions at 3e-4,
                       # 0.96/0.93/1.11M at 6e-4, 0.70/0.69/0.71M at 1e-3; 2e-3 (seed 10): 1.30M,
                       # no crashes from 0.75M but every goal missed by 0.15-0.28 m until 1.2M
  gamma: 0.99
  batch_size: 256
  utd_ratio: 0.25
  reward_scale: 0.001
  # compile: false     # torch.compile (seed 10, lr 1e-3): 0.70M decisions in 87 s against 90 s without; not worth its warm-up here
network:
  hidden_sizes: [128, 128]
  action_limit: [1.0, 0.2, 0.2, 0.2]
  # The value function sees the privileged state (true kinematics, rotor speeds, previous action;
  # docs/sim2real.md). Time to the criterion is about the same: seeds 10 / 11 met it after 0.60M /
  # 0.61M decisions (without: 0.70M / 0.69M), the matrix seeds 0-4 in a median 65 s (without: 59 s,
  # both at load 2-2.7). Trained on past the criterion (train.stop_on_success=false), it holds its
  # goals within millimetres (docs/results.md, "precision").
  asymmetric_critic: true
train:
  episodes: 1000000
  max_minutes: 20      # a cap: the criterion is met after 1-2 minutes of a free machine, 3-5 of a busy one
  stop_on_success: true    # stop at the first evaluation that meets the Stage 3 criterion
  success_final_error: 0.10
  success_rate: 0.9    # the Stage 3 criterion in training: >= 90 % of eval.rollouts goals held, no crash
  curriculum: {goal_scale_from: 0.1, env_steps: 3000000}   # 1.5M (lr 3e-4, seed 10): every evaluation still crashed at 1.8M
eval:
  rollouts: 100        # 100 goals of eval.seed (12345): 1.4 CPU-s per evaluation, less early (crashed flights end)
  every_episodes: 500  # every 9-18 s of training at 128 drones (2000: every 25-55 s, finding the solve up to a minute late)
per_algo:
  # The off-policy methods on Stage 3 (docs/results.md: with this block DDPG met the criterion on
  # seeds 0-4 in 378-654 s (Dec 15 host), TD3 on 4 of seeds 0-4 in 20 minutes (88-98 % of the
  # held-out goals held), SAC on 5 of seeds 0-4 with its cheaper critics): 32 drones in this process (their updates,
  # not the env, bound the run), the curriculum over 1M decisions (about what they collect in 10
  # minutes), a critic that sees the privileged state, inputs normalized inside the networks,
  # 3-step returns and wider LayerNorm critics (each a named option, docs/training.md; one at a
  # time, experiments/recipes/offpolicy3d_ablation.sh on tuning seed 10: only the 3-step returns
  # were needed alone, and the [128, 128] critics without LayerNorm made 1.9x the decisions in
  # the same 15 minutes; not changed on one seed), and torch on every core (train.threads: all;
  # TD3's updates run 1.29x faster on two threads than on one, benchmarks/bench_offpolicy3d.py,
  # and the run is the same to the bit).
  ddpg: &offpolicy3d
    env: {num_envs: 32}
    collector: {backend: inprocess}
    train: {curriculum: {goal_scale_from: 0.1, env_steps: 1000000}, threads: all}
    eval: {every_episodes: 200}
    network: {asymmetric_critic: true, observation_norm: true, critic_hidden_sizes: [256, 256],
              critic_layer_norm: true}
    optim: {n_steps: 3}
  td3:                 # the same block, and TD3's target smoothing noise in units of each entry's
                       # range of the actor (seed 0: every evaluation crashed for 697 s with it in units
                       # of [-1, 1]; with it, 92 % of the held-out goals held, none crashed at 19 min)
    <<: *offpolicy3d
    algo: {policy_noise_relative: true}
  sac:                 # the same block with [128, 128] critics and no LayerNorm: 2.1x the updates per
                       # second (benchmarks/bench_offpolicy3d.py, one thread: 152 against 71); on tuning
                       # seeds 10 and 11 (two runs at a time, one thread each) the criterion at 1087 s and
                       # 839 s, then on seeds 0-4 at 849-1089 s (5/5; the block's LayerNorm critics: 2/5)
    <<: *offpolicy3d
    network: {asymmetric_critic: true, observation_norm: true, critic_hidden_sizes: [128, 128],
              critic_layer_norm: false}
