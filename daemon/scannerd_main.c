/*
 * scannerd — the scanner daemon (DESIGN §2, §7): the control socket, the
 * sequencer, the journal; under systemd Type=notify with a watchdog.
 *
 *   scannerd --config etc/scannerd.conf [--log-level debug] [--no-resume]
 *   scannerd --describe-config | --check-config --config FILE
 *
 * Start-up order matters:
 *   1. read the config (nothing else is running yet);
 *   2. fork the worker pool HERE (daemon/pool.h: a fork server that forks
 *      every worker, replacements included), while the process is still
 *      single-threaded and before libusb or Aravis are initialised (both
 *      start threads and hold fds and USB/GigE sessions a child must not
 *      inherit); children close every fd but their own socket;
 *   3. signals (handlers only set flags), the wake eventfd;
 *   4. bind the control socket;
 *   5. create the sequencer; devices (libusb, Aravis, libmodbus) are opened
 *      only by the sequencer thread when a scan starts or resumes;
 *   6. READY=1 to systemd, then the main loop: poll on the socket, the
 *      sequencer's eventfd and the signal pipe; WATCHDOG=1 from the loop, so
 *      a stuck loop gets the daemon restarted; STATUS= on every change.
 * SIGTERM/SIGINT stop the scan at a step boundary without ending it: the
 * journal makes the next start resume it.
 */
#include <dirent.h>
#include <errno.h>
#include <pthread.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <math.h>
#include <fcntl.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <systemd/sd-daemon.h>

#include "daemon/config.h"
#include "daemon/control.h"
#include "daemon/pool.h"
#include "daemon/sequencer.h"
#include "daemon/spool.h"
#include "lib/atomic_file.h"
#include "lib/log.h"
#include "proto/rpc.h"
#include "render/hull.h"
#include "render/hullio.h"
#include "render/render.h"

static volatile sig_atomic_t got_stop, got_child;
static int sig_pipe[2] = {-1, -1};

static void on_signal(int sig)
{
	int saved = errno;
	char c = 0;

	if (sig == SIGCHLD)
		got_child = 1;
	else
		got_stop = 1;
	if (sig_pipe[1] >= 0 && write(sig_pipe[1], &c, 1) < 0) {
		/* pipe full: the loop wakes anyway */
	}
	errno = saved;
}

/*
 * The opacity hull of a finished scan (issue 6): once the scan is done and
 * the last of its alpha fits is in, the hull is built (render/hull.h, as
 * `scanrender hull SPOOL`) into SCAN/model/hull.bin on a thread of its own,
 * nice'd like the workers (the workers' stage table is workers/job.c's); its
 * end is the notification "scan.hull_done" (topic state).
 */
struct hull_job {
	char scan_id[128], scan_dir[PATH_MAX];          /* the running build's (thread reads) */
	char want_id[128], want_dir[PATH_MAX], want_prefix[PATH_MAX + 16]; /* the next one */
	bool wanted, running;
	pthread_t thread;
	int wake_fd;
	int nice;
	_Atomic int finished;   /* the thread is done: join it */
	int rc;
	size_t points, views;
	double seconds;
	char msg[512];
};

struct daemon_ctx {
	struct scannerd_config cfg;
	struct sequencer *seq;
	struct ctrl_server *ctrl;
	struct pool *pool;
	struct hull_job hull;
};

/* ---- control methods (proto/schema.md) ---- */

static int bad_params(struct ctrl_error *e, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));
static int bad_params(struct ctrl_error *e, const char *fmt, ...)
{
	va_list ap;

	e->code = RPC_INVALID_PARAMS;
	va_start(ap, fmt);
	vsnprintf(e->message, sizeof(e->message), fmt, ap);
	va_end(ap);
	return RPC_INVALID_PARAMS;
}

/* Refuse members of params not in allowed. */
static int only_keys(json_t *params, const char *const *allowed, struct ctrl_error *e)
{
	const char *key;
	json_t *v;

	json_object_foreach(params, key, v)
	{
		bool ok = false;
		for (const char *const *a = allowed; *a; a++)
			if (!strcmp(*a, key))
				ok = true;
		if (!ok)
			return bad_params(e, "unknown parameter \"%.100s\"", key);
	}
	return 0;
}

static int seq_failure(int rc, const struct vt_err *err, struct ctrl_error *e)
{
	e->code = (rc == -EBUSY || rc == -VT_ERANGE) ? RPC_WRONG_STATE : RPC_FAILED;
	snprintf(e->message, sizeof(e->message), "%s", err->msg[0] ? err->msg : vt_strerror(rc));
	return e->code;
}

static int m_start(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		   struct ctrl_error *e)
{
	static const char *const keys[] = {"plan", NULL};
	struct daemon_ctx *d = user;
	json_t *plan = json_object_get(params, "plan");
	char id[128];
	struct vt_err err = {{0}};
	int rc;

	if ((rc = only_keys(params, keys, e)))
		return rc;
	if (!json_is_string(plan) || !json_string_length(plan))
		return bad_params(e, "%s", "params.plan must be a plan name or path (string)");
	rc = seq_start(d->seq, json_string_value(plan), NULL, id, &err);
	if (rc)
		return seq_failure(rc, &err, e);
	vt_info("scannerd", "scan %s started by uid %d (pid %d)", id, (int)peer->uid,
		(int)peer->pid);
	*result = json_pack("{s:s}", "scan_id", id);
	return 0;
}

static int m_calibrate(void *user, const struct ctrl_peer *peer, json_t *params,
		       json_t **result, struct ctrl_error *e)
{
	static const char *const keys[] = {"plan", NULL};
	struct daemon_ctx *d = user;
	json_t *plan = json_object_get(params, "plan");
	char id[128], dir[PATH_MAX];
	struct vt_err err = {{0}};
	int rc;

	if ((rc = only_keys(params, keys, e)))
		return rc;
	if (!json_is_string(plan) || !json_string_length(plan))
		return bad_params(e, "%s", "params.plan must be a plan name or path (string)");
	rc = seq_calibrate(d->seq, json_string_value(plan), id, dir, sizeof(dir), &err);
	if (rc)
		return seq_failure(rc, &err, e);
	vt_info("scannerd", "calibration %s started by uid %d (pid %d)", id, (int)peer->uid,
		(int)peer->pid);
	*result = json_pack("{s:s, s:s}", "scan_id", id, "references", dir);
	return 0;
}

static int m_status(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		    struct ctrl_error *e)
{
	static const char *const keys[] = {NULL};
	struct daemon_ctx *d = user;
	int rc;

	(void)peer;
	if ((rc = only_keys(params, keys, e)))
		return rc;
	*result = seq_status_json(d->seq);
	if (json_is_object(*result))
		json_object_set_new(*result, "jobs", pool_counts_json(d->pool));
	return 0;
}

static int m_pause(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		   struct ctrl_error *e)
{
	static const char *const keys[] = {"reason", NULL};
	struct daemon_ctx *d = user;
	json_t *r = json_object_get(params, "reason");
	char why[256];
	struct vt_err err = {{0}};
	int rc;

	if ((rc = only_keys(params, keys, e)))
		return rc;
	if (r && !json_is_string(r))
		return bad_params(e, "%s", "params.reason must be a string");
	snprintf(why, sizeof(why), "paused by uid %d%s%s", (int)peer->uid, r ? ": " : "",
		 r ? json_string_value(r) : "");
	if ((rc = seq_pause(d->seq, why, &err)))
		return seq_failure(rc, &err, e);
	*result = json_pack("{s:b}", "pausing", 1);
	return 0;
}

static int m_resume(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		    struct ctrl_error *e)
{
	static const char *const keys[] = {"scan_id", NULL};
	struct daemon_ctx *d = user;
	json_t *id = json_object_get(params, "scan_id");
	struct vt_err err = {{0}};
	char out[128];
	int rc;

	(void)peer;
	if ((rc = only_keys(params, keys, e)))
		return rc;
	if (id) {
		if (!json_is_string(id))
			return bad_params(e, "%s", "params.scan_id must be a string");
		rc = seq_start(d->seq, NULL, json_string_value(id), out, &err);
		if (rc)
			return seq_failure(rc, &err, e);
		*result = json_pack("{s:s, s:b}", "scan_id", out, "resumed", 1);
		return 0;
	}
	if ((rc = seq_resume(d->seq, &err)))
		return seq_failure(rc, &err, e);
	*result = json_pack("{s:b}", "resumed", 1);
	return 0;
}

static int m_abort(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		   struct ctrl_error *e)
{
	static const char *const keys[] = {NULL};
	struct daemon_ctx *d = user;
	struct vt_err err = {{0}};
	int rc;

	if ((rc = only_keys(params, keys, e)))
		return rc;
	if ((rc = seq_abort(d->seq, &err)))
		return seq_failure(rc, &err, e);
	vt_info("scannerd", "abort asked by uid %d (pid %d)", (int)peer->uid, (int)peer->pid);
	*result = json_pack("{s:b}", "aborting", 1);
	return 0;
}

static int m_list(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		  struct ctrl_error *e)
{
	static const char *const keys[] = {NULL};
	struct daemon_ctx *d = user;
	struct spool_scan *scans = calloc(256, sizeof(*scans));
	json_t *arr = json_array(), *plans = json_array(), *cals = json_array();
	size_t n;
	int rc;

	(void)peer;
	if ((rc = only_keys(params, keys, e))) {
		free(scans);
		json_decref(arr);
		json_decref(plans);
		json_decref(cals);
		return rc;
	}
	n = scans ? spool_list(d->cfg.spool_dir, scans, 256) : 0;
	for (size_t i = 0; i < n; i++) {
		json_t *o = json_pack("{s:s, s:s, s:s, s:I, s:I}", "scan_id", scans[i].id, "plan",
				      scans[i].plan, "state", scans[i].state, "steps_done",
				      (json_int_t)scans[i].steps_done, "steps_total",
				      (json_int_t)scans[i].steps_total);
		if (o && scans[i].problem[0])
			json_object_set_new(o, "problem", json_string(scans[i].problem));
		json_array_append_new(arr, o);
	}
	{
		/* calibration runs (alpha references), <spool>/references/<plan> */
		n = scans ? spool_list_calibrations(d->cfg.spool_dir, scans, 256) : 0;
		for (size_t i = 0; i < n; i++) {
			char dir[PATH_MAX + 160];
			snprintf(dir, sizeof(dir), "%s/references/%s", d->cfg.spool_dir,
				 scans[i].plan);
			json_array_append_new(cals, json_pack("{s:s, s:s, s:s, s:I, s:I, s:s}",
							     "scan_id", scans[i].id, "plan",
							     scans[i].plan, "state", scans[i].state,
							     "steps_done",
							     (json_int_t)scans[i].steps_done,
							     "steps_total",
							     (json_int_t)scans[i].steps_total, "dir",
							     dir));
		}
	}
	free(scans);
	{
		/* plans: *.json in plan_dir */
		DIR *dir = opendir(d->cfg.plan_dir);
		struct dirent *de;
		while (dir && (de = readdir(dir)) != NULL) {
			size_t l = strlen(de->d_name);
			if (l > 5 && !strcmp(de->d_name + l - 5, ".json") && de->d_name[0] != '.')
				json_array_append_new(plans, json_stringn(de->d_name, l - 5));
		}
		if (dir)
			closedir(dir);
	}
	*result = json_pack("{s:o, s:o, s:o}", "scans", arr, "calibrations", cals, "plans", plans);
	return 0;
}

static int m_rig(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		 struct ctrl_error *e)
{
	static const char *const keys[] = {NULL};
	struct daemon_ctx *d = user;
	int rc;

	(void)peer;
	if ((rc = only_keys(params, keys, e)))
		return rc;
	*result = seq_rig_json(d->seq);
	return 0;
}

/* params.turntable: "object" (0), "lights" (1); absent: dflt. -2 if invalid. */
static int turntable_param(json_t *params, int dflt)
{
	json_t *t = json_object_get(params, "turntable");

	if (!t)
		return dflt;
	if (!json_is_string(t))
		return -2;
	if (!strcmp(json_string_value(t), "object"))
		return 0;
	if (!strcmp(json_string_value(t), "lights"))
		return 1;
	if (dflt == -1 && !strcmp(json_string_value(t), "both"))
		return -1;
	return -2;
}

static int m_move(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		  struct ctrl_error *e)
{
	static const char *const keys[] = {"deg", "turntable", NULL};
	struct daemon_ctx *d = user;
	json_t *deg = json_object_get(params, "deg");
	struct vt_err err = {{0}};
	int rc, which;

	if ((rc = only_keys(params, keys, e)))
		return rc;
	if (!json_is_number(deg) || !isfinite(json_number_value(deg)))
		return bad_params(e, "%s", "params.deg must be a number (degrees, unwrapped)");
	if ((which = turntable_param(params, 0)) < 0)
		return bad_params(e, "%s", "params.turntable must be \"object\" or \"lights\"");
	if ((rc = seq_rig_move(d->seq, which, json_number_value(deg), &err)))
		return seq_failure(rc, &err, e);
	vt_info("scannerd", "move of the %s turntable to %g deg asked by uid %d (pid %d)",
		which ? "lights" : "object", json_number_value(deg), (int)peer->uid,
		(int)peer->pid);
	*result = json_pack("{s:b, s:s, s:f}", "moving", 1, "turntable",
			    which ? "lights" : "object", "target_deg", json_number_value(deg));
	return 0;
}

static int m_home(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		  struct ctrl_error *e)
{
	static const char *const keys[] = {"turntable", NULL};
	struct daemon_ctx *d = user;
	struct vt_err err = {{0}};
	int rc, which;

	if ((rc = only_keys(params, keys, e)))
		return rc;
	if ((which = turntable_param(params, -1)) < -1)
		return bad_params(e, "%s",
				  "params.turntable must be \"object\", \"lights\" or \"both\"");
	if ((rc = seq_rig_home(d->seq, which, &err)))
		return seq_failure(rc, &err, e);
	vt_info("scannerd", "homing asked by uid %d (pid %d)", (int)peer->uid, (int)peer->pid);
	*result = json_pack("{s:b, s:s}", "homing", 1, "turntable",
			    which < 0 ? "both" : which ? "lights" : "object");
	return 0;
}

static const struct ctrl_method methods[] = {
	{"scan.start", true, m_start},   {"scan.calibrate", true, m_calibrate},
	{"scan.status", false, m_status},
	{"scan.pause", true, m_pause},   {"scan.resume", true, m_resume},
	{"scan.abort", true, m_abort},   {"scan.list", false, m_list},
	{"rig.status", false, m_rig},
	{"rig.move", true, m_move},      {"rig.home", true, m_home},
};

/*
 * A viewpoint's capture set is complete: queue its fits (alpha, then
 * envmatte and pca, which read its alpha.exr) into <scan>/fit/pPPP/cC (as
 * captures/pPPP/cC), results journaled in <scan>/jobs.journal (the main
 * loop's own journal: the scan journal has one writer, the sequencer thread).
 * When a scan (re)starts running, the viewpoints finished before a restart
 * whose jobs have no result yet are queued again.
 */
static void queue_fit_jobs(struct daemon_ctx *d, const char *method, json_t *params)
{
	const char *id = json_string_value(json_object_get(params, "scan_id"));
	const char *in = json_string_value(json_object_get(params, "dir"));
	json_t *pos = json_object_get(params, "position"), *cam = json_object_get(params, "camera");
	char scan[PATH_MAX], out[PATH_MAX], journal[PATH_MAX];
	struct vt_err err = {{0}};

	if (!d->pool || !id || !*id || !spool_id_ok(id))
		return;
	spool_dir(d->cfg.spool_dir, id, scan, sizeof(scan));
	if (!strcmp(method, "scan.state_changed")) {
		const char *to = json_string_value(json_object_get(params, "to"));
		if (to && !strcmp(to, "running") && pool_resume_scan(d->pool, scan, &err) < 0)
			vt_error("scannerd", "re-queueing the fits of %s: %s", id, err.msg);
		return;
	}
	if (!in || !json_is_integer(pos) || !json_is_integer(cam))
		return;
	if ((size_t)snprintf(out, sizeof(out), "%s/fit/p%03lld/c%lld", scan,
			     (long long)json_integer_value(pos),
			     (long long)json_integer_value(cam)) >= sizeof(out) ||
	    (size_t)snprintf(journal, sizeof(journal), "%s/jobs.journal", scan) >= sizeof(journal))
		return;
	if (pool_submit_viewpoint(d->pool, in, out, journal, &err) < 0)
		vt_error("scannerd", "queueing the fits of %s: %s", in, err.msg);
}

static void *hull_main(void *arg)
{
	struct hull_job *h = arg;
	struct rnd_model m;
	struct hull_opts o;
	struct vt_err err = {{0}};
	char path[PATH_MAX + 64];
	struct timespec t0, t1;
	uint64_t one = 1;
	int rc;

	clock_gettime(CLOCK_MONOTONIC, &t0);
	/* below the daemon, like the workers */
	setpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid), h->nice);
	memset(&m, 0, sizeof(m));
	hull_opts_default(&o);
	rc = rnd_model_load_views(h->scan_dir, &m, &err);
	if (!rc)
		rc = rnd_model_build_hull(&m, &o, &err);
	snprintf(path, sizeof(path), "%s/model", h->scan_dir);
	if (!rc)
		rc = af_mkdirs(path, &err);
	if (!rc)
		rc = hullio_write(rnd_hull_path(h->scan_dir, path, sizeof(path)), &m.hull, &err);
	h->rc = rc;
	h->points = rc ? 0 : m.hull.n_points;
	h->views = m.n_views;
	snprintf(h->msg, sizeof(h->msg), "%s", rc ? err.msg : path);
	rnd_model_free(&m);
	clock_gettime(CLOCK_MONOTONIC, &t1);
	h->seconds = (double)(t1.tv_sec - t0.tv_sec) + (t1.tv_nsec - t0.tv_nsec) / 1e9;
	h->finished = 1;
	if (write(h->wake_fd, &one, sizeof(one)) < 0) {
		/* the main loop polls once a second anyway */
	}
	return NULL;
}

/* Start the hull of the done scan when its alpha fits are all in; reap a finished one. */
static void hull_step(struct daemon_ctx *d)
{
	struct hull_job *h = &d->hull;

	if (h->running && h->finished) {
		pthread_join(h->thread, NULL);
		h->running = false;
		if (h->rc)
			vt_warn("scannerd", "hull of scan %s: %s", h->scan_id, h->msg);
		else
			vt_info("scannerd", "hull of scan %s: %zu points from %zu viewpoints in %.2f s: %s",
				h->scan_id, h->points, h->views, h->seconds, h->msg);
		ctrl_broadcast(d->ctrl, CTRL_EV_STATE, "scan.hull_done",
			       json_pack("{s:s, s:b, s:s, s:I, s:I, s:f}", "scan_id", h->scan_id, "ok",
					 h->rc == 0, "message", h->rc ? h->msg : "", "points",
					 (json_int_t)h->points, "views", (json_int_t)h->views,
					 "seconds", h->seconds));
	}
	if (!h->wanted || h->running || pool_pending(d->pool, "alpha", h->want_prefix))
		return;
	h->wanted = false;
	snprintf(h->scan_id, sizeof(h->scan_id), "%s", h->want_id);
	snprintf(h->scan_dir, sizeof(h->scan_dir), "%s", h->want_dir);
	h->finished = 0;
	h->nice = 10; /* as the workers (pool_config_default) */
	if (pthread_create(&h->thread, NULL, hull_main, h)) {
		vt_error("scannerd", "hull of scan %s: cannot start its thread", h->scan_id);
		return;
	}
	h->running = true;
	vt_info("scannerd", "scan %s: the last silhouette is in; building the hull", h->scan_id);
}

/* A scan (not a calibration) is done: its hull is wanted once its alpha fits are in. */
static void hull_want(struct daemon_ctx *d, json_t *params)
{
	const char *id = json_string_value(json_object_get(params, "scan_id"));
	const char *to = json_string_value(json_object_get(params, "to"));
	struct hull_job *h = &d->hull;
	char caps[PATH_MAX + 16];
	struct stat st;

	if (!d->pool || !id || !to || strcmp(to, "done") || !spool_id_ok(id))
		return;
	if (h->running && !strcmp(h->scan_id, id))
		return;
	snprintf(h->want_id, sizeof(h->want_id), "%s", id);
	spool_dir(d->cfg.spool_dir, id, h->want_dir, sizeof(h->want_dir));
	snprintf(caps, sizeof(caps), "%s/captures", h->want_dir);
	if (stat(caps, &st) || !S_ISDIR(st.st_mode))
		return; /* a calibration: no viewpoints of its own */
	snprintf(h->want_prefix, sizeof(h->want_prefix), "%s/", caps);
	h->wanted = true;
}

/*
 * After a restart: the newest scan, done but without its hull (scannerd was
 * stopped or killed after the last viewpoint, before model/hull.bin), gets
 * its unfinished fits queued again and its hull wanted, as if it had just
 * ended. Returns whether it did.
 */
static bool hull_resume(struct daemon_ctx *d)
{
	struct spool_scan scans[1];
	char dir[PATH_MAX], hull[PATH_MAX + 64];
	struct vt_err err = {{0}};
	json_t *params;
	int n;

	if (!d->pool || spool_list(d->cfg.spool_dir, scans, 1) < 1 ||
	    strcmp(scans[0].state, "done"))
		return false;
	spool_dir(d->cfg.spool_dir, scans[0].id, dir, sizeof(dir));
	if (access(rnd_hull_path(dir, hull, sizeof(hull)), F_OK) == 0)
		return false;
	params = json_pack("{s:s, s:s}", "scan_id", scans[0].id, "to", "done");
	hull_want(d, params);
	json_decref(params);
	if (!d->hull.wanted)
		return false; /* a calibration, or no captures */
	if ((n = pool_resume_scan(d->pool, dir, &err)) < 0)
		vt_error("scannerd", "re-queueing the fits of %s: %s", scans[0].id, err.msg);
	vt_info("scannerd", "scan %s is done but has no hull: %d fit jobs queued again, the "
		"hull follows its silhouettes", scans[0].id, n < 0 ? 0 : n);
	return true;
}

static void broadcast(void *user, unsigned topic, const char *method, json_t *params)
{
	struct daemon_ctx *d = user;

	if (!strcmp(method, "scan.viewpoint_done") || !strcmp(method, "scan.state_changed"))
		queue_fit_jobs(d, method, params);
	if (!strcmp(method, "scan.state_changed"))
		hull_want(d, params);
	ctrl_broadcast(d->ctrl, topic, method, params);
}

static void usage(FILE *f)
{
	fprintf(f, "usage: scannerd --config FILE [--log-level LEVEL] [--no-resume]\n"
		   "       scannerd --check-config --config FILE\n"
		   "       scannerd --describe-config\n");
}

static long long mono_ms(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

int main(int argc, char **argv)
{
	struct daemon_ctx d;
	struct vt_err err = {{0}};
	const char *config = NULL, *level = NULL;
	bool check = false, no_resume = false;
	struct pollfd *fds = NULL;
	struct ctrl_config cc;
	uint64_t wd_usec = 0;
	long long last_wd = 0, last_status = 0;
	char last_line[512] = "";
	int wake_fd = -1, rc, status = 1;

	memset(&d, 0, sizeof(d));
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--config") && i + 1 < argc)
			config = argv[++i];
		else if (!strcmp(argv[i], "--log-level") && i + 1 < argc)
			level = argv[++i];
		else if (!strcmp(argv[i], "--check-config"))
			check = true;
		else if (!strcmp(argv[i], "--no-resume"))
			no_resume = true;
		else if (!strcmp(argv[i], "--describe-config")) {
			cfg_describe(stdout);
			return 0;
		} else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
			usage(stdout);
			return 0;
		} else {
			usage(stderr);
			return 2;
		}
	}
	if (!config) {
		usage(stderr);
		return 2;
	}
	/* 1. config */
	cfg_defaults(&d.cfg);
	if (cfg_load(config, &d.cfg, &err)) {
		fprintf(stderr, "scannerd: %s\n", err.msg);
		return 1;
	}
	if (level && cfg_set(&d.cfg, "log_level", level, &err)) {
		fprintf(stderr, "scannerd: --log-level: %s\n", err.msg);
		return 2;
	}
	vt_log_set_level((enum vt_log_level)vt_log_parse_level(d.cfg.log_level));
	if (check) {
		printf("%s: ok\n", config);
		return 0;
	}
	if (no_resume)
		d.cfg.resume_on_start = false;
	/* who may read the scans: before the pool forks, before any file is written */
	if (spool_prepare_root(d.cfg.spool_dir, d.cfg.spool_access, d.cfg.spool_group, &err)) {
		vt_error("scannerd", "%s", err.msg);
		return 1;
	}

	/* 2. the worker pool forks here, before any thread exists */
	{
		struct pool_config pc;
		pool_config_default(&pc);
		pc.workers = d.cfg.workers > POOL_MAX_WORKERS ? POOL_MAX_WORKERS
							      : (size_t)d.cfg.workers;
		if ((rc = pool_create(&pc, &d.pool, &err))) {
			vt_error("scannerd", "%s", err.msg);
			return 1;
		}
	}

	/* 3. signals and the wake fd */
	if (pipe2(sig_pipe, O_CLOEXEC | O_NONBLOCK) < 0) {
		vt_error("scannerd", "pipe: %s", strerror(errno));
		return 1;
	}
	{
		struct sigaction sa;
		memset(&sa, 0, sizeof(sa));
		sa.sa_handler = on_signal;
		sigemptyset(&sa.sa_mask);
		sa.sa_flags = SA_RESTART;
		sigaction(SIGTERM, &sa, NULL);
		sigaction(SIGINT, &sa, NULL);
		sigaction(SIGCHLD, &sa, NULL);
		sa.sa_handler = SIG_IGN;
		sigaction(SIGPIPE, &sa, NULL);
	}
	wake_fd = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
	if (wake_fd < 0) {
		vt_error("scannerd", "eventfd: %s", strerror(errno));
		goto out;
	}
	/* 4. the control socket */
	{
		char dir[sizeof(d.cfg.control_socket)];
		char *slash;
		snprintf(dir, sizeof(dir), "%s", d.cfg.control_socket);
		slash = strrchr(dir, '/');
		if (slash && slash != dir) {
			*slash = 0;
			/* observers of control_group must reach the socket, whatever spool_access */
			if (mkdir(dir, 0755) == 0)
				chmod(dir, 0755);
		}
	}
	memset(&cc, 0, sizeof(cc));
	cc.path = d.cfg.control_socket;
	cc.group = d.cfg.control_group;
	cc.operator_group = d.cfg.operator_group;
	cc.max_clients = (size_t)d.cfg.max_clients;
	cc.operator_slots = (size_t)d.cfg.operator_slots;
	cc.max_observers_per_uid = (size_t)d.cfg.max_observers_per_uid;
	cc.max_line_bytes = (size_t)d.cfg.max_message_bytes;
	cc.max_output_bytes = (size_t)d.cfg.client_buffer_bytes;
	if ((rc = ctrl_open(&cc, methods, sizeof(methods) / sizeof(methods[0]), &d, &d.ctrl,
			    &err))) {
		vt_error("scannerd", "%s", err.msg);
		goto out;
	}
	d.hull.wake_fd = wake_fd;
	/* 5. the sequencer (its thread and the devices come with the first scan) */
	if ((rc = seq_create(&d.cfg, wake_fd, &d.seq, &err))) {
		vt_error("scannerd", "%s", err.msg);
		goto out;
	}
	if (d.cfg.resume_on_start) {
		rc = seq_resume_unfinished(d.seq, &err);
		if (rc < 0)
			vt_error("scannerd", "resuming the unfinished scan: %s", err.msg);
		if (rc == 0)
			hull_resume(&d);
	}
	fds = calloc(ctrl_max_fds(d.ctrl) + 2 + pool_max_fds(d.pool), sizeof(*fds));
	if (!fds)
		goto out;
	/* 6. ready */
	if (sd_watchdog_enabled(0, &wd_usec) <= 0)
		wd_usec = 0;
	sd_notifyf(0, "READY=1\nSTATUS=listening on %s", d.cfg.control_socket);
	vt_info("scannerd", "listening on %s (pid %d)", d.cfg.control_socket, (int)getpid());

	while (!got_stop) {
		size_t n = ctrl_fill(d.ctrl, fds, ctrl_max_fds(d.ctrl));
		int timeout = wd_usec ? (int)(wd_usec / 4000) : 1000;
		char line[512];
		long long t;
		fds[n].fd = wake_fd;
		fds[n].events = POLLIN;
		fds[n].revents = 0;
		fds[n + 1].fd = sig_pipe[0];
		fds[n + 1].events = POLLIN;
		fds[n + 1].revents = 0;
		if (timeout > 1000)
			timeout = 1000;
		if (ctrl_has_work(d.ctrl))
			timeout = 0; /* pipelined requests wait in a client's buffer */
		size_t np = pool_fill(d.pool, fds + n + 2, pool_max_fds(d.pool));
		if (poll(fds, n + 2 + np, timeout) < 0 && errno != EINTR) {
			vt_error("scannerd", "poll: %s", strerror(errno));
			break;
		}
		ctrl_handle(d.ctrl, fds, n);
		pool_handle(d.pool, fds + n + 2, np);
		if (fds[n].revents & POLLIN) {
			uint64_t v;
			if (read(wake_fd, &v, sizeof(v)) < 0) {
				/* EAGAIN: nothing new */
			}
		}
		seq_drain_events(d.seq, broadcast, &d);
		pool_handle(d.pool, NULL, 0); /* hand out the jobs just queued */
		hull_step(&d);
		if (fds[n + 1].revents & POLLIN) {
			char buf[64];
			while (read(sig_pipe[0], buf, sizeof(buf)) > 0)
				;
		}
		if (got_child) {
			got_child = 0;
			while (waitpid(-1, NULL, WNOHANG) > 0)
				;
		}
		t = mono_ms();
		if (wd_usec && t - last_wd >= (long long)(wd_usec / 2000)) {
			sd_notify(0, "WATCHDOG=1");
			last_wd = t;
		}
		if (t - last_status >= 1000) {
			seq_status_line(d.seq, line, sizeof(line));
			if (strcmp(line, last_line)) {
				sd_notifyf(0, "STATUS=%s", line);
				snprintf(last_line, sizeof(last_line), "%s", line);
			}
			last_status = t;
		}
	}
	sd_notify(0, "STOPPING=1\nSTATUS=stopping");
	vt_info("scannerd", "stopping");
	status = 0;
out:
	if (d.hull.running)
		pthread_join(d.hull.thread, NULL);
	seq_destroy(d.seq);
	pool_destroy(d.pool);
	ctrl_close(d.ctrl);
	free(fds);
	if (wake_fd >= 0)
		close(wake_fd);
	return status;
}
