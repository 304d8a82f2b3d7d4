// quad_mj.sim.rotor: the paper's rotor model inside MuJoCo's own step.
//
// One plugin instance drives the rotor actuators that name it (<actuator><plugin
// instance="rotors" .../>) and has two capabilities:
//
//   ACTUATOR  thrust of each rotor, ct w^2 (16), with w its speed after this step's motor-lag
//             update (actearly); the actuator's site transmission applies it along the rotor
//             axis, and the gear's sixth entry, -s cq / ct, adds the drag reaction about it.
//   PASSIVE   the rotor gyroscopic torque (18) on the free joint the rotors are mounted on.
//
// The rotor speed [RPM] is the actuator's activation: dyntype="filterexact" with
// dynprm[0] = Tm makes MuJoCo itself integrate the first-order lag (30) exactly,
// dw/dt = (w_cmd - w) / Tm with w_cmd = ctrl, so mjData's state stays the whole state
// (mj_getState, mujoco.rollout and mujoco.batch carry it) and the plugin keeps no state.
//
// Parameters live in standard per-actuator model fields, so mujoco.batch can give every
// simulation its own (Batch.expand):
//   actuator_dynprm[0]   Tm, the motor time constant [s] (of speeding up, when dynprm[1] > 0)
//   actuator_dynprm[1]   the time constant of slowing down [s]; 0: the same as speeding up
//   actuator_gainprm[0]  ct, thrust per RPM^2 [N/RPM^2]
//   actuator_gainprm[1]  Jm, rotor inertia about its axis [kg m^2]
//   actuator_gainprm[2]  s, spin direction: +1 counter-clockwise seen from +z, -1 clockwise
//   actuator_gainprm[3..5]  (c0, c1, c2), the thrust curve of lag="command" [N] (zeros otherwise)
//   actuator_gear[5]     -s cq / ct, drag torque per newton of thrust [m]
//   actuator_ctrlrange   [rpm_min, rpm_max], the speeds the motor can be commanded to (their
//                        thrusts for lag="thrust", their commands u for lag="command")
//
// Config attribute "lag" (optional): "speed" (default, the paper's lag on rotor speed),
// "thrust" (the activation is the thrust [N] and lags instead; ctrl is a thrust command and
// gainprm[0] still gives ct, for the rotor speed w = sqrt(act / ct) of the gyroscopic term), or
// "command" (the activation is the normalized motor command u in [0, 1] and lags, as L2F's
// Crazyflie motors do; the thrust is the identified curve c0 + c1 u + c2 u^2 with
// gainprm[3..5] = (c0, c1, c2) [N], and the rotor speed is w = sqrt(thrust / ct)).
//
// The headers this file is compiled against are reported by quad_mj_rotor_abi(); the Python
// loader compares them with the running library's mj_version() before it registers anything.

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define RPM_TO_RAD_S (2.0 * 3.14159265358979323846 / 60.0)

enum { LAG_SPEED = 0, LAG_THRUST = 1, LAG_COMMAND = 2 };

// ---- the rotor math (one place; a GPU kernel can mirror it) -------------------------------

// Per-rotor thrust (16) [N] and the rotor's contribution to k of (18), from the rotor speed
// [RPM] this step: the net rotor angular momentum about body z is h = -k, with
// k = Jm (2 pi / 60) sum_i (-s_i w_i), which for equal rotors and s = (+1, -1, +1, -1) is
// (18)'s Jm (2 pi / 60) (-w1 - w3 + w2 + w4).
static inline mjtNum rotor_thrust(mjtNum ct, mjtNum w) {
  return ct * w * w;
}

// The identified thrust of a normalized motor command u [N]: c0 + c1 u + c2 u^2.
static inline mjtNum command_thrust(const mjtNum* gain, mjtNum u) {
  return gain[3] + (gain[4] + gain[5] * u) * u;
}

static inline mjtNum rotor_gyro_k(mjtNum jm, mjtNum spin, mjtNum w) {
  return -spin * jm * w * RPM_TO_RAD_S;
}

// (18): tau_gyro = (Q k, -P k, 0) in the body frame, from the body rates (P, Q).
static inline void gyroscopic_torque(mjtNum p, mjtNum q, mjtNum k, mjtNum torque[2]) {
  torque[0] = q * k;
  torque[1] = -p * k;
}

// ---- model access ---------------------------------------------------------------------------

static int lag_mode(const mjModel* m, int instance) {
  const char* value = mj_getPluginConfig(m, instance, "lag");
  if (value && strcmp(value, "thrust") == 0) {
    return LAG_THRUST;
  }
  return (value && strcmp(value, "command") == 0) ? LAG_COMMAND : LAG_SPEED;
}

// The activation after this step's update, as MuJoCo's own integrator will compute it
// (engine_forward.c mj_nextActivation), when the actuator acts early; the current one otherwise.
static mjtNum step_activation(const mjModel* m, const mjData* d, int i) {
  int adr = m->actuator_actadr[i] + m->actuator_actnum[i] - 1;
  mjtNum act = d->act[adr];
  if (!m->actuator_actearly[i]) {
    return act;
  }
  mjtNum tau = mju_max(mjMINVAL, m->actuator_dynprm[i * mjNDYN]);
  act = act + d->act_dot[adr] * tau * (1 - mju_exp(-m->opt.timestep / tau));
  if (m->actuator_actlimited[i]) {
    act = mju_clip(act, m->actuator_actrange[2 * i], m->actuator_actrange[2 * i + 1]);
  }
  return act;
}

static mjtNum rotor_speed(const mjModel* m, mjtNum act, int i, int mode) {
  const mjtNum* gain = m->actuator_gainprm + i * mjNGAIN;
  if (mode == LAG_THRUST) {
    return mju_sqrt(mju_max(act, 0) / gain[0]);
  }
  if (mode == LAG_COMMAND) {
    return mju_sqrt(mju_max(command_thrust(gain, act), 0) / gain[0]);
  }
  return act;
}

static int rotor_body(const mjModel* m, int i) {
  return m->site_bodyid[m->actuator_trnid[2 * i]];
}

// ---- plugin callbacks -----------------------------------------------------------------------

static char last_error[512] = "";

static int fail(const char* message, int actuator) {
  if (actuator >= 0) {
    snprintf(last_error, sizeof(last_error), "actuator %d: %s", actuator, message);
  } else {
    snprintf(last_error, sizeof(last_error), "%s", message);
  }
  mju_warning("quad_mj.rotor: %s", last_error);
  return -1;
}

static int rotor_nstate(const mjModel* m, int instance) {
  return 0;
}

// Asymmetric lag: a rotor slowing down (ctrl < act) follows (30) with dynprm[1] instead of
// dynprm[0]. MuJoCo integrates the filterexact activation as act + act_dot Tm (1 - e^(-h/Tm))
// with Tm = dynprm[0]; scaling act_dot by (1 - e^(-h/T_down)) / (1 - e^(-h/Tm)) makes that the
// exact update of the falling lag, act + (ctrl - act)(1 - e^(-h/T_down)).
static void rotor_act_dot(const mjModel* m, mjData* d, int instance) {
  const mjtNum h = m->opt.timestep;
  for (int i = 0; i < m->nu; i++) {
    const mjtNum* dyn = m->actuator_dynprm + i * mjNDYN;
    if (m->actuator_plugin[i] != instance || !(dyn[1] > 0)) {
      continue;
    }
    int adr = m->actuator_actadr[i] + m->actuator_actnum[i] - 1;
    if (d->act_dot[adr] < 0) {
      mjtNum up = mju_max(mjMINVAL, dyn[0]), down = mju_max(mjMINVAL, dyn[1]);
      d->act_dot[adr] *= (1 - mju_exp(-h / down)) / (1 - mju_exp(-h / up));
    }
  }
}

static int rotor_init(const mjModel* m, mjData* d, int instance) {
  int body = -1, count = 0;
  for (int i = 0; i < m->nu; i++) {
    if (m->actuator_plugin[i] != instance) {
      continue;
    }
    count++;
    const mjtNum* gain = m->actuator_gainprm + i * mjNGAIN;
    if (m->actuator_trntype[i] != mjTRN_SITE) {
      return fail("needs a site transmission (site=\"...\" on the rotor axis)", i);
    }
    if (m->actuator_dyntype[i] != mjDYN_FILTEREXACT || m->actuator_actnum[i] != 1) {
      return fail("needs dyntype=\"filterexact\" and one activation (the rotor speed)", i);
    }
    if (!(gain[0] > 0) || !(gain[1] >= 0) || !(gain[2] == 1 || gain[2] == -1)) {
      return fail("gainprm must be (ct > 0, Jm >= 0, spin +1 or -1)", i);
    }
    if (!(m->actuator_dynprm[i * mjNDYN] > 0) || !(m->actuator_dynprm[i * mjNDYN + 1] >= 0)) {
      return fail("dynprm must be (Tm > 0, slowing-down time constant >= 0)", i);
    }
    if (lag_mode(m, instance) == LAG_COMMAND && !(gain[3] >= 0 && gain[4] >= 0 && gain[5] > 0)) {
      return fail("lag=\"command\" needs gainprm[3..5] = (c0 >= 0, c1 >= 0, c2 > 0), the thrust curve [N]", i);
    }
    int b = rotor_body(m, i);
    if (body >= 0 && b != body) {
      return fail("all rotors of one instance must sit on one body", i);
    }
    body = b;
  }
  if (!count) {
    return fail("no actuator names this plugin instance", -1);
  }
  if (m->body_jntnum[body] < 1 || m->jnt_type[m->body_jntadr[body]] != mjJNT_FREE) {
    return fail("the rotors' body must have a free joint (its first joint)", -1);
  }
  if ((m->opt.disableflags & mjDSBL_SPRING) && (m->opt.disableflags & mjDSBL_DAMPER)) {
    return fail("the model disables both spring and damper, so MuJoCo would skip the passive "
                "forces and with them the gyroscopic torque (18); enable one of them", -1);
  }
  return 0;
}

static void rotor_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data, int instance) {
}

static void rotor_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  int mode = lag_mode(m, instance);
  if (capability_bit & mjPLUGIN_ACTUATOR) {
    for (int i = 0; i < m->nu; i++) {
      if (m->actuator_plugin[i] != instance) {
        continue;
      }
      mjtNum act = step_activation(m, d, i);
      const mjtNum* gain = m->actuator_gainprm + i * mjNGAIN;
      d->actuator_force[i] = mode == LAG_THRUST    ? act
                             : mode == LAG_COMMAND ? command_thrust(gain, act)
                                                   : rotor_thrust(gain[0], act);
    }
  }
  if (capability_bit & mjPLUGIN_PASSIVE) {
    mjtNum k = 0;
    int body = -1;
    for (int i = 0; i < m->nu; i++) {
      if (m->actuator_plugin[i] != instance) {
        continue;
      }
      const mjtNum* gain = m->actuator_gainprm + i * mjNGAIN;
      mjtNum act = d->act[m->actuator_actadr[i] + m->actuator_actnum[i] - 1];
      k += rotor_gyro_k(gain[1], gain[2], rotor_speed(m, act, i, mode));
      body = rotor_body(m, i);
    }
    if (body < 0) {
      return;
    }
    // the free joint's angular dofs are the body rates (P, Q, R), in the body frame
    int dof = m->jnt_dofadr[m->body_jntadr[body]] + 3;
    mjtNum torque[2];
    gyroscopic_torque(d->qvel[dof], d->qvel[dof + 1], k, torque);
    d->qfrc_passive[dof] += torque[0];
    d->qfrc_passive[dof + 1] += torque[1];
  }
}

// ---- library interface (called from quad_mj.sim.rotor through ctypes) ---------------------------

int quad_mj_rotor_abi(void) {
  return mjVERSION_HEADER;
}

// why the last model was refused (init returned -1), for the Python error message
const char* quad_mj_rotor_last_error(void) {
  return last_error;
}

static const char* const kAttributes[] = {"lag"};

int quad_mj_rotor_register(void) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = "quad_mj.rotor";   // the name MJCF files use: kept across package layouts
  plugin.capabilityflags = mjPLUGIN_ACTUATOR | mjPLUGIN_PASSIVE;
  plugin.nattribute = 1;
  plugin.attributes = kAttributes;
  plugin.nstate = rotor_nstate;
  plugin.init = rotor_init;
  plugin.reset = rotor_reset;
  plugin.compute = rotor_compute;
  plugin.actuator_act_dot = rotor_act_dot;
  return mjp_registerPlugin(&plugin);
}
