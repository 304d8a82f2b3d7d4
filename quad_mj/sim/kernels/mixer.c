// Action2RPM (25)-(29) for N drones in one call: the action of the unlocked channels, clipped to
// [-1, 1] and placed in the full (a_T, a_tau_x, a_tau_y, a_tau_z) action (locked channels 0);
// the body wrench T = T_hover (1 + alpha_T a_1), tau = diag(tau_scale) (a_2, a_3, a_4) (25)-(26);
// the squared rotor speeds w^2 = M^+ u (28); and w = sqrt(max(w^2, 0)) clamped to
// [rpm_min, rpm_max] (29). quad_mj.sim.mixer.Mixer calls it through ctypes; tests/test_mixer.py holds
// it to hand-derived values and to the numpy reference.
//
// Saturation. With torque_priority = 0, (29) clamps each rotor alone (the paper): a command past a
// rotor's range loses the torque that rotor was to make, so a full-thrust command loses all of
// it. With torque_priority = 1, a command that some rotor cannot make keeps its torques and
// gives up thrust instead, as flight controllers desaturate their mixers: with w^2 = p T + D tau
// (p = M^+'s thrust column, every entry > 0), the roll and pitch torques are scaled by the largest
// k_rp in [0, 1] for which some thrust puts every rotor in [rpm_min^2, rpm_max^2], then the yaw
// torque by the largest such k_y given them, and the thrust is the one closest to the command in
// what is left. A command every rotor can make is mixed exactly as with torque_priority = 0.

#include <math.h>
#include <stdint.h>

typedef struct {
  int64_t n, num_channels;
  int64_t channels[4];        // the unlocked channels, increasing
  double hover_thrust, alpha_thrust, tau_scale[3];
  double pinv[16];            // M^+ of (28), row-major (rotor, wrench component)
  double rpm_min, rpm_max;
  int64_t torque_priority;    // 0: clamp each rotor (29); 1: keep the torques, give up thrust
  const double* action;       // (n, num_channels)
  double* full_action;        // (n, 4) out: clipped, locked channels 0
  double* rpm;                // (n, 4) out [RPM]
} QuadMixer;

// The largest k in [0, 1] with lo[r] - base[r] - k t[r] <= hi[s] - base[s] - k t[s] for every
// pair of rotors: some thrust T then has lo[r] <= T + base[r] + k t[r] <= hi[r] for every r. Two
// rotors whose shares differ by rounding only (the yaw shares of rotors turning the same way)
// move together with the thrust, so they bound nothing.
static double largest_share(const double lo[4], const double hi[4], const double base[4], const double t[4]) {
  double k = 1.0;
  for (int r = 0; r < 4; r++) {
    for (int s = 0; s < 4; s++) {
      const double dt = t[s] - t[r];
      if (dt > 1e-9 * (fabs(t[s]) + fabs(t[r]))) {   // equal shares (to rounding) bind no pair
        double bound = (hi[s] - base[s] - lo[r] + base[r]) / dt;
        bound = bound > 0.0 ? bound : 0.0;
        k = bound < k ? bound : k;
      }
    }
  }
  return k;
}

// Whether every rotor can make its squared speed.
static int in_range(const double w2[4], double lo2, double hi2) {
  for (int r = 0; r < 4; r++) {
    if (w2[r] < lo2 || w2[r] > hi2) return 0;
  }
  return 1;
}

// Squared rotor speeds w2 = M^+ u with the torques kept before the thrust (torque_priority).
static void prioritize(const QuadMixer* m, const double u[4], double w2[4]) {
  const double lo2 = m->rpm_min * m->rpm_min, hi2 = m->rpm_max * m->rpm_max;
  double lo[4], hi[4], zero[4] = {0, 0, 0, 0}, t_rp[4], t_y[4], base[4];
  for (int r = 0; r < 4; r++) {
    const double* p = m->pinv + 4 * r;
    lo[r] = lo2 / p[0];
    hi[r] = hi2 / p[0];
    t_rp[r] = (p[1] * u[1] + p[2] * u[2]) / p[0];
    t_y[r] = p[3] * u[3] / p[0];
  }
  const double k_rp = largest_share(lo, hi, zero, t_rp);
  for (int r = 0; r < 4; r++) base[r] = k_rp * t_rp[r];
  const double k_y = largest_share(lo, hi, base, t_y);
  double t_lo = -INFINITY, t_hi = INFINITY;
  for (int r = 0; r < 4; r++) {
    base[r] += k_y * t_y[r];
    t_lo = fmax(t_lo, lo[r] - base[r]);
    t_hi = fmin(t_hi, hi[r] - base[r]);
  }
  const double thrust = u[0] < t_lo ? t_lo : (u[0] > t_hi ? t_hi : u[0]);
  for (int r = 0; r < 4; r++) w2[r] = m->pinv[4 * r] * (thrust + base[r]);
}

// Returns -1, or the flat index of the first non-finite action entry (nothing is written then).
int64_t quad_mj_mix(const QuadMixer* m) {
  const int64_t count = m->n * m->num_channels;
  for (int64_t i = 0; i < count; i++) {
    if (!isfinite(m->action[i])) {
      return i;
    }
  }
  const double lo2 = m->rpm_min * m->rpm_min, hi2 = m->rpm_max * m->rpm_max;
  for (int64_t i = 0; i < m->n; i++) {
    double a[4] = {0, 0, 0, 0};
    for (int64_t c = 0; c < m->num_channels; c++) {
      double v = m->action[i * m->num_channels + c];
      a[m->channels[c]] = v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v);
    }
    double u[4] = {m->hover_thrust * (1.0 + m->alpha_thrust * a[0]), a[1] * m->tau_scale[0],
                   a[2] * m->tau_scale[1], a[3] * m->tau_scale[2]};
    double w2[4];
    for (int r = 0; r < 4; r++) {
      const double* p = m->pinv + 4 * r;
      w2[r] = u[0] * p[0] + u[1] * p[1] + u[2] * p[2] + u[3] * p[3];
    }
    if (m->torque_priority && !in_range(w2, lo2, hi2)) {
      prioritize(m, u, w2);
    }
    for (int r = 0; r < 4; r++) {
      double w = sqrt(w2[r] > 0.0 ? w2[r] : 0.0);
      m->rpm[4 * i + r] = w < m->rpm_min ? m->rpm_min : (w > m->rpm_max ? m->rpm_max : w);
      m->full_action[4 * i + r] = a[r];
    }
  }
  return -1;
}
