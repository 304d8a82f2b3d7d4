# @package _global_
# A robust Crazyflie policy that also recovers from wide starts, L2F's (docs/crazyflie.md,
# "Wide starts"):
#   quad-mj train profile=crazyflie_wide seed=S out=DIR
#   quad-mj crosscheck checkpoint=DIR sim=l2f episodes=100 out=DIR/l2f
# L2F's initial-state sampler tilts a start by up to 1 rad, spins it at up to 1 rad/s, moves it at
# up to 1 m/s and draws each motor on its own in [0, 0.5] of its command range, below hover: the
# drone falls with its rotors out of balance. crazyflie_robust's policy crashes 90-97 % of those
# starts. This profile is crazyflie_robust's two phases, then a third on such starts. In all at most
# 31 minutes of training (phases_max_minutes). What each phase does:
#   1. nominal: crazyflie_robust's;
#   2. robust:  crazyflie_robust's, capped at 13 minutes (what crazyflie_robust's 15 leave it after
#               its 1.9-2.1-minute nominal phase on seeds 1-5);
#   3. wide:    the robust phase's conditions, with
#               - the torque-priority mixer (env.mixer_saturation=torque_priority): a falling drone
#                 asks for full thrust, and the paper's per-rotor clamp then removes the torques
#                 that would level it (a hand-written attitude controller crashes 77-80 % of L2F's
#                 starts with the clamp at any torque scale, none with torque priority);
#               - ten times goal3d's roll and pitch torque scale and four times its yaw (of which
#                 the action bound lets the policy use 80 % and 30 %), the warm-started actor
#                 rescaled to command what it did (train.init_rescale);
#               - a decision every 10 ms (env.action_repeat=2, optim.gamma=0.998): L2F's rotors
#                 catch up with each other in about 40 ms;
#               - L2F-like starts (env.initial_state: +-0.5 m, a rotation of up to 1 rad,
#                 +-1 rad/s, +-1 m/s, each rotor at 0.22-0.67 of its hover speed, which is the
#                 thrust of L2F's motor states 0-0.5), their share ramped from none to all over 2M
#                 decisions (train.starts_curriculum); its evaluations fly them;
#               - the motors as L2F identifies them (env.motor_model=command): the lag on the
#                 normalized motor command and its thrust curve c0 + c1 u + c2 u^2, slower than
#                 a lagged rotor speed from L2F's low motor states. On seeds 1-4 it left L2F's
#                 crash rate as it was (48 against 46 crashes in 1600 flights each) and the
#                 robustness suite's target was met on 4 of 4 seeds (2 of 4 with the rotor-speed
#                 lag; seed 6, run after, met it too); quad_mj then gives the outcome L2F gives
#                 for 97-100 % of its starts;
#               - PPO's learning rate at 1e-4 (at 3e-4 the tuning seed's phase fell apart after
#                 9 minutes: 93 % of its evaluation crashed);
#               9 minutes. Trained on 6 minutes more, all on wide starts, the tuning seed's policy
#               crashed more of L2F's starts (2-5 %, against 1-3 %), not fewer.
defaults:
  - fast3d
  - override /algo: ppo
  - _self_

task: goal3d
env:
  airframe: crazyflie
phases_max_minutes: 31

phases:
  - name: nominal
    overrides: [train.max_minutes=3.5, train.stop_on_success=true]
  - name: robust
    overrides:
      - train.max_minutes=13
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
  - name: wide
    overrides:
      - train.max_minutes=9
      - train.stop_on_success=false
      - *conditions
      - optim.lr=1e-4
      - train.init_rescale=true
      - env.mixer_saturation=torque_priority
      - env.motor_model=command
      - env.torque_scale=[10,10,4]
      - env.action_repeat=2
      - optim.gamma=0.998
      - "env.initial_state={position_std: [0.5, 0.5, 0.5], euler_std: [0, 0, 0], rotation_max: 1.0, rate_std: [1, 1, 1], velocity_std: [1, 1, 1], rotor_speed: [0.22, 0.67]}"
      - "train.starts_curriculum={share_from: 0.0, env_steps: 2000000}"
      - eval.every_episodes=1000
