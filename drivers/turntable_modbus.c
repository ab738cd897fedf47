/*
 * turntable_modbus — the turntable backend for drives with the register map
 * of drivers/turntable-registers.md, over Modbus TCP or RTU (libmodbus).
 *
 * libmodbus errors (errno right after the call) are converted here and go no
 * further. A request that times out or fails at the transport level closes
 * the connection; the next call reconnects (libmodbus would otherwise pair a
 * late answer with the next request). Every fd libmodbus gets is checked to
 * be below FD_SETSIZE before libmodbus select()s on it (turntable.h).
 */
#include "drivers/turntable_backend.h"

#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <modbus.h>

#include "lib/log.h"

enum {
	REG_DEVICE_ID = 0,
	REG_TARGET_POS = 2,
	REG_COMMAND = 8,
	REG_CMD_COUNT = 9,
	REG_ACTUAL_POS = 16,
	REG_STATUS = 18,
	REG_FAULT_CODE = 19,
	REG_MAX_SPEED = 22,
	REG_MAX_ACCEL = 24,
	DEVICE_ID = 0x5654,
	CMD_MOVE = 1,
	CMD_HOME = 2,
	CMD_STOP = 3,
	CMD_CLEAR_FAULT = 4,
	ST_MOVING = 1 << 0,
	ST_IN_POSITION = 1 << 1,
	ST_HOMED = 1 << 2,
	ST_FAULT = 1 << 3,
};

struct mb {
	modbus_t *ctx;
	bool connected;
	bool ever_connected;
	uint16_t cmd_count;     /* from the last poll */
	uint32_t max_speed, max_accel; /* mdeg/s, mdeg/s^2 (from the drive) */
	bool warned_down;       /* log a lost connection once, then count */
};

static void disconnect(struct turntable *tt)
{
	struct mb *m = tt->priv;

	if (m->ctx) {
		modbus_close(m->ctx);
		modbus_free(m->ctx);
		m->ctx = NULL;
	}
	m->connected = false;
	tt->st.connected = false;
}

/* A libmodbus failure: convert errno once, drop the link on transport errors. */
static int mb_fail(struct turntable *tt, const char *what, struct vt_err *err)
{
	int e = errno;
	int code;

	if (e == ETIMEDOUT) {
		tt->st.timeouts++;
		code = -VT_ETIMEOUT;
	} else if (e >= MODBUS_ENOBASE && e < MODBUS_ENOBASE + 20) {
		tt->st.errors++;
		code = -VT_EDEVICE;
	} else {
		tt->st.errors++;
		code = -EIO;
	}
	/* exceptions are answers: the link is fine; anything else resets it */
	if (!(e > MODBUS_ENOBASE && e <= MODBUS_ENOBASE + 11 && e != EMBBADDATA))
		disconnect(tt);
	return vt_errf(err, code, "turntable %s: %s: %s (%s)", tt->name, what, modbus_strerror(e),
		       e == ETIMEDOUT ? "no answer within the timeout" : "request failed");
}

static int mb_connect(struct turntable *tt, struct vt_err *err)
{
	struct mb *m = tt->priv;
	uint16_t r[4];
	int rc, fd;

	if (m->connected)
		return 0;
	if (tt_fd_headroom() != 0)
		return vt_errf(err, -EMFILE,
			       "turntable %s: no free file descriptor below %d; libmodbus's select() "
			       "cannot use higher ones", tt->name, FD_SETSIZE);
	if (!strcmp(tt->rig.protocol, "modbus-rtu"))
		m->ctx = modbus_new_rtu(tt->rig.host, 19200, 'N', 8, 1);
	else
		m->ctx = modbus_new_tcp(tt->rig.host, tt->rig.port);
	if (!m->ctx)
		return vt_errf(err, -VT_ECONFIG, "turntable %s: bad address %s:%d: %s", tt->name,
			       tt->rig.host, tt->rig.port, modbus_strerror(errno));
	modbus_set_slave(m->ctx, tt->rig.unit > 0 ? tt->rig.unit : 1);
	modbus_set_response_timeout(m->ctx, (uint32_t)(tt->timeout_ms / 1000),
				    (uint32_t)(tt->timeout_ms % 1000) * 1000);
	modbus_set_byte_timeout(m->ctx, (uint32_t)(tt->timeout_ms / 1000),
				(uint32_t)(tt->timeout_ms % 1000) * 1000);
	if (modbus_connect(m->ctx) < 0) {
		int e = errno;
		modbus_free(m->ctx);
		m->ctx = NULL;
		tt->st.errors++;
		return vt_errf(err, -EIO, "turntable %s: cannot connect to %s:%d: %s", tt->name,
			       tt->rig.host, tt->rig.port, modbus_strerror(e));
	}
	fd = modbus_get_socket(m->ctx);
	rc = tt_fd_below_setsize(fd);
	if (rc < 0) {
		modbus_close(m->ctx);
		modbus_free(m->ctx);
		m->ctx = NULL;
		return vt_errf(err, -EMFILE, "turntable %s: connection got fd %d >= %d", tt->name,
			       fd, FD_SETSIZE);
	}
	if (rc != fd)
		modbus_set_socket(m->ctx, rc);
	m->connected = true;
	tt->st.connected = true;
	/* identify the map and read the drive's limits */
	if (modbus_read_registers(m->ctx, REG_DEVICE_ID, 2, r) != 2)
		return mb_fail(tt, "reading the device id", err);
	if (r[0] != DEVICE_ID || r[1] != 1) {
		disconnect(tt);
		return vt_errf(err, -VT_EDEVICE,
			       "turntable %s: device id 0x%04x version %u is not a vitrine drive "
			       "(0x5654 v1)", tt->name, r[0], r[1]);
	}
	if (modbus_read_registers(m->ctx, REG_MAX_SPEED, 4, r) != 4)
		return mb_fail(tt, "reading the drive limits", err);
	m->max_speed = (uint32_t)r[0] << 16 | r[1];
	m->max_accel = (uint32_t)r[2] << 16 | r[3];
	if (m->ever_connected) {
		tt->st.reconnects++;
		vt_info("turntable", "%s: reconnected to %s:%d", tt->name, tt->rig.host,
			tt->rig.port);
	}
	m->ever_connected = true;
	m->warned_down = false;
	return 0;
}

static int mb_open(struct turntable *tt, struct vt_err *err)
{
	tt->priv = calloc(1, sizeof(struct mb));
	if (!tt->priv)
		return vt_errf(err, -ENOMEM, "turntable %s: out of memory", tt->name);
	return mb_connect(tt, err);
}

static void mb_close(struct turntable *tt)
{
	if (!tt->priv)
		return;
	disconnect(tt);
	free(tt->priv);
	tt->priv = NULL;
}

static int mb_poll(struct turntable *tt, struct vt_err *err)
{
	struct mb *m = tt->priv;
	uint16_t r[REG_FAULT_CODE - REG_CMD_COUNT + 1];
	int rc = mb_connect(tt, err);

	if (rc)
		return rc;
	if (modbus_read_registers(m->ctx, REG_CMD_COUNT, (int)(sizeof(r) / sizeof(r[0])), r) !=
	    (int)(sizeof(r) / sizeof(r[0])))
		return mb_fail(tt, "reading the status", err);
	m->cmd_count = r[0];
	tt->st.position_deg =
		(double)(int32_t)((uint32_t)r[REG_ACTUAL_POS - REG_CMD_COUNT] << 16 |
				  r[REG_ACTUAL_POS - REG_CMD_COUNT + 1]) / 1000.0;
	uint16_t s = r[REG_STATUS - REG_CMD_COUNT];
	tt->st.moving = s & ST_MOVING;
	tt->st.in_position = s & ST_IN_POSITION;
	tt->st.homed = s & ST_HOMED;
	tt->st.fault = s & ST_FAULT;
	tt->st.fault_code = r[REG_FAULT_CODE - REG_CMD_COUNT];
	return 0;
}

/* Write registers, then check CMD_COUNT moved on (the drive took the command). */
static int send_command(struct turntable *tt, int addr, const uint16_t *regs, int n,
			const char *what, struct vt_err *err)
{
	struct mb *m = tt->priv;
	uint16_t before;
	int rc = mb_poll(tt, err);

	if (rc)
		return rc;
	before = m->cmd_count;
	if (modbus_write_registers(m->ctx, addr, n, regs) != n)
		return mb_fail(tt, what, err);
	if ((rc = mb_poll(tt, err)))
		return rc;
	if (m->cmd_count == before) {
		tt->st.errors++;
		return vt_errf(err, -VT_EDEVICE, "turntable %s: %s refused by the drive (fault %d)",
			       tt->name, what, tt->st.fault_code);
	}
	return 0;
}

static int mb_start_home(struct turntable *tt, struct vt_err *err)
{
	uint16_t cmd = CMD_HOME;

	return send_command(tt, REG_COMMAND, &cmd, 1, "home", err);
}

static uint32_t clamp_u32(double v, uint32_t max)
{
	if (!(v >= 1))
		return max ? max : 1;
	if (max && v > max)
		return max;
	return v > 4e9 ? 4000000000u : (uint32_t)v;
}

static int mb_start_move(struct turntable *tt, double target_deg, double speed_dps,
			 double accel_dps2, struct vt_err *err)
{
	struct mb *m = tt->priv;
	int32_t target = (int32_t)(target_deg * 1000.0 + (target_deg < 0 ? -0.5 : 0.5));
	uint32_t speed, accel;
	uint16_t r[7];
	int rc = mb_connect(tt, err);

	if (rc)
		return rc;
	speed = clamp_u32(speed_dps * 1000.0, m->max_speed);
	accel = clamp_u32(accel_dps2 * 1000.0, m->max_accel);
	r[0] = (uint16_t)((uint32_t)target >> 16);
	r[1] = (uint16_t)((uint32_t)target & 0xffff);
	r[2] = (uint16_t)(speed >> 16);
	r[3] = (uint16_t)(speed & 0xffff);
	r[4] = (uint16_t)(accel >> 16);
	r[5] = (uint16_t)(accel & 0xffff);
	r[6] = CMD_MOVE;
	return send_command(tt, REG_TARGET_POS, r, 7, "move", err);
}

static int mb_stop(struct turntable *tt, struct vt_err *err)
{
	uint16_t cmd = CMD_STOP;

	return send_command(tt, REG_COMMAND, &cmd, 1, "stop", err);
}

static int mb_clear_fault(struct turntable *tt, struct vt_err *err)
{
	uint16_t cmd = CMD_CLEAR_FAULT;

	return send_command(tt, REG_COMMAND, &cmd, 1, "clear fault", err);
}

const struct tt_ops tt_modbus_ops = {
	.name = "modbus",
	.open = mb_open,
	.close = mb_close,
	.poll = mb_poll,
	.start_home = mb_start_home,
	.start_move = mb_start_move,
	.stop = mb_stop,
	.clear_fault = mb_clear_fault,
};
