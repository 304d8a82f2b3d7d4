task: goal3d
seed: 100
out: tests/data/crazyflie_policy
resume: false
init_from: null
phases: null
device: cpu
env:
  airframe: crazyflie
  num_envs: 128
  motor_model: rpm
  rotor_speed_observation: true
  horizon: null
  dwell_time: null
  crash_penalty: -10000.0
  action_repeat: 2
  position_error_clip: 1.0
  alpha_thrust: 0.8
  action_history: 0
  error_integral: 0.5
  error_integral_radius: 0.3
  sim2real: sim2real
  proportional_conditions: true
  randomization:
    preset: null
    mass: null
    inertia: null
    arm_length: null
    ct: null
    cq: null
    motor_time_constant: null
    motor_time_constant_down: null
    rpm_min: null
    rpm_max: null
    com_offset: null
    rotor_mismatch: null
  sensors:
    noise: null
    bias: null
    latency: null
  wind:
    constant: null
    gust: null
    gust_time_constant: null
    push_force: null
    push_duration: null
    push_probability: null
  action_latency: null
  motor_noise: null
  motor_noise_hold: null
train:
  episodes: 1000000
  max_minutes: 4
  threads: null
  stop_on_success: false
  init_rescale: false
  init_integral_gain: 0.0
  success_final_error: 0.1
  success_rate: 0.9
  criterion: null
  curriculum: null
  conditions_curriculum: null
  progress: true
  quiet: true
  checkpoint_minutes: 2
collector:
  frames_per_batch: 256
  init_random_frames: 16384
  backend: async
  workers: 2
  weight_sync_every: 1
  launcher: mp
  tcp_port: null
  slurm:
    timeout_min: 240
    slurm_partition: null
    slurm_cpus_per_task: 2
    slurm_mem: null
  ray_address: null
optim:
  lr: 0.0003
  batch_size: 256
  gamma: 0.998
  polyak: 0.005
  utd_ratio: 0.25
  n_steps: 1
  reward_scale: 0.001
  max_grad_norm: null
  weight_decay: 0.0
  actor_preactivation_l2: 0.0
  learner: auto
  compile: false
  fused_adam: true
network:
  hidden_sizes:
  - 128
  - 128
  activation: relu
  asymmetric_critic: true
  critic_memory: false
  action_limit:
  - 1.0
  - 0.8
  - 0.8
  - 0.3
  observation_norm: false
  observation_norm_clip: 10.0
  critic_hidden_sizes: null
  critic_layer_norm: false
replay:
  size: 1000000
eval:
  every_episodes: 500
  rollouts: 100
  seed: 12345
  record: true
  threads: null
logger:
  tensorboard: true
  csv: true
algo:
  name: ppo
  steps_per_env: 64
  epochs: 10
  minibatch_size: 1024
  clip_epsilon: 0.2
  gae_lambda: 0.95
  entropy_coeff: 0.0
  critic_coeff: 0.5
