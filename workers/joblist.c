/* joblist — a spool's fitting jobs as a list, run one by one (workers/joblist.h). */
#include "workers/joblist.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "daemon/hullbuild.h"
#include "daemon/journal.h"
#include "lib/atomic_file.h"
#include "lib/monoclock.h"
#include "lib/spool_layout.h"
#include "render/model.h"

void jl_list_free(struct jl_list *l)
{
	free(l->job);
	memset(l, 0, sizeof(*l));
}

static int push(struct jl_list *l, const struct jl_job *j, struct vt_err *err)
{
	if (l->n == l->cap) {
		size_t cap = l->cap ? 2 * l->cap : 64;
		struct jl_job *nj = realloc(l->job, cap * sizeof(*nj));
		if (!nj)
			return vt_errf(err, -ENOMEM, "job list: out of memory for %zu jobs", cap);
		l->job = nj;
		l->cap = cap;
	}
	l->job[l->n++] = *j;
	return 0;
}

/* ---- what the journals say ---- */

/* One result per key "stage pPPP/cC" (the last one recorded wins). */
struct rec {
	char key[96];
	bool ok;
	char message[160];
};

struct journals {
	struct rec *r;
	size_t n, cap;
	bool ended, ended_done; /* the scan journal's SCAN_END, and whether "done" */
	bool have_scan_journal;
};

/* "pPPP/cC" of a viewpoint path: its last two components; NULL if it has none. */
static const char *viewpoint_tail(const char *path)
{
	const char *end = path + strlen(path), *p = end;
	int slashes = 0;

	while (p > path && p[-1] == '/')
		end = --p; /* trailing slashes */
	(void)end;
	for (; p > path; p--)
		if (p[-1] == '/' && ++slashes == 2)
			return p;
	return NULL;
}

static struct rec *rec_find(struct journals *J, const char *key)
{
	for (size_t i = 0; i < J->n; i++)
		if (!strcmp(J->r[i].key, key))
			return &J->r[i];
	return NULL;
}

static void jobs_fn(void *user, uint64_t seq, enum jr_type type, const void *payload, size_t len)
{
	struct journals *J = user;
	const char *st, *in, *tail, *msg;
	struct rec *r;
	char key[96];
	json_t *o;

	(void)seq;
	if (type != JR_JOB_DONE || !(o = json_loadb(payload, len, 0, NULL)))
		return;
	st = json_string_value(json_object_get(o, "stage"));
	in = json_string_value(json_object_get(o, "input"));
	msg = json_string_value(json_object_get(o, "message"));
	if (st && !strcmp(st, JL_HULL))
		tail = "";
	else
		tail = in ? viewpoint_tail(in) : NULL;
	if (st && tail && (size_t)snprintf(key, sizeof(key), "%s %s", st, tail) < sizeof(key)) {
		if (!(r = rec_find(J, key))) {
			if (J->n == J->cap) {
				size_t cap = J->cap ? 2 * J->cap : 64;
				struct rec *nr = realloc(J->r, cap * sizeof(*nr));
				if (!nr)
					goto out;
				J->r = nr;
				J->cap = cap;
			}
			r = &J->r[J->n++];
			snprintf(r->key, sizeof(r->key), "%s", key);
		}
		r->ok = json_is_true(json_object_get(o, "ok"));
		snprintf(r->message, sizeof(r->message), "%s", msg ? msg : "");
	}
out:
	json_decref(o);
}

static void scan_fn(void *user, uint64_t seq, enum jr_type type, const void *payload, size_t len)
{
	struct journals *J = user;
	json_t *o;

	(void)seq;
	if (type != JR_SCAN_END || !(o = json_loadb(payload, len, 0, NULL)))
		return;
	J->ended = true;
	J->ended_done = !strcmp(json_string_value(json_object_get(o, "state")) ?
					json_string_value(json_object_get(o, "state")) : "", "done");
	json_decref(o);
}

static int read_journals(const char *spool, struct journals *J, struct vt_err *err)
{
	char path[PATH_MAX];
	int rc;

	memset(J, 0, sizeof(*J));
	if (!sl_path(spool, SL_JOBS_JOURNAL, path, sizeof(path)))
		return vt_errf(err, -ENAMETOOLONG, "spool path too long: %.100s", spool);
	if (access(path, F_OK) == 0 && (rc = jr_scan(path, jobs_fn, J, NULL, err)))
		goto fail;
	sl_path(spool, SL_JOURNAL, path, sizeof(path));
	if (access(path, F_OK) == 0) {
		J->have_scan_journal = true;
		if ((rc = jr_scan(path, scan_fn, J, NULL, err)))
			goto fail;
	}
	return 0;
fail:
	free(J->r);
	J->r = NULL;
	J->n = 0;
	return rc;
}

static void key_of(const struct jl_job *j, char *key, size_t size)
{
	if (j->phase == 2)
		snprintf(key, size, "%s ", JL_HULL);
	else
		snprintf(key, size, "%s %s/%s", j->stage, j->pos_dir, j->cam_dir);
}

/* ---- paths and locks ---- */

static int job_paths(const char *spool, const struct jl_job *j, char *in, char *out, size_t size,
		     struct vt_err *err)
{
	if (j->phase == 2) {
		if (!sl_path(spool, SL_MODEL, out, size) || (size_t)snprintf(in, size, "%s", spool) >= size)
			return vt_errf(err, -ENAMETOOLONG, "spool path too long: %.100s", spool);
		return 0;
	}
	if (!sl_viewpoint_named(spool, SL_CAPTURES, j->pos_dir, j->cam_dir, in, size) ||
	    !sl_viewpoint_named(spool, SL_FIT, j->pos_dir, j->cam_dir, out, size))
		return vt_errf(err, -ENAMETOOLONG, "spool path too long: %.100s", spool);
	return 0;
}

/* Open the job's lock file; with nb, -EWOULDBLOCK when another run holds it. */
static int lock_job(const char *spool, const struct jl_job *j, bool nb, long wait_s, int *fd,
		    struct vt_err *err)
{
	char dir[PATH_MAX], path[PATH_MAX + 128];
	int rc;

	*fd = -1;
	if (!sl_path(spool, SL_JOB_LOCKS, dir, sizeof(dir)))
		return vt_errf(err, -ENAMETOOLONG, "spool path too long: %.100s", spool);
	if (j->phase == 2)
		snprintf(path, sizeof(path), "%s/%s.lock", dir, JL_HULL);
	else
		snprintf(path, sizeof(path), "%s/%s-%s-%s.lock", dir, j->stage, j->pos_dir, j->cam_dir);
	if (nb && access(path, F_OK))
		return 0; /* never run: nobody holds it (and a listing creates nothing) */
	if (!nb && (rc = af_mkdirs(dir, err)))
		return rc;
	int f = open(path, (nb ? O_RDONLY : O_RDWR | O_CREAT) | O_CLOEXEC, 0644);
	if (f < 0)
		return vt_errf(err, -errno, "job lock %s: %s", path, strerror(errno));
	/* bounded: try, then sleep 50 ms, until wait_s passed */
	long long end = mono_ms() + (nb ? 0 : wait_s * 1000);
	for (;;) {
		/* a probe takes it shared: enough to see an exclusive holder, and allowed on a
		 * read-only fd where NFS maps flock to POSIX locks */
		if (flock(f, (nb ? LOCK_SH : LOCK_EX) | LOCK_NB) == 0)
			break;
		if (errno != EWOULDBLOCK && errno != EINTR) {
			int e = errno;
			close(f);
			return vt_errf(err, -e, "job lock %s: flock: %s", path, strerror(e));
		}
		if (mono_ms() >= end) {
			close(f);
			if (nb)
				return -EWOULDBLOCK;
			return vt_errf(err, -VT_ETIMEOUT, "job lock %s: held by another run for %ld s",
				       path, wait_s);
		}
		struct timespec ts = {0, 50000000L};
		nanosleep(&ts, NULL);
	}
	*fd = f;
	return 0;
}

/* ---- the list ---- */

static bool numbered(const char *name, char lead, long *v)
{
	char *end;

	if (name[0] != lead || name[1] < '0' || name[1] > '9')
		return false;
	errno = 0;
	*v = strtol(name + 1, &end, 10);
	return !*end && !errno && *v >= 0 && *v < 100000000;
}

bool jl_lists_kind(const char *input, const char *kind)
{
	char path[PATH_MAX];
	json_t *doc, *img;
	size_t i;
	bool any = false;

	if ((size_t)snprintf(path, sizeof(path), "%s/captures.json", input) >= sizeof(path) ||
	    !(doc = json_load_file(path, 0, NULL)))
		return true;
	if (!json_is_array(json_object_get(doc, "images")) ||
	    !json_array_size(json_object_get(doc, "images")))
		any = true; /* not a capture set: the job says why */
	json_array_foreach(json_object_get(doc, "images"), i, img)
	{
		const char *k = json_string_value(json_object_get(img, "kind"));
		if (k && !strcmp(k, kind))
			any = true;
	}
	json_decref(doc);
	return any;
}

static int cmp_job(const void *a, const void *b)
{
	const struct jl_job *x = a, *y = b;
	if (x->phase != y->phase)
		return x->phase - y->phase;
	if (x->position != y->position)
		return x->position < y->position ? -1 : 1;
	if (x->camera != y->camera)
		return x->camera - y->camera;
	return job_viewpoint_stage_index(x->stage) - job_viewpoint_stage_index(y->stage);
}

static void count_job(const char *spool, const struct jl_job *j, struct jl_counts *c)
{
	struct vt_err e = {{0}};
	int fd, rc = lock_job(spool, j, true, 0, &fd, &e);

	if (rc == -EWOULDBLOCK) {
		c->running++;
		return;
	}
	if (fd >= 0)
		close(fd);
	c->queued++;
}

/* The viewpoint jobs of one camera folder not recorded yet, pushed to out. */
static int viewpoint_jobs(const char *spool, const char *pd, long pos, const char *cd, long cam,
			  struct journals *J, struct jl_list *out, struct vt_err *err)
{
	char in[PATH_MAX], path[PATH_MAX + 16], key[96];
	const struct job_stage *st;
	int rc;

	if (!sl_viewpoint_named(spool, SL_CAPTURES, pd, cd, in, sizeof(in)))
		return 0;
	snprintf(path, sizeof(path), "%s/captures.json", in);
	if (access(path, F_OK))
		return 0; /* the viewpoint is not complete */
	for (size_t i = 0; (st = job_viewpoint_stage(i)) != NULL; i++) {
		struct jl_job j;
		memset(&j, 0, sizeof(j));
		snprintf(j.stage, sizeof(j.stage), "%s", st->name);
		snprintf(j.pos_dir, sizeof(j.pos_dir), "%s", pd);
		snprintf(j.cam_dir, sizeof(j.cam_dir), "%s", cd);
		j.position = pos;
		j.camera = (int)cam;
		j.phase = st->after >= 0 ? 1 : 0;
		key_of(&j, key, sizeof(key));
		if (rec_find(J, key))
			continue;
		if (st->needs_kind && !jl_lists_kind(in, st->needs_kind))
			continue;
		if ((rc = push(out, &j, err)))
			return rc;
	}
	return 0;
}

int jl_needed(const char *spool, struct jl_list *out, struct jl_counts *counts,
	      struct vt_err *err)
{
	struct journals J;
	char caps[PATH_MAX], path[PATH_MAX + 64];
	DIR *pd = NULL;
	struct dirent *pe;
	int rc;

	memset(out, 0, sizeof(*out));
	if (counts)
		memset(counts, 0, sizeof(*counts));
	if ((rc = read_journals(spool, &J, err)))
		goto out;
	if (!sl_tree_dir(spool, SL_CAPTURES, caps, sizeof(caps))) {
		rc = vt_errf(err, -ENAMETOOLONG, "spool path too long: %.100s", spool);
		goto out;
	}
	pd = opendir(caps);
	while (pd && (pe = readdir(pd)) != NULL) {
		long pos, cam;
		DIR *cdir;
		struct dirent *ce;
		if (!numbered(pe->d_name, 'p', &pos) || strlen(pe->d_name) >= sizeof(out->job->pos_dir))
			continue;
		snprintf(path, sizeof(path), "%s/%s", caps, pe->d_name);
		if (!(cdir = opendir(path)))
			continue;
		while (!rc && (ce = readdir(cdir)) != NULL)
			if (numbered(ce->d_name, 'c', &cam) && cam < 1000 &&
			    strlen(ce->d_name) < sizeof(out->job->cam_dir))
				rc = viewpoint_jobs(spool, pe->d_name, pos, ce->d_name, cam, &J, out, err);
		closedir(cdir);
		if (rc)
			goto out;
	}
	/* the hull, once the scan ended done and model/hull.bin is not there */
	if ((!J.have_scan_journal || J.ended_done) &&
	    access(rnd_hull_path(spool, path, sizeof(path)), F_OK)) {
		struct jl_job h;
		memset(&h, 0, sizeof(h));
		snprintf(h.stage, sizeof(h.stage), "%s", JL_HULL);
		h.position = -1;
		h.camera = -1;
		h.phase = 2;
		if ((rc = push(out, &h, err)))
			goto out;
	}
	if (out->n)
		qsort(out->job, out->n, sizeof(*out->job), cmp_job);
	if (counts) {
		for (size_t i = 0; i < J.n; i++) {
			if (!strncmp(J.r[i].key, JL_HULL " ", 5))
				continue; /* the hull is not a fitting job in the pool's counts */
			if (J.r[i].ok)
				counts->done++;
			else
				counts->failed++;
		}
		for (size_t i = 0; i < out->n; i++)
			if (out->job[i].phase < 2)
				count_job(spool, &out->job[i], counts);
	}
out:
	if (pd)
		closedir(pd);
	free(J.r);
	if (rc)
		jl_list_free(out);
	return rc;
}

json_t *jl_counts_json(const struct jl_counts *c)
{
	return json_pack("{s:I, s:I, s:I, s:I}", "queued", (json_int_t)c->queued, "running",
			 (json_int_t)c->running, "done", (json_int_t)c->done, "failed",
			 (json_int_t)c->failed);
}

/* ---- one job ---- */

int jl_parse(const char *text, struct jl_job *job, struct vt_err *err)
{
	char buf[160], *w[4] = {0}, *save = NULL;
	int n = 0;

	memset(job, 0, sizeof(*job));
	if (!text || strlen(text) >= sizeof(buf))
		return vt_errf(err, -VT_EUSAGE, "job: expected \"STAGE pPPP cC\" or \"hull\"");
	snprintf(buf, sizeof(buf), "%s", text);
	for (char *t = strtok_r(buf, " \t/\n", &save); t && n < 4; t = strtok_r(NULL, " \t/\n", &save))
		w[n++] = t;
	if (n == 1 && !strcmp(w[0], JL_HULL)) {
		snprintf(job->stage, sizeof(job->stage), "%s", JL_HULL);
		job->position = -1;
		job->camera = -1;
		job->phase = 2;
		return 0;
	}
	long pos, cam;
	int idx = n == 3 ? job_viewpoint_stage_index(w[0]) : -1;
	if (n != 3)
		return vt_errf(err, -VT_EUSAGE, "job \"%.60s\": expected \"STAGE pPPP cC\" or \"hull\"",
			       text);
	if (idx < 0)
		return vt_errf(err, -VT_EUSAGE, "job \"%.60s\": unknown stage \"%.31s\"", text, w[0]);
	if (!numbered(w[1], 'p', &pos) || strlen(w[1]) >= sizeof(job->pos_dir))
		return vt_errf(err, -VT_EUSAGE, "job \"%.60s\": \"%.20s\" is not a position (pPPP)",
			       text, w[1]);
	if (!numbered(w[2], 'c', &cam) || cam >= 1000 || strlen(w[2]) >= sizeof(job->cam_dir))
		return vt_errf(err, -VT_EUSAGE, "job \"%.60s\": \"%.20s\" is not a camera (cC)", text,
			       w[2]);
	snprintf(job->stage, sizeof(job->stage), "%s", w[0]);
	snprintf(job->pos_dir, sizeof(job->pos_dir), "%s", w[1]);
	snprintf(job->cam_dir, sizeof(job->cam_dir), "%s", w[2]);
	job->position = pos;
	job->camera = (int)cam;
	job->phase = job_viewpoint_stage(idx)->after >= 0 ? 1 : 0;
	return 0;
}

void jl_format(const struct jl_job *job, char *buf, size_t size)
{
	if (job->phase == 2)
		snprintf(buf, size, "%s", JL_HULL);
	else
		snprintf(buf, size, "%s %s %s", job->stage, job->pos_dir, job->cam_dir);
}

json_t *jl_job_json(const char *spool, const struct jl_job *job)
{
	char in[PATH_MAX], out[PATH_MAX];
	struct vt_err e = {{0}};

	if (job_paths(spool, job, in, out, sizeof(in), &e))
		in[0] = out[0] = 0;
	if (job->phase == 2)
		return json_pack("{s:s, s:n, s:n, s:i, s:s, s:s}", "stage", job->stage, "position",
				 "camera", "phase", job->phase, "input", in, "output", out);
	return json_pack("{s:s, s:I, s:i, s:i, s:s, s:s}", "stage", job->stage, "position",
			 (json_int_t)job->position, "camera", job->camera, "phase", job->phase,
			 "input", in, "output", out);
}

int jl_journal_append(const char *spool, int type, const char *payload, struct vt_err *err)
{
	char path[PATH_MAX];
	struct journal *jr = NULL;
	int fd, rc;

	if (!sl_path(spool, SL_JOBS_JOURNAL, path, sizeof(path)))
		return vt_errf(err, -ENAMETOOLONG, "spool path too long: %.100s", spool);
	/* the lock is the journal file's own: flock is per open file, so jr_open's fd is free */
	if ((fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644)) < 0)
		return vt_errf(err, -errno, "%s: %s", path, strerror(errno));
	while (flock(fd, LOCK_EX) < 0) {
		if (errno != EINTR) {
			rc = vt_errf(err, -errno, "%s: flock: %s", path, strerror(errno));
			close(fd);
			return rc;
		}
	}
	if (!(rc = jr_open(path, NULL, NULL, &jr, NULL, err)))
		rc = jr_append(jr, (enum jr_type)type, payload, strlen(payload), true, err);
	jr_close(jr);
	close(fd); /* drops the lock */
	return rc;
}

/* The pool's JR_JOB_DONE record (daemon/supervisor.c journal_result), plus the backend. */
static int record(const char *spool, const char *stage, const char *in, const char *out, bool ok,
		  int status, double elapsed_s, const char *message, const struct jl_run_opts *o,
		  struct vt_err *err)
{
	json_t *j = json_pack("{s:I, s:s, s:s, s:s, s:b, s:i, s:i, s:f, s:s, s:s}", "job",
			      (json_int_t)0, "stage", stage, "input", in, "output", out, "ok", ok,
			      "status", status, "attempts", 1, "elapsed_s", elapsed_s, "message",
			      message, "backend", o->backend ? o->backend : "cli");
	char *s;
	int rc;

	if (j && o->backend_id)
		json_object_set_new(j, "backend_id", json_string(o->backend_id));
	s = j ? json_dumps(j, JSON_COMPACT) : NULL;
	json_decref(j);
	if (!s)
		return vt_errf(err, -ENOMEM, "%s on %s: out of memory for its record", stage, in);
	rc = jl_journal_append(spool, JR_JOB_DONE, s, err);
	free(s);
	return rc;
}

static int run_hull(const char *spool, const struct jl_run_opts *o, char *summary,
		    size_t summary_size, struct vt_err *err)
{
	struct jl_list l;
	size_t alphas = 0, points = 0, views = 0;
	char first[96] = "";
	double t0 = mono_s();
	int rc;

	if ((rc = jl_needed(spool, &l, NULL, err)))
		return rc;
	for (size_t i = 0; i < l.n; i++)
		if (l.job[i].phase == 0 && !alphas++)
			jl_format(&l.job[i], first, sizeof(first));
	jl_list_free(&l);
	if (alphas)
		return vt_errf(err, -VT_EMISSING, "hull of %s: %zu alpha jobs still to run (%s, ...): "
				"the hull follows the alpha jobs", spool, alphas, first);
	(void)o;
	if ((rc = hb_build(spool, &points, &views, err)))
		return vt_err_prefix(err, rc, "hull of %s", spool);
	if (summary)
		snprintf(summary, summary_size, "hull: %zu points from %zu viewpoints in %.2f s",
			 points, views, mono_s() - t0);
	return 0;
}

int jl_run(const char *spool, const struct jl_job *job, const struct jl_run_opts *o,
	   enum jl_outcome *outcome, char *summary, size_t summary_size, struct vt_err *err)
{
	char in[PATH_MAX], out[PATH_MAX], key[96], path[PATH_MAX + 16];
	const struct job_stage *st = job->phase < 2 ?
		job_viewpoint_stage((size_t)job_viewpoint_stage_index(job->stage)) : NULL;
	char real[PATH_MAX];
	struct journals J;
	struct stat sb;
	int fd = -1, rc;

	*outcome = JL_RAN;
	if (summary && summary_size)
		summary[0] = 0;
	if (stat(spool, &sb) || !S_ISDIR(sb.st_mode) || !realpath(spool, real))
		return vt_errf(err, -VT_EMISSING, "spool %s: not a folder", spool);
	spool = real; /* records name the input as scannerd does: an absolute path */
	if ((rc = job_paths(spool, job, in, out, sizeof(in), err)))
		return rc;
	if (st) {
		snprintf(path, sizeof(path), "%s/captures.json", in);
		if (access(path, R_OK))
			return vt_errf(err, -VT_EMISSING, "%s on %s: the viewpoint is not complete "
					"(no captures.json)", job->stage, in);
		if (st->needs_kind && !jl_lists_kind(in, st->needs_kind)) {
			*outcome = JL_SKIPPED;
			return 0;
		}
	}
	if ((rc = lock_job(spool, job, false, o->wait_s, &fd, err)))
		return rc;
	/* under the lock: done already? (a second run of the same job ends here) */
	if ((rc = read_journals(spool, &J, err)))
		goto out_unlock;
	key_of(job, key, sizeof(key));
	struct rec *r = rec_find(&J, key);
	if (r && r->ok) {
		*outcome = JL_ALREADY;
		goto out_free;
	}
	if (!st) {
		if (access(rnd_hull_path(spool, path, sizeof(path)), F_OK) == 0) {
			*outcome = JL_ALREADY;
			goto out_free;
		}
		rc = run_hull(spool, o, summary, summary_size, err);
		goto out_free;
	}
	if (st->after >= 0) { /* reads the results of its viewpoint's stage `after` */
		const struct job_stage *dep = job_viewpoint_stage((size_t)st->after);
		char dkey[96];
		snprintf(dkey, sizeof(dkey), "%s %s/%s", dep->name, job->pos_dir, job->cam_dir);
		struct rec *d = rec_find(&J, dkey);
		if (!d && (!dep->needs_kind || jl_lists_kind(in, dep->needs_kind))) {
			rc = vt_errf(err, -VT_EMISSING, "%s on %s: not run: its %s job has not run yet",
				     job->stage, in, dep->name);
			goto out_free;
		}
		if (d && !d->ok) {
			char msg[400];
			snprintf(msg, sizeof(msg), "%s on %s: not run: its %s job failed", job->stage, in,
				 dep->name);
			rc = record(spool, job->stage, in, out, false, -VT_EMISSING, 0, msg, o, err);
			if (!rc)
				rc = vt_errf(err, -VT_EMISSING, "%s", msg);
			goto out_free;
		}
	}
	{
		struct job_opts jo;
		struct vt_err e = {{0}};
		double t0 = mono_s();
		job_opts_default(&jo);
		jo.threads = o->threads;
		int st_rc = job_run_opts(job->stage, in, out, &jo, summary, summary_size, &e);
		double dt = mono_s() - t0;
		rc = record(spool, job->stage, in, out, st_rc == 0, st_rc, dt,
			    st_rc ? vt_err_msg(&e, st_rc) : "", o, err);
		if (!rc && st_rc) {
			rc = st_rc;
			*err = e;
		}
	}
out_free:
	free(J.r);
out_unlock:
	close(fd);
	return rc;
}

int jl_result(const char *spool, const struct jl_job *job, int *result, char *message,
	      size_t message_size, struct vt_err *err)
{
	struct journals J;
	char key[96], path[PATH_MAX + 64];
	struct rec *r;
	int rc;

	*result = -1;
	if (message && message_size)
		message[0] = 0;
	if (job->phase == 2) {
		*result = access(rnd_hull_path(spool, path, sizeof(path)), F_OK) == 0 ? 1 : -1;
		return 0;
	}
	if ((rc = read_journals(spool, &J, err)))
		return rc;
	key_of(job, key, sizeof(key));
	if ((r = rec_find(&J, key)) != NULL) {
		*result = r->ok;
		if (message && message_size)
			snprintf(message, message_size, "%s", r->message);
	}
	free(J.r);
	return 0;
}

int jl_complete(const char *spool, struct vt_err *err)
{
	struct jl_list l;
	struct jl_counts c;
	struct journals J;
	char path[PATH_MAX + 32], first[96] = "";
	json_t *failed, *doc;
	char *s;
	int rc;

	if ((rc = jl_needed(spool, &l, &c, err)))
		return rc;
	if (l.n) {
		jl_format(&l.job[0], first, sizeof(first));
		rc = vt_errf(err, -EBUSY, "%s: %zu jobs still needed (%s, ...): the model is not "
			     "complete", spool, l.n, first);
		jl_list_free(&l);
		return rc;
	}
	jl_list_free(&l);
	if ((rc = read_journals(spool, &J, err)))
		return rc;
	if ((J.have_scan_journal && !J.ended_done) ||
	    access(rnd_hull_path(spool, path, sizeof(path)), F_OK)) {
		free(J.r);
		return vt_errf(err, -EBUSY, "%s: %s: the model is not complete", spool,
			       J.have_scan_journal && !J.ended_done ? "the scan has not ended done"
								    : "no model/hull.bin");
	}
	failed = json_array();
	for (size_t i = 0; i < J.n; i++)
		if (!J.r[i].ok)
			json_array_append_new(failed, json_pack("{s:s, s:s}", "job", J.r[i].key,
								"message", J.r[i].message));
	free(J.r);
	doc = json_pack("{s:s, s:i, s:I, s:I, s:o, s:I}", "format", "vitrine-model-complete",
			"version", 1, "jobs_done", (json_int_t)c.done, "jobs_failed",
			(json_int_t)c.failed, "failed", failed, "time", (json_int_t)time(NULL));
	s = doc ? json_dumps(doc, JSON_INDENT(2)) : NULL;
	json_decref(doc);
	if (!s)
		return vt_errf(err, -ENOMEM, "complete: out of memory");
	if (!(rc = sl_path(spool, SL_MODEL, path, sizeof(path)) ? 0 : -ENAMETOOLONG) &&
	    !(rc = af_mkdirs(path, err)))
		rc = af_write(sl_path(spool, SL_COMPLETE, path, sizeof(path)), s, strlen(s), err);
	free(s);
	return rc;
}
