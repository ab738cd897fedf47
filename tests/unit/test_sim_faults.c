/*
 * Fault injection: schedules are checked whole before anything starts (errors
 * name the entry and field), scheduled faults fire and end on time, and the
 * control socket applies, refuses and reports, one JSON line per request.
 * Runs against a real backdrop and a real Modbus turntable (no cameras).
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <time.h>

#include <modbus.h>

#include "tests/sim/sim_faults.h"

#include "lib/monoclock.h"

static struct rig_monitor mon(void)
{
	struct rig_monitor m = { 0 };
	snprintf(m.name, sizeof(m.name), "back");
	m.width_px = 8;
	m.height_px = 4;
	m.refresh_hz = 60;
	m.latency_frames = 0;
	return m;
}

static void write_file(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	if (f) {
		fputs(text, f);
		fclose(f);
	}
}

struct world {
	struct simbd *bd;
	struct simbd_writer *w;
	struct simtt *tt;
	struct simfault_targets t;
	char name[64];
};

static int world_up(struct world *x)
{
	struct rig_monitor m = mon();
	struct vt_err err = { "" };
	memset(x, 0, sizeof(*x));
	snprintf(x->name, sizeof(x->name), "/vitrine-test%d-faults", (int)getpid());
	struct simtt_opts o = { .name = "object", .time_scale = 0.01, .seed = 1, .powerup_deg = 0 };
	snprintf(o.rig.host, sizeof(o.rig.host), "127.0.0.1");
	o.rig.unit = 1;
	o.rig.max_speed_dps = 30;
	o.rig.accel_dps2 = 60;
	int rc = simbd_create(x->name, &m, 1.0, &x->bd, &err);
	if (!rc)
		rc = simbd_writer_open(x->name, 8, 4, &x->w, &err);
	if (!rc)
		rc = simtt_start(&o, &x->tt, &err);
	if (rc)
		printf("  %s\n", err.msg);
	x->t.backdrop[RIG_BACK] = x->bd;
	x->t.object_tt = x->tt;
	return rc;
}

static void world_down(struct world *x)
{
	simtt_stop(x->tt);
	simbd_writer_close(x->w);
	simbd_destroy(x->bd);
}

static uint64_t shown(struct world *x)
{
	struct simbd_snapshot *s = simbd_acquire(x->bd, mono_ns());
	uint64_t f = s ? s->frame : 0;
	simbd_release(x->bd, s);
	return f;
}

static void publish(struct world *x)
{
	struct vt_image img = { 0 };
	if (img_alloc(&img, 8, 4, 3, NULL) == 0)
		simbd_writer_publish(x->w, &img, NULL, NULL);
	img_free(&img);
}

static void test_schedule_errors(void)
{
	struct world x;
	struct simfault *f = NULL;
	struct vt_err err = { "" };
	char path[300];
	const char *dir = check_tmpdir();
	if (world_up(&x))
		goto out;
	snprintf(path, sizeof(path), "%s/f.json", dir);
	static const struct { const char *json, *want; } bad[] = {
		{ "{\"faults\": [{\"at_s\": 1, \"device\": \"camera:3\", \"fault\": \"vanish\"}]}",
		  "faults[0].device" },
		{ "{\"faults\": [{\"at_s\": 1, \"device\": \"backdrop:back\", \"fault\": \"stall\"}]}",
		  "faults[0].fault" },
		{ "{\"faults\": [{\"device\": \"backdrop:back\", \"fault\": \"frozen\"}]}", "at_s" },
		{ "{\"faults\": [{\"at_s\": 0, \"device\": \"turntable:object\", \"fault\": \"exception\", "
		  "\"code\": 99}]}", "code" },
		{ "{\"faults\": [{\"at_s\": 0, \"device\": \"backdrop:back\", \"fault\": \"frozen\", "
		  "\"colour\": 1}]}", "colour" },
		{ "{\"faults\": 3}", "faults" },
		{ "{\"faults\": [", "f.json" },
	};
	for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); i++) {
		write_file(path, bad[i].json);
		err.msg[0] = 0;
		int rc = simfault_start(&x.t, path, NULL, &f, &err);
		CHECK(rc < 0 && f == NULL);
		if (!strstr(err.msg, bad[i].want))
			printf("  entry %zu: \"%s\" lacks \"%s\"\n", i, err.msg, bad[i].want);
		CHECK(strstr(err.msg, bad[i].want) != NULL);
	}
	CHECK(simfault_start(&x.t, "/nonexistent/f.json", NULL, &f, &err) < 0);
out:
	world_down(&x);
}

static void test_schedule_runs(void)
{
	struct world x;
	struct simfault *f = NULL;
	struct vt_err err = { "" };
	char path[300];
	const char *dir = check_tmpdir();
	if (world_up(&x))
		goto out;
	publish(&x);
	CHECK(shown(&x) == 1);
	snprintf(path, sizeof(path), "%s/f.json", dir);
	write_file(path, "{\"faults\": ["
			 "{\"at_s\": 0, \"device\": \"backdrop:back\", \"fault\": \"frozen\", \"for_s\": 0.3},"
			 "{\"at_s\": 0, \"device\": \"turntable:object\", \"fault\": \"exception\", \"code\": 2}]}");
	uint64_t t0 = mono_ns();
	CHECK_OK(simfault_start(&x.t, path, NULL, &f, &err));
	/* the freeze fires at once: wait (bounded) until a new frame stays unseen */
	bool frozen = false;
	for (int i = 0; i < 100 && !frozen; i++) {
		publish(&x);
		uint64_t s = shown(&x);
		frozen = s != 0 && s < 2 + (uint64_t)i;
		if (!frozen) {
			struct timespec ts = { 0, 2000000 };
			nanosleep(&ts, NULL);
		}
	}
	CHECK(frozen);
	/* and ends after for_s: the newest frame shows again */
	uint64_t end = 0;
	for (int i = 0; i < 400; i++) {
		publish(&x);
		struct simbd_snapshot *s = simbd_acquire(x.bd, mono_ns());
		bool live = s && s->frame >= 3 && s->frame == shown(&x);
		simbd_release(x.bd, s);
		if (live && mono_ns() - t0 > 250000000ull) {
			end = mono_ns();
			break;
		}
		struct timespec ts = { 0, 5000000 };
		nanosleep(&ts, NULL);
	}
	CHECK(end != 0);
	/* the thaw is seen after the 0.25 s gate above; its exact time (0.3 s + display
	 * latency) jitters by tens of ms under sanitizers, so no tighter bound here */
	CHECK(end - t0 < 2000000000ull);
	/* the Modbus exception fired once */
	modbus_t *m = modbus_new_tcp("127.0.0.1", simtt_port(x.tt));
	modbus_set_slave(m, 1);
	CHECK(modbus_connect(m) == 0);
	uint16_t v;
	CHECK(modbus_read_registers(m, 0, 1, &v) == -1 && errno == EMBXILADD);
	CHECK(modbus_read_registers(m, 0, 1, &v) == 1);
	modbus_close(m);
	modbus_free(m);
	simfault_stop(f);
out:
	world_down(&x);
}

static int ask(const char *sock, const char *line, char *reply, size_t size)
{
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	snprintf(sa.sun_path, sizeof(sa.sun_path), "%s", sock);
	int fd = socket(AF_UNIX, SOCK_STREAM, 0);
	if (fd < 0 || connect(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0) {
		if (fd >= 0)
			close(fd);
		return -1;
	}
	struct timeval tv = { 5, 0 };
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	if (write(fd, line, strlen(line)) < 0) {
		close(fd);
		return -1;
	}
	size_t n = 0;
	while (n + 1 < size) {
		ssize_t k = read(fd, reply + n, size - 1 - n);
		if (k <= 0)
			break;
		n += (size_t)k;
		if (memchr(reply, '\n', n))
			break;
	}
	reply[n] = 0;
	close(fd);
	return 0;
}

static void test_control_socket(void)
{
	struct world x;
	struct simfault *f = NULL;
	struct vt_err err = { "" };
	char sock[300], r[4096];
	const char *dir = check_tmpdir();
	if (world_up(&x))
		goto out;
	snprintf(sock, sizeof(sock), "%s/ctl.sock", dir);
	CHECK_OK(simfault_start(&x.t, NULL, sock, &f, &err));
	struct stat st;
	CHECK(stat(sock, &st) == 0 && S_ISSOCK(st.st_mode) && (st.st_mode & 0077) == 0);
	CHECK(ask(sock, "{\"cmd\":\"status\"}\n", r, sizeof(r)) == 0);
	CHECK(strstr(r, "\"ok\":true") && strstr(r, "\"object\""));
	CHECK(ask(sock, "{\"device\":\"turntable:object\",\"fault\":\"stall\"}\n", r, sizeof(r)) == 0);
	CHECK(strstr(r, "\"ok\":true") != NULL);
	CHECK(ask(sock, "{\"device\":\"lights\",\"fault\":\"unplug\"}\n", r, sizeof(r)) == 0);
	CHECK(strstr(r, "\"ok\":false") && strstr(r, "light array"));
	CHECK(ask(sock, "not json\n", r, sizeof(r)) == 0);
	CHECK(strstr(r, "\"ok\":false") != NULL);
	CHECK(ask(sock, "{\"cmd\":\"reboot\"}\n", r, sizeof(r)) == 0);
	CHECK(strstr(r, "\"ok\":false") != NULL);
	/* silence through the socket: the Modbus client times out */
	CHECK(ask(sock, "{\"device\":\"turntable:object\",\"fault\":\"silent\",\"for_s\":5}\n", r,
		  sizeof(r)) == 0);
	modbus_t *m = modbus_new_tcp("127.0.0.1", simtt_port(x.tt));
	modbus_set_slave(m, 1);
	modbus_set_response_timeout(m, 0, 200000);
	CHECK(modbus_connect(m) == 0);
	uint16_t v;
	CHECK(modbus_read_registers(m, 0, 1, &v) == -1 && errno == ETIMEDOUT);
	CHECK(ask(sock, "{\"device\":\"turntable:object\",\"fault\":\"silent\",\"end\":true}\n", r,
		  sizeof(r)) == 0);
	modbus_flush(m);
	modbus_set_response_timeout(m, 1, 0);
	int ok = 0;
	for (int i = 0; i < 3 && !ok; i++)
		ok = modbus_read_registers(m, 0, 1, &v) == 1 && v == SIMTT_DEVICE_ID;
	CHECK(ok);
	modbus_close(m);
	modbus_free(m);
	/* a line longer than 4096 bytes is refused */
	static char big[5000];
	memset(big, ' ', sizeof(big) - 2);
	big[sizeof(big) - 2] = '\n';
	CHECK(ask(sock, big, r, sizeof(r)) == 0);
	CHECK(strstr(r, "longer") != NULL);
	simfault_stop(f);
	CHECK(stat(sock, &st) != 0); /* unlinked */
out:
	world_down(&x);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_schedule_errors);
	RUN(test_schedule_runs);
	RUN(test_control_socket);
	return check_done();
}
