// quad_mj periods kernel: the task's per-period bookkeeping of one decision, for N drones.
//
// One decision flies k control periods in one MuJoCo call (mujoco.batch); this function reads
// the k states of every drone and computes, period by period, what the task says of them:
// the kinematics the reward and the observation use (position error, Z-Y-X Euler angles (12),
// body velocity (22)-(23), body rates), the goal dwell, the episode end (bounds, non-finite
// state, success, time limit; tasks.EndReason) and the shaped reward (31)-(32) with its terms
// and the crash penalty. A drone whose episode ends at period j reports period j's kinematics,
// flags and reason and the reward summed over periods 0..j (added in period order); its later
// periods are flown but not counted.
//
// It has no MuJoCo dependency and keeps no state; quad_mj.envs.periods calls it through
// ctypes with one QuadPeriods struct. tests/test_periods.py holds it against the numpy
// reference (tests/task_oracle.py).

#include <math.h>
#include <stdint.h>

enum { RUNNING = 0, SUCCESS = 1, OUT_OF_BOUNDS = 2, NON_FINITE = 3, TIME_LIMIT = 4 };
enum { T_DISTANCE = 0, T_ATTITUDE, T_VELOCITY, T_RATE, T_LIVING, T_CRASH, NTERM };

typedef struct {
  // sizes
  int64_t n, k, nq, nv;
  // reward (31)-(32) weights
  double w_d, beta, d_th, kappa[3], lambda_v, lambda_w, rho, b_live, far_slope, crash_penalty;
  // goal ball, dwell and horizon (dwell_steps < 0: no success; max_steps <= 0: no time limit)
  double goal_radius;
  int64_t dwell_steps, max_steps;
  // bounds
  double max_position_error, max_tilt, max_rate;
  // inputs: (n, k, nq), (n, k, nv), (n, k, na) states and (n, k) times after each period, the
  // (n,) times before the decision and the period [s]; (n, 3) goals; (n,) counters
  int64_t na;
  double period;
  const double* qpos;
  const double* qvel;
  const double* act;
  const double* time;
  const double* start_time;
  const double* goal;
  const int64_t* steps_in_goal;
  const int64_t* step_count;
  // outputs per drone: the counted end period's kinematics (n, 12: error, euler, body
  // velocity, rates), reward and terms sums (n), (n, NTERM), flags, reason, distance, that
  // period's index, and the dwell count after the last period
  double* kinematics;
  double* reward;
  double* terms;
  uint8_t* terminated;
  uint8_t* truncated;
  int64_t* reason;
  double* distance;
  int64_t* last_period;
  int64_t* steps_in_goal_out;
  // optional per-period outputs (NULL to skip): (n, k), (n, k, NTERM), (n, k), (n, k)
  double* period_reward;
  double* period_terms;
  int64_t* period_reason;
  uint8_t* period_terminated;
  // optional (NULL to skip): (n, k, 12) every period's kinematics (for a delayed observation)
  double* period_kinematics;
} QuadPeriods;

static int all_finite(const double* x, int64_t count) {
  for (int64_t c = 0; c < count; c++) {
    if (!isfinite(x[c])) {
      return 0;
    }
  }
  return 1;
}

// Z-Y-X Euler angles (phi, theta, psi) of a (w, x, y, z) quaternion, (12).
static void euler_zyx(const double* q, double* e) {
  double w = q[0], x = q[1], y = q[2], z = q[3];
  double s = 2 * (w * y - z * x);
  e[0] = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y));
  e[1] = asin(s < -1.0 ? -1.0 : (s > 1.0 ? 1.0 : s));
  e[2] = atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

// v_b = R_ib^T v_i: the body-frame velocity (U, V, W) of (22)-(23).
static void body_velocity(const double* q, const double* v, double* out) {
  double w = q[0], x = q[1], y = q[2], z = q[3];
  double xx = x * x, yy = y * y, zz = z * z, xy = x * y, xz = x * z, yz = y * z;
  double wx = w * x, wy = w * y, wz = w * z;
  double r00 = 1 - 2 * (yy + zz), r01 = 2 * (xy - wz), r02 = 2 * (xz + wy);
  double r10 = 2 * (xy + wz), r11 = 1 - 2 * (xx + zz), r12 = 2 * (yz - wx);
  double r20 = 2 * (xz - wy), r21 = 2 * (yz + wx), r22 = 1 - 2 * (xx + yy);
  out[0] = r00 * v[0] + r10 * v[1] + r20 * v[2];
  out[1] = r01 * v[0] + r11 * v[1] + r21 * v[2];
  out[2] = r02 * v[0] + r12 * v[1] + r22 * v[2];
}

// The terms of (32), each with its sign: r = r_d(d) - sum kappa |eta| - lambda_v |v_b|^2
// - lambda_w (P^2 + Q^2 + rho^2 R^2) + b_live, with r_d of (31).
static double shaped_reward(const QuadPeriods* a, double d, const double* euler, const double* vb,
                            const double* rates, double* terms) {
  terms[T_DISTANCE] = d <= a->d_th ? a->w_d * exp(-a->beta * d) : -a->far_slope * d;
  terms[T_ATTITUDE] = -(a->kappa[0] * fabs(euler[0]) + a->kappa[1] * fabs(euler[1])
                        + a->kappa[2] * fabs(euler[2]));
  terms[T_VELOCITY] = -a->lambda_v * (vb[0] * vb[0] + vb[1] * vb[1] + vb[2] * vb[2]);
  terms[T_RATE] = -a->lambda_w * (rates[0] * rates[0] + rates[1] * rates[1]
                                  + a->rho * a->rho * rates[2] * rates[2]);
  terms[T_LIVING] = a->b_live;
  return terms[T_DISTANCE] + terms[T_ATTITUDE] + terms[T_VELOCITY] + terms[T_RATE] + terms[T_LIVING];
}

// Why an episode ends after a period; precedence non-finite > out of bounds > success > time.
static int64_t end_reason(const QuadPeriods* a, int finite, double d, const double* euler,
                          const double* rates, int64_t dwell, int64_t count) {
  if (!finite) {
    return NON_FINITE;
  }
  if (d > a->max_position_error || fabs(euler[0]) > a->max_tilt || fabs(euler[1]) > a->max_tilt
      || fabs(rates[0]) > a->max_rate || fabs(rates[1]) > a->max_rate || fabs(rates[2]) > a->max_rate) {
    return OUT_OF_BOUNDS;
  }
  if (a->dwell_steps >= 0 && dwell >= a->dwell_steps) {
    return SUCCESS;
  }
  if (a->max_steps > 0 && count >= a->max_steps) {
    return TIME_LIMIT;
  }
  return RUNNING;
}

void quad_mj_periods(const QuadPeriods* a) {
  const int64_t n = a->n, k = a->k;
  for (int64_t i = 0; i < n; i++) {
    int64_t dwell = a->steps_in_goal[i], last = -1;
    double sum = 0, term_sum[NTERM] = {0};
    int finite = 1;
    for (int64_t j = 0; j < k; j++) {
      const double* qpos = a->qpos + (i * k + j) * a->nq;
      const double* qvel = a->qvel + (i * k + j) * a->nv;
      // diverged from here on: a non-finite state, or MuJoCo found a bad state and reset the
      // drone (its time then stops following t0 + (j + 1) h)
      finite = finite && all_finite(qpos, a->nq) && all_finite(qvel, a->nv)
               && all_finite(a->act + (i * k + j) * a->na, a->na)
               && fabs(a->time[i * k + j] - (a->start_time[i] + (j + 1) * a->period)) <= 0.5 * a->period;
      double kin[12] = {0};            // error, euler, body velocity, rates; 0 when diverged
      if (finite) {
        for (int c = 0; c < 3; c++) {
          kin[c] = qpos[c] - a->goal[3 * i + c];
          kin[9 + c] = qvel[3 + c];
        }
        euler_zyx(qpos + 3, kin + 3);
        body_velocity(qpos + 3, qvel, kin + 6);
      }
      double d = sqrt(kin[0] * kin[0] + kin[1] * kin[1] + kin[2] * kin[2]);
      dwell = d <= a->goal_radius ? dwell + 1 : 0;
      int64_t why = end_reason(a, finite, d, kin + 3, kin + 9, dwell, a->step_count[i] + j + 1);
      double terms[NTERM];
      double r = shaped_reward(a, d, kin + 3, kin + 6, kin + 9, terms);
      if (!finite) {
        r = 0;
        for (int t = 0; t < T_CRASH; t++) {
          terms[t] = 0;
        }
      }
      terms[T_CRASH] = (why == OUT_OF_BOUNDS || why == NON_FINITE) ? a->crash_penalty : 0.0;
      r += terms[T_CRASH];
      if (a->period_kinematics) {
        for (int c = 0; c < 12; c++) {
          a->period_kinematics[(i * k + j) * 12 + c] = kin[c];
        }
      }
      if (a->period_reward) {
        a->period_reward[i * k + j] = r;
        a->period_reason[i * k + j] = why;
        a->period_terminated[i * k + j] = why == OUT_OF_BOUNDS || why == NON_FINITE;
        for (int t = 0; t < NTERM; t++) {
          a->period_terms[(i * k + j) * NTERM + t] = terms[t];
        }
      }
      if (last >= 0) {
        continue;                      // the episode ended earlier in this decision
      }
      sum += r;
      for (int t = 0; t < NTERM; t++) {
        term_sum[t] += terms[t];
      }
      if (why != RUNNING || j == k - 1) {
        last = j;
        for (int c = 0; c < 12; c++) {
          a->kinematics[12 * i + c] = kin[c];
        }
        a->reason[i] = why;
        a->terminated[i] = why == OUT_OF_BOUNDS || why == NON_FINITE;
        a->truncated[i] = why == SUCCESS || why == TIME_LIMIT;
        a->distance[i] = d;
      }
    }
    a->reward[i] = sum;
    for (int t = 0; t < NTERM; t++) {
      a->terms[NTERM * i + t] = term_sum[t];
    }
    a->last_period[i] = last;
    a->steps_in_goal_out[i] = dwell;
  }
}

// The kinematics of drones now, as the kernel books them: for i < n, drone r = rows[i] (or i
// when rows is NULL): out[12 i ...] = (position error, Z-Y-X Euler angles, body velocity, body
// rates) from its qpos row (qpos + r * qpos_stride), qvel row and goal (goal + 3 r). No finite
// check: a diverged state gives what the arithmetic gives, as its numpy form does.
void quad_mj_kinematics(int64_t n, const int64_t* rows, const double* qpos, int64_t qpos_stride,
                        const double* qvel, int64_t qvel_stride, const double* goal, double* out) {
  for (int64_t i = 0; i < n; i++) {
    const int64_t r = rows ? rows[i] : i;
    const double* q = qpos + r * qpos_stride;
    const double* v = qvel + r * qvel_stride;
    double* kin = out + 12 * i;
    for (int c = 0; c < 3; c++) {
      kin[c] = q[c] - goal[3 * r + c];
      kin[9 + c] = v[3 + c];
    }
    euler_zyx(q + 3, kin + 3);
    body_velocity(q + 3, v, kin + 6);
  }
}
