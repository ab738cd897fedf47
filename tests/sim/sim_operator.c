/* sim_operator — the simulated operator of a calibration plan (sim_operator.h). */
#include "tests/sim/sim_operator.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "lib/cliarg.h"
#include "lib/error.h"
#include "lib/monoclock.h"
#include "proto/client.h"

static void usage(FILE *f)
{
	fputs("usage: scansim operator --daemon SOCKET --sim CONTROL [options]\n"
	      "  --daemon SOCKET   scannerd's control socket\n"
	      "  --sim CONTROL     scansim serve's control socket (its ready line's \"control\")\n"
	      "  --ss N            rays a pixel side for the board scene (4)\n"
	      "  --delay-ms MS     how long the operator takes per step (0)\n"
	      "  --timeout S       give up after S seconds (600)\n",
	      f);
}

/* One request line to the simulator's control socket; 0 if it answered ok. */
static int sim_request(const char *path, json_t *req, struct vt_err *err)
{
	struct sockaddr_un a = { .sun_family = AF_UNIX };
	char *line = json_dumps(req, JSON_COMPACT), buf[4096];
	size_t n = 0;
	int fd = -1, rc = 0;

	json_decref(req);
	if (!line)
		return vt_errf(err, -ENOMEM, "operator: out of memory");
	if (strlen(path) >= sizeof(a.sun_path)) {
		rc = vt_errf(err, -ENAMETOOLONG, "operator: %s: path too long", path);
		goto out;
	}
	snprintf(a.sun_path, sizeof(a.sun_path), "%s", path);
	if ((fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0)) < 0 ||
	    connect(fd, (struct sockaddr *)&a, sizeof(a))) {
		rc = vt_errf(err, -errno, "operator: simulator %s: %s", path, strerror(errno));
		goto out;
	}
	struct timeval tv = { 30, 0 }; /* a board picture is drawn before the answer */
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
	size_t len = strlen(line);
	line[len] = '\n';
	if (write(fd, line, len + 1) != (ssize_t)(len + 1)) {
		rc = vt_errf(err, -EIO, "operator: simulator %s: short write", path);
		goto out;
	}
	while (n < sizeof(buf) - 1 && (n == 0 || buf[n - 1] != '\n')) {
		ssize_t r = read(fd, buf + n, sizeof(buf) - 1 - n);
		if (r <= 0) {
			rc = vt_errf(err, -EIO, "operator: simulator %s: no answer", path);
			goto out;
		}
		n += (size_t)r;
	}
	buf[n] = 0;
	json_t *ans = json_loads(buf, 0, NULL);
	if (!json_is_true(json_object_get(ans, "ok")))
		rc = vt_errf(err, -VT_EDEVICE, "operator: simulator refused: %.200s",
			     json_string_value(json_object_get(ans, "error")) ?
				     json_string_value(json_object_get(ans, "error")) : buf);
	json_decref(ans);
out:
	if (fd >= 0)
		close(fd);
	free(line);
	return rc;
}

static void nap_ms(long ms)
{
	struct timespec ts = { ms / 1000, (ms % 1000) * 1000000L };
	nanosleep(&ts, NULL);
}

int simop_main(int argc, char **argv)
{
	const char *daemon = NULL, *sim = NULL;
	int ss = 4, delay = 0, timeout_s = 600;
	struct vt_err err = { "" };
	struct client *c = NULL;
	bool seen_calib = false;

	for (int i = 1; i < argc; i += 2) { /* every option takes a value */
		const char *o = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		int rc = 0;
		if (!strcmp(o, "--help")) {
			usage(stdout);
			return 0;
		}
		if (!v) {
			usage(stderr);
			return 2;
		}
		if (!strcmp(o, "--daemon"))
			daemon = v;
		else if (!strcmp(o, "--sim"))
			sim = v;
		else if (!strcmp(o, "--ss"))
			rc = cliarg_int(o, v, 1, 16, &ss, &err);
		else if (!strcmp(o, "--delay-ms"))
			rc = cliarg_int(o, v, 0, 600000, &delay, &err);
		else if (!strcmp(o, "--timeout"))
			rc = cliarg_int(o, v, 1, 86400, &timeout_s, &err);
		else {
			usage(stderr);
			return 2;
		}
		if (rc) {
			fprintf(stderr, "scansim operator: %s\n", err.msg);
			return 2;
		}
	}
	if (!daemon || !sim) {
		usage(stderr);
		return 2;
	}
	uint64_t end = mono_ns() + (uint64_t)timeout_s * 1000000000ull;
	while (mono_ns() < end) {
		json_t *st = NULL;
		if (!c && client_connect(daemon, &c, &err)) {
			c = NULL;
			nap_ms(100); /* the daemon is (re)starting */
			continue;
		}
		if (client_call(c, "scan.status", NULL, 5000, &st, NULL, &err)) {
			client_close(c);
			c = NULL;
			nap_ms(100);
			continue;
		}
		const char *state = json_string_value(json_object_get(st, "state"));
		const char *kind = json_string_value(json_object_get(st, "kind"));
		json_t *op = json_object_get(st, "operator_step");
		bool calib = kind && !strcmp(kind, "calibration");
		seen_calib |= calib && state && strcmp(state, "idle");
		if (seen_calib && calib && state &&
		    (!strcmp(state, "done") || !strcmp(state, "aborted") || !strcmp(state, "faulted"))) {
			int rc = strcmp(state, "done") ? 1 : 0;
			printf("operator: the calibration ended %s\n", state);
			json_decref(st);
			client_close(c);
			return rc;
		}
		if (state && !strcmp(state, "paused") && json_is_object(op)) {
			const char *action = json_string_value(json_object_get(op, "action"));
			json_t *req = NULL;
			int rc;
			if (action && !strcmp(action, "wedge") &&
			    json_is_number(json_object_get(op, "tilt_deg")))
				req = json_pack("{s:s, s:s, s:f, s:i}", "cmd", "scene", "scene", "board",
						"tilt_deg", json_number_value(json_object_get(op, "tilt_deg")),
						"ss", ss);
			if (req && json_is_object(json_object_get(op, "board")))
				json_object_set(req, "board", json_object_get(op, "board"));
			else if (action && !strcmp(action, "ball") &&
				 json_is_array(json_object_get(op, "center_mm")) &&
				 json_is_number(json_object_get(op, "radius_mm")))
				req = json_pack("{s:s, s:s, s:O, s:O}", "cmd", "scene", "scene", "ball",
						"center_mm", json_object_get(op, "center_mm"), "radius_mm",
						json_object_get(op, "radius_mm"));
			else if (action && !strcmp(action, "clear"))
				req = json_pack("{s:s, s:s}", "cmd", "scene", "scene", "empty");
			else {
				fprintf(stderr, "scansim operator: an operator step I cannot do: %.200s\n",
					json_string_value(json_object_get(op, "prompt")));
				json_decref(st);
				client_close(c);
				return 1;
			}
			printf("operator: step %lld: %s\n",
			       (long long)json_integer_value(json_object_get(op, "index")),
			       json_string_value(json_object_get(op, "prompt")));
			fflush(stdout);
			if (delay)
				nap_ms(delay);
			if ((rc = sim_request(sim, req, &err))) {
				fprintf(stderr, "scansim operator: %s\n", err.msg);
				json_decref(st);
				client_close(c);
				return 1;
			}
			json_t *res = NULL;
			if (client_call(c, "scan.resume", NULL, 5000, &res, NULL, &err))
				fprintf(stderr, "scansim operator: scan.resume: %s (asked again)\n", err.msg);
			json_decref(res);
		}
		json_decref(st);
		nap_ms(100);
	}
	fprintf(stderr, "scansim operator: no end of the calibration after %d s\n", timeout_s);
	client_close(c);
	return 3;
}
