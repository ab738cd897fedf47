/*
 * The uDMX light array through plain libusb in a second process (this binary
 * re-executed under LD_PRELOAD=libumockdev-preload.so.0 UMOCKDEV_DIR=<testbed>):
 * enumeration, descriptors, set-channel and set-range requests, lamp
 * warm-up, unplug (LIBUSB_ERROR_NO_DEVICE) and replug (found again), and a
 * process killed between a transfer's submit and reap (the next one's still work).
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdint.h>
#include <sys/wait.h>
#include <time.h>

#include <libusb.h>

#include "tests/sim/sim_lights.h"

#include "lib/monoclock.h"

extern char **environ;

/* ---- the client: plain libusb, driven by lines on stdin ---- */

static libusb_device_handle *find_open(libusb_context *ctx, bool open_it, int *devaddr)
{
	libusb_device **list = NULL;
	libusb_device_handle *h = NULL;
	ssize_t n = libusb_get_device_list(ctx, &list);
	*devaddr = -1;
	for (ssize_t i = 0; i < n; i++) {
		struct libusb_device_descriptor d;
		if (libusb_get_device_descriptor(list[i], &d) == 0 && d.idVendor == 0x16c0 &&
		    d.idProduct == 0x05dc) {
			*devaddr = libusb_get_device_address(list[i]);
			if (open_it && libusb_open(list[i], &h) != 0)
				h = NULL;
			break;
		}
	}
	if (n >= 0)
		libusb_free_device_list(list, 1);
	return h;
}

static int client_main(void)
{
	libusb_context *ctx = NULL;
	libusb_device_handle *h = NULL;
	char line[512];
	int addr;

	if (libusb_init(&ctx) != 0) {
		printf("init failed\n");
		return 1;
	}
	setvbuf(stdout, NULL, _IOLBF, 0);
	while (fgets(line, sizeof(line), stdin)) {
		int a, b, n;
		unsigned char vals[64];
		if (!strncmp(line, "find", 4)) {
			/* bounded wait for hotplug to catch up: want "present" or "absent" */
			bool want = !strncmp(line, "find present", 12);
			bool any = !strncmp(line, "find any", 8);
			for (int i = 0; i < 200; i++) {
				libusb_device_handle *x = find_open(ctx, false, &addr);
				(void)x;
				if (any || (addr >= 0) == want)
					break;
				struct timespec ts = { 0, 10000000 };
				nanosleep(&ts, NULL);
			}
			printf("addr %d\n", addr);
		} else if (!strncmp(line, "open", 4)) {
			h = find_open(ctx, true, &addr);
			int rc = h ? libusb_claim_interface(h, 0) : -99;
			printf("open %d\n", rc);
		} else if (!strncmp(line, "product", 7)) {
			unsigned char s[64] = "";
			int rc = h ? libusb_get_string_descriptor_ascii(h, 2, s, sizeof(s)) : -99;
			printf("product %d %s\n", rc, rc > 0 ? (char *)s : "-");
		} else if (sscanf(line, "set %d %d", &a, &b) == 2) {
			int rc = h ? libusb_control_transfer(h, 0x40, 1, (uint16_t)b, (uint16_t)(a - 1),
							     NULL, 0, 1000) : -99;
			printf("rc %d\n", rc);
		} else if (sscanf(line, "range %d %d%n", &a, &b, &n) == 2) {
			/* range START COUNT v... */
			char *p = line + n;
			for (int i = 0; i < b && i < 64; i++)
				vals[i] = (unsigned char)strtol(p, &p, 10);
			int rc = h ? libusb_control_transfer(h, 0x40, 2, (uint16_t)b, (uint16_t)(a - 1),
							     vals, (uint16_t)b, 1000) : -99;
			printf("rc %d\n", rc);
		} else if (sscanf(line, "submit %d %d", &a, &b) == 2) {
			/* a set submitted and never reaped (the process is killed next, as
			 * scannerd under kill -9 between libusb's submit and reap) */
			static unsigned char setup[LIBUSB_CONTROL_SETUP_SIZE];
			struct libusb_transfer *t = libusb_alloc_transfer(0);
			libusb_fill_control_setup(setup, 0x40, 1, (uint16_t)b, (uint16_t)(a - 1), 0);
			libusb_fill_control_transfer(t, h, setup, NULL, NULL, 1000);
			printf("submitted %d\n", h && t ? libusb_submit_transfer(t) : -99);
		} else if (!strncmp(line, "close", 5)) {
			if (h) {
				libusb_release_interface(h, 0);
				libusb_close(h);
			}
			h = NULL;
			printf("closed\n");
		} else if (!strncmp(line, "quit", 4)) {
			break;
		}
	}
	if (h)
		libusb_close(h);
	libusb_exit(ctx);
	return 0;
}

/* ---- the parent: the simulator ---- */

struct child {
	pid_t pid;
	FILE *to, *from;
};

static int spawn_client(struct child *c, const char *testbed)
{
	int in[2], out[2];
	char env_pre[] = "LD_PRELOAD=libumockdev-preload.so.0";
	char env_dir[512];
	char *envp[64];
	int ne = 0;

	snprintf(env_dir, sizeof(env_dir), "UMOCKDEV_DIR=%s", testbed);
	for (char **e = environ; *e && ne < 60; e++)
		if (strncmp(*e, "LD_PRELOAD=", 11) && strncmp(*e, "UMOCKDEV_DIR=", 13))
			envp[ne++] = *e;
	envp[ne++] = env_pre;
	envp[ne++] = env_dir;
	envp[ne] = NULL;
	if (pipe2(in, O_CLOEXEC) || pipe2(out, O_CLOEXEC))
		return -errno;
	posix_spawn_file_actions_t fa;
	posix_spawn_file_actions_init(&fa);
	posix_spawn_file_actions_adddup2(&fa, in[0], 0);
	posix_spawn_file_actions_adddup2(&fa, out[1], 1);
	char *argv[] = { "test_sim_lights", "--client", NULL };
	int rc = posix_spawn(&c->pid, "/proc/self/exe", &fa, NULL, argv, envp);
	posix_spawn_file_actions_destroy(&fa);
	close(in[0]);
	close(out[1]);
	if (rc) {
		close(in[1]);
		close(out[0]);
		return -rc;
	}
	c->to = fdopen(in[1], "w");
	c->from = fdopen(out[0], "r");
	setvbuf(c->to, NULL, _IOLBF, 0);
	return 0;
}

/* Send a command, read one reply line (the child answers every command). */
static const char *ask(struct child *c, const char *cmd, char *buf, size_t size)
{
	fprintf(c->to, "%s\n", cmd);
	fflush(c->to);
	/* bounded: a client stuck in libusb (a reply that never comes) fails, not hangs */
	struct pollfd pf = { fileno(c->from), POLLIN, 0 };
	if (poll(&pf, 1, 10000) != 1 || !fgets(buf, (int)size, c->from))
		snprintf(buf, size, "(no answer)");
	buf[strcspn(buf, "\n")] = 0;
	return buf;
}

static void finish(struct child *c)
{
	int st;
	fprintf(c->to, "quit\n");
	fclose(c->to);
	fclose(c->from);
	CHECK(waitpid(c->pid, &st, 0) == c->pid && WIFEXITED(st) && WEXITSTATUS(st) == 0);
}

static struct rig test_rig(void)
{
	struct rig r;
	memset(&r, 0, sizeof(r));
	r.n_lights = 4;
	for (int i = 0; i < 4; i++) {
		r.light[i].channel = i + 1;
		r.light[i].warmup_ms = 400;
	}
	r.light[3].channel = 10; /* a gap: channel 10 drives light 3 */
	r.light_vid = 0x16c0;
	r.light_pid = 0x05dc;
	return r;
}

static void test_second_process(void)
{
	struct rig r = test_rig();
	struct simlight *l = NULL;
	struct vt_err err = { "" };
	struct child c;
	char buf[256], node[64];
	double lv[4];

	CHECK_OK(simlight_start(&r, 0.25, &l, &err)); /* warm-up 100 ms real */
	if (!l) {
		printf("  %s\n", err.msg);
		return;
	}
	CHECK(strstr(simlight_devnode(l, node, sizeof(node)), "/dev/bus/usb/001/") == node);
	CHECK(spawn_client(&c, simlight_testbed_dir(l)) == 0);
	CHECK(strcmp(ask(&c, "find present", buf, sizeof(buf)), "addr 1") == 0);
	CHECK(strcmp(ask(&c, "open", buf, sizeof(buf)), "open 0") == 0);
	CHECK(strcmp(ask(&c, "product", buf, sizeof(buf)), "product 4 uDMX") == 0);

	uint64_t ta = mono_ns();
	CHECK(strcmp(ask(&c, "set 2 255", buf, sizeof(buf)), "rc 0") == 0);
	uint64_t tb = mono_ns();
	CHECK(simlight_channel(l, 2) == 255);
	/* warm-up: 100 ms real to full output, linear */
	simlight_levels(l, tb, lv, 4);
	CHECK(lv[0] == 0 && lv[2] == 0 && lv[3] == 0);
	CHECK(lv[1] <= (double)(tb - ta) / 100e6 + 1e-9);
	/* the set arrived in [ta, tb]: output(tb + 50 ms) in [0.5, 0.5 + (tb - ta)/100 ms] */
	simlight_levels(l, tb + 50000000, lv, 4);
	CHECK(lv[1] >= 0.5 - 1e-9 && lv[1] <= 0.5 + (double)(tb - ta) / 100e6 + 1e-9);
	simlight_levels(l, ta + 100000000, lv, 4);
	CHECK(lv[1] < 1.0 || tb == ta);
	simlight_levels(l, tb + 100000000, lv, 4);
	CHECK_NEAR(lv[1], 1.0, 1e-9);
	/* wait (bounded) until the lamp is at full output, then dimming follows at once */
	simlight_levels(l, mono_ns(), lv, 4);
	for (int i = 0; i < 400 && lv[1] < 1.0; i++) {
		struct timespec ts = { 0, 5000000 };
		nanosleep(&ts, NULL);
		simlight_levels(l, mono_ns(), lv, 4);
	}
	CHECK_NEAR(lv[1], 1.0, 1e-9);
	CHECK(strcmp(ask(&c, "set 2 51", buf, sizeof(buf)), "rc 0") == 0);
	simlight_levels(l, mono_ns(), lv, 4);
	CHECK_NEAR(lv[1], 0.2, 1e-9);
	/* a range: channels 8..10 (10 drives light 3) */
	CHECK(strcmp(ask(&c, "range 8 3 7 8 255", buf, sizeof(buf)), "rc 3") == 0);
	CHECK(simlight_channel(l, 8) == 7 && simlight_channel(l, 9) == 8 &&
	      simlight_channel(l, 10) == 255);
	simlight_levels(l, mono_ns() + 200000000, lv, 4);
	CHECK_NEAR(lv[3], 1.0, 1e-9);
	/* a channel beyond 512 stalls: LIBUSB_ERROR_PIPE */
	CHECK(strcmp(ask(&c, "set 600 1", buf, sizeof(buf)), "rc -9") == 0);
	CHECK(simlight_transfers(l) >= 4);

	/* unplug: the open handle fails with NO_DEVICE, enumeration loses it */
	CHECK_OK(simlight_unplug(l));
	CHECK(!simlight_plugged(l));
	CHECK(strcmp(ask(&c, "set 1 255", buf, sizeof(buf)), "rc -4") == 0);
	CHECK(strcmp(ask(&c, "find absent", buf, sizeof(buf)), "addr -1") == 0);
	simlight_levels(l, mono_ns(), lv, 4);
	CHECK(lv[3] == 0);
	ask(&c, "close", buf, sizeof(buf));
	/* replug: found again at a new address, channels from 0 */
	CHECK_OK(simlight_replug(l));
	CHECK(strcmp(ask(&c, "find present", buf, sizeof(buf)), "addr 2") == 0);
	CHECK(strcmp(ask(&c, "open", buf, sizeof(buf)), "open 0") == 0);
	CHECK(simlight_channel(l, 10) == 0);
	CHECK(strcmp(ask(&c, "set 1 128", buf, sizeof(buf)), "rc 0") == 0);
	CHECK(simlight_channel(l, 1) == 128);
	/* killed between submit and reap: the next process's transfers still complete
	 * (its reap got the dead one's URB, and its libusb waited for ever) */
	CHECK(strcmp(ask(&c, "submit 4 200", buf, sizeof(buf)), "submitted 0") == 0);
	kill(c.pid, SIGKILL);
	waitpid(c.pid, NULL, 0);
	fclose(c.to);
	fclose(c.from);
	CHECK(spawn_client(&c, simlight_testbed_dir(l)) == 0);
	CHECK(strcmp(ask(&c, "find present", buf, sizeof(buf)), "addr 2") == 0);
	CHECK(strcmp(ask(&c, "open", buf, sizeof(buf)), "open 0") == 0);
	CHECK(strcmp(ask(&c, "set 3 77", buf, sizeof(buf)), "rc 0") == 0);
	CHECK(simlight_channel(l, 3) == 77);
	finish(&c);

	char root[512];
	snprintf(root, sizeof(root), "%s", simlight_testbed_dir(l));
	simlight_stop(l);
	CHECK(access(root, F_OK) != 0); /* the testbed folder is gone */
}

int main(int argc, char **argv)
{
	if (argc > 1 && !strcmp(argv[1], "--client"))
		return client_main();
	int rc = simlight_preload_reexec(argv);
	check_init(argc, argv);
	if (rc) {
		printf("FAIL test_sim_lights/preload: exec under %s: %s\n", "libumockdev-preload.so.0",
		       strerror(-rc));
		return 1;
	}
	RUN(test_second_process);
	return check_done();
}
