# @package _global_
# A robust policy for the Crazyflie (env.airframe=crazyflie: L2F's identification) in one command
# (docs/crazyflie.md):
#   quad-mj train profile=crazyflie_robust seed=S out=DIR
# PPO on goal3d with the Stage 3 profile (fast3d) in two phases, the second warm-started from the
# first, each in DIR/NAME; DIR then holds a copy of the last phase's best policy and config
# (quad-mj eval checkpoint=DIR suite=robust, quad-mj export checkpoint=DIR format=crazyflie). The
# same command continues a killed schedule. At most 15 minutes of training in all
# (phases_max_minutes): the robust phase trains what the nominal one leaves of them. The command
# line's overrides apply to every phase, after the phase's own. What each phase does:
#   1. nominal: the nominal plant, to the Stage 3 criterion (stop_on_success), at most 3.5 minutes
#               (seeds 1-5 met it after 114-127 s, leaving the robust phase 12.9-13.1 minutes);
#   2. robust:  every training drone under the sim2real conditions in proportion to the Crazyflie
#               (quad_mj.tasks.sim2real.Sim2Real.for_airframe), ramped in from none over 2M
#               decisions (train.conditions_curriculum; latencies are on from the start),
#               observing the position-error integral (env.error_integral, growing only within
#               0.3 m of the goal; a PI prior for its input weights: train.init_integral_gain), a
#               thrust channel of hover x (1 +- 0.8), 80 % of the roll and pitch and 30 % of the
#               yaw torque scale (the preset's draws need up to 0.38, 0.38 and 0.04 of it to hold
#               level, quad_mj.tasks.sim2real.holding_command), the warm-started actor's mean rows
#               scaled so that it first commands what the nominal one did (train.init_rescale),
#               PPO's learning rate at a constant 3e-4 (with optim.lr_end=5e-5, a linear anneal over
#               the phase, seed 1 held 77 % of the suite where the constant rate held 98 %), deciding every 50 ms as
#               fast3d does, and a crash penalty of -100000 (fast3d's -10000 is less than a 10 s
#               flight far from its goal under the conditions costs: on seed 0 the policy learnt
#               to crash at once); the rest of the 15 minutes, evaluated every 2000 episodes (about
#               35 s; every 500 took 14 % of the phase) and at its end.
#               The policy is still improving when the phase ends, so its minutes are what the
#               schedule spends best: on tuning seed 0, the suite held 88 % (3.2 cm median) after
#               9 minutes of it and 98-99 % (2.6-2.7 cm) after 2.5 more, at 3e-4 or at 1e-4; 3 more
#               minutes with a narrower reward well (env.reward_weights={beta: 10}) did not lower
#               the median below 3.1 cm.
#               A phase deciding every 10 ms after it gained nothing the robust phase could not
#               reach in the same minutes (docs/results-log.md).
defaults:
  - fast3d
  - override /algo: ppo
  - _self_

task: goal3d
env:
  airframe: crazyflie
phases_max_minutes: 15

phases:
  - name: nominal
    overrides: [train.max_minutes=3.5, train.stop_on_success=true]
  - name: robust
    overrides:
      - train.max_minutes=15         # and at most what the nominal phase left of phases_max_minutes
      - train.stop_on_success=false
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
