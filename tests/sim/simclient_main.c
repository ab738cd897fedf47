/*
 * simclient — drive `scansim serve` through the real client libraries, for
 * the integration tests, the benchmark and anyone poking the simulated rig:
 *
 *   simclient cameras                       Aravis discovery: "SERIAL ADDRESS" per camera
 *   simclient grab SERIAL|ADDRESS [--format RGB8|BayerRG8|Mono16] [--exposure-us N]
 *                  [--gain-db N] [--count N] [--timeout-ms N] [--out FILE.ppm|.pgm]
 *                                           software-triggered frames: "frame I status S bytes B sum X hash H"
 *   simclient bench [--seconds S] [--format F] [--exposure-us N] [--sim-pid PID]
 *                                           all cameras, triggered as fast as they deliver:
 *                                           frames/s, and the simulator's CPU ms per frame
 *   simclient modbus ENDPOINT UNIT status | home | move DEG [SPEED_DPS] | wait [TIMEOUT_S]
 *                                           ENDPOINT tcp:HOST:PORT or rtu:DEVICE (libmodbus)
 *   simclient udmx find | set CH VAL | range CH V1 V2 ...
 *                                           libusb (run with the ready file's "env")
 *   simclient show SHM PATTERN              publish a pattern (lib/pattern.h spec) on a backdrop
 *   simclient control SOCKET JSON           one request to the control socket, print the reply
 *
 * Every command exits 0 on success, 1 on a device error (printed), 2 on usage;
 * numbers are parsed strictly (lib/cliarg.h: finite, in range, no trailing
 * text), a bad one is a usage error naming the option.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <arv.h>
#include <libusb.h>
#include <modbus.h>

#include "lib/cliarg.h"
#include "lib/monoclock.h"
#include "lib/pattern.h"
#include "tests/sim/sim_backdrop.h"
#include "tests/sim/sim_turntable.h"

static const char *opt(int argc, char **argv, const char *name, const char *dflt)
{
	for (int i = 0; i + 1 < argc; i++)
		if (!strcmp(argv[i], name))
			return argv[i + 1];
	return dflt;
}

/* Option or argument `name` as a number in [lo, hi]; false (message printed) if it is not. */
static bool num(const char *name, const char *s, double lo, double hi, double *v)
{
	struct vt_err err = { "" };

	if (cliarg_double(name, s, lo, hi, v, &err)) {
		fprintf(stderr, "simclient: %s\n", err.msg);
		return false;
	}
	return true;
}

/* The same for integers. */
static bool inum(const char *name, const char *s, long lo, long hi, long *v)
{
	struct vt_err err = { "" };

	if (cliarg_long(name, s, lo, hi, v, &err)) {
		fprintf(stderr, "simclient: %s\n", err.msg);
		return false;
	}
	return true;
}

static ArvPixelFormat parse_format(const char *s)
{
	if (!strcmp(s, "RGB8"))
		return ARV_PIXEL_FORMAT_RGB_8_PACKED;
	if (!strcmp(s, "BayerRG8"))
		return ARV_PIXEL_FORMAT_BAYER_RG_8;
	if (!strcmp(s, "Mono16"))
		return ARV_PIXEL_FORMAT_MONO_16;
	if (!strcmp(s, "Mono8"))
		return ARV_PIXEL_FORMAT_MONO_8;
	return 0;
}

/* A camera by serial (discovery, ~1 s) or by IP address (opened directly). */
static const char *find_id(const char *serial)
{
	static char id[256];
	if (serial[0] >= '0' && serial[0] <= '9')
		return serial;
	arv_update_device_list();
	for (unsigned k = 0; k < arv_get_n_devices(); k++) {
		const char *sn = arv_get_device_serial_nbr(k);
		if (sn && !strcmp(sn, serial)) {
			snprintf(id, sizeof(id), "%s", arv_get_device_id(k));
			return id;
		}
	}
	return NULL;
}

struct cam {
	ArvCamera *cam;
	ArvStream *stream;
	size_t payload;
	int w, h;
};

static int cam_open(struct cam *c, const char *serial, ArvPixelFormat pf, double exposure_us,
		    double gain_db)
{
	GError *e = NULL;
	const char *id = find_id(serial);
	memset(c, 0, sizeof(*c));
	if (!id) {
		fprintf(stderr, "camera %s: not found\n", serial);
		return -1;
	}
	c->cam = arv_camera_new(id, &e);
	if (c->cam)
		arv_camera_set_pixel_format(c->cam, pf, &e);
	if (!e)
		arv_camera_set_exposure_time(c->cam, exposure_us, &e);
	if (!e)
		arv_camera_set_gain(c->cam, gain_db, &e);
	if (!e)
		arv_camera_set_acquisition_mode(c->cam, ARV_ACQUISITION_MODE_CONTINUOUS, &e);
	if (!e)
		arv_camera_set_trigger(c->cam, "Software", &e);
	if (!e)
		c->payload = (size_t)arv_camera_get_payload(c->cam, &e);
	if (!e) {
		gint x, y, w, h;
		arv_camera_get_region(c->cam, &x, &y, &w, &h, &e);
		c->w = w;
		c->h = h;
	}
	if (!e)
		c->stream = arv_camera_create_stream(c->cam, NULL, NULL, &e);
	if (!e) {
		for (int i = 0; i < 4; i++)
			arv_stream_push_buffer(c->stream, arv_buffer_new(c->payload, NULL));
		arv_camera_start_acquisition(c->cam, &e);
	}
	if (e || !c->cam) {
		fprintf(stderr, "camera %s: %s\n", serial, e ? e->message : "cannot open");
		g_clear_error(&e);
		g_clear_object(&c->stream);
		g_clear_object(&c->cam);
		return -1;
	}
	return 0;
}

static void cam_close(struct cam *c)
{
	if (c->cam)
		arv_camera_stop_acquisition(c->cam, NULL);
	g_clear_object(&c->stream);
	g_clear_object(&c->cam);
}

static int cmd_cameras(void)
{
	arv_update_device_list();
	for (unsigned k = 0; k < arv_get_n_devices(); k++)
		if (!strcmp(arv_get_device_protocol(k), "GigEVision"))
			printf("%s %s\n", arv_get_device_serial_nbr(k), arv_get_device_address(k));
	return 0;
}

static int write_image(const char *path, const struct cam *c, const uint8_t *d, size_t n,
		       ArvPixelFormat pf)
{
	FILE *f = fopen(path, "wb");
	if (!f)
		return -errno;
	if (pf == ARV_PIXEL_FORMAT_RGB_8_PACKED)
		fprintf(f, "P6\n%d %d\n255\n", c->w, c->h);
	else if (pf == ARV_PIXEL_FORMAT_MONO_16)
		fprintf(f, "P5\n%d %d\n65535\n", c->w, c->h);
	else
		fprintf(f, "P5\n%d %d\n255\n", c->w, c->h);
	if (pf == ARV_PIXEL_FORMAT_MONO_16) { /* PGM is big-endian */
		for (size_t i = 0; i + 1 < n; i += 2) {
			fputc(d[i + 1], f);
			fputc(d[i], f);
		}
	} else {
		fwrite(d, 1, n, f);
	}
	return fclose(f) ? -errno : 0;
}

static int cmd_grab(int argc, char **argv)
{
	if (argc < 1)
		return 2;
	ArvPixelFormat pf = parse_format(opt(argc, argv, "--format", "RGB8"));
	double exposure, gain;
	long count, timeout_ms;
	if (!num("--exposure-us", opt(argc, argv, "--exposure-us", "10000"), 1, 60e6, &exposure) ||
	    !num("--gain-db", opt(argc, argv, "--gain-db", "0"), -100, 100, &gain) ||
	    !inum("--count", opt(argc, argv, "--count", "1"), 0, 1000000, &count) ||
	    !inum("--timeout-ms", opt(argc, argv, "--timeout-ms", "5000"), 1, 3600000, &timeout_ms))
		return 2;
	const char *out = opt(argc, argv, "--out", NULL);
	long timeout_us = 1000 * timeout_ms;
	struct cam c;
	int bad = 0;
	if (!pf)
		return 2;
	if (cam_open(&c, argv[0], pf, exposure, gain))
		return 1;
	for (int i = 0; i < count; i++) {
		GError *e = NULL;
		arv_camera_software_trigger(c.cam, &e);
		if (e) {
			printf("frame %d trigger-error %s\n", i, e->message);
			g_clear_error(&e);
			bad++;
			continue;
		}
		ArvBuffer *b = arv_stream_timeout_pop_buffer(c.stream, (guint64)timeout_us);
		if (!b) {
			printf("frame %d status timeout\n", i);
			bad++;
			continue;
		}
		size_t n = 0;
		const uint8_t *d = arv_buffer_get_data(b, &n);
		int st = arv_buffer_get_status(b);
		uint64_t sum = 0, hash = 1469598103934665603ull;
		for (size_t k = 0; st == ARV_BUFFER_STATUS_SUCCESS && k < n; k++) {
			sum += d[k];
			hash = (hash ^ d[k]) * 1099511628211ull;
		}
		printf("frame %d status %d bytes %zu sum %llu hash %016llx\n", i, st, n,
		       (unsigned long long)sum, (unsigned long long)hash);
		if (st == ARV_BUFFER_STATUS_SUCCESS && out && i == count - 1)
			write_image(out, &c, d, n, pf);
		bad += st != ARV_BUFFER_STATUS_SUCCESS;
		arv_stream_push_buffer(c.stream, b);
	}
	cam_close(&c);
	return bad ? 1 : 0;
}

static double proc_cpu_s(int pid)
{
	char path[64], buf[1024];
	snprintf(path, sizeof(path), "/proc/%d/stat", pid);
	FILE *f = fopen(path, "r");
	if (!f)
		return NAN;
	size_t n = fread(buf, 1, sizeof(buf) - 1, f);
	fclose(f);
	buf[n] = 0;
	char *p = strrchr(buf, ')');
	unsigned long ut = 0, st = 0;
	if (!p || sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %lu %lu", &ut, &st) != 2)
		return NAN;
	return (double)(ut + st) / (double)sysconf(_SC_CLK_TCK);
}

static int cmd_bench(int argc, char **argv)
{
	double seconds, exposure;
	long pid;
	ArvPixelFormat pf = parse_format(opt(argc, argv, "--format", "RGB8"));
	if (!num("--seconds", opt(argc, argv, "--seconds", "5"), 0.001, 86400, &seconds) ||
	    !num("--exposure-us", opt(argc, argv, "--exposure-us", "1000"), 1, 60e6, &exposure) ||
	    !inum("--sim-pid", opt(argc, argv, "--sim-pid", "0"), 0, INT32_MAX, &pid))
		return 2;
	struct cam c[16];
	char serial[16][64];
	int n = 0;

	arv_update_device_list();
	for (unsigned k = 0; k < arv_get_n_devices() && n < 16; k++)
		if (!strcmp(arv_get_device_protocol(k), "GigEVision"))
			snprintf(serial[n++], sizeof(serial[0]), "%s", arv_get_device_serial_nbr(k));
	for (int i = 0; i < n; i++)
		if (cam_open(&c[i], serial[i], pf, exposure, 0))
			return 1;
	/* warm-up: one frame each (transports loaded) */
	for (int i = 0; i < n; i++) {
		arv_camera_software_trigger(c[i].cam, NULL);
		ArvBuffer *b = arv_stream_timeout_pop_buffer(c[i].stream, 60000000);
		if (b)
			arv_stream_push_buffer(c[i].stream, b);
	}
	double cpu0 = pid ? proc_cpu_s((int)pid) : NAN, t0 = mono_s();
	long frames = 0, failed = 0;
	size_t bytes = 0;
	for (int i = 0; i < n; i++)
		arv_camera_software_trigger(c[i].cam, NULL);
	while (mono_s() - t0 < seconds) {
		for (int i = 0; i < n; i++) {
			ArvBuffer *b = arv_stream_try_pop_buffer(c[i].stream);
			if (!b)
				continue;
			if (arv_buffer_get_status(b) == ARV_BUFFER_STATUS_SUCCESS) {
				size_t sz;
				arv_buffer_get_data(b, &sz);
				frames++;
				bytes += sz;
			} else {
				failed++;
			}
			arv_stream_push_buffer(c[i].stream, b);
			arv_camera_software_trigger(c[i].cam, NULL);
		}
		struct timespec ts = { 0, 200000 };
		nanosleep(&ts, NULL);
	}
	double dt = mono_s() - t0, cpu1 = pid ? proc_cpu_s((int)pid) : NAN;
	printf("bench: %d cameras, %dx%d %s, exposure %g us: %ld frames in %.2f s = %.1f frames/s "
	       "(%.1f MB/s), %ld failed", n, c[0].w, c[0].h, opt(argc, argv, "--format", "RGB8"),
	       exposure, frames, dt, frames / dt, bytes / dt / 1e6, failed);
	if (pid)
		printf("; simulator CPU %.2f ms/frame", (cpu1 - cpu0) * 1e3 / (frames ? frames : 1));
	printf("\n");
	for (int i = 0; i < n; i++)
		cam_close(&c[i]);
	return frames ? 0 : 1;
}

static modbus_t *mb_open(const char *ep, int unit)
{
	modbus_t *m = NULL;
	if (!strncmp(ep, "tcp:", 4)) {
		char host[128];
		snprintf(host, sizeof(host), "%s", ep + 4);
		char *colon = strrchr(host, ':');
		if (!colon)
			return NULL;
		*colon = 0;
		long port;
		if (!inum("ENDPOINT port", colon + 1, 1, 65535, &port))
			return NULL;
		m = modbus_new_tcp(host, (int)port);
	} else if (!strncmp(ep, "rtu:", 4)) {
		m = modbus_new_rtu(ep + 4, 19200, 'N', 8, 1);
	}
	if (!m)
		return NULL;
	modbus_set_slave(m, unit);
	modbus_set_response_timeout(m, 1, 0);
	if (modbus_connect(m) < 0) {
		modbus_free(m);
		return NULL;
	}
	return m;
}

static int mb_status(modbus_t *m, bool print)
{
	uint16_t r[12];
	if (modbus_read_registers(m, SIMTT_REG_ACTUAL_POS, 4, r) != 4) {
		printf("modbus error: %s\n", modbus_strerror(errno));
		return -1;
	}
	int32_t pos = (int32_t)((uint32_t)r[0] << 16 | r[1]);
	if (print)
		printf("position_mdeg %d status 0x%04x fault %u\n", pos, r[2], r[3]);
	return r[2];
}

static int cmd_modbus(int argc, char **argv)
{
	if (argc < 3)
		return 2;
	long unit;
	double deg = 0, dps = 0, timeout = 30;
	if (!inum("UNIT", argv[1], 0, 247, &unit) ||
	    (!strcmp(argv[2], "move") && argc > 3 &&
	     !num("DEG", argv[3], -2147483, 2147483, &deg)) ||
	    (!strcmp(argv[2], "move") && argc > 4 && !num("SPEED_DPS", argv[4], 0, 4e6, &dps)) ||
	    (!strcmp(argv[2], "wait") && argc > 3 && !num("TIMEOUT_S", argv[3], 0, 86400, &timeout)))
		return 2;
	modbus_t *m = mb_open(argv[0], (int)unit);
	int rc = 0;
	if (!m) {
		printf("modbus error: cannot connect to %s: %s\n", argv[0], modbus_strerror(errno));
		return 1;
	}
	const char *cmd = argv[2];
	if (!strcmp(cmd, "status")) {
		rc = mb_status(m, true) < 0;
	} else if (!strcmp(cmd, "home") || !strcmp(cmd, "move")) {
		int32_t t = (int32_t)lround(deg * 1000);
		uint32_t v = (uint32_t)lround(dps * 1000);
		uint16_t mx[2];
		if (!v && modbus_read_registers(m, SIMTT_REG_MAX_SPEED, 2, mx) == 2)
			v = (uint32_t)mx[0] << 16 | mx[1];
		uint16_t a[2];
		uint32_t acc = 0;
		if (modbus_read_registers(m, SIMTT_REG_MAX_ACCEL, 2, a) == 2)
			acc = (uint32_t)a[0] << 16 | a[1];
		uint16_t r[7] = { (uint16_t)((uint32_t)t >> 16), (uint16_t)t, (uint16_t)(v >> 16),
				  (uint16_t)v, (uint16_t)(acc >> 16), (uint16_t)acc,
				  !strcmp(cmd, "home") ? SIMTT_CMD_HOME : SIMTT_CMD_MOVE };
		if (modbus_write_registers(m, SIMTT_REG_TARGET_POS, 7, r) != 7) {
			printf("modbus error: %s\n", modbus_strerror(errno));
			rc = 1;
		} else {
			printf("ok\n");
		}
	} else if (!strcmp(cmd, "wait")) {
		double t0 = mono_s();
		int s = 0;
		for (;;) {
			s = mb_status(m, false);
			if (s < 0 || (s & SIMTT_ST_FAULT) ||
			    (!(s & (SIMTT_ST_MOVING | SIMTT_ST_SETTLING)) &&
			     (s & (SIMTT_ST_IN_POSITION | SIMTT_ST_HOMED))) ||
			    mono_s() - t0 > timeout)
				break;
			struct timespec ts = { 0, 5000000 };
			nanosleep(&ts, NULL);
		}
		mb_status(m, true);
		rc = s < 0 || (s & SIMTT_ST_FAULT) || mono_s() - t0 > timeout;
	} else {
		rc = 2;
	}
	modbus_close(m);
	modbus_free(m);
	return rc;
}

static int cmd_udmx(int argc, char **argv)
{
	libusb_context *ctx = NULL;
	libusb_device **list = NULL;
	libusb_device_handle *h = NULL;
	int rc = 1;

	if (argc < 1 || libusb_init(&ctx))
		return argc < 1 ? 2 : 1;
	ssize_t n = libusb_get_device_list(ctx, &list);
	for (ssize_t i = 0; i < n && !h; i++) {
		struct libusb_device_descriptor d;
		if (libusb_get_device_descriptor(list[i], &d) == 0 && d.idVendor == 0x16c0 &&
		    d.idProduct == 0x05dc) {
			if (!strcmp(argv[0], "find")) {
				printf("found bus %d address %d\n", libusb_get_bus_number(list[i]),
				       libusb_get_device_address(list[i]));
				rc = 0;
				goto out;
			}
			int e = libusb_open(list[i], &h);
			if (e)
				printf("open: %s\n", libusb_error_name(e));
		}
	}
	if (!h) {
		printf("udmx: no device 16c0:05dc\n");
		goto out;
	}
	int r = -99;
	long ch, val;
	if (argc >= 3 && !inum("CH", argv[1], 1, 512, &ch)) {
		rc = 2;
		goto out;
	}
	if (!strcmp(argv[0], "set") && argc == 3) {
		if (!inum("VAL", argv[2], 0, 255, &val)) {
			rc = 2;
			goto out;
		}
		r = libusb_control_transfer(h, 0x40, 1, (uint16_t)val, (uint16_t)(ch - 1), NULL, 0,
					    1000);
	} else if (!strcmp(argv[0], "range") && argc >= 3 && argc < 64) {
		unsigned char v[64];
		int cnt = argc - 2;
		for (int i = 0; i < cnt; i++) {
			if (!inum("V", argv[2 + i], 0, 255, &val)) {
				rc = 2;
				goto out;
			}
			v[i] = (unsigned char)val;
		}
		r = libusb_control_transfer(h, 0x40, 2, (uint16_t)cnt, (uint16_t)(ch - 1), v,
					    (uint16_t)cnt, 1000);
	} else {
		rc = 2;
		goto out;
	}
	printf("rc %d %s\n", r, r < 0 ? libusb_error_name(r) : "ok");
	rc = r < 0;
out:
	if (h)
		libusb_close(h);
	if (n >= 0)
		libusb_free_device_list(list, 1);
	libusb_exit(ctx);
	return rc;
}

static int cmd_show(int argc, char **argv)
{
	struct simbd_writer *w = NULL;
	struct pattern p;
	struct vt_image img = { 0 };
	struct vt_err err = { "" };
	size_t width, height;
	uint64_t f = 0;
	int rc;

	if (argc < 2)
		return 2;
	if ((rc = pat_parse(argv[1], &p, &err)) || (rc = simbd_writer_open(argv[0], 0, 0, &w, &err)))
		goto out;
	simbd_writer_size(w, &width, &height);
	if ((rc = pat_render(&p, width, height, &img, &err)) ||
	    (rc = simbd_writer_publish(w, &img, &f, &err)))
		goto out;
	printf("frame %llu\n", (unsigned long long)f);
out:
	if (rc)
		printf("show: %s\n", vt_err_msg(&err, rc));
	img_free(&img);
	simbd_writer_close(w);
	return rc ? 1 : 0;
}

static int cmd_control(int argc, char **argv)
{
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	char buf[65536];
	if (argc < 2)
		return 2;
	snprintf(sa.sun_path, sizeof(sa.sun_path), "%s", argv[0]);
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd < 0 || connect(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0) {
		printf("control %s: %s\n", argv[0], strerror(errno));
		if (fd >= 0)
			close(fd);
		return 1;
	}
	struct timeval tv = { 5, 0 };
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	snprintf(buf, sizeof(buf), "%s\n", argv[1]);
	if (write(fd, buf, strlen(buf)) < 0) {
		close(fd);
		return 1;
	}
	size_t len = 0;
	while (len < sizeof(buf) - 1) {
		ssize_t n = read(fd, buf + len, sizeof(buf) - 1 - len);
		if (n <= 0)
			break;
		len += (size_t)n;
		if (memchr(buf, '\n', len))
			break;
	}
	close(fd);
	buf[len] = 0;
	fputs(buf, stdout);
	return strstr(buf, "\"ok\":true") || strstr(buf, "\"ok\": true") ? 0 : 1;
}

int main(int argc, char **argv)
{
	static const char usage[] =
		"usage: simclient cameras\n"
		"       simclient grab SERIAL|ADDRESS [--format RGB8|BayerRG8|Mono16] [--exposure-us N]\n"
		"                      [--gain-db N] [--count N] [--timeout-ms N] [--out FILE.ppm|.pgm]\n"
		"       simclient bench [--seconds S] [--format F] [--exposure-us N] [--sim-pid PID]\n"
		"       simclient modbus ENDPOINT UNIT status | home | move DEG [SPEED_DPS] | wait [TIMEOUT_S]\n"
		"       simclient udmx find | set CH VAL | range CH V1 V2 ...\n"
		"       simclient show SHM PATTERN\n"
		"       simclient control SOCKET JSON\n";

	if (argc == 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
		fputs(usage, stdout);
		return 0;
	}
	if (argc < 2) {
		fputs(usage, stderr);
		return 2;
	}
	const char *c = argv[1];
	int rc = 2;
	if (!strcmp(c, "cameras"))
		rc = cmd_cameras();
	else if (!strcmp(c, "grab"))
		rc = cmd_grab(argc - 2, argv + 2);
	else if (!strcmp(c, "bench"))
		rc = cmd_bench(argc - 2, argv + 2);
	else if (!strcmp(c, "modbus"))
		rc = cmd_modbus(argc - 2, argv + 2);
	else if (!strcmp(c, "udmx"))
		rc = cmd_udmx(argc - 2, argv + 2);
	else if (!strcmp(c, "show"))
		rc = cmd_show(argc - 2, argv + 2);
	else if (!strcmp(c, "control"))
		rc = cmd_control(argc - 2, argv + 2);
	if (rc == 2)
		fprintf(stderr, "simclient %s: bad usage\n", c);
	return rc;
}
