# @package _global_
# What reaches the same evaluation quality in the least wall time on 2 CPU cores
# (docs/training.md: what differs from `paper` and why). One recipe for the stage, shared by all
# four algorithms; per_algo holds what only one algorithm reads.
# Retuned on seeds 10-14 (train.max_minutes=3, one run at a time, another training campaign
# and a test suite on the other core: load average 1-3.8 on the 2 cores). The numbers below
# are time to the stage criterion (wall s of training); "old" is this profile before the
# retune (action_repeat 1, crash_penalty -1000, utd 1/16, reward_scale 0.01, eval every 100).
# Old: PPO seeds 10/11/12 18/39/76 s; DDPG seeds 0/1 47/38 s; TD3 seeds 0/1 113 s / unsolved
# (every evaluation crashed for 3 min); SAC seeds 0/1 172/178 s.
# This profile: PPO 2.8-6.0 s (seeds 10-14); DDPG 8-26 s, TD3 12-37 s, SAC 20-41 s (seeds 10-14).
collector:
  frames_per_batch: 256
  # 16384 decisions of uniform random actions (each held 50 ms) before learning. 8192 gave the
  # same medians (DDPG 13 s, TD3 26 s, SAC 29 s on seeds 10-12 vs 17/26/29 s) with a slower
  # outlier (DDPG seed 10: 54 s), so the measured 16384 stays.
  init_random_frames: 16384
optim:
  lr: 1.0e-3
  batch_size: 256
  # 64 updates per 256 decisions. Seeds 10-12, median s: utd 1/8 DDPG 32, TD3 28, SAC 28;
  # 1/4 DDPG 17, TD3 26, SAC 29; 1/2 DDPG 18, TD3 23, SAC 35. No setting wins for all; 1/4
  # is as fast as either within the load noise and in the middle.
  utd_ratio: 0.25
  # A decision's reward is the sum of its 10 control periods: 0.01 per period, as before.
  reward_scale: 0.001
network:
  hidden_sizes: [64, 64]
env:
  # 32 drones. 64 (seeds 10-12): DDPG 36/24/21 s (32: 17/8/25), TD3 13/21/23 (12/28/26),
  # SAC 22/20/19 (21/29/41): no consistent gain, so the smaller batch stays.
  num_envs: 32
  # A decision every 10 control periods, 50 ms (docs/tasks.md, "Action repeat"; the mixer, lag,
  # reward and ends still run every 5 ms). At 1 the policy has 2000 decisions per episode and an
  # evaluation of 5 rollouts took 2.8 s (10: 0.3 s); PPO met the criterion at 18/39/76 s on
  # seeds 10-12, at 10 at 4.2/3.1/2.8 s. TD3 seed 10 (with crash_penalty -1000): 19 s,
  # SAC 25 s.
  action_repeat: 10
  # The named reward variant crash_penalty (docs/tasks.md), sized for 50 ms decisions (as
  # fast3d): with -1000 and action_repeat 10, DDPG seed 10 learnt to leave the bounds (all 100
  # evaluations crashed, -1000 is about 100 decisions at 1 m from the goal, which is the start
  # of every episode). With -10000 DDPG met the criterion on seeds 10-14 in 8-26 s; PPO
  # seeds 10-12 2.9/3.0/3.0 s (with -1000: 4.2/3.1/2.8 s).
  crash_penalty: -10000.0
train:
  # The wall clock (max_minutes) is the budget: 2000 episodes stopped DDPG seed 10 after 97 s,
  # crashing episodes being short.
  episodes: 1000000
  max_minutes: 3      # the matrix budget of Stage 1 (docs/results.md); every seed 0-4 met the criterion within 31 s
  stop_on_success: true
eval:
  # The criterion is only seen at an evaluation; with 10 s episodes of 200 decisions and 32
  # drones, 20 episodes are about 4k-6k decisions; an evaluation (5 rollouts, record included,
  # with its checkpoint) costs about 0.2-0.3 s of training wall time. 40 (seeds 10-12, training
  # bit-identical, in-process collector) detected the same solution 0-101 episodes later
  # (DDPG seed 12: 606 episodes instead of 505) for half the evaluations.
  every_episodes: 20
per_algo:
  # The off-policy learners evaluate in a worker process beside training (eval.background,
  # docs/training.md). Seeds 10-14, one run at a time, alternated (2026-12-21, nothing else
  # running), time to the criterion at the same decision: DDPG 33.2 / 14.0 / 42.5 / 24.9 / 33.5 s
  # -> 21.9 / 14.8 / 39.5 / 19.0 / 21.1 s; TD3 18.4 / 20.6 / 26.1 / 12.3 / 20.6 -> 16.7 / 16.7 /
  # 21.0 / 11.5 / 16.7; SAC 21.8 / 25.2 / 27.0 / 11.6 / 23.9 -> 18.7 / 17.0 / 20.8 / 12.3 / 26.7.
  # PPO does not: its runs end within the worker's start-up, whose imports on the other core slowed
  # them (4.0 / 3.8 / 4.3 / 8.8 / 5.5 s -> 7.6 / 5.3 / 4.9 / 7.3 / 6.5 s, the same decisions).
  # Tuned on seeds 10-14 (one run at a time, 2026-12-21, train.max_minutes=3), in gradient updates
  # to the criterion (a run is bit-reproducible; its wall time is the updates at 3-7 ms each on
  # this host, which drifted by 30 % within an hour). Each was solved on all five seeds unless said.
  td3:
    # lr 2e-3: 3648 / 4096 / 5824 / 3200 / 5504 updates (median 4096); 1e-3: 5248 / 5568 / 5824 /
    # 5248 / 7936 (5568). 3e-3 (seeds 10-12): 4160 / 9984 / 5120. Batch 1024 at 1/16 update per
    # decision (seed 10): 5088 updates, 2.6 times the decisions and 2.9 times the wall time.
    optim: {lr: 2.0e-3}
    eval: {background: true}
  sac:
    # alpha_init 0.1: 2752 / 3200 / 3584 / 1792 / 3520 updates (median 3200); 1.0: 4736 / 4800 /
    # 4736 / 4416 / 4352 (4736); 0.01 (seeds 10-12): 3392 / 3264 / 3328. lr 2e-3 with alpha_init 1
    # never met the criterion on seed 11 in 3 minutes; with 0.1: 2688 / 3328 / 2944 / 3648 (10-13).
    algo: {alpha_init: 0.1}
    eval: {background: true}
  # DDPG keeps lr 1e-3: at 2e-3 seed 12 never met the criterion in 3 minutes (the others 2880 /
  # 3136 / 4352 / 6976 updates, against 6976 / 3712 / 8512 / 4096 / 7680 at 1e-3).
  ddpg:
    eval: {background: true}
  ppo:
    # 64 decisions per drone per iteration (2048 per batch, about 10 episodes' worth at 50 ms
    # decisions, instead of 256: 8192): with it PPO met the criterion in 2.8-6.0 s on seeds
    # 10-14 (epochs 10, minibatch 256 unchanged).
    algo: {steps_per_env: 64}
