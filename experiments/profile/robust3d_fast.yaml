# @package _global_
# The Table I robust schedule in 15 minutes (docs/sim2real.md, "In 15 minutes: robust3d_fast"):
#   quad-mj train profile=robust3d_fast seed=S out=DIR
# It holds the robustness suite's goals without a crash (92-100 % held on training seeds 2-5), but
# its median final error is 3.2-3.8 cm on each of them, above the suite's 3 cm target, which
# profile=robust3d reaches in 54 minutes (docs/results.md).
# PPO on goal3d with the Stage 3 profile (fast3d) in three phases, each warm-started from the one
# before (init_from), each in DIR/NAME; DIR then holds a copy of the last phase's best policy and
# config (quad-mj eval checkpoint=DIR suite=robust, quad-mj export checkpoint=DIR). The same
# command continues a killed schedule: finished phases are skipped, the interrupted one resumes.
# At most 15 minutes of training in all (phases_max_minutes): the last phase trains what the
# first two leave of them. Command-line overrides apply to every phase, after the phase's own.
# What each phase does and why:
#   1. nominal:    the nominal plant, to the Stage 3 criterion (stop_on_success), at most 3.5
#                  minutes (tuning seed 100 met it after 72 s);
#   2. robust:     robust3d's robust phase (experiments/profile/robust3d.yaml says why each of its
#                  settings is what it is), with the conditions ramped in over 2M decisions
#                  instead of 3M, a crash penalty of -100000 (as profile=crazyflie_robust:
#                  fast3d's -10000 is less than a 10 s flight far from its goal costs under the
#                  conditions) and evaluations every 2000 episodes (about 25 s), for 9 minutes
#                  (11, leaving the last phase 2.7, held 99 % at 3.26 cm on seed 100);
#   3. decide10ms: the same conditions in full, deciding every 10 ms instead of 50 ms
#                  (env.action_repeat=2, the discount per decision optim.gamma=0.998 so that the
#                  discount per second stays fast3d's), the rest of the 15 minutes (3.8-5.1 on
#                  seeds 2-5): the policy the schedule makes (the target: 90 % of the robustness
#                  suite held, no crash, 3 cm median). Faster decisions lower the final error
#                  under the conditions' sensor noise and latencies; on tuning seed 100 the
#                  two-phase schedule of crazyflie_robust (14 minutes at 50 ms) held 97 % of the
#                  suite, crashed 1 %, at 3.16 cm, and this one 99 %, 0 %, 2.97 cm.
# In the 10 ms phase the in-training evaluations' mean final error stays where its first
# evaluation puts it (3.2-3.3 cm on seeds 2 and 3): the gain is the decision rate's, not that
# phase's training; with algo.epochs=3 there (twice the decisions) seed 100's suite median rose
# from 2.97 to 3.09 cm. Each phase's overrides are command-line key=value strings; an entry that is
# a list (a YAML anchor of shared ones: &conditions) is spliced in.
defaults:
  - fast3d
  - override /algo: ppo
  - _self_

task: goal3d
phases_max_minutes: 15

phases:
  - name: nominal
    overrides: [train.max_minutes=3.5, train.stop_on_success=true]
  - name: robust
    overrides:
      - train.max_minutes=9
      - train.stop_on_success=false
      - &conditions
        - env.crash_penalty=-100000.0
        - env.sim2real=sim2real
        - env.alpha_thrust=0.8
        - network.action_limit=[1.0,0.8,0.8,0.3]
        - train.curriculum=null
        - env.error_integral=0.5
        - env.error_integral_radius=0.3
        - optim.lr=3e-4
      - train.init_rescale=true
      - train.init_integral_gain=1.0
      - "train.conditions_curriculum={scale_from: 0.0, env_steps: 2000000}"
      - eval.every_episodes=2000
  - name: decide10ms
    overrides: [train.max_minutes=15, train.stop_on_success=false, *conditions, env.action_repeat=2,
                optim.gamma=0.998]
