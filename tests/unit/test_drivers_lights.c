/*
 * The light driver (drivers/lights_udmx.c, plain libusb) against scansim's
 * uDMX device (tests/sim/sim_lights.c, a umockdev testbed): channels set,
 * unplug (-ENODEV, never a crash), replug (reopened, every channel restored).
 *
 * umockdev needs its preload library in both processes: the test re-executes
 * itself under LD_PRELOAD=libumockdev-preload.so.0; the parent serves the
 * device, a child (exec'd afresh) drives it with libusb, and the two step
 * through the scenario over pipes.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "drivers/lights_backend.h"
#include "lib/rig.h"
#include "tests/sim/sim_lights.h"
#include "tests/unit/check.h"

static int child_main(int in, int out)
{
	struct lights *l = NULL;
	struct vt_err err = {{0}};
	char cmd;
	int rc;

	while (read(in, &cmd, 1) == 1) {
		char reply[256];
		switch (cmd) {
		case 'o':
			rc = lights_open("udmx", 0x16c0, 0x05dc, 1000, &l, &err);
			break;
		case 's': {
			int ch[4] = {1, 2, 3, 4};
			uint8_t v[4] = {255, 0, 128, 0};
			rc = lights_set_many(l, ch, v, 4, &err);
			break;
		}
		case 't':
			rc = lights_set(l, 2, 200, &err);
			break;
		case 'q':
			lights_close(l);
			return 0;
		default:
			rc = -EINVAL;
		}
		snprintf(reply, sizeof(reply), "%d %lu %d\n", rc, l ? l->st.reopens : 0,
			 l ? (int)l->st.connected : 0);
		if (write(out, reply, strlen(reply)) < 0)
			return 1;
	}
	return 1;
}

static int ask(int to, int from, char cmd, int *rc, unsigned long *reopens, int *connected)
{
	char buf[256];
	size_t n = 0;

	if (write(to, &cmd, 1) != 1)
		return -1;
	while (n + 1 < sizeof(buf)) {
		ssize_t r = read(from, buf + n, 1);
		if (r <= 0)
			return -1;
		if (buf[n++] == '\n')
			break;
	}
	buf[n] = 0;
	return sscanf(buf, "%d %lu %d", rc, reopens, connected) == 3 ? 0 : -1;
}

static void test_udmx(void)
{
	struct rig rig;
	struct simlight *sim = NULL;
	struct vt_err err = {{0}};
	int p2c[2], c2p[2], rc = 0, conn = 0, st;
	unsigned long reopens = 0;
	pid_t pid;

	if (rig_load("etc/rig-sim.json", &rig, &err)) {
		printf("  %s\n", err.msg);
		CHECK(0);
		return;
	}
	for (size_t i = 0; i < rig.n_lights; i++)
		rig.light[i].channel = (int)i + 1;
	if (simlight_start(&rig, 0.01, &sim, &err)) {
		SKIP("umockdev testbed unavailable: %s", err.msg);
		return;
	}
	if (pipe(p2c) || pipe(c2p)) {
		CHECK(0);
		simlight_stop(sim);
		return;
	}
	pid = fork();
	if (pid == 0) {
		char fd_in[16], fd_out[16];
		close(p2c[1]);
		close(c2p[0]);
		snprintf(fd_in, sizeof(fd_in), "%d", p2c[0]);
		snprintf(fd_out, sizeof(fd_out), "%d", c2p[1]);
		setenv("VT_LIGHTS_CHILD_IN", fd_in, 1);
		setenv("VT_LIGHTS_CHILD_OUT", fd_out, 1);
		execl("/proc/self/exe", "test_drivers_lights", (char *)NULL);
		_exit(127);
	}
	close(p2c[0]);
	close(c2p[1]);
	CHECK(ask(p2c[1], c2p[0], 'o', &rc, &reopens, &conn) == 0 && rc == 0 && conn == 1);
	CHECK(ask(p2c[1], c2p[0], 's', &rc, &reopens, &conn) == 0 && rc == 0);
	CHECK(simlight_channel(sim, 1) == 255 && simlight_channel(sim, 2) == 0 &&
	      simlight_channel(sim, 3) == 128);
	/* unplugged: the call fails cleanly with -ENODEV */
	CHECK_OK(simlight_unplug(sim));
	CHECK(ask(p2c[1], c2p[0], 't', &rc, &reopens, &conn) == 0 && rc == -ENODEV && conn == 0);
	/* still away: fails again, no crash */
	CHECK(ask(p2c[1], c2p[0], 't', &rc, &reopens, &conn) == 0 && rc == -ENODEV);
	/* replugged (channels at 0 after power-up): reopened, everything restored */
	CHECK_OK(simlight_replug(sim));
	CHECK(simlight_channel(sim, 1) == 0);
	CHECK(ask(p2c[1], c2p[0], 't', &rc, &reopens, &conn) == 0 && rc == 0 && conn == 1 &&
	      reopens == 1);
	CHECK(simlight_channel(sim, 1) == 255 && simlight_channel(sim, 2) == 200 &&
	      simlight_channel(sim, 3) == 128);
	if (write(p2c[1], "q", 1) != 1)
		CHECK(0);
	CHECK(waitpid(pid, &st, 0) == pid && WIFEXITED(st) && WEXITSTATUS(st) == 0);
	close(p2c[1]);
	close(c2p[0]);
	simlight_stop(sim);
}

int main(int argc, char **argv)
{
	const char *in = getenv("VT_LIGHTS_CHILD_IN"), *out = getenv("VT_LIGHTS_CHILD_OUT");
	const char *pre = getenv("LD_PRELOAD");

	if (in && out)
		return child_main(atoi(in), atoi(out));
	if (!pre || !strstr(pre, "libumockdev-preload")) {
		setenv("LD_PRELOAD", "libumockdev-preload.so.0", 1);
		/* sanitizer builds: the preload comes before the ASan runtime */
		setenv("ASAN_OPTIONS", "verify_asan_link_order=0", 0);
		execv("/proc/self/exe", argv);
		perror("re-exec under libumockdev-preload");
		return 1;
	}
	check_init(argc, argv);
	RUN(test_udmx);
	return check_done();
}
