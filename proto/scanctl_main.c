/*
 * scanctl — the operator's client of scannerd's control socket.
 *
 *   scanctl [--socket PATH] [--timeout MS] COMMAND
 *     start PLAN         start a scan (plan name in plan_dir, or a path)
 *     calibrate PLAN     take the plan's alpha reference images (turntable empty);
 *                        follow it with `scanctl watch`
 *     status [--json]    state, position, step, images, ETA, last fault
 *     watch              live progress bar with ETA; exits when the scan ends
 *     pause [REASON] | resume [SCAN_ID] | abort
 *     list [--json]      scans in the spool and plans available
 *     jobs SCAN_ID [--json]  the scan's fitting jobs as its spool records them
 *                        (whoever runs them: the local pool, scannerd's Slurm
 *                        backend, Slurm arrays of etc/slurm/fit.sbatch), in
 *                        status's "jobs:" format
 *     rig [--json]       every device: connected, position, counters
 *     move DEG [--lights]  move the object turntable (or the light arc) to DEG,
 *                        waiting until it is there (operators; not while a scan runs
 *                        unless it is paused)
 *     home [object|lights|both]  home the turntables (default both), waiting
 *
 * The socket defaults to $SCANNERD_SOCKET or /run/scannerd/control.sock.
 * Exit status: 0 done, 1 the daemon refused or failed (message printed),
 * 2 usage (numbers parsed strictly, lib/cliarg.h: --timeout 1..3600000 ms,
 * DEG finite within the drives' int32 millidegree range), 3 cannot talk to the daemon (not running, permission denied),
 * 4 (watch) the scan ended aborted or faulted.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <jansson.h>

#include "lib/cliarg.h"
#include "proto/client.h"
#include "proto/rpc.h"

static int timeout_ms = 10000;

static void usage(FILE *f)
{
	fprintf(f, "usage: scanctl [--socket PATH] [--timeout MS] COMMAND\n"
		   "  start PLAN | calibrate PLAN | status [--json] | watch | pause [REASON] |\n"
		   "  resume [SCAN_ID] | abort | list [--json] | jobs SCAN_ID [--json] | rig [--json] |\n"
		   "  move DEG [--lights] | home [object|lights|both]\n");
}

static const char *str(json_t *o, const char *k)
{
	json_t *v = json_object_get(o, k);
	return json_is_string(v) ? json_string_value(v) : "";
}

static double num(json_t *o, const char *k)
{
	json_t *v = json_object_get(o, k);
	return json_is_number(v) ? json_number_value(v) : 0;
}

static void fmt_duration(double s, char *buf, size_t size)
{
	long t = s < 0 ? -1 : lround(s);

	if (t < 0)
		snprintf(buf, size, "--:--");
	else if (t >= 3600)
		snprintf(buf, size, "%ldh%02ldm", t / 3600, (t / 60) % 60);
	else
		snprintf(buf, size, "%ldm%02lds", t / 60, t % 60);
}

/* One "jobs:" line, the local pool's and every backend's (with its name when given). */
static void print_jobs(json_t *j)
{
	printf("jobs:      %.0f queued, %.0f running, %.0f done, %.0f failed", num(j, "queued"),
	       num(j, "running"), num(j, "done"), num(j, "failed"));
	if (str(j, "backend")[0])
		printf(" (%s)", str(j, "backend"));
	printf("\n");
}

static void print_status(json_t *st)
{
	char el[32], eta[32];
	json_t *f = json_object_get(st, "last_fault");

	fmt_duration(num(st, "elapsed_s"), el, sizeof(el));
	fmt_duration(num(st, "eta_s"), eta, sizeof(eta));
	printf("state:     %s\n", str(st, "state"));
	if (!strcmp(str(st, "state"), "idle") && !str(st, "scan_id")[0])
		return;
	if (!strcmp(str(st, "kind"), "calibration"))
		printf("calibration: %s (plan %s, alpha references in %s)\n", str(st, "scan_id"),
		       str(st, "plan"), str(st, "scan_dir"));
	else
		printf("scan:      %s (plan %s)\n", str(st, "scan_id"), str(st, "plan"));
	printf("position:  %d of %d\n", (int)num(st, "position") + 1, (int)num(st, "positions"));
	printf("step:      %s %s (%.0f of %.0f steps)\n", str(st, "step"), str(st, "substep"),
	       num(st, "steps_done"), num(st, "steps_total"));
	printf("images:    %.0f of %.0f, %.1f MB written\n", num(st, "images_captured"),
	       num(st, "images_expected"), num(st, "bytes_written") / 1e6);
	printf("time:      %s elapsed, ETA %s\n", el, eta);
	{
		json_t *j = json_object_get(st, "jobs");
		if (json_is_object(j))
			print_jobs(j);
	}
	{
		json_t *cal = json_object_get(st, "calibration");
		if (json_is_object(cal))
			printf("rig steps: %.0f of %.0f (operator steps, board and pin; set in %s), "
			       "solve %s\n", num(cal, "steps_done"), num(cal, "steps"), str(cal, "set"),
			       json_is_true(json_object_get(cal, "solved")) ? "done" : "to do");
	}
	if (json_is_string(json_object_get(st, "pause_reason")))
		printf("paused:    %s\n", str(st, "pause_reason"));
	if (json_is_object(json_object_get(st, "operator_step")))
		printf("operator:  waiting for you: %s\n",
		       str(json_object_get(st, "operator_step"), "prompt"));
	if (json_is_object(f))
		printf("fault:     %s: %s (%s)%s\n", str(f, "device"), str(f, "message"),
		       str(f, "hint"), json_is_true(json_object_get(f, "active")) ? "" : " [cleared]");
}

static int call(struct client *c, const char *method, json_t *params, json_t **res)
{
	struct vt_err err = {{0}};
	int code = 0;
	int rc = client_call(c, method, params, timeout_ms, res, &code, &err);

	if (rc == 0)
		return 0;
	if (code == RPC_PERMISSION_DENIED)
		fprintf(stderr, "scanctl: %s\n", err.msg);
	else if (code)
		fprintf(stderr, "scanctl: %s: %s\n", method, err.msg);
	else
		fprintf(stderr, "scanctl: %s\n", err.msg);
	return code ? 1 : 3;
}

/* rig.move / rig.home, then wait for its rig.move_done (moves can take minutes). */
static int move_wait(struct client *c, const char *method, json_t *params)
{
	json_t *res = NULL;
	int rc;

	if ((rc = call(c, "events.subscribe", json_pack("{s:[s]}", "events", "rig"), &res))) {
		json_decref(params);
		return rc;
	}
	json_decref(res);
	res = NULL;
	if ((rc = call(c, method, params, &res)))
		return rc;
	json_decref(res);
	for (int waited_s = 0; waited_s < 1800;) {
		char *m = NULL;
		json_t *p = NULL;
		struct vt_err err = {{0}};
		rc = client_next_event(c, 1000, &m, &p, &err);
		if (rc < 0) {
			fprintf(stderr, "scanctl: %s\n", err.msg);
			return 3;
		}
		if (rc == 0) {
			waited_s++;
			continue;
		}
		if (!strcmp(m, "rig.move_done")) {
			bool okay = json_is_true(json_object_get(p, "ok"));
			if (okay) {
				printf("%s done:", str(p, "action"));
				if (json_is_number(json_object_get(p, "object_deg")))
					printf(" object at %.3f deg", num(p, "object_deg"));
				if (json_is_number(json_object_get(p, "lights_deg")))
					printf(" light arc at %.3f deg", num(p, "lights_deg"));
				printf("\n");
			} else {
				fprintf(stderr, "scanctl: %s failed: %s\n", str(p, "action"),
					str(p, "message"));
			}
			free(m);
			json_decref(p);
			return okay ? 0 : 1;
		}
		free(m);
		json_decref(p);
	}
	fprintf(stderr, "scanctl: no end of the move after 30 minutes (see scanctl rig)\n");
	return 1;
}

static bool ended(const char *state)
{
	return !strcmp(state, "done") || !strcmp(state, "aborted") || !strcmp(state, "faulted") ||
	       !strcmp(state, "idle");
}

static void bar(json_t *p, bool tty)
{
	double done = num(p, "steps_done"), total = num(p, "steps_total");
	double frac = total > 0 ? done / total : 0;
	char eta[32], line[256];
	int w = 30, k = (int)(frac * w + 0.5);

	fmt_duration(num(p, "eta_s"), eta, sizeof(eta));
	snprintf(line, sizeof(line), "[%.*s%*s] %5.1f%%  pos %d/%d  %s %-14s ETA %s  %s",
		 k, "##############################", w - k, "", 100 * frac,
		 (int)num(p, "position") + 1, (int)num(p, "positions"), str(p, "step"),
		 str(p, "substep"), eta, str(p, "state"));
	if (tty)
		printf("\r%s\033[K", line);
	else
		printf("%s\n", line);
	fflush(stdout);
}

static int watch(struct client *c)
{
	json_t *st = NULL, *res = NULL;
	bool tty = isatty(1);
	int rc;
	char last[16] = "";

	if ((rc = call(c, "events.subscribe", json_pack("{s:[s,s,s]}", "events", "progress",
							"state", "fault"),
		       &res)))
		return rc;
	json_decref(res);
	if ((rc = call(c, "scan.status", NULL, &st)))
		return rc;
	snprintf(last, sizeof(last), "%s", str(st, "state"));
	if (ended(last)) {
		print_status(st);
		json_decref(st);
		return 0;
	}
	bar(st, tty);
	json_decref(st);
	for (;;) {
		char *method = NULL;
		json_t *p = NULL;
		struct vt_err err = {{0}};
		rc = client_next_event(c, 1000, &method, &p, &err);
		if (rc < 0) {
			fprintf(stderr, "%sscanctl: %s\n", tty ? "\n" : "", err.msg);
			return 3;
		}
		if (rc == 0)
			continue;
		if (!strcmp(method, "scan.progress")) {
			bar(p, tty);
		} else if (!strcmp(method, "scan.fault_raised")) {
			printf("%sfault: %s: %s (%s)\n", tty ? "\n" : "", str(p, "device"),
			       str(p, "message"), str(p, "hint"));
		} else if (!strcmp(method, "scan.fault_cleared")) {
			printf("%sfault cleared: %s\n", tty ? "\n" : "", str(p, "device"));
		} else if (!strcmp(method, "scan.state_changed")) {
			const char *to = str(p, "to");
			if (!strcmp(to, "paused") && str(p, "reason")[0])
				/* an operator step's prompt, or why the scan paused */
				printf("%spaused: %s\n", tty ? "\n" : "", str(p, "reason"));
			else if (!strcmp(to, "running") && !strcmp(str(p, "from"), "paused"))
				printf("%sresumed\n", tty ? "\n" : "");
			if (ended(to)) {
				json_t *fin = NULL;
				printf("%sscan %s %s%s%s\n", tty ? "\n" : "", str(p, "scan_id"), to,
				       str(p, "reason")[0] ? ": " : "", str(p, "reason"));
				rc = !strcmp(to, "done") ? 0 : 4;
				if (call(c, "scan.status", NULL, &fin) == 0) {
					print_status(fin);
					json_decref(fin);
				}
				free(method);
				json_decref(p);
				return rc;
			}
		}
		free(method);
		json_decref(p);
	}
}

int main(int argc, char **argv)
{
	const char *sock = getenv("SCANNERD_SOCKET");
	struct client *c = NULL;
	struct vt_err err = {{0}};
	json_t *res = NULL;
	const char *cmd;
	int i = 1, rc;

	if (!sock || !*sock)
		sock = "/run/scannerd/control.sock";
	for (; i < argc && argv[i][0] == '-'; i++) {
		if (!strcmp(argv[i], "--socket") && i + 1 < argc)
			sock = argv[++i];
		else if (!strcmp(argv[i], "--timeout") && i + 1 < argc) {
			if (cliarg_int("--timeout", argv[++i], 1, 3600000, &timeout_ms, &err)) {
				fprintf(stderr, "scanctl: %s\n", err.msg);
				return 2;
			}
		}
		else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
			usage(stdout);
			return 0;
		} else {
			usage(stderr);
			return 2;
		}
	}
	if (i >= argc) {
		usage(stderr);
		return 2;
	}
	cmd = argv[i++];
	if (strcmp(cmd, "start") && strcmp(cmd, "calibrate") && strcmp(cmd, "status") && strcmp(cmd, "watch") &&
	    strcmp(cmd, "pause") && strcmp(cmd, "resume") && strcmp(cmd, "abort") &&
	    strcmp(cmd, "list") && strcmp(cmd, "rig") && strcmp(cmd, "move") &&
	    strcmp(cmd, "home") && strcmp(cmd, "jobs")) {
		fprintf(stderr, "scanctl: unknown command \"%s\"\n", cmd);
		usage(stderr);
		return 2;
	}
	if (!strcmp(cmd, "jobs") && i >= argc) {
		fprintf(stderr, "scanctl: jobs needs a SCAN_ID (see scanctl list)\n");
		return 2;
	}
	if ((!strcmp(cmd, "start") || !strcmp(cmd, "calibrate")) && i >= argc) {
		fprintf(stderr, "scanctl: %s needs a PLAN (see scanctl list)\n", cmd);
		return 2;
	}
	double move_deg = 0;
	bool move_lights = false;
	if (!strcmp(cmd, "move")) {
		if (i >= argc) {
			fprintf(stderr, "scanctl: move needs DEG\n");
			return 2;
		}
		/* the drives' target register: int32 millidegrees */
		if (cliarg_double("move DEG", argv[i], -2147483, 2147483, &move_deg, &err)) {
			fprintf(stderr, "scanctl: %s\n", err.msg);
			return 2;
		}
		move_lights = i + 1 < argc && !strcmp(argv[i + 1], "--lights");
		if (i + 1 < argc && !move_lights) {
			fprintf(stderr, "scanctl: move: unknown option \"%s\"\n", argv[i + 1]);
			return 2;
		}
	}
	if (!strcmp(cmd, "home") && i < argc && strcmp(argv[i], "object") &&
	    strcmp(argv[i], "lights") && strcmp(argv[i], "both")) {
		fprintf(stderr, "scanctl: home: \"%s\" is not object, lights or both\n", argv[i]);
		return 2;
	}
	if (client_connect(sock, &c, &err)) {
		fprintf(stderr, "scanctl: %s\n", err.msg);
		return 3;
	}
	if (!strcmp(cmd, "start")) {
		rc = call(c, "scan.start", json_pack("{s:s}", "plan", argv[i]), &res);
		if (!rc)
			printf("started scan %s\n", str(res, "scan_id"));
	} else if (!strcmp(cmd, "calibrate")) {
		rc = call(c, "scan.calibrate", json_pack("{s:s}", "plan", argv[i]), &res);
		if (!rc)
			printf("started calibration %s: references in %s\n", str(res, "scan_id"),
			       str(res, "references"));
	} else if (!strcmp(cmd, "status")) {
		bool js = i < argc && !strcmp(argv[i], "--json");
		rc = call(c, "scan.status", NULL, &res);
		if (!rc && js) {
			char *s = json_dumps(res, JSON_INDENT(2) | JSON_SORT_KEYS);
			printf("%s\n", s ? s : "{}");
			free(s);
		} else if (!rc) {
			print_status(res);
		}
	} else if (!strcmp(cmd, "jobs")) {
		bool js = i + 1 < argc && !strcmp(argv[i + 1], "--json");
		rc = call(c, "scan.jobs", json_pack("{s:s}", "scan_id", argv[i]), &res);
		if (!rc && js) {
			char *s = json_dumps(res, JSON_INDENT(2) | JSON_SORT_KEYS);
			printf("%s\n", s ? s : "{}");
			free(s);
		} else if (!rc) {
			printf("scan:      %s\n", str(res, "scan_id"));
			print_jobs(json_object_get(res, "jobs"));
		}
	} else if (!strcmp(cmd, "move")) {
		rc = move_wait(c, "rig.move",
			       json_pack("{s:f, s:s}", "deg", move_deg, "turntable",
					 move_lights ? "lights" : "object"));
	} else if (!strcmp(cmd, "home")) {
		rc = move_wait(c, "rig.home",
			       json_pack("{s:s}", "turntable", i < argc ? argv[i] : "both"));
	} else if (!strcmp(cmd, "watch")) {
		rc = watch(c);
	} else if (!strcmp(cmd, "pause")) {
		rc = call(c, "scan.pause",
			  i < argc ? json_pack("{s:s}", "reason", argv[i]) : NULL, &res);
		if (!rc)
			printf("pausing at the next step\n");
	} else if (!strcmp(cmd, "resume")) {
		rc = call(c, "scan.resume",
			  i < argc ? json_pack("{s:s}", "scan_id", argv[i]) : NULL, &res);
		if (!rc)
			printf("resumed\n");
	} else if (!strcmp(cmd, "abort")) {
		rc = call(c, "scan.abort", NULL, &res);
		if (!rc)
			printf("aborting\n");
	} else if (!strcmp(cmd, "list") && !(i < argc && !strcmp(argv[i], "--json"))) {
		rc = call(c, "scan.list", NULL, &res);
		if (!rc) {
			size_t k;
			json_t *v;
			printf("plans:");
			json_array_foreach(json_object_get(res, "plans"), k, v)
				printf(" %s", json_string_value(v));
			printf("\nscans:\n");
			json_array_foreach(json_object_get(res, "scans"), k, v) {
				printf("  %-40s %-10s %-10s %.0f/%.0f steps\n", str(v, "scan_id"),
				       str(v, "plan"), str(v, "state"), num(v, "steps_done"),
				       num(v, "steps_total"));
				if (str(v, "problem")[0])
					printf("    problem: %s\n", str(v, "problem"));
			}
			printf("calibrations:\n");
			json_array_foreach(json_object_get(res, "calibrations"), k, v)
				printf("  %-40s %-10s %-10s %.0f/%.0f steps\n", str(v, "scan_id"),
				       str(v, "plan"), str(v, "state"), num(v, "steps_done"),
				       num(v, "steps_total"));
		}
	} else if (i < argc && !strcmp(argv[i], "--json")) {
		rc = call(c, !strcmp(cmd, "rig") ? "rig.status" : "scan.list", NULL, &res);
		if (!rc) {
			char *s = json_dumps(res, JSON_INDENT(2) | JSON_SORT_KEYS);
			printf("%s\n", s ? s : "{}");
			free(s);
		}
	} else {
		rc = call(c, "rig.status", NULL, &res);
		if (!rc) {
			size_t k;
			json_t *v;
			json_array_foreach(json_object_get(res, "turntables"), k, v)
				printf("turntable %-7s %-12s %s at %.3f deg, %.0f moves, %.0f timeouts, "
				       "%.0f reconnects\n",
				       str(v, "name"),
				       json_is_true(json_object_get(v, "connected")) ? "connected"
										    : "disconnected",
				       json_is_true(json_object_get(v, "homed")) ? "homed" : "not homed",
				       num(v, "position_deg"), num(v, "moves"), num(v, "timeouts"),
				       num(v, "reconnects"));
			v = json_object_get(res, "lights");
			printf("lights            %-12s %.0f transfers, %.0f errors, %.0f reopens\n",
			       json_is_true(json_object_get(v, "connected")) ? "connected" : "disconnected",
			       num(v, "transfers"), num(v, "errors"), num(v, "reopens"));
			v = json_object_get(res, "backdrop");
			printf("backdrop          %-12s %s, %.0f frames\n",
			       json_is_true(json_object_get(v, "connected")) ? "connected" : "disconnected",
			       str(v, "backend"), num(v, "frames"));
			json_array_foreach(json_object_get(res, "cameras"), k, v)
				printf("camera %d %-8s %-12s %.0f frames, %.0f retries, %.0f timeouts, "
				       "%.0f reconnects\n",
				       (int)num(v, "index"), str(v, "serial"),
				       json_is_true(json_object_get(v, "connected")) ? "connected"
										    : "disconnected",
				       num(v, "frames"), num(v, "retries"), num(v, "timeouts"),
				       num(v, "reconnects"));
		}
	}
	json_decref(res);
	client_close(c);
	return rc;
}
