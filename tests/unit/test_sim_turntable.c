/*
 * The simulated turntable through the real libmodbus client: homing, moves
 * against an independent trapezoid, settle time, status and fault bits,
 * exception replies, injected faults, and Modbus RTU over a pseudo-terminal.
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <time.h>

#include <modbus.h>

#include "tests/sim/sim_turntable.h"

#include "lib/monoclock.h"

#define SCALE 0.05 /* real s per modelled s */

static struct simtt_opts opts(bool rtu)
{
	struct simtt_opts o = { 0 };
	o.name = "object";
	snprintf(o.rig.protocol, sizeof(o.rig.protocol), "%s", rtu ? "modbus-rtu" : "modbus-tcp");
	snprintf(o.rig.host, sizeof(o.rig.host), "127.0.0.1");
	o.rig.port = 0;
	o.rig.unit = 3;
	o.rig.max_speed_dps = 30;
	o.rig.accel_dps2 = 60;
	o.rig.settle_ms = 300;
	o.rig.position_noise_deg = 0.005;
	o.time_scale = SCALE;
	o.seed = 7;
	o.rtu_pty = rtu;
	o.powerup_deg = 350; /* 10 degrees to the index mark */
	return o;
}

static modbus_t *client(struct simtt *tt, bool rtu)
{
	modbus_t *c;
	if (rtu)
		c = modbus_new_rtu(simtt_endpoint(tt) + 4, 19200, 'N', 8, 1);
	else
		c = modbus_new_tcp("127.0.0.1", simtt_port(tt));
	if (!c)
		return NULL;
	modbus_set_slave(c, 3);
	modbus_set_response_timeout(c, 1, 0);
	if (modbus_connect(c) < 0) {
		modbus_free(c);
		return NULL;
	}
	return c;
}

static uint16_t rd(modbus_t *c, int addr)
{
	uint16_t v = 0xffff;
	if (modbus_read_registers(c, addr, 1, &v) != 1)
		return 0xffff;
	return v;
}

static int32_t rd32(modbus_t *c, int addr)
{
	uint16_t v[2] = { 0, 0 };
	if (modbus_read_registers(c, addr, 2, v) != 2)
		return INT32_MIN;
	return (int32_t)((uint32_t)v[0] << 16 | v[1]);
}

static int command(modbus_t *c, int32_t target_mdeg, uint32_t speed, uint32_t accel, uint16_t cmd)
{
	uint16_t r[7] = { (uint16_t)((uint32_t)target_mdeg >> 16), (uint16_t)target_mdeg,
			  (uint16_t)(speed >> 16), (uint16_t)speed, (uint16_t)(accel >> 16),
			  (uint16_t)accel, cmd };
	return modbus_write_registers(c, 2, 7, r) == 7 ? 0 : -errno;
}

/* Poll STATUS until (s & mask) == want, bounded; returns the status or 0xffff. */
static uint16_t wait_status(modbus_t *c, uint16_t mask, uint16_t want, double timeout_s)
{
	double end = mono_s() + timeout_s;
	uint16_t s = 0xffff;
	while (mono_s() < end) {
		s = rd(c, SIMTT_REG_STATUS);
		if (s != 0xffff && (s & mask) == want)
			return s;
		struct timespec ts = { 0, 2000000 };
		nanosleep(&ts, NULL);
	}
	return 0xffff;
}

/* Independent rest-to-rest trapezoid: position after t s of a move of D > 0. */
static double trapezoid(double D, double v, double a, double t)
{
	double ta = v / a, da = 0.5 * a * ta * ta;
	if (2 * da > D) { /* triangular */
		ta = sqrt(D / a);
		double T = 2 * ta;
		if (t <= 0) return 0;
		if (t >= T) return D;
		if (t < ta) return 0.5 * a * t * t;
		double r = T - t;
		return D - 0.5 * a * r * r;
	}
	double tc = (D - 2 * da) / v, T = 2 * ta + tc;
	if (t <= 0) return 0;
	if (t >= T) return D;
	if (t < ta) return 0.5 * a * t * t;
	if (t < ta + tc) return da + v * (t - ta);
	double r = T - t;
	return D - 0.5 * a * r * r;
}

static void home(modbus_t *c)
{
	CHECK(command(c, 0, 30000, 60000, SIMTT_CMD_HOME) == 0);
	uint16_t s = wait_status(c, SIMTT_ST_HOMED | SIMTT_ST_MOVING, SIMTT_ST_HOMED, 5);
	CHECK(s != 0xffff);
}

static void test_homing_required(void)
{
	struct simtt *tt = NULL;
	struct simtt_opts o = opts(false);
	struct vt_err err = { "" };
	CHECK_OK(simtt_start(&o, &tt, &err));
	if (!tt)
		return;
	modbus_t *c = client(tt, false);
	CHECK(c != NULL);
	if (!c)
		goto out;
	CHECK(rd(c, SIMTT_REG_DEVICE_ID) == SIMTT_DEVICE_ID);
	CHECK(rd(c, SIMTT_REG_STATUS) == 0);
	CHECK(rd32(c, SIMTT_REG_MAX_SPEED) == 30000);
	uint16_t count0 = rd(c, SIMTT_REG_CMD_COUNT);
	/* a move before homing is refused with NOT_HOMED */
	CHECK(command(c, 5000, 20000, 40000, SIMTT_CMD_MOVE) == 0);
	CHECK(rd(c, SIMTT_REG_STATUS) & SIMTT_ST_FAULT);
	CHECK(rd(c, SIMTT_REG_FAULT_CODE) == SIMTT_FAULT_NOT_HOMED);
	CHECK(rd(c, SIMTT_REG_CMD_COUNT) == count0);
	/* while faulted, HOME is refused too; CLEAR_FAULT clears */
	CHECK(command(c, 0, 20000, 40000, SIMTT_CMD_HOME) == 0);
	CHECK(!(rd(c, SIMTT_REG_STATUS) & SIMTT_ST_MOVING));
	CHECK(modbus_write_register(c, SIMTT_REG_COMMAND, SIMTT_CMD_CLEAR_FAULT) == 1);
	CHECK(rd(c, SIMTT_REG_STATUS) == 0);
	CHECK(rd(c, SIMTT_REG_FAULT_CODE) == 0);
	/* homing: 10 degrees at half speed, then HOMED and position 0 */
	double t0 = mono_s();
	CHECK(command(c, 0, 30000, 60000, SIMTT_CMD_HOME) == 0);
	uint16_t s = rd(c, SIMTT_REG_STATUS);
	CHECK((s & (SIMTT_ST_MOVING | SIMTT_ST_HOMING)) == (SIMTT_ST_MOVING | SIMTT_ST_HOMING));
	s = wait_status(c, SIMTT_ST_HOMED | SIMTT_ST_MOVING, SIMTT_ST_HOMED, 5);
	double dt = mono_s() - t0;
	CHECK(s != 0xffff);
	double model = simtt_move_time_s(10, 15, 60);
	CHECK(dt >= model * SCALE * 0.95);
	CHECK(dt < model * SCALE + 0.5);
	CHECK(rd32(c, SIMTT_REG_ACTUAL_POS) == 0);
	struct simtt_state st;
	simtt_get_state(tt, &st);
	CHECK_NEAR(st.angle_deg, 0, 1e-9);
	modbus_close(c);
	modbus_free(c);
out:
	simtt_stop(tt);
}

static void test_move_profile(void)
{
	struct simtt *tt = NULL;
	struct simtt_opts o = opts(false);
	struct vt_err err = { "" };
	CHECK_OK(simtt_start(&o, &tt, &err));
	if (!tt)
		return;
	modbus_t *c = client(tt, false);
	CHECK(c != NULL);
	if (!c)
		goto out;
	home(c);
	/* 90 degrees at 30 deg/s, 60 deg/s^2: 3.5 s profile + 0.3 s settle (modelled) */
	double D = 90, v = 30, a = 60;
	double t0 = mono_s();
	CHECK(command(c, 90000, 30000, 60000, SIMTT_CMD_MOVE) == 0);
	double t_cmd = mono_s();
	int reads = 0, bad = 0;
	int32_t last = -1;
	uint16_t s = 0;
	while (mono_s() - t0 < 5) {
		double ta = mono_s();
		int32_t p = rd32(c, SIMTT_REG_ACTUAL_POS);
		double tb = mono_s();
		s = rd(c, SIMTT_REG_STATUS);
		if (s & SIMTT_ST_IN_POSITION)
			break;
		if (!(s & SIMTT_ST_MOVING))
			continue; /* settling */
		/* the true position lies between the profile at the bracketing times */
		double lo = trapezoid(D, v, a, (ta - t_cmd) / SCALE) * 1000 - 2;
		double hi = trapezoid(D, v, a, (tb - t0) / SCALE) * 1000 + 2;
		if (p < lo || p > hi || p < last)
			bad++;
		last = p;
		reads++;
	}
	double dt = mono_s() - t0;
	CHECK(s & SIMTT_ST_IN_POSITION);
	CHECK(!(s & SIMTT_ST_MOVING));
	CHECK(reads >= 3);
	CHECK(bad == 0);
	double model = 3.5 + 0.3;
	CHECK_NEAR(simtt_move_time_s(D, v, a), 3.5, 1e-12);
	CHECK(dt >= model * SCALE * 0.97);
	CHECK(dt < model * SCALE + 0.5);
	/* repeatability error: a few mdeg */
	CHECK(abs(rd32(c, SIMTT_REG_ACTUAL_POS) - 90000) <= 30);
	/* a short move is triangular: 2*sqrt(d/a) */
	CHECK_NEAR(simtt_move_time_s(5, 30, 60), 2 * sqrt(5.0 / 60), 1e-12);
	t0 = mono_s();
	CHECK(command(c, 95000, 30000, 60000, SIMTT_CMD_MOVE) == 0);
	CHECK(!(rd(c, SIMTT_REG_STATUS) & SIMTT_ST_IN_POSITION));
	s = wait_status(c, SIMTT_ST_IN_POSITION, SIMTT_ST_IN_POSITION, 5);
	dt = mono_s() - t0;
	CHECK(dt >= (2 * sqrt(5.0 / 60) + 0.3) * SCALE * 0.97);
	struct simtt_state st;
	simtt_get_state(tt, &st);
	CHECK_NEAR(st.angle_deg, 95, 0.05);
	CHECK(st.moves == 2);
	modbus_close(c);
	modbus_free(c);
out:
	simtt_stop(tt);
}

static void test_exceptions(void)
{
	struct simtt *tt = NULL;
	struct simtt_opts o = opts(false);
	struct vt_err err = { "" };
	CHECK_OK(simtt_start(&o, &tt, &err));
	if (!tt)
		return;
	modbus_t *c = client(tt, false);
	CHECK(c != NULL);
	if (!c)
		goto out;
	uint16_t v[40];
	/* read-only registers */
	CHECK(modbus_write_register(c, SIMTT_REG_STATUS, 1) == -1 && errno == EMBXILADD);
	/* beyond the map */
	CHECK(modbus_read_registers(c, 30, 4, v) == -1 && errno == EMBXILADD);
	/* speed above the maximum, speed 0, unknown command: nothing applied */
	CHECK(command(c, 1000, 31000, 60000, SIMTT_CMD_HOME) == -EMBXILVAL);
	CHECK(command(c, 1000, 0, 60000, SIMTT_CMD_HOME) == -EMBXILVAL);
	CHECK(command(c, 1000, 1000, 60000, 9) == -EMBXILVAL);
	CHECK(rd32(c, SIMTT_REG_TARGET_POS) == 0);
	CHECK(rd(c, SIMTT_REG_STATUS) == 0);
	/* unsupported function */
	uint8_t bits[8];
	CHECK(modbus_read_bits(c, 0, 8, bits) == -1 && errno == EMBXILFUN);
	/* the whole map reads, input registers mirror it */
	CHECK(modbus_read_registers(c, 0, SIMTT_N_REGS, v) == SIMTT_N_REGS);
	CHECK(modbus_read_input_registers(c, 0, 2, v + 32) == 2 && v[32] == SIMTT_DEVICE_ID);
	/* another unit id gets no answer */
	modbus_set_slave(c, 4);
	modbus_set_response_timeout(c, 0, 200000);
	CHECK(modbus_read_registers(c, 0, 1, v) == -1 && errno == ETIMEDOUT);
	modbus_close(c);
	modbus_free(c);
out:
	simtt_stop(tt);
}

static void test_faults(void)
{
	struct simtt *tt = NULL;
	struct simtt_opts o = opts(false);
	struct vt_err err = { "" };
	CHECK_OK(simtt_start(&o, &tt, &err));
	if (!tt)
		return;
	modbus_t *c = client(tt, false);
	CHECK(c != NULL);
	if (!c)
		goto out;
	home(c);
	/* stall: never in position, FAULT + STALL; position stuck short of the target */
	simtt_fault_stall(tt, true);
	CHECK(command(c, 60000, 30000, 60000, SIMTT_CMD_MOVE) == 0);
	uint16_t s = wait_status(c, SIMTT_ST_FAULT, SIMTT_ST_FAULT, 5);
	CHECK(s != 0xffff && !(s & SIMTT_ST_IN_POSITION) && !(s & SIMTT_ST_MOVING));
	CHECK(rd(c, SIMTT_REG_FAULT_CODE) == SIMTT_FAULT_STALL);
	int32_t p = rd32(c, SIMTT_REG_ACTUAL_POS);
	CHECK(p > 0 && p < 60000);
	/* refused while faulted; clear, remove the cause, move again */
	uint16_t n0 = rd(c, SIMTT_REG_CMD_COUNT);
	CHECK(command(c, 60000, 30000, 60000, SIMTT_CMD_MOVE) == 0);
	CHECK(rd(c, SIMTT_REG_CMD_COUNT) == n0);
	simtt_fault_stall(tt, false);
	CHECK(modbus_write_register(c, SIMTT_REG_COMMAND, SIMTT_CMD_CLEAR_FAULT) == 1);
	CHECK(command(c, 60000, 30000, 60000, SIMTT_CMD_MOVE) == 0);
	s = wait_status(c, SIMTT_ST_IN_POSITION, SIMTT_ST_IN_POSITION, 5);
	CHECK(s != 0xffff && !(s & SIMTT_ST_FAULT));
	/* STOP during a move: stops, never in position */
	CHECK(command(c, 0, 30000, 60000, SIMTT_CMD_MOVE) == 0);
	CHECK(modbus_write_register(c, SIMTT_REG_COMMAND, SIMTT_CMD_STOP) == 1);
	s = wait_status(c, SIMTT_ST_MOVING, 0, 5);
	CHECK(s != 0xffff && !(s & SIMTT_ST_IN_POSITION));
	p = rd32(c, SIMTT_REG_ACTUAL_POS);
	CHECK(p > 0 && p < 60000);
	/* exception replies */
	simtt_fault_exception(tt, MODBUS_EXCEPTION_SLAVE_OR_SERVER_FAILURE, 2);
	uint16_t v;
	CHECK(modbus_read_registers(c, 0, 1, &v) == -1 && errno == EMBXSFAIL);
	CHECK(modbus_read_registers(c, 0, 1, &v) == -1 && errno == EMBXSFAIL);
	CHECK(modbus_read_registers(c, 0, 1, &v) == 1 && v == SIMTT_DEVICE_ID);
	/* silence: the client times out, then the device answers again */
	simtt_fault_silent(tt, 0.4);
	modbus_set_response_timeout(c, 0, 150000);
	CHECK(modbus_read_registers(c, 0, 1, &v) == -1 && errno == ETIMEDOUT);
	simtt_fault_silent(tt, 0);
	modbus_flush(c);
	modbus_set_response_timeout(c, 1, 0);
	int ok = 0;
	for (int i = 0; i < 3 && !ok; i++) /* a late answer may still be in flight */
		ok = modbus_read_registers(c, 0, 1, &v) == 1 && v == SIMTT_DEVICE_ID;
	CHECK(ok);
	modbus_close(c);
	modbus_free(c);
out:
	simtt_stop(tt);
}

static void test_rtu_pty(void)
{
	struct simtt *tt = NULL;
	struct simtt_opts o = opts(true);
	struct vt_err err = { "" };
	CHECK_OK(simtt_start(&o, &tt, &err));
	if (!tt)
		return;
	CHECK(strncmp(simtt_endpoint(tt), "rtu:/dev/pts/", 13) == 0);
	modbus_t *c = client(tt, true);
	CHECK(c != NULL);
	if (!c)
		goto out;
	CHECK(rd(c, SIMTT_REG_DEVICE_ID) == SIMTT_DEVICE_ID);
	home(c);
	CHECK(command(c, 20000, 30000, 60000, SIMTT_CMD_MOVE) == 0);
	uint16_t s = wait_status(c, SIMTT_ST_IN_POSITION, SIMTT_ST_IN_POSITION, 5);
	CHECK(s != 0xffff);
	CHECK(abs(rd32(c, SIMTT_REG_ACTUAL_POS) - 20000) <= 30);
	CHECK(modbus_write_register(c, SIMTT_REG_STATUS, 0) == -1 && errno == EMBXILADD);
	modbus_close(c);
	modbus_free(c);
out:
	simtt_stop(tt);
}

static void test_bad_options(void)
{
	struct simtt *tt = NULL;
	struct simtt_opts o = opts(false);
	struct vt_err err = { "" };
	o.time_scale = 0;
	CHECK(simtt_start(&o, &tt, &err) == -VT_ECONFIG && tt == NULL);
	o = opts(false);
	o.rig.max_speed_dps = NAN;
	CHECK(simtt_start(&o, &tt, &err) == -VT_ECONFIG);
	simtt_stop(NULL);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_homing_required);
	RUN(test_move_profile);
	RUN(test_exceptions);
	RUN(test_faults);
	RUN(test_rtu_pty);
	RUN(test_bad_options);
	return check_done();
}
