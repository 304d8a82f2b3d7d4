# @package _global_
# A robust policy for the Table I airframe in one command (docs/sim2real.md, "A robust policy in
# one command"):
#   quad-mj train profile=robust3d seed=S out=DIR
# PPO on goal3d with the Stage 3 profile (fast3d) in four phases, each warm-started from the one
# before (init_from), each in DIR/NAME; DIR then holds a copy of the last phase's best policy and
# config (quad-mj eval checkpoint=DIR suite=robust, quad-mj export checkpoint=DIR). The same
# command continues a killed schedule: finished phases are skipped, the interrupted one resumes.
# 54 minutes of training (4 + 20 + 15 + 15); command-line overrides apply to every phase, after
# the phase's own. docs/results.md has what it reaches per seed. What each phase does and why:
#   1. nominal:    the nominal plant, trained on past the Stage 3 criterion (4 minutes);
#   2. robust:     every training drone under the sim2real conditions, ramped from none (the
#                  nominal plant, exact sensors, no wind) to the full preset over 3M decisions
#                  (train.conditions_curriculum; latencies are on from the start), observing the
#                  integral of the position error (env.error_integral, growing only within 0.3 m of
#                  the goal: env.error_integral_radius; the actor's input weights for it start as
#                  1.0/s times its position-error ones, a PI prior: train.init_integral_gain),
#                  full-distance goals, a thrust channel of hover x (1 +- 0.8) (a drone of
#                  mass x 1.2 and c_t x 0.9 needs 1.33 x the nominal hover thrust; at +- 0.5 the
#                  channel left it 1.5), 80 % of the roll and pitch and 30 % of the yaw torque
#                  scale (the preset's draws need up to 0.53 and 0.22 of it to hold level,
#                  quad_mj.tasks.sim2real.holding_command; at 0.4 two of the suite's plants could not be
#                  held), the warm-started actor's mean rows scaled so that it first commands
#                  what the nominal one did (train.init_rescale), and PPO's learning rate at 3e-4
#                  (optim.lr; the nominal phase keeps fast3d's 1e-3), 20 minutes;
#   3. decide25ms: the same conditions in full, deciding every 25 ms instead of 50 ms
#                  (env.action_repeat=5, the discount per decision optim.gamma=0.995 so that the
#                  discount per second stays fast3d's), 15 minutes;
#   4. decide10ms: the same, deciding every 10 ms (env.action_repeat=2, optim.gamma=0.998), 15
#                  minutes: the policy the schedule makes (the target: 90 % of the robustness
#                  suite held, no crash, 3 cm median).
# Each phase's overrides are command-line key=value strings; an entry that is a list (a YAML
# anchor of shared ones: &conditions) is spliced in.
defaults:
  - fast3d
  - override /algo: ppo
  - _self_

task: goal3d
train:
  stop_on_success: false   # trained on past the Stage 3 criterion, for the time caps below

phases:
  - name: nominal
    overrides: [train.max_minutes=4]
  - name: robust
    overrides:
      - train.max_minutes=20
      - &conditions
        - env.sim2real=sim2real
        - env.alpha_thrust=0.8
        - network.action_limit=[1.0,0.8,0.8,0.3]
        - train.curriculum=null
        - env.error_integral=0.5
        - env.error_integral_radius=0.3
        - optim.lr=3e-4
      - train.init_rescale=true
      - train.init_integral_gain=1.0
      - "train.conditions_curriculum={scale_from: 0.0, env_steps: 3000000}"
  - name: decide25ms
    overrides: [train.max_minutes=15, *conditions, env.action_repeat=5, optim.gamma=0.995]
  - name: decide10ms
    overrides: [train.max_minutes=15, *conditions, env.action_repeat=2, optim.gamma=0.998]
