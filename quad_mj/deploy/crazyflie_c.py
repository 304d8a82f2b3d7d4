"""The fixed C sources of the Crazyflie controller app (:mod:`quad_mj.deploy.crazyflie` writes them
with the generated policy): the controller glue, its header, the SIL declarations of the firmware
types and the app's build files.

All of it is quad_mj's own text. It is written against the *interface* of Bitcraze's
crazyflie-firmware (the out-of-tree controller entry points, the ``state_t``/``sensorData_t``/
``setpoint_t``/``control_t`` field names and units, ``controlModeForce``, the param and log
macros); no firmware code or comment is copied. Inside the firmware build the real headers are
included; with ``-DQUAD_MJ_SIL`` (the host tests) :data:`FIRMWARE_H` declares the few types and
fields the controller reads, so the layout does not matter, only the names.
"""

from __future__ import annotations

CONTROLLER_H = r"""/* quad_mj_controller.h - what quad_mj_controller.c shares with the firmware's log and param
 * tables and with the software-in-the-loop harness (written by `quad-mj export format=crazyflie`).
 */
#ifndef QUAD_MJ_CONTROLLER_H
#define QUAD_MJ_CONTROLLER_H

#include <stdint.h>

#include "quad_mj_policy.h"

/* param quadmj.arm: 0 = the firmware's PID flies (the policy runs alongside and is only logged),
 * 1 = the policy flies. Setting it to 1 starts an "episode": the policy's memory is cleared and the
 * position held is taken there. The guard sets it back to 0. */
extern uint8_t quadMjArm;
/* params quadmj.gx, gy, gz: the goal relative to the position where the policy was armed [m]
 * (world frame), used on each axis the commander gives no absolute position for. */
extern float quadMjGoalOffset[3];
/* log quadmj.f1..f4: the normalized force (0..1 of QUAD_MJ_THRUST_MAX) the policy commands for
 * motors M1..M4 (also while disarmed: the bench check). */
extern float quadMjForce[4];
/* the last observation the policy saw (log quadmj.ex, ey, ez: its position error) and its last full
 * action (a_T, a_tau_x, a_tau_y, a_tau_z; log quadmj.aT, ax, ay, az). */
extern float quadMjObs[QUAD_MJ_OBS_DIM];
extern float quadMjAction[4];
/* log quadmj.engaged (the policy drives the motors), quadmj.trips (times the guard disarmed it),
 * quadmj.us (microseconds the last decision took). */
extern uint8_t quadMjEngaged;
extern uint8_t quadMjTrips;
extern uint32_t quadMjPolicyUs;

#endif
"""

FIRMWARE_H = r"""/* quad_mj_firmware.h - quad_mj's own declarations of the Crazyflie firmware types the controller
 * reads, for host builds with -DQUAD_MJ_SIL (tests, CI). Inside the firmware build the real headers
 * (controller.h, stabilizer_types.h, ...) are used instead; the controller uses field names only,
 * so these need not match the firmware's layout, only its names and units.
 */
#ifndef QUAD_MJ_FIRMWARE_H
#define QUAD_MJ_FIRMWARE_H

#include <stdbool.h>
#include <stdint.h>

typedef uint32_t stabilizerStep_t;            /* stabilizer loop count, 1 kHz */

typedef struct { float x, y, z; } Axis3f;     /* a sensor triple */
typedef struct { uint32_t timestamp; float x, y, z; } point_t;      /* [m] */
typedef struct { uint32_t timestamp; float x, y, z; } velocity_t;   /* [m/s] */
typedef struct { float x, y, z, w; } quaternion_t;                  /* body to world */

typedef struct {
  point_t position;                           /* [m], world frame */
  velocity_t velocity;                        /* [m/s], world frame */
  quaternion_t attitudeQuaternion;
} state_t;

typedef struct {
  Axis3f gyro;                                /* body rates [deg/s] */
} sensorData_t;

typedef enum { modeDisable = 0, modeAbs, modeVelocity } stab_mode_t;
typedef struct { stab_mode_t x, y, z; } setpoint_mode_t;
typedef struct {
  point_t position;                           /* [m], world frame */
  setpoint_mode_t mode;
} setpoint_t;

typedef enum { controlModeLegacy = 0, controlModeForceTorque = 1, controlModeForce = 2 } control_mode_t;
typedef struct {
  float normalizedForces[4];                  /* per motor M1..M4, 0..1 of THRUST_MAX */
  control_mode_t controlMode;
} control_t;

/* The Crazyflie 2.1(+) per-motor full thrust of the battery-compensated curve [N]. */
#ifndef THRUST_MAX
#define THRUST_MAX 0.12f
#endif

void controllerOutOfTreeInit(void);
bool controllerOutOfTreeTest(void);
void controllerOutOfTree(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                         const state_t *state, const stabilizerStep_t stabilizerStep);

#endif
"""

CONTROLLER_C = r"""/* quad_mj_controller.c - a quad_mj policy as the Crazyflie's out-of-tree controller.
 *
 * Written by `quad-mj export format=crazyflie` (README.md beside src/ says how to build, flash,
 * check on the bench and fly it). Built inside the firmware (make, with CRAZYFLIE_BASE) against
 * the firmware's headers; with -DQUAD_MJ_SIL on a host against quad_mj_firmware.h.
 *
 * Every stabilizer tick (1 kHz) this controller
 *   1. runs the firmware's PID controller, which flies while the policy is not armed;
 *   2. on the first armed tick starts an episode: previous action, action history and error
 *      integral 0, the motor-lag model at hover, and the position held (the anchor) taken here;
 *   3. reads the state estimate: position and world velocity [m, m/s], the attitude quaternion
 *      (Z-Y-X Euler angles from it; state->attitude is not used: its pitch has the legacy sign),
 *      the gyro [deg/s] as body rates [rad/s]; the goal is the commander's absolute position on
 *      each axis that has one (setpoint->mode.x/y/z == modeAbs), else anchor + goal offset;
 *   4. every QUAD_MJ_DECISION_TICKS ticks (the policy's decision period) builds the observation
 *      as quad_mj's environment does and runs the policy and the trained mixer, Action2RPM; the
 *      rotor speeds are held until the next decision;
 *   5. when armed, writes the per-motor forces F = ct w^2 as controlModeForce, normalized by
 *      QUAD_MJ_THRUST_MAX (the firmware's THRUST_MAX), to motors M1..M4;
 *   6. steps the motor-lag model (the rotor speeds the policy observes when the task has them).
 * The guard disarms the policy (the PID takes over) when the drone leaves the task's bounds.
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#ifdef QUAD_MJ_SIL
#include "quad_mj_firmware.h"
#define QUAD_MJ_NOW_US() 0u
#else
#include "autoconf.h"         /* the CONFIG_ options first: controller.h declares the OOT entry points under one */
#include "FreeRTOS.h"
#include "task.h"
#include "app.h"
#include "controller.h"
#include "controller_pid.h"
#include "log.h"
#include "param.h"
#include "platform_defaults.h"
#include "usec_time.h"
#define QUAD_MJ_NOW_US() ((uint32_t)usecTimestamp())
#endif

#include "quad_mj_controller.h"

/* Without the battery-compensated thrust curve the firmware sends a normalized force to the motor
 * as its PWM ratio, not as a force: the commands would mean something else. */
#if !defined(QUAD_MJ_SIL) && !defined(CONFIG_ENABLE_THRUST_BAT_COMPENSATED)
#error "quad_mj: CONFIG_ENABLE_THRUST_BAT_COMPENSATED must be on (app-config): the policy commands forces, which only the battery-compensated thrust curve turns into PWM"
#endif

/* Per-motor force of a normalized command of 1 [N]: the firmware's own THRUST_MAX (its
 * battery-compensated thrust curve maps normalizedForces[i] * THRUST_MAX newtons to a PWM ratio),
 * or -DQUAD_MJ_THRUST_MAX=... */
#ifndef QUAD_MJ_THRUST_MAX
#define QUAD_MJ_THRUST_MAX THRUST_MAX
#endif

uint8_t quadMjArm = 0;
float quadMjGoalOffset[3] = QUAD_MJ_GOAL_OFFSET;
float quadMjForce[4];
float quadMjObs[QUAD_MJ_OBS_DIM];
float quadMjAction[4];
uint8_t quadMjEngaged = 0;
uint8_t quadMjTrips = 0;
uint32_t quadMjPolicyUs = 0;

static const int channelOf[QUAD_MJ_ACTION_DIM] = QUAD_MJ_CHANNELS;   /* action entry -> full-action channel */
static const int rotorOf[4] = QUAD_MJ_ROTOR_OF_MOTOR;                /* firmware motor M1..M4 -> quad_mj rotor */

static bool engaged;             /* the policy drives the motors */
static bool episodeStart;        /* the next decision is an episode's first */
static uint32_t ticksToDecision; /* 0: decide at this tick */
static float anchor[3];          /* where the policy was armed [m] */
static float previousAction[4];  /* the last decision's full action, clipped to [-1, 1] */
#if QUAD_MJ_ACTION_HISTORY > 0
static float actionHistory[QUAD_MJ_ACTION_HISTORY][4];   /* the ones before it, most recent first */
#endif
#ifdef QUAD_MJ_ERROR_INTEGRAL_CLIP
static float errorIntegral[3];   /* [m s] */
#endif
static float rotorCommand[4];    /* quad_mj rotor order, held between decisions [RPM] */
static float rotorLag[4];        /* the motor-lag model: rotor speed [RPM] (thrust [N] when the lag is on thrust) */

static float clampf(float v, float lo, float hi) {
  return v < lo ? lo : (v > hi ? hi : v);
}

#if QUAD_MJ_LAG_ON_COMMAND
/* The identified thrust curve T(u) = c0 + c1 u + c2 u^2 [N] and its inverse, clipped to [0, 1]. */
static float curveThrust(float u) {
  return QUAD_MJ_THRUST_C0 + (QUAD_MJ_THRUST_C1 + QUAD_MJ_THRUST_C2 * u) * u;
}

static float curveCommand(float force) {
  float disc = QUAD_MJ_THRUST_C1 * QUAD_MJ_THRUST_C1 - 4.0f * QUAD_MJ_THRUST_C2 * (QUAD_MJ_THRUST_C0 - force);
  float u = (sqrtf(disc > 0.0f ? disc : 0.0f) - QUAD_MJ_THRUST_C1) / (2.0f * QUAD_MJ_THRUST_C2);
  return clampf(u, 0.0f, 1.0f);
}
#endif

static float lagValueOf(float rpm) {
#if QUAD_MJ_LAG_ON_COMMAND
  return curveCommand(QUAD_MJ_CT * rpm * rpm);
#elif QUAD_MJ_LAG_ON_THRUST
  return QUAD_MJ_CT * rpm * rpm;
#else
  return rpm;
#endif
}

static float rotorSpeedOf(float lagValue) {
#if QUAD_MJ_LAG_ON_COMMAND
  const float force = curveThrust(lagValue);
  return sqrtf((force > 0.0f ? force : 0.0f) / QUAD_MJ_CT);
#elif QUAD_MJ_LAG_ON_THRUST
  return sqrtf((lagValue > 0.0f ? lagValue : 0.0f) / QUAD_MJ_CT);
#else
  return lagValue;
#endif
}

/* A new episode, as quad_mj's environment starts one: memory cleared, rotors at hover. */
static void startEpisode(void) {
  memset(previousAction, 0, sizeof(previousAction));
#if QUAD_MJ_ACTION_HISTORY > 0
  memset(actionHistory, 0, sizeof(actionHistory));
#endif
#ifdef QUAD_MJ_ERROR_INTEGRAL_CLIP
  memset(errorIntegral, 0, sizeof(errorIntegral));
#endif
  for (int r = 0; r < 4; r++) {
    rotorCommand[r] = QUAD_MJ_HOVER_RPM;
    rotorLag[r] = lagValueOf(QUAD_MJ_HOVER_RPM);
  }
  episodeStart = true;
  ticksToDecision = 0;
}

void controllerOutOfTreeInit(void) {
#ifndef QUAD_MJ_SIL
  controllerPidInit();
#endif
  engaged = false;
  quadMjEngaged = 0;
  startEpisode();
}

bool controllerOutOfTreeTest(void) {
  return true;
}

/* kin = position error [m], Z-Y-X Euler angles (phi, theta, psi) [rad], body velocity R^T v [m/s],
 * body rates (P, Q, R) [rad/s]: quad_mj's kinematics (12), (22)-(23), in float. */
static void kinematics(const state_t *state, const sensorData_t *sensors, const float goal[3], float kin[12]) {
  const float x = state->attitudeQuaternion.x, y = state->attitudeQuaternion.y;
  const float z = state->attitudeQuaternion.z, w = state->attitudeQuaternion.w;
  const float deg = 0.017453292519943295f;
  const float vx = state->velocity.x, vy = state->velocity.y, vz = state->velocity.z;
  const float s = 2.0f * (w * y - z * x);
  kin[0] = state->position.x - goal[0];
  kin[1] = state->position.y - goal[1];
  kin[2] = state->position.z - goal[2];
  kin[3] = atan2f(2.0f * (w * x + y * z), 1.0f - 2.0f * (x * x + y * y));
  kin[4] = asinf(clampf(s, -1.0f, 1.0f));
  kin[5] = atan2f(2.0f * (w * z + x * y), 1.0f - 2.0f * (y * y + z * z));
  /* R_ib columns dotted with v: (U, V, W) = R_ib^T v */
  kin[6] = (1.0f - 2.0f * (y * y + z * z)) * vx + 2.0f * (x * y + w * z) * vy + 2.0f * (x * z - w * y) * vz;
  kin[7] = 2.0f * (x * y - w * z) * vx + (1.0f - 2.0f * (x * x + z * z)) * vy + 2.0f * (y * z + w * x) * vz;
  kin[8] = 2.0f * (x * z + w * y) * vx + 2.0f * (y * z - w * x) * vy + (1.0f - 2.0f * (x * x + y * y)) * vz;
  kin[9] = sensors->gyro.x * deg;
  kin[10] = sensors->gyro.y * deg;
  kin[11] = sensors->gyro.z * deg;
}

#ifndef QUAD_MJ_NO_GUARD
/* Outside the task's bounds (where the policy never flew in training), or a non-finite state. */
static bool outOfBounds(const float kin[12]) {
  const float d2 = kin[0] * kin[0] + kin[1] * kin[1] + kin[2] * kin[2];
  for (int c = 0; c < 12; c++) {
    if (!isfinite(kin[c])) return true;
  }
  return d2 > QUAD_MJ_MAX_POSITION_ERROR * QUAD_MJ_MAX_POSITION_ERROR || fabsf(kin[3]) > QUAD_MJ_MAX_TILT
         || fabsf(kin[4]) > QUAD_MJ_MAX_TILT || fabsf(kin[9]) > QUAD_MJ_MAX_RATE
         || fabsf(kin[10]) > QUAD_MJ_MAX_RATE || fabsf(kin[11]) > QUAD_MJ_MAX_RATE;
}
#endif

#ifdef QUAD_MJ_ERROR_INTEGRAL_CLIP
/* Conditional integration (Task.error_integral_radius): the integral grows only while the error's
 * norm is within the radius, and holds outside it. */
static bool integralGrows(const float kin[12]) {
#ifdef QUAD_MJ_ERROR_INTEGRAL_RADIUS
  return kin[0] * kin[0] + kin[1] * kin[1] + kin[2] * kin[2]
         <= QUAD_MJ_ERROR_INTEGRAL_RADIUS * QUAD_MJ_ERROR_INTEGRAL_RADIUS;
#else
  (void)kin;
  return true;
#endif
}
#endif

/* One decision: the observation in the task's layout, the policy, Action2RPM; the memory moves on
 * as quad_mj/envs/core.py moves it (the error integral grows by the error the decision sees, except
 * at an episode's first; the history takes the previous action, which becomes this one). */
static void decide(const float kin[12]) {
  float *obs = quadMjObs;
  float action[QUAD_MJ_ACTION_DIM];
  float scale = 1.0f;
#ifdef QUAD_MJ_ERROR_INTEGRAL_CLIP
  if (!episodeStart && integralGrows(kin)) {
    for (int c = 0; c < 3; c++) {
      errorIntegral[c] = clampf(errorIntegral[c] + kin[c] * QUAD_MJ_DECISION_PERIOD,
                                -QUAD_MJ_ERROR_INTEGRAL_CLIP, QUAD_MJ_ERROR_INTEGRAL_CLIP);
    }
  }
#endif
#ifdef QUAD_MJ_POSITION_ERROR_CLIP
  {
    const float norm = sqrtf(kin[0] * kin[0] + kin[1] * kin[1] + kin[2] * kin[2]);
    if (norm > QUAD_MJ_POSITION_ERROR_CLIP) scale = QUAD_MJ_POSITION_ERROR_CLIP / norm;
  }
#endif
  for (int c = 0; c < 3; c++) {
    obs[QUAD_MJ_OBS_POSITION_ERROR + c] = kin[c] * scale;
    obs[QUAD_MJ_OBS_EULER + c] = kin[3 + c];
    obs[QUAD_MJ_OBS_BODY_VELOCITY + c] = kin[6 + c];
    obs[QUAD_MJ_OBS_BODY_RATES + c] = kin[9 + c];
  }
  for (int k = 0; k < 4; k++) obs[QUAD_MJ_OBS_PREVIOUS_ACTION + k] = previousAction[k];
#ifdef QUAD_MJ_OBS_ROTOR_SPEED
  for (int r = 0; r < 4; r++) obs[QUAD_MJ_OBS_ROTOR_SPEED + r] = rotorSpeedOf(rotorLag[r]) / QUAD_MJ_HOVER_RPM - 1.0f;
#endif
#if QUAD_MJ_ACTION_HISTORY > 0
  for (int j = 0; j < QUAD_MJ_ACTION_HISTORY; j++) {
    for (int k = 0; k < 4; k++) obs[QUAD_MJ_OBS_ACTION_HISTORY + 4 * j + k] = actionHistory[j][k];
  }
#endif
#ifdef QUAD_MJ_ERROR_INTEGRAL_CLIP
  for (int c = 0; c < 3; c++) obs[QUAD_MJ_OBS_ERROR_INTEGRAL + c] = errorIntegral[c];
#endif

  quad_mj_policy(obs, action);

  float full[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  for (int k = 0; k < QUAD_MJ_ACTION_DIM; k++) {
    full[channelOf[k]] = isfinite(action[k]) ? clampf(action[k], -1.0f, 1.0f) : 0.0f;
  }
#if QUAD_MJ_ACTION_HISTORY > 0
  for (int j = QUAD_MJ_ACTION_HISTORY - 1; j > 0; j--) {
    for (int k = 0; k < 4; k++) actionHistory[j][k] = actionHistory[j - 1][k];
  }
  for (int k = 0; k < 4; k++) actionHistory[0][k] = previousAction[k];
#endif
  for (int k = 0; k < 4; k++) {
    previousAction[k] = full[k];
    quadMjAction[k] = full[k];
  }
  quad_mj_action_to_rpm(full, rotorCommand);
  episodeStart = false;
}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                         const state_t *state, const stabilizerStep_t stabilizerStep) {
  float goal[3], kin[12];
#ifdef QUAD_MJ_SIL
  (void)stabilizerStep;
  control->controlMode = controlModeForce;          /* the SIL's stand-in for the PID: motors off */
  for (int k = 0; k < 4; k++) control->normalizedForces[k] = 0.0f;
#else
  controllerPid(control, setpoint, sensors, state, stabilizerStep);
#endif
  const bool armed = quadMjArm != 0;
  if (armed && !engaged) {
    startEpisode();
  }
  if (!engaged || !armed) {                          /* disarmed: the anchor follows the drone */
    anchor[0] = state->position.x;
    anchor[1] = state->position.y;
    anchor[2] = state->position.z;
  }
  engaged = armed;
  goal[0] = setpoint->mode.x == modeAbs ? setpoint->position.x : anchor[0] + quadMjGoalOffset[0];
  goal[1] = setpoint->mode.y == modeAbs ? setpoint->position.y : anchor[1] + quadMjGoalOffset[1];
  goal[2] = setpoint->mode.z == modeAbs ? setpoint->position.z : anchor[2] + quadMjGoalOffset[2];
  kinematics(state, sensors, goal, kin);
#ifndef QUAD_MJ_NO_GUARD
  if (engaged && outOfBounds(kin)) {
    engaged = false;
    quadMjArm = 0;
    if (quadMjTrips < 255) quadMjTrips++;
  }
#endif
  quadMjEngaged = engaged ? 1 : 0;

  if (ticksToDecision == 0) {
    const uint32_t start = QUAD_MJ_NOW_US();
    decide(kin);
    quadMjPolicyUs = QUAD_MJ_NOW_US() - start;
    ticksToDecision = QUAD_MJ_DECISION_TICKS;
  }
  ticksToDecision--;

  for (int m = 0; m < 4; m++) {
    const int r = rotorOf[m];
    const float w = rotorCommand[r];
    const float force = QUAD_MJ_CT * w * w;
    /* what the motor is sent: the firmware clips a normalized force to [0, 1] */
    const float sent = force > QUAD_MJ_THRUST_MAX ? sqrtf(QUAD_MJ_THRUST_MAX / QUAD_MJ_CT) : w;
    quadMjForce[m] = clampf(force / QUAD_MJ_THRUST_MAX, 0.0f, 1.0f);
    /* the motor-lag model, one tick: the exact first-order lag (30) of the speed sent */
    const float target = lagValueOf(sent);
    const float gain = target < rotorLag[r] ? QUAD_MJ_LAG_DOWN : QUAD_MJ_LAG_UP;
    rotorLag[r] += (target - rotorLag[r]) * gain;
  }
  if (engaged) {
    control->controlMode = controlModeForce;
    for (int m = 0; m < 4; m++) control->normalizedForces[m] = quadMjForce[m];
  }
}

#ifndef QUAD_MJ_SIL
/* The app layer needs an appMain; the controller runs in the stabilizer task, so this one sleeps. */
void appMain(void) {
  while (1) {
    vTaskDelay(M2T(1000));
  }
}

PARAM_GROUP_START(quadmj)
PARAM_ADD(PARAM_UINT8, arm, &quadMjArm)
PARAM_ADD(PARAM_FLOAT, gx, &quadMjGoalOffset[0])
PARAM_ADD(PARAM_FLOAT, gy, &quadMjGoalOffset[1])
PARAM_ADD(PARAM_FLOAT, gz, &quadMjGoalOffset[2])
PARAM_GROUP_STOP(quadmj)

LOG_GROUP_START(quadmj)
LOG_ADD(LOG_FLOAT, f1, &quadMjForce[0])
LOG_ADD(LOG_FLOAT, f2, &quadMjForce[1])
LOG_ADD(LOG_FLOAT, f3, &quadMjForce[2])
LOG_ADD(LOG_FLOAT, f4, &quadMjForce[3])
LOG_ADD(LOG_FLOAT, ex, &quadMjObs[QUAD_MJ_OBS_POSITION_ERROR + 0])
LOG_ADD(LOG_FLOAT, ey, &quadMjObs[QUAD_MJ_OBS_POSITION_ERROR + 1])
LOG_ADD(LOG_FLOAT, ez, &quadMjObs[QUAD_MJ_OBS_POSITION_ERROR + 2])
LOG_ADD(LOG_FLOAT, aT, &quadMjAction[0])
LOG_ADD(LOG_FLOAT, ax, &quadMjAction[1])
LOG_ADD(LOG_FLOAT, ay, &quadMjAction[2])
LOG_ADD(LOG_FLOAT, az, &quadMjAction[3])
LOG_ADD(LOG_UINT8, engaged, &quadMjEngaged)
LOG_ADD(LOG_UINT8, trips, &quadMjTrips)
LOG_ADD(LOG_UINT32, us, &quadMjPolicyUs)
LOG_GROUP_STOP(quadmj)
#endif
"""

MAKEFILE = r"""# A quad_mj policy as a Crazyflie out-of-tree controller app (written by `quad-mj export format=crazyflie`).
#
#   make CRAZYFLIE_BASE=/path/to/crazyflie-firmware          # build (the firmware's own Kbuild build)
#   make CRAZYFLIE_BASE=/path/to/crazyflie-firmware cload    # flash over the Crazyradio (bootloader mode)
#   make sil                                                 # host check: compile with -DQUAD_MJ_SIL, no firmware
#
# CRAZYFLIE_BASE is a checkout of https://github.com/bitcraze/crazyflie-firmware (with its
# submodules); app-config holds the firmware options this app needs (merged into the build's .config).

CRAZYFLIE_BASE ?= ../crazyflie-firmware
OOT := $(CURDIR)
OOT_CONFIG := $(CURDIR)/app-config

SIL_CC ?= gcc
SIL_CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror

ifeq ($(MAKECMDGOALS),sil)
.PHONY: sil
sil:
	$(SIL_CC) $(SIL_CFLAGS) -DQUAD_MJ_SIL -Isrc -c src/quad_mj_policy.c -o build_sil_policy.o
	$(SIL_CC) $(SIL_CFLAGS) -DQUAD_MJ_SIL -Isrc -c src/quad_mj_controller.c -o build_sil_controller.o
	@echo "quad_mj: the controller compiles on the host (-DQUAD_MJ_SIL)"
else
ifeq ($(wildcard $(CRAZYFLIE_BASE)/tools/make/oot.mk),)
$(error CRAZYFLIE_BASE=$(CRAZYFLIE_BASE) is not a crazyflie-firmware checkout (no tools/make/oot.mk): run make CRAZYFLIE_BASE=/path/to/crazyflie-firmware)
endif
include $(CRAZYFLIE_BASE)/tools/make/oot.mk
endif
"""

KBUILD = "obj-y += src/\n"
SRC_KBUILD = "obj-y += quad_mj_policy.o\nobj-y += quad_mj_controller.o\n"

APP_CONFIG = """CONFIG_APP_ENABLE=y
CONFIG_APP_PRIORITY=1
CONFIG_APP_STACKSIZE=350
CONFIG_CONTROLLER_OOT=y
CONFIG_ENABLE_THRUST_BAT_COMPENSATED=y
"""
"""The firmware options: the app layer (it needs an appMain), the out-of-tree controller, and the
battery-compensated thrust curve whose THRUST_MAX the normalized forces are fractions of. The
propeller choice (2.1+ by default, legacy, thrust upgrade kit) is left to the firmware's
configuration: THRUST_MAX follows it."""

GITIGNORE = "build/\nbuild_sil_*.o\n"
