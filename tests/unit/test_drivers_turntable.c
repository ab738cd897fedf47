/*
 * The turntable driver (drivers/turntable_modbus.c) against scansim's Modbus
 * turntable (tests/sim/sim_turntable.c) on loopback TCP and on a pty (RTU):
 * homing, moves, stall, silence (timeout + reconnect), exception replies, and
 * the guard against libmodbus's select() on fds >= 1024.
 */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/select.h>
#include <unistd.h>

#include "drivers/turntable_backend.h"
#include "tests/sim/sim_turntable.h"
#include "tests/unit/check.h"

static struct rig_turntable sim_rig(void)
{
	struct rig_turntable r;

	memset(&r, 0, sizeof(r));
	snprintf(r.protocol, sizeof(r.protocol), "modbus-tcp");
	snprintf(r.host, sizeof(r.host), "127.0.0.1");
	r.port = 0;
	r.unit = 1;
	r.max_speed_dps = 90;
	r.accel_dps2 = 360;
	r.settle_ms = 100;
	r.position_noise_deg = 0.001;
	return r;
}

static struct simtt *start_sim(struct rig_turntable *client_rig, bool rtu)
{
	struct simtt_opts o;
	struct simtt *sim = NULL;
	struct vt_err err;

	memset(&o, 0, sizeof(o));
	o.name = "object";
	o.rig = sim_rig();
	o.time_scale = 0.02;
	o.seed = 7;
	o.rtu_pty = rtu;
	o.powerup_deg = 123;
	if (simtt_start(&o, &sim, &err)) {
		printf("  simtt_start: %s\n", err.msg);
		return NULL;
	}
	*client_rig = o.rig;
	if (rtu) {
		snprintf(client_rig->protocol, sizeof(client_rig->protocol), "modbus-rtu");
		snprintf(client_rig->host, sizeof(client_rig->host), "%s",
			 simtt_endpoint(sim) + strlen("rtu:"));
	} else {
		client_rig->port = simtt_port(sim);
	}
	return sim;
}

static void home_and_move(bool rtu)
{
	struct rig_turntable rig;
	struct simtt *sim = start_sim(&rig, rtu);
	struct turntable *tt = NULL;
	struct simtt_state st;
	struct vt_err err = {{0}};
	int rc;

	CHECK(sim != NULL);
	if (!sim)
		return;
	rc = tt_open("object", &rig, 1000, &tt, &err);
	CHECK(rc == 0);
	if (rc) {
		printf("  %s\n", err.msg);
		goto out;
	}
	/* a move before homing is refused with a clear message */
	CHECK(tt_move(tt, 5, 2000, &err) == -VT_EDEVICE && strstr(err.msg, "not homed"));
	rc = tt_home(tt, 20000, &err);
	CHECK(rc == 0);
	if (rc)
		printf("  home: %s\n", err.msg);
	simtt_get_state(sim, &st);
	CHECK(st.status & SIMTT_ST_HOMED);
	CHECK_NEAR(tt->st.position_deg, 0, 0.01);
	for (int k = 1; k <= 3; k++) {
		rc = tt_move(tt, 5.0 * k, 10000, &err);
		CHECK(rc == 0);
		if (rc)
			printf("  move: %s\n", err.msg);
		simtt_get_state(sim, &st);
		CHECK((st.status & SIMTT_ST_IN_POSITION) && !(st.status & SIMTT_ST_MOVING));
		CHECK_NEAR(st.position_deg, 5.0 * k, 0.01);
		CHECK_NEAR(tt->st.position_deg, 5.0 * k, 0.01);
	}
	/* unwrapped: past one full turn without rewinding */
	CHECK_OK(tt_move(tt, 365, 20000, &err));
	simtt_get_state(sim, &st);
	CHECK_NEAR(st.angle_deg, 5, 0.01);
	CHECK(tt->st.moves == 4);
out:
	tt_close(tt);
	simtt_stop(sim);
}

static void test_tcp_home_move(void) { home_and_move(false); }
static void test_rtu_home_move(void) { home_and_move(true); }

static void test_stall_fault(void)
{
	struct rig_turntable rig;
	struct simtt *sim = start_sim(&rig, false);
	struct turntable *tt = NULL;
	struct vt_err err = {{0}};

	if (!sim) {
		CHECK(0);
		return;
	}
	CHECK_OK(tt_open("object", &rig, 1000, &tt, &err));
	CHECK_OK(tt_home(tt, 20000, &err));
	simtt_fault_stall(sim, true);
	CHECK(tt_move(tt, 90, 20000, &err) == -VT_EDEVICE);
	CHECK(strstr(err.msg, "turntable object") && strstr(err.msg, "stall"));
	/* still stalled: the fault comes back on the next move */
	CHECK(tt_move(tt, 90, 20000, &err) == -VT_EDEVICE);
	simtt_fault_stall(sim, false);
	/* the cause is gone: the driver clears the latched fault and moves */
	CHECK_OK(tt_move(tt, 90, 20000, &err));
	CHECK_NEAR(tt->st.position_deg, 90, 0.01);
	tt_close(tt);
	simtt_stop(sim);
}

static void test_silence_and_reconnect(void)
{
	struct rig_turntable rig;
	struct simtt *sim = start_sim(&rig, false);
	struct turntable *tt = NULL;
	struct vt_err err = {{0}};
	int rc;

	if (!sim) {
		CHECK(0);
		return;
	}
	CHECK_OK(tt_open("object", &rig, 150, &tt, &err));
	CHECK_OK(tt_home(tt, 20000, &err));
	simtt_fault_silent(sim, 0.5);
	rc = tt_poll(tt, &err);
	CHECK(rc == -VT_ETIMEOUT && strstr(err.msg, "turntable object"));
	CHECK(tt->st.timeouts >= 1 && !tt->st.connected);
	/* after the silence ends the next calls reconnect (bounded loop) */
	rc = -1;
	for (int i = 0; i < 40 && rc; i++)
		rc = tt_poll(tt, &err);
	CHECK(rc == 0);
	CHECK(tt->st.connected && tt->st.reconnects >= 1);
	CHECK_OK(tt_move(tt, 10, 10000, &err));

	/* exception replies are device errors, not a lost link */
	simtt_fault_exception(sim, 4, 1);
	rc = tt_poll(tt, &err);
	CHECK(rc == -VT_EDEVICE);
	CHECK_OK(tt_poll(tt, &err));
	tt_close(tt);
	simtt_stop(sim);
}

static void test_server_gone(void)
{
	struct rig_turntable rig;
	struct simtt *sim = start_sim(&rig, false);
	struct turntable *tt = NULL;
	struct vt_err err = {{0}};

	if (!sim) {
		CHECK(0);
		return;
	}
	CHECK_OK(tt_open("object", &rig, 300, &tt, &err));
	simtt_stop(sim);
	CHECK(tt_poll(tt, &err) < 0);
	CHECK(tt_poll(tt, &err) < 0 && strstr(err.msg, "cannot connect"));
	tt_close(tt);
	/* never connected at all: the handle comes back for later retries */
	tt = NULL;
	CHECK(tt_open("object", &rig, 300, &tt, &err) < 0 && tt != NULL);
	tt_close(tt);
}

/* libmodbus 3.1.6 select()s: with every fd below 1024 in use the driver refuses. */
static void test_fd_guard(void)
{
	struct rig_turntable rig;
	struct simtt *sim = start_sim(&rig, false);
	struct turntable *tt = NULL;
	struct rlimit rl;
	struct vt_err err = {{0}};
	int fds[1200], n = 0, rc;

	if (!sim) {
		CHECK(0);
		return;
	}
	getrlimit(RLIMIT_NOFILE, &rl);
	if (rl.rlim_cur < 1300) {
		rl.rlim_cur = rl.rlim_max < 2048 ? rl.rlim_max : 2048;
		setrlimit(RLIMIT_NOFILE, &rl);
	}
	if (rl.rlim_cur < 1300) {
		SKIP("RLIMIT_NOFILE hard limit %lu < 1300", (unsigned long)rl.rlim_max);
		simtt_stop(sim);
		return;
	}
	/* take every fd up to beyond 1024 */
	while (n < 1200) {
		int fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
		if (fd < 0)
			break;
		fds[n++] = fd;
		if (fd >= FD_SETSIZE + 20)
			break;
	}
	CHECK(n > 0 && fds[n - 1] >= FD_SETSIZE);
	CHECK(tt_fd_headroom() == -EMFILE);
	rc = tt_open("object", &rig, 500, &tt, &err);
	CHECK(rc == -EMFILE && strstr(err.msg, "below 1024"));
	tt_close(tt);
	tt = NULL;
	/* an fd above the limit moves below it once one is free */
	{
		int high = fds[n - 1];
		int low_slot = 100;
		int low_fd = fds[low_slot];
		close(low_fd);
		int got = tt_fd_below_setsize(high);
		CHECK(got == low_fd);
		fds[n - 1] = got;
		fds[low_slot] = -1;
	}
	/*
	 * free two low fds (ours, and the one the in-process simulator accepts on,
	 * since it runs libmodbus too): the driver connects below 1024 and works
	 * while fds >= 1024 are open
	 */
	close(fds[200]);
	close(fds[201]);
	fds[200] = fds[201] = -1;
	rc = tt_open("object", &rig, 1000, &tt, &err);
	CHECK(rc == 0);
	if (rc)
		printf("  %s\n", err.msg);
	else {
		CHECK_OK(tt_home(tt, 20000, &err));
		CHECK_OK(tt_move(tt, 5, 10000, &err));
	}
	tt_close(tt);
	for (int i = 0; i < n; i++)
		if (fds[i] >= 0)
			close(fds[i]);
	simtt_stop(sim);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_tcp_home_move);
	RUN(test_rtu_home_move);
	RUN(test_stall_fault);
	RUN(test_silence_and_reconnect);
	RUN(test_server_gone);
	RUN(test_fd_guard);
	return check_done();
}
