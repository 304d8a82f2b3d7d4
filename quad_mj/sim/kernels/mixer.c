// Action2RPM (25)-(29) for N drones in one call: the action of the unlocked channels, clipped to
// [-1, 1] and placed in the full (a_T, a_tau_x, a_tau_y, a_tau_z) action (locked channels 0);
// the body wrench T = T_hover (1 + alpha_T a_1), tau = diag(tau_scale) (a_2, a_3, a_4) (25)-(26);
// the squared rotor speeds w^2 = M^+ u (28); and w = sqrt(max(w^2, 0)) clamped to
// [rpm_min, rpm_max] (29). quad_mj.sim.mixer.Mixer calls it through ctypes; tests/test_mixer.py holds
// it to hand-derived values and to the numpy reference.

#include <math.h>
#include <stdint.h>

typedef struct {
  int64_t n, num_channels;
  int64_t channels[4];        // the unlocked channels, increasing
  double hover_thrust, alpha_thrust, tau_scale[3];
  double pinv[16];            // M^+ of (28), row-major (rotor, wrench component)
  double rpm_min, rpm_max;
  const double* action;       // (n, num_channels)
  double* full_action;        // (n, 4) out: clipped, locked channels 0
  double* rpm;                // (n, 4) out [RPM]
} QuadMixer;

// Returns -1, or the flat index of the first non-finite action entry (nothing is written then).
int64_t quad_mj_mix(const QuadMixer* m) {
  const int64_t count = m->n * m->num_channels;
  for (int64_t i = 0; i < count; i++) {
    if (!isfinite(m->action[i])) {
      return i;
    }
  }
  for (int64_t i = 0; i < m->n; i++) {
    double a[4] = {0, 0, 0, 0};
    for (int64_t c = 0; c < m->num_channels; c++) {
      double v = m->action[i * m->num_channels + c];
      a[m->channels[c]] = v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v);
    }
    double u[4] = {m->hover_thrust * (1.0 + m->alpha_thrust * a[0]), a[1] * m->tau_scale[0],
                   a[2] * m->tau_scale[1], a[3] * m->tau_scale[2]};
    for (int r = 0; r < 4; r++) {
      const double* p = m->pinv + 4 * r;
      double w2 = u[0] * p[0] + u[1] * p[1] + u[2] * p[2] + u[3] * p[3];
      double w = sqrt(w2 > 0.0 ? w2 : 0.0);
      m->rpm[4 * i + r] = w < m->rpm_min ? m->rpm_min : (w > m->rpm_max ? m->rpm_max : w);
      m->full_action[4 * i + r] = a[r];
    }
  }
  return -1;
}
