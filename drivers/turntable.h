/*
 * turntable — one rotary axis (the object turntable, the light arc), behind
 * a small table of operations chosen by the rig's protocol name
 * ("modbus-tcp", "modbus-rtu": drivers/turntable_modbus.c speaking the
 * register map of drivers/turntable-registers.md).
 *
 * Every call is bounded by a timeout; a lost connection is re-established on
 * the next call (counted in the status); a drive fault (stall) is reported
 * with the drive's reason, and cleared once before a new move. Positions are
 * unwrapped degrees: the sequencer asks for 5, 10, ... 355, 360, never the
 * shortest way round, so the table never rewinds.
 *
 * Workload: a few calls per second while a move is polled. Not thread-safe:
 * one owner (the sequencer); status counters may be copied by others under
 * the owner's lock.
 */
#ifndef VT_TURNTABLE_H
#define VT_TURNTABLE_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/rig.h"

struct tt_status {
	bool connected;
	bool homed, moving, in_position, fault;
	int fault_code;           /* drive's code (1 stall, 2 not homed) */
	double position_deg;      /* last read, unwrapped */
	double target_deg;        /* last commanded */
	unsigned long moves;      /* moves completed */
	unsigned long timeouts;   /* calls that timed out */
	unsigned long reconnects; /* connections re-established */
	unsigned long errors;     /* other failed calls */
};

/* An open turntable: opaque (its fields are the backends', drivers/turntable_backend.h). */
struct turntable;

/* The counters and state as of the last call (borrowed while tt is open). */
const struct tt_status *tt_get_status(const struct turntable *tt);
/* "object" or "lights", as named in every message. */
const char *tt_name(const struct turntable *tt);



/*
 * Open the turntable described by rig (backend by rig->protocol), named
 * `name` in messages, each request bounded by timeout_ms. The connection is
 * attempted now; failing that, *out is still returned (disconnected) when
 * the error is a connection error, so that the caller can retry later.
 * Caller owns *out, free with tt_close().
 */
int tt_open(const char *name, const struct rig_turntable *rig, int timeout_ms,
	    struct turntable **out, struct vt_err *err);
void tt_close(struct turntable *tt);

/* Home and wait (up to timeout_ms overall) until homed and still. */
int tt_home(struct turntable *tt, int timeout_ms, struct vt_err *err);
/*
 * Move to target_deg (unwrapped) at the rig's speed and acceleration and
 * wait until in position (settled) or timeout_ms. A stall is -VT_EDEVICE
 * naming the turntable and the drive's fault.
 */
int tt_move(struct turntable *tt, double target_deg, int timeout_ms, struct vt_err *err);
/*
 * tt_move in two halves, so that the caller can work while the table turns:
 * tt_move_start returns once the drive took the move (after the same checks);
 * tt_move_wait waits (up to timeout_ms) until the table is in position at the
 * last target started, with tt_move's errors.
 */
int tt_move_start(struct turntable *tt, double target_deg, struct vt_err *err);
int tt_move_wait(struct turntable *tt, int timeout_ms, struct vt_err *err);
/* Stop now (decelerate). */
int tt_stop(struct turntable *tt, struct vt_err *err);
/* Refresh tt->st from the drive. */
int tt_poll(struct turntable *tt, struct vt_err *err);
/* Backend names known (for config errors), NULL-terminated. */
const char *const *tt_backends(void);


/*
 * libmodbus 3.1.6 waits with select() (in connect and in every receive),
 * which writes past the fd_set for fds >= FD_SETSIZE (1024). The Modbus
 * backend therefore refuses to call libmodbus unless the lowest free fd is
 * below FD_SETSIZE (the socket or tty it opens gets the lowest free fd), and
 * checks the fd it got. tt_fd_headroom(): 0 if the lowest free fd is below
 * FD_SETSIZE, else -EMFILE. tt_fd_below_setsize(fd): fd itself if below
 * FD_SETSIZE, else a close-on-exec dup below it (fd is closed), or -EMFILE.
 */
int tt_fd_headroom(void);
int tt_fd_below_setsize(int fd);

#endif
