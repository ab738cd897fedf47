#include "drivers/turntable_backend.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <time.h>
#include <unistd.h>

#include "lib/log.h"
#include "lib/monoclock.h"

/* Polling period while waiting for a move: short against settle times, cheap on loopback. */
#define TT_POLL_US 2000

static const struct {
	const char *protocol;
	const struct tt_ops *ops;
} backends[] = {
	{"modbus-tcp", &tt_modbus_ops},
	{"modbus-rtu", &tt_modbus_ops},
};

const char *const *tt_backends(void)
{
	static const char *const names[] = {"modbus-tcp", "modbus-rtu", NULL};
	return names;
}

int tt_fd_headroom(void)
{
	int probe = fcntl(0, F_DUPFD_CLOEXEC, 0);

	if (probe < 0 && errno == EBADF) {
		/* fd 0 closed: then 0 is free and below FD_SETSIZE */
		return 0;
	}
	if (probe < 0)
		return -errno;
	close(probe);
	return probe < FD_SETSIZE ? 0 : -EMFILE;
}

int tt_fd_below_setsize(int fd)
{
	int low;

	if (fd < FD_SETSIZE)
		return fd;
	low = fcntl(fd, F_DUPFD_CLOEXEC, 0);
	if (low < 0)
		return -errno;
	if (low >= FD_SETSIZE) {
		close(low);
		return -EMFILE;
	}
	close(fd);
	return low;
}

static void sleep_us(long us)
{
	struct timespec ts = {us / 1000000, (us % 1000000) * 1000};

	while (nanosleep(&ts, &ts) < 0 && errno == EINTR)
		;
}

int tt_open(const char *name, const struct rig_turntable *rig, int timeout_ms,
	    struct turntable **out, struct vt_err *err)
{
	const struct tt_ops *ops = NULL;
	struct turntable *tt;
	int rc;

	*out = NULL;
	for (size_t i = 0; i < sizeof(backends) / sizeof(backends[0]); i++)
		if (!strcmp(backends[i].protocol, rig->protocol))
			ops = backends[i].ops;
	if (!ops)
		return vt_errf(err, -VT_ECONFIG,
			       "turntable %s: protocol \"%s\" is not modbus-tcp or modbus-rtu", name,
			       rig->protocol);
	tt = calloc(1, sizeof(*tt));
	if (!tt)
		return vt_errf(err, -ENOMEM, "turntable %s: out of memory", name);
	tt->ops = ops;
	snprintf(tt->name, sizeof(tt->name), "%s", name);
	tt->rig = *rig;
	tt->timeout_ms = timeout_ms > 0 ? timeout_ms : 1000;
	rc = ops->open(tt, err);
	if (rc && tt->priv) {
		/* a connection error: hand the handle back, the caller retries later */
		*out = tt;
		return rc;
	}
	if (rc) {
		free(tt);
		return rc;
	}
	*out = tt;
	return 0;
}

void tt_close(struct turntable *tt)
{
	if (!tt)
		return;
	tt->ops->close(tt);
	free(tt);
}

int tt_poll(struct turntable *tt, struct vt_err *err) { return tt->ops->poll(tt, err); }

int tt_stop(struct turntable *tt, struct vt_err *err) { return tt->ops->stop(tt, err); }

static const char *fault_name(int code)
{
	switch (code) {
	case 1: return "stall (following error: the axis is blocked)";
	case 2: return "not homed";
	default: return "unknown fault";
	}
}

/* Clear a latched drive fault once; fail if it stays. */
static int clear_fault(struct turntable *tt, struct vt_err *err)
{
	int rc, code = tt->st.fault_code;

	vt_warn("turntable", "%s: clearing drive fault %d (%s)", tt->name, code,
		fault_name(code));
	rc = tt->ops->clear_fault(tt, err);
	if (!rc)
		rc = tt->ops->poll(tt, err);
	if (!rc && tt->st.fault)
		rc = vt_errf(err, -VT_EDEVICE, "turntable %s: fault %d (%s) does not clear",
			     tt->name, tt->st.fault_code, fault_name(tt->st.fault_code));
	return rc;
}

int tt_home(struct turntable *tt, int timeout_ms, struct vt_err *err)
{
	long long deadline = mono_us() + (long long)timeout_ms * 1000;
	int rc;

	if ((rc = tt->ops->poll(tt, err)))
		return rc;
	if (tt->st.fault && (rc = clear_fault(tt, err)))
		return rc;
	if ((rc = tt->ops->start_home(tt, err)))
		return rc;
	for (;;) {
		if ((rc = tt->ops->poll(tt, err)))
			return rc;
		if (tt->st.fault)
			return vt_errf(err, -VT_EDEVICE, "turntable %s: homing failed: fault %d (%s)",
				       tt->name, tt->st.fault_code, fault_name(tt->st.fault_code));
		if (tt->st.homed && !tt->st.moving)
			return 0;
		if (mono_us() > deadline) {
			tt->st.timeouts++;
			return vt_errf(err, -VT_ETIMEOUT,
				       "turntable %s: not homed after %d ms (at %.3f deg)", tt->name,
				       timeout_ms, tt->st.position_deg);
		}
		sleep_us(TT_POLL_US);
	}
}

int tt_move_start(struct turntable *tt, double target_deg, struct vt_err *err)
{
	int rc;

	if (!isfinite(target_deg) || fabs(target_deg) > 2e6)
		return vt_errf(err, -VT_ERANGE, "turntable %s: target %g deg out of range",
			       tt->name, target_deg);
	if ((rc = tt->ops->poll(tt, err)))
		return rc;
	if (tt->st.fault && (rc = clear_fault(tt, err)))
		return rc;
	if (!tt->st.homed)
		return vt_errf(err, -VT_EDEVICE, "turntable %s: not homed; home it first", tt->name);
	if ((rc = tt->ops->start_move(tt, target_deg, tt->rig.max_speed_dps, tt->rig.accel_dps2,
				      err)))
		return rc;
	tt->st.target_deg = target_deg;
	return 0;
}

int tt_move_wait(struct turntable *tt, int timeout_ms, struct vt_err *err)
{
	long long deadline = mono_us() + (long long)timeout_ms * 1000;
	double target_deg = tt->st.target_deg;
	int rc;

	for (;;) {
		if ((rc = tt->ops->poll(tt, err)))
			return rc;
		if (tt->st.fault)
			return vt_errf(err, -VT_EDEVICE,
				       "turntable %s: move to %.3f deg failed at %.3f deg: %s",
				       tt->name, target_deg, tt->st.position_deg,
				       fault_name(tt->st.fault_code));
		if (tt->st.in_position && !tt->st.moving) {
			tt->st.moves++;
			return 0;
		}
		if (mono_us() > deadline) {
			tt->st.timeouts++;
			return vt_errf(err, -VT_ETIMEOUT,
				       "turntable %s: not in position at %.3f deg after %d ms (at %.3f)",
				       tt->name, target_deg, timeout_ms, tt->st.position_deg);
		}
		sleep_us(TT_POLL_US);
	}
}

int tt_move(struct turntable *tt, double target_deg, int timeout_ms, struct vt_err *err)
{
	int rc = tt_move_start(tt, target_deg, err);

	return rc ? rc : tt_move_wait(tt, timeout_ms, err);
}

const struct tt_status *tt_get_status(const struct turntable *tt) { return &tt->st; }

const char *tt_name(const struct turntable *tt) { return tt->name; }
