#include "daemon/methods.h"

#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "daemon/supervisor.h"
#include "daemon/sequencer.h"
#include "daemon/spool.h"
#include "workers/joblist.h"
#include "lib/log.h"
#include "proto/rpc.h"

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
	struct scannerd *d = user;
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
	struct scannerd *d = user;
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
	struct scannerd *d = user;
	int rc;

	(void)peer;
	if ((rc = only_keys(params, keys, e)))
		return rc;
	*result = seq_status_json(d->seq);
	if (json_is_object(*result)) { /* the counts of the backend in use, named */
		json_t *j = d->slurm ? slurm_counts_json(d->slurm) : sup_counts_json(d->pool);
		if (json_is_object(j) && !d->slurm)
			json_object_set_new(j, "backend", json_string("local"));
		json_object_set_new(*result, "jobs", j);
	}
	return 0;
}

static int m_pause(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		   struct ctrl_error *e)
{
	static const char *const keys[] = {"reason", NULL};
	struct scannerd *d = user;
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
	struct scannerd *d = user;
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
	struct scannerd *d = user;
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
	struct scannerd *d = user;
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
	struct scannerd *d = user;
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
	struct scannerd *d = user;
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
	struct scannerd *d = user;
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

/*
 * scan.jobs {scan_id}: the scan's fitting jobs as its spool records them
 * (workers/joblist.h: done and failed from jobs.journal, running = held job
 * locks, queued = still needed), whichever backend runs them.
 */
static int m_jobs(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		  struct ctrl_error *e)
{
	static const char *const keys[] = {"scan_id", NULL};
	struct scannerd *d = user;
	json_t *id = json_object_get(params, "scan_id");
	char dir[PATH_MAX];
	struct jl_list l;
	struct jl_counts c;
	struct vt_err err = {{0}};
	int rc;

	(void)peer;
	if ((rc = only_keys(params, keys, e)))
		return rc;
	if (!json_is_string(id) || !spool_id_ok(json_string_value(id)))
		return bad_params(e, "%s", "params.scan_id must be a scan id (string)");
	spool_dir(d->cfg.spool_dir, json_string_value(id), dir, sizeof(dir));
	if (access(dir, F_OK))
		return bad_params(e, "no scan %s in the spool", json_string_value(id));
	if (jl_needed(dir, &l, &c, &err))
		return bad_params(e, "scan %s: %s", json_string_value(id), err.msg);
	jl_list_free(&l);
	json_t *j = jl_counts_json(&c);
	json_object_set_new(j, "backend", json_string("spool"));
	*result = json_pack("{s:s, s:o}", "scan_id", json_string_value(id), "jobs", j);
	return 0;
}

static const struct ctrl_method table[] = {
	{"scan.start", true, m_start},   {"scan.calibrate", true, m_calibrate},
	{"scan.status", false, m_status},
	{"scan.pause", true, m_pause},   {"scan.resume", true, m_resume},
	{"scan.abort", true, m_abort},   {"scan.list", false, m_list},
	{"scan.jobs", false, m_jobs},
	{"rig.status", false, m_rig},
	{"rig.move", true, m_move},      {"rig.home", true, m_home},
};

const struct ctrl_method *methods_table(size_t *n)
{
	*n = sizeof(table) / sizeof(table[0]);
	return table;
}
