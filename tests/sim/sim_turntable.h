/*
 * sim_turntable — a simulated turntable drive: a Modbus server (TCP on
 * loopback, or RTU on a pseudo-terminal) speaking the register map of
 * drivers/turntable-registers.md, with a motion model behind it.
 *
 * Motion: trapezoidal profiles (re-targeting and stopping from any state),
 * settling after the profile, a repeatability error per move, homing required
 * after power-up. The model runs in modelled time = real time / time_scale and
 * is evaluated lazily from CLOCK_MONOTONIC whenever someone asks (a Modbus
 * request, a camera trigger), so there is no ticking thread and positions
 * are exact functions of time.
 *
 * One server thread per turntable serves up to SIMTT_MAX_CLIENTS TCP
 * connections (or the pty) one request at a time. Faults (stall, silence,
 * exception replies) can be switched at any time from any thread.
 * Workload: a few requests per second per client while polling a move.
 */
#ifndef VT_SIM_TURNTABLE_H
#define VT_SIM_TURNTABLE_H

#include <stdbool.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/rig.h"

#define SIMTT_MAX_CLIENTS 8

/* Register addresses and values (drivers/turntable-registers.md). */
enum {
	SIMTT_REG_DEVICE_ID = 0,
	SIMTT_REG_MAP_VERSION = 1,
	SIMTT_REG_TARGET_POS = 2,
	SIMTT_REG_SPEED = 4,
	SIMTT_REG_ACCEL = 6,
	SIMTT_REG_COMMAND = 8,
	SIMTT_REG_CMD_COUNT = 9,
	SIMTT_REG_ACTUAL_POS = 16,
	SIMTT_REG_STATUS = 18,
	SIMTT_REG_FAULT_CODE = 19,
	SIMTT_REG_ACTUAL_SPEED = 20,
	SIMTT_REG_MAX_SPEED = 22,
	SIMTT_REG_MAX_ACCEL = 24,
	SIMTT_REG_SETTLE_MS = 26,
	SIMTT_N_REGS = 32,
};
#define SIMTT_DEVICE_ID 0x5654
enum { SIMTT_CMD_MOVE = 1, SIMTT_CMD_HOME = 2, SIMTT_CMD_STOP = 3, SIMTT_CMD_CLEAR_FAULT = 4 };
enum {
	SIMTT_ST_MOVING = 1 << 0,
	SIMTT_ST_IN_POSITION = 1 << 1,
	SIMTT_ST_HOMED = 1 << 2,
	SIMTT_ST_FAULT = 1 << 3,
	SIMTT_ST_HOMING = 1 << 4,
	SIMTT_ST_SETTLING = 1 << 5,
};
enum { SIMTT_FAULT_NONE = 0, SIMTT_FAULT_STALL = 1, SIMTT_FAULT_NOT_HOMED = 2 };

struct simtt;

struct simtt_opts {
	const char *name;               /* "object", "lights": for logs and faults */
	struct rig_turntable rig;       /* protocol, host, port, unit, limits */
	double time_scale;              /* real duration = modelled duration * time_scale, > 0 */
	uint64_t seed;                  /* repeatability errors, power-up angle */
	bool rtu_pty;                   /* serve Modbus RTU on a new pty (ignores host/port) */
	double powerup_deg;             /* physical angle at power-up, [0, 360); < 0: from seed */
};

/* The state at one moment (modelled). */
struct simtt_state {
	double position_deg;            /* encoder position, unwrapped (meaningful when homed) */
	double angle_deg;               /* physical angle of the table, [0, 360) */
	double velocity_dps;
	double target_deg;              /* the last MOVE's target */
	uint16_t status;                /* SIMTT_ST_* */
	uint16_t fault;                 /* SIMTT_FAULT_* */
	uint32_t moves;                 /* MOVE commands accepted since start */
};

/*
 * Create the server, bind/listen (TCP) or open the pty (RTU), start its
 * thread. On success *out is owned by the caller, free with simtt_stop().
 * Errors: -EADDRINUSE etc. (bind), -VT_ECONFIG (bad options), -ENOMEM.
 */
int simtt_start(const struct simtt_opts *o, struct simtt **out, struct vt_err *err);
/* Stop the thread, close every socket/pty, free. NULL is fine. */
void simtt_stop(struct simtt *tt);
/* "tcp:127.0.0.1:1502" or "rtu:/dev/pts/7"; borrowed, valid until simtt_stop. */
const char *simtt_endpoint(const struct simtt *tt);
const char *simtt_name(const struct simtt *tt);
/* The TCP port bound (rig port 0 binds an ephemeral one); 0 for RTU. */
int simtt_port(const struct simtt *tt);
/* The state now. Thread-safe. */
void simtt_get_state(struct simtt *tt, struct simtt_state *st);
/*
 * Callback run (on the server thread) whenever a MOVE or HOME is accepted,
 * with the target angle in degrees [0, 360): lets the simulator prefetch
 * what the cameras will need there. May be NULL.
 */
void simtt_set_move_hook(struct simtt *tt, void (*fn)(void *ctx, double angle_deg), void *ctx);

/* Faults (tests/sim/sim_faults.h drives these). Thread-safe. */
/* The next moves stall halfway (fault STALL) while on; also blocks a move running now. */
void simtt_fault_stall(struct simtt *tt, bool on);
/* Read requests and never answer, for `seconds` of real time (0 ends it). */
void simtt_fault_silent(struct simtt *tt, double seconds);
/* Answer the next `count` requests with Modbus exception `code` (1..11). */
void simtt_fault_exception(struct simtt *tt, int code, int count);

/* Profile duration (modelled seconds) of a move of `distance_deg` from rest to rest. */
double simtt_move_time_s(double distance_deg, double speed_dps, double accel_dps2);

#endif
