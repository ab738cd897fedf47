/* slurm — scannerd's Slurm backend for the fitting jobs (daemon/slurm.h). */
#include "daemon/slurm.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "daemon/journal.h"
#include "daemon/spool.h"
#include "lib/atomic_file.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/spool_layout.h"
#include "render/hullio.h"
#include "render/model.h"
#include "workers/joblist.h"

extern char **environ;

#define CMD_TIMEOUT_MS 60000
#define CMD_OUT_BYTES 65536

enum sj_state { SJ_WAIT, SJ_QUEUED, SJ_RUNNING, SJ_DONE, SJ_FAILED };

struct sjob {
	char scan[PATH_MAX];    /* the scan's folder, absolute */
	char scan_id[128];
	struct jl_job job;
	enum sj_state state;
	char id[32];            /* Slurm job id, "" before the first submission */
	unsigned attempts;      /* submissions */
	long after;             /* index of the job it waits for, -1: none */
	char slurm_state[32];   /* the last state squeue or sacct named */
};

struct hull_event {             /* a hull job's end, for the main loop's "scan.hull_done" */
	char scan_id[128], message[400];
	bool ok;
	size_t points, views;
	double seconds;
};

struct want {                   /* a done scan whose hull follows its alpha jobs */
	char scan[PATH_MAX], scan_id[128];
	bool taken;
};

struct slurm_backend {
	pthread_t thread;
	pthread_mutex_t mu;
	pthread_cond_t cv;
	bool stop, kick;
	/* config (read-only once the thread runs) */
	char partition[64], account[64], time_limit[32], scanfit[PATH_MAX], bin[PATH_MAX];
	long cpus, poll_ms;
	unsigned attempts;
	/* jobs, under mu */
	struct sjob *jobs;
	size_t n, cap;
	struct want *wants;
	size_t n_wants, cap_wants;
	size_t resubmitted, submit_errors;
	struct hull_event events[8];
	size_t n_events;
};

/* Queue a hull's end for slurm_step (mu held); the oldest is dropped when full. */
static void hull_ended(struct slurm_backend *b, const struct sjob *j, bool ok, const char *msg)
{
	struct hull_event *e;
	char path[PATH_MAX + 64];
	struct hull h;
	struct vt_err err = {{0}};

	if (b->n_events == sizeof(b->events) / sizeof(b->events[0])) {
		memmove(b->events, b->events + 1, sizeof(b->events) - sizeof(b->events[0]));
		b->n_events--;
	}
	e = &b->events[b->n_events++];
	memset(e, 0, sizeof(*e));
	snprintf(e->scan_id, sizeof(e->scan_id), "%s", j->scan_id);
	snprintf(e->message, sizeof(e->message), "%s", msg);
	e->ok = ok;
	memset(&h, 0, sizeof(h));
	if (ok && !hullio_read(rnd_hull_path(j->scan, path, sizeof(path)), &h, &err)) {
		e->points = h.n_points;
		e->views = h.n_views;
	}
	hull_free(&h);
}

/* ---- running a command ---- */

/*
 * Run argv (argv[0] looked up in b->bin, else PATH) through /bin/sh with its
 * stderr merged into out (NUL-terminated, cut at size), bounded by
 * CMD_TIMEOUT_MS. *code is its exit code, -1 if it did not finish. sh prints
 * the code as the last line: scannerd's main loop reaps every child, so
 * waitpid here may find it gone.
 */
static int run_cmd(const struct slurm_backend *b, const char *const *argv, char *out, size_t size,
		   int *code)
{
	const char *sh[40];
	char exe[PATH_MAX + 32];
	posix_spawn_file_actions_t fa;
	int pfd[2], n = 0, rc;
	size_t len = 0;
	pid_t pid;

	*code = -1;
	out[0] = 0;
	if (b->bin[0]) {
		snprintf(exe, sizeof(exe), "%s/%s", b->bin, argv[0]);
	} else {
		snprintf(exe, sizeof(exe), "%s", argv[0]);
	}
	sh[n++] = "/bin/sh";
	sh[n++] = "-c";
	sh[n++] = "\"$@\" 2>&1; echo \"vt-rc=$?\"";
	sh[n++] = "sh";
	sh[n++] = exe;
	for (size_t i = 1; argv[i] && n < 39; i++)
		sh[n++] = argv[i];
	sh[n] = NULL;
	if (pipe2(pfd, O_CLOEXEC) < 0)
		return -errno;
	posix_spawn_file_actions_init(&fa);
	posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
	posix_spawn_file_actions_adddup2(&fa, pfd[1], 1);
	posix_spawn_file_actions_adddup2(&fa, pfd[1], 2);
	posix_spawn_file_actions_addclosefrom_np(&fa, 3);
	rc = posix_spawn(&pid, "/bin/sh", &fa, NULL, (char *const *)sh, environ);
	posix_spawn_file_actions_destroy(&fa);
	close(pfd[1]);
	if (rc) {
		close(pfd[0]);
		return -rc;
	}
	long long end = mono_ms() + CMD_TIMEOUT_MS;
	for (;;) {
		struct pollfd p = {pfd[0], POLLIN, 0};
		long long left = end - mono_ms();
		char buf[4096];
		if (left <= 0) {
			kill(pid, SIGKILL);
			break;
		}
		if (poll(&p, 1, (int)left) < 0 && errno != EINTR)
			break;
		if (!p.revents)
			continue;
		ssize_t r = read(pfd[0], buf, sizeof(buf));
		if (r < 0 && errno == EINTR)
			continue;
		if (r <= 0)
			break;
		size_t take = (size_t)r < size - 1 - len ? (size_t)r : size - 1 - len;
		memcpy(out + len, buf, take);
		len += take;
	}
	close(pfd[0]);
	out[len] = 0;
	while (waitpid(pid, NULL, 0) < 0 && errno == EINTR)
		;
	char *rcl = NULL;
	for (char *p = strstr(out, "vt-rc="); p; p = strstr(p + 1, "vt-rc="))
		if (p == out || p[-1] == '\n')
			rcl = p;
	if (rcl) {
		*code = atoi(rcl + 6);
		*rcl = 0;
	}
	while (len && (out[strlen(out) - 1] == '\n' || out[strlen(out) - 1] == ' '))
		out[strlen(out) - 1] = 0, len--;
	return 0;
}

/* ---- journal notes ---- */

static void note_submitted(const struct sjob *j)
{
	char in[PATH_MAX + 64], words[96];
	struct vt_err err = {{0}};
	json_t *o;
	char *s;

	if (j->job.phase == 2)
		snprintf(in, sizeof(in), "%s", j->scan);
	else
		sl_viewpoint_named(j->scan, SL_CAPTURES, j->job.pos_dir, j->job.cam_dir, in, sizeof(in));
	jl_format(&j->job, words, sizeof(words));
	o = json_pack("{s:s, s:s, s:s, s:s, s:s, s:i}", "event", "slurm.submitted", "stage",
		      j->job.stage, "input", in, "job", words, "slurm_job", j->id, "attempt",
		      (int)j->attempts);
	s = o ? json_dumps(o, JSON_COMPACT) : NULL;
	json_decref(o);
	if (!s || jl_journal_append(j->scan, JR_NOTE, s, &err))
		vt_error("slurm", "%s: cannot journal Slurm job %s: %s", words, j->id,
			 s ? err.msg : "out of memory");
	free(s);
}

/* The backend's failure of a job that died without a result: its JR_JOB_DONE record. */
static void record_failed(const struct sjob *j, const char *msg)
{
	char in[PATH_MAX + 64], out[PATH_MAX + 64];
	struct vt_err err = {{0}};
	json_t *o;
	char *s;

	if (j->job.phase == 2)
		return; /* the hull is told by model/hull.bin, as the local builder's */
	sl_viewpoint_named(j->scan, SL_CAPTURES, j->job.pos_dir, j->job.cam_dir, in, sizeof(in));
	sl_viewpoint_named(j->scan, SL_FIT, j->job.pos_dir, j->job.cam_dir, out, sizeof(out));
	o = json_pack("{s:I, s:s, s:s, s:s, s:b, s:i, s:i, s:f, s:s, s:s, s:s}", "job",
		      (json_int_t)0, "stage", j->job.stage, "input", in, "output", out, "ok", 0,
		      "status", -VT_EDEVICE, "attempts", (int)j->attempts, "elapsed_s", 0.0,
		      "message", msg, "backend", "slurm", "backend_id", j->id);
	s = o ? json_dumps(o, JSON_COMPACT) : NULL;
	json_decref(o);
	if (!s || jl_journal_append(j->scan, JR_JOB_DONE, s, &err))
		vt_error("slurm", "%s: cannot journal the failure: %s", in, s ? err.msg : "out of memory");
	free(s);
}

struct notes {
	struct {
		char job[96], id[32];
		int attempt;
	} *v;
	size_t n, cap;
};

static void notes_fn(void *user, uint64_t seq, enum jr_type type, const void *payload, size_t len)
{
	struct notes *N = user;
	const char *ev, *job, *id;
	json_t *o;

	(void)seq;
	if (type != JR_NOTE || !(o = json_loadb(payload, len, 0, NULL)))
		return;
	ev = json_string_value(json_object_get(o, "event"));
	job = json_string_value(json_object_get(o, "job"));
	id = json_string_value(json_object_get(o, "slurm_job"));
	if (ev && !strcmp(ev, "slurm.submitted") && job && id) {
		size_t i;
		for (i = 0; i < N->n && strcmp(N->v[i].job, job); i++)
			;
		if (i == N->n && N->n == N->cap) {
			size_t cap = N->cap ? 2 * N->cap : 64;
			void *nv = realloc(N->v, cap * sizeof(*N->v));
			if (!nv)
				goto out;
			N->v = nv;
			N->cap = cap;
		}
		if (i == N->n)
			N->n++;
		snprintf(N->v[i].job, sizeof(N->v[i].job), "%s", job);
		snprintf(N->v[i].id, sizeof(N->v[i].id), "%s", id);
		N->v[i].attempt = (int)json_integer_value(json_object_get(o, "attempt"));
	}
out:
	json_decref(o);
}

/* ---- the job table (under mu) ---- */

static long find_job(const struct slurm_backend *b, const char *scan, const struct jl_job *job)
{
	for (size_t i = 0; i < b->n; i++)
		if (!strcmp(b->jobs[i].job.stage, job->stage) &&
		    !strcmp(b->jobs[i].job.pos_dir, job->pos_dir) &&
		    !strcmp(b->jobs[i].job.cam_dir, job->cam_dir) && !strcmp(b->jobs[i].scan, scan))
			return (long)i;
	return -1;
}

static long add_job(struct slurm_backend *b, const char *scan, const char *scan_id,
		    const struct jl_job *job, long after)
{
	long have = find_job(b, scan, job);
	struct sjob *j;

	if (have >= 0)
		return have;
	if (b->n == b->cap) {
		size_t cap = b->cap ? 2 * b->cap : 64;
		struct sjob *nj = realloc(b->jobs, cap * sizeof(*nj));
		if (!nj) {
			vt_error("slurm", "out of memory for %zu jobs", cap);
			return -1;
		}
		b->jobs = nj;
		b->cap = cap;
	}
	j = &b->jobs[b->n];
	memset(j, 0, sizeof(*j));
	snprintf(j->scan, sizeof(j->scan), "%s", scan);
	snprintf(j->scan_id, sizeof(j->scan_id), "%s", scan_id);
	j->job = *job;
	j->state = SJ_WAIT;
	j->after = after;
	return (long)b->n++;
}

/*
 * Take up scan's jobs that have no result (jl_needed): followed under the id
 * of their last submission if they have one, else queued for submission.
 * With hull, the hull too once its alpha jobs are finished.
 */
static int take_up(struct slurm_backend *b, const char *scan, const char *scan_id, bool hull)
{
	struct jl_list l;
	struct notes N = {NULL, 0, 0};
	struct vt_err err = {{0}};
	char path[PATH_MAX + 32];
	int n = 0, followed = 0;

	if (jl_needed(scan, &l, NULL, &err)) {
		vt_error("slurm", "jobs of %s: %s", scan, err.msg);
		return -1;
	}
	sl_path(scan, SL_JOBS_JOURNAL, path, sizeof(path));
	if (access(path, F_OK) == 0 && jr_scan(path, notes_fn, &N, NULL, &err))
		vt_warn("slurm", "%s: %s", path, err.msg);
	pthread_mutex_lock(&b->mu);
	for (size_t i = 0; i < l.n; i++) {
		const struct jl_job *job = &l.job[i];
		char words[96];
		long k, after = -1;
		if (job->phase == 2)
			continue; /* the hull: through the want below */
		if (job->phase == 1) { /* after its viewpoint's alpha, if that one is still to run */
			struct jl_job a = *job;
			snprintf(a.stage, sizeof(a.stage), "%s", job_viewpoint_stage(0)->name);
			after = find_job(b, scan, &a);
		}
		if (find_job(b, scan, job) >= 0)
			continue;
		if ((k = add_job(b, scan, scan_id, job, after)) < 0)
			break;
		n++;
		jl_format(job, words, sizeof(words));
		for (size_t t = 0; t < N.n; t++)
			if (!strcmp(N.v[t].job, words)) {
				snprintf(b->jobs[k].id, sizeof(b->jobs[k].id), "%s", N.v[t].id);
				b->jobs[k].attempts = N.v[t].attempt > 0 ? (unsigned)N.v[t].attempt : 1;
				b->jobs[k].state = SJ_QUEUED; /* what squeue says next decides */
				followed++;
			}
	}
	if (hull) {
		bool have = false;
		for (size_t w = 0; w < b->n_wants; w++)
			have |= !strcmp(b->wants[w].scan, scan);
		if (!have && b->n_wants == b->cap_wants) {
			size_t cap = b->cap_wants ? 2 * b->cap_wants : 8;
			struct want *nw = realloc(b->wants, cap * sizeof(*nw));
			if (nw) {
				b->wants = nw;
				b->cap_wants = cap;
			}
		}
		if (!have && b->n_wants < b->cap_wants) {
			struct want *w = &b->wants[b->n_wants++];
			memset(w, 0, sizeof(*w));
			snprintf(w->scan, sizeof(w->scan), "%s", scan);
			snprintf(w->scan_id, sizeof(w->scan_id), "%s", scan_id);
			/* a hull submitted before a restart is followed, not submitted again */
			for (size_t t = 0; t < N.n; t++)
				if (!strcmp(N.v[t].job, JL_HULL) &&
				    access(rnd_hull_path(scan, path, sizeof(path)), F_OK)) {
					struct jl_job h;
					jl_parse(JL_HULL, &h, &err);
					long k = add_job(b, scan, scan_id, &h, -1);
					if (k >= 0) {
						snprintf(b->jobs[k].id, sizeof(b->jobs[k].id), "%s", N.v[t].id);
						b->jobs[k].attempts = N.v[t].attempt > 0 ? (unsigned)N.v[t].attempt : 1;
						b->jobs[k].state = SJ_QUEUED;
						w->taken = true;
						followed++;
					}
				}
		}
	}
	b->kick = true;
	pthread_cond_signal(&b->cv);
	pthread_mutex_unlock(&b->mu);
	if (n || followed)
		vt_info("slurm", "%s: %d unfinished fitting jobs taken up (%d followed under their "
			"Slurm job ids, %d to submit)", scan, n, followed, n - followed);
	free(N.v);
	jl_list_free(&l);
	return n;
}

/* ---- the thread ---- */

static bool safe_word(const char *s)
{
	return !strchr(s, '\'') && !strchr(s, '\n');
}

/* Submit job k (mu held on entry and exit; released while sbatch runs). */
static void submit(struct slurm_backend *b, size_t k)
{
	struct sjob j = b->jobs[k];
	char logs[PATH_MAX], wrap[3 * PATH_MAX], name[96], outopt[PATH_MAX + 32], out[CMD_OUT_BYTES];
	char timeopt[64], cpuopt[32], partopt[96], acctopt[96], words[96];
	const char *argv[16];
	struct vt_err err = {{0}};
	int n = 0, code;

	pthread_mutex_unlock(&b->mu);
	jl_format(&j.job, words, sizeof(words));
	snprintf(logs, sizeof(logs), "%s/slurm/logs", j.scan);
	if (af_mkdirs(logs, &err))
		vt_warn("slurm", "%s", err.msg);
	if (j.job.phase == 2)
		snprintf(name, sizeof(name), "vt-hull");
	else
		snprintf(name, sizeof(name), "vt-%s-%s-%s", j.job.stage, j.job.pos_dir, j.job.cam_dir);
	snprintf(outopt, sizeof(outopt), "--output=%s/%%x-%%j.log", logs);
	/* LD_PRELOAD: the daemon's own (a test's USB emulation) is not the task's */
	snprintf(wrap, sizeof(wrap), "unset LD_PRELOAD; exec '%s' run '%s' %s --threads %ld",
		 b->scanfit, j.scan, words, b->cpus);
	snprintf(timeopt, sizeof(timeopt), "--time=%s", b->time_limit);
	snprintf(cpuopt, sizeof(cpuopt), "--cpus-per-task=%ld", b->cpus);
	argv[n++] = "sbatch";
	argv[n++] = "--parsable";
	argv[n++] = "--job-name";
	argv[n++] = name;
	argv[n++] = outopt;
	argv[n++] = timeopt;
	argv[n++] = cpuopt;
	if (b->partition[0]) {
		snprintf(partopt, sizeof(partopt), "--partition=%s", b->partition);
		argv[n++] = partopt;
	}
	if (b->account[0]) {
		snprintf(acctopt, sizeof(acctopt), "--account=%s", b->account);
		argv[n++] = acctopt;
	}
	argv[n++] = "--wrap";
	argv[n++] = wrap;
	argv[n] = NULL;
	bool ok = false;
	long id = -1;
	if (!safe_word(j.scan) || !safe_word(b->scanfit)) {
		snprintf(out, sizeof(out), "a path holds a quote or a newline");
	} else if (run_cmd(b, argv, out, sizeof(out), &code) == 0 && code == 0) {
		char *end;
		id = strtol(out, &end, 10);
		ok = id > 0 && (*end == 0 || *end == ';' || *end == '\n');
	}
	pthread_mutex_lock(&b->mu);
	struct sjob *jj = &b->jobs[k];
	if (!ok) {
		if (!b->submit_errors++ || b->submit_errors % 100 == 0)
			vt_error("slurm", "sbatch of %s on %s failed (%zu so far; tried again every "
				 "poll): %.300s", words, j.scan_id, b->submit_errors, out);
		return; /* stays SJ_WAIT: the controller may be back next round */
	}
	snprintf(jj->id, sizeof(jj->id), "%ld", id);
	jj->attempts++;
	jj->state = SJ_QUEUED;
	jj->slurm_state[0] = 0;
	struct sjob copy = *jj;
	pthread_mutex_unlock(&b->mu);
	note_submitted(&copy);
	vt_info("slurm", "%s of scan %s: Slurm job %s (attempt %u of %u)", words, copy.scan_id,
		copy.id, copy.attempts, b->attempts);
	pthread_mutex_lock(&b->mu);
}

/* sacct's State of job id, "" if accounting is off or it does not know it. */
static void sacct_state(struct slurm_backend *b, const char *id, char *state, size_t size)
{
	char opt[64], out[4096];
	const char *argv[] = {"sacct", "-n", "-X", "-P", "-o", "State", "-j", opt, NULL};
	int code;

	state[0] = 0;
	snprintf(opt, sizeof(opt), "%s", id);
	if (run_cmd(b, argv, out, sizeof(out), &code) || code != 0 || !out[0] ||
	    strchr(out, ' '))
		return; /* "Slurm accounting storage is disabled", or nothing */
	snprintf(state, size, "%.*s", (int)strcspn(out, "\n"), out);
}

static bool waiting_state(const char *s)
{
	return !strcmp(s, "PENDING") || !strcmp(s, "CONFIGURING") || !strcmp(s, "REQUEUED") ||
	       !strcmp(s, "REQUEUE_HOLD") || !strcmp(s, "REQUEUE_FED") || !strcmp(s, "RESIZING") ||
	       !strcmp(s, "SUSPENDED");
}

static bool running_state(const char *s)
{
	return !strcmp(s, "RUNNING") || !strcmp(s, "COMPLETING") || !strcmp(s, "STAGE_OUT") ||
	       !strcmp(s, "SIGNALING");
}

/* Follow the submitted jobs (mu held on entry and exit). */
static void follow(struct slurm_backend *b)
{
	static char out[1 << 20];
	const char *argv[] = {"squeue", "--me", "-h", "-a", "-t", "all", "-o", "%i|%T", NULL};
	size_t *gone = NULL, n_gone = 0;
	int code;
	bool any = false;

	for (size_t i = 0; i < b->n && !any; i++)
		any = b->jobs[i].state == SJ_QUEUED || b->jobs[i].state == SJ_RUNNING;
	if (!any)
		return;
	pthread_mutex_unlock(&b->mu);
	int rc = run_cmd(b, argv, out, sizeof(out), &code);
	pthread_mutex_lock(&b->mu);
	if (rc || code != 0) {
		vt_warn("slurm", "squeue failed (exit %d): %.200s", code, out);
		return;
	}
	if (strlen(out) >= sizeof(out) - 2) { /* cut short: a job missing from it is not gone */
		vt_warn("slurm", "squeue listed more than %zu bytes: jobs not judged this round",
			sizeof(out));
		return;
	}
	gone = calloc(b->n ? b->n : 1, sizeof(*gone));
	for (size_t i = 0; i < b->n; i++) {
		struct sjob *j = &b->jobs[i];
		char pat[48];
		const char *at = NULL;
		if (j->state != SJ_QUEUED && j->state != SJ_RUNNING)
			continue;
		int pl = snprintf(pat, sizeof(pat), "%s|", j->id);
		for (const char *p = out; p && *p; p = strchr(p, '\n') ? strchr(p, '\n') + 1 : NULL)
			if (!strncmp(p, pat, (size_t)pl)) {
				at = p + pl;
				break;
			}
		if (at)
			snprintf(j->slurm_state, sizeof(j->slurm_state), "%.*s", (int)strcspn(at, "\n"),
				 at);
		if (at && waiting_state(j->slurm_state))
			j->state = SJ_QUEUED;
		else if (at && running_state(j->slurm_state))
			j->state = SJ_RUNNING;
		else if (gone) /* finished (COMPLETED, FAILED, ...) or no longer known */
			gone[n_gone++] = i;
	}
	/* the journal judges what left the queue (read without the mutex) */
	for (size_t g = 0; g < n_gone; g++) {
		struct sjob j = b->jobs[gone[g]];
		char msg[400] = "", st[32] = "";
		struct vt_err err = {{0}};
		int result = -1;
		pthread_mutex_unlock(&b->mu);
		if (jl_result(j.scan, &j.job, &result, msg, sizeof(msg), &err))
			vt_warn("slurm", "%s: %s", j.scan, err.msg);
		if (result < 0 && !j.slurm_state[0])
			sacct_state(b, j.id, st, sizeof(st));
		pthread_mutex_lock(&b->mu);
		struct sjob *jj = &b->jobs[gone[g]];
		char words[96];
		jl_format(&jj->job, words, sizeof(words));
		if (st[0])
			snprintf(jj->slurm_state, sizeof(jj->slurm_state), "%s", st);
		if (result == 1) {
			jj->state = SJ_DONE;
			if (jj->job.phase == 2) {
				vt_info("scannerd", "hull of scan %s: built by Slurm job %s", jj->scan_id,
					jj->id);
				hull_ended(b, jj, true, "");
			}
			else
				vt_info("slurm", "%s of scan %s done (Slurm job %s)", words, jj->scan_id,
					jj->id);
			continue;
		}
		if (result == 0) { /* the stage's own error: it would fail the same way again */
			jj->state = SJ_FAILED;
			vt_error("slurm", "%s of scan %s failed (Slurm job %s): %s", words, jj->scan_id,
				 jj->id, msg);
			continue;
		}
		if (jj->attempts < b->attempts) {
			vt_warn("slurm", "%s of scan %s: Slurm job %s ended %s without a result; "
				"resubmitting (attempt %u of %u)", words, jj->scan_id, jj->id,
				jj->slurm_state[0] ? jj->slurm_state : "(gone from the queue)",
				jj->attempts + 1, b->attempts);
			jj->state = SJ_WAIT;
			b->resubmitted++;
			continue;
		}
		snprintf(msg, sizeof(msg), "%s on %s: Slurm job %s ended %s without a result "
			 "(attempt %u of %u)", jj->job.stage, jj->scan, jj->id,
			 jj->slurm_state[0] ? jj->slurm_state : "(gone from the queue)", jj->attempts,
			 b->attempts);
		jj->state = SJ_FAILED;
		struct sjob copy = *jj;
		pthread_mutex_unlock(&b->mu);
		vt_error("slurm", "%s", msg);
		if (copy.job.phase == 2)
			vt_warn("scannerd", "hull of scan %s: %s", copy.scan_id, msg);
		record_failed(&copy, msg);
		pthread_mutex_lock(&b->mu);
		if (copy.job.phase == 2)
			hull_ended(b, &copy, false, msg);
	}
	free(gone);
}

/* Hulls of done scans whose alpha jobs are all finished (mu held). */
static void want_hulls(struct slurm_backend *b)
{
	const char *alpha = job_viewpoint_stage(0)->name;

	for (size_t w = 0; w < b->n_wants; w++) {
		struct want *wt = &b->wants[w];
		bool busy = false;
		if (wt->taken)
			continue;
		for (size_t i = 0; i < b->n && !busy; i++)
			busy = b->jobs[i].state < SJ_DONE && !strcmp(b->jobs[i].job.stage, alpha) &&
			       !strcmp(b->jobs[i].scan, wt->scan);
		if (busy)
			continue;
		struct jl_job h;
		struct vt_err err = {{0}};
		char path[PATH_MAX + 64];
		wt->taken = true;
		if (access(rnd_hull_path(wt->scan, path, sizeof(path)), F_OK) == 0)
			continue; /* built already */
		jl_parse(JL_HULL, &h, &err);
		add_job(b, wt->scan, wt->scan_id, &h, -1);
		vt_info("scannerd", "scan %s: the last silhouette is in; the hull goes to Slurm",
			wt->scan_id);
	}
}

static void *slurm_main(void *arg)
{
	struct slurm_backend *b = arg;

	pthread_mutex_lock(&b->mu);
	while (!b->stop) {
		want_hulls(b);
		for (size_t i = 0; i < b->n && !b->stop; i++) {
			struct sjob *j = &b->jobs[i];
			if (j->state != SJ_WAIT)
				continue;
			if (j->after >= 0 && b->jobs[j->after].state < SJ_DONE)
				continue; /* reads its alpha job's results */
			submit(b, i);
		}
		if (!b->stop)
			follow(b);
		if (b->stop)
			break;
		if (!b->kick) {
			struct timespec ts;
			clock_gettime(CLOCK_REALTIME, &ts);
			ts.tv_sec += b->poll_ms / 1000;
			ts.tv_nsec += (b->poll_ms % 1000) * 1000000L;
			if (ts.tv_nsec >= 1000000000L) {
				ts.tv_sec++;
				ts.tv_nsec -= 1000000000L;
			}
			pthread_cond_timedwait(&b->cv, &b->mu, &ts);
		}
		b->kick = false;
	}
	pthread_mutex_unlock(&b->mu);
	return NULL;
}

/* ---- the interface ---- */

int slurm_create(const struct scannerd_config *cfg, struct slurm_backend **out,
		 struct vt_err *err)
{
	struct slurm_backend *b;
	int rc;

	*out = NULL;
	for (const char *c = cfg->slurm_time_limit; *c; c++)
		if (!strchr("0123456789:-", *c))
			return vt_errf(err, -VT_ECONFIG, "slurm_time_limit: \"%s\" is not a Slurm time "
					"(MM, MM:SS, HH:MM:SS, D-HH)", cfg->slurm_time_limit);
	if (!cfg->slurm_time_limit[0])
		return vt_errf(err, -VT_ECONFIG, "slurm_time_limit: empty");
	b = calloc(1, sizeof(*b));
	if (!b)
		return vt_errf(err, -ENOMEM, "slurm: out of memory");
	snprintf(b->partition, sizeof(b->partition), "%s", cfg->slurm_partition);
	snprintf(b->account, sizeof(b->account), "%s", cfg->slurm_account);
	snprintf(b->time_limit, sizeof(b->time_limit), "%s", cfg->slurm_time_limit);
	snprintf(b->bin, sizeof(b->bin), "%s", cfg->slurm_bin);
	b->cpus = cfg->slurm_cpus_per_job;
	b->poll_ms = cfg->slurm_poll_ms;
	b->attempts = (unsigned)cfg->job_attempts;
	if (cfg->slurm_scanfit[0]) {
		snprintf(b->scanfit, sizeof(b->scanfit), "%s", cfg->slurm_scanfit);
	} else { /* the scanfit installed beside this scannerd */
		char self[PATH_MAX];
		ssize_t l = readlink("/proc/self/exe", self, sizeof(self) - 1);
		if (l <= 0) {
			free(b);
			return vt_errf(err, -VT_ECONFIG, "slurm_scanfit: empty, and /proc/self/exe "
					"cannot be read: set it");
		}
		self[l] = 0;
		char *slash = strrchr(self, '/');
		if (slash)
			*slash = 0;
		snprintf(b->scanfit, sizeof(b->scanfit), "%.*s/scanfit", (int)(sizeof(b->scanfit) - 9),
			 self);
	}
	if (access(b->scanfit, X_OK))
		vt_warn("slurm", "%s is not executable here (it must be on the nodes)", b->scanfit);
	pthread_mutex_init(&b->mu, NULL);
	pthread_cond_init(&b->cv, NULL);
	if ((rc = pthread_create(&b->thread, NULL, slurm_main, b))) {
		pthread_mutex_destroy(&b->mu);
		pthread_cond_destroy(&b->cv);
		free(b);
		return vt_errf(err, -rc, "slurm: cannot start its thread: %s", strerror(rc));
	}
	vt_info("slurm", "fitting jobs go to Slurm (partition %s, account %s, time %s, %ld cpus "
		"a job, %u attempts, every %ld ms; tasks run %s)", b->partition[0] ? b->partition
		: "(default)", b->account[0] ? b->account : "(default)", b->time_limit, b->cpus,
		b->attempts, b->poll_ms, b->scanfit);
	*out = b;
	return 0;
}

void slurm_destroy(struct slurm_backend *b)
{
	if (!b)
		return;
	pthread_mutex_lock(&b->mu);
	b->stop = true;
	pthread_cond_signal(&b->cv);
	pthread_mutex_unlock(&b->mu);
	pthread_join(b->thread, NULL);
	pthread_mutex_destroy(&b->mu);
	pthread_cond_destroy(&b->cv);
	free(b->jobs);
	free(b->wants);
	free(b);
}

static bool is_scan(const char *scan)
{
	char caps[PATH_MAX + 16];
	struct stat st;

	sl_tree_dir(scan, SL_CAPTURES, caps, sizeof(caps));
	return !stat(caps, &st) && S_ISDIR(st.st_mode);
}

void slurm_on_event(struct slurm_backend *b, const char *spool_root, const char *method,
		    json_t *params)
{
	const char *id = json_string_value(json_object_get(params, "scan_id"));
	char scan[PATH_MAX], real[PATH_MAX];

	if (!b || !id || !*id || !spool_id_ok(id))
		return;
	spool_dir(spool_root, id, scan, sizeof(scan));
	if (!realpath(scan, real))
		return;
	if (!strcmp(method, "scan.state_changed")) {
		const char *to = json_string_value(json_object_get(params, "to"));
		if (to && !strcmp(to, "running") && is_scan(real))
			take_up(b, real, id, false);
		else if (to && !strcmp(to, "done") && is_scan(real))
			take_up(b, real, id, true);
		return;
	}
	if (strcmp(method, "scan.viewpoint_done"))
		return;
	json_t *pos = json_object_get(params, "position"), *cam = json_object_get(params, "camera");
	if (!json_is_integer(pos) || !json_is_integer(cam) || json_integer_value(pos) < 0 ||
	    json_integer_value(cam) < 0)
		return;
	char text[96], in[PATH_MAX];
	struct jl_job job;
	struct vt_err err = {{0}};
	const struct job_stage *st;
	long alpha = -1;
	sl_viewpoint_dir(real, (size_t)json_integer_value(pos), (int)json_integer_value(cam), in,
			 sizeof(in));
	pthread_mutex_lock(&b->mu);
	for (size_t i = 0; (st = job_viewpoint_stage(i)) != NULL; i++) {
		snprintf(text, sizeof(text), "%s p%03lld c%lld", st->name,
			 (long long)json_integer_value(pos), (long long)json_integer_value(cam));
		if (jl_parse(text, &job, &err))
			break;
		if (st->needs_kind && !jl_lists_kind(in, st->needs_kind)) {
			vt_info("slurm", "%s: no %s images: %s fit skipped", in, st->needs_kind, st->name);
			continue;
		}
		long k = add_job(b, real, id, &job, st->after >= 0 ? alpha : -1);
		if (i == 0)
			alpha = k;
	}
	b->kick = true;
	pthread_cond_signal(&b->cv);
	pthread_mutex_unlock(&b->mu);
}

bool slurm_resume_done(struct slurm_backend *b, const char *spool_root)
{
	struct spool_scan scans[1];
	char dir[PATH_MAX], real[PATH_MAX], hull[PATH_MAX + 64];

	if (!b || spool_list(spool_root, scans, 1) < 1 || strcmp(scans[0].state, "done"))
		return false;
	spool_dir(spool_root, scans[0].id, dir, sizeof(dir));
	if (!realpath(dir, real) || !is_scan(real) ||
	    access(rnd_hull_path(real, hull, sizeof(hull)), F_OK) == 0)
		return false;
	int n = take_up(b, real, scans[0].id, true);
	vt_info("scannerd", "scan %s is done but has no hull: %d fit jobs taken up again, the "
		"hull follows its silhouettes (Slurm)", scans[0].id, n < 0 ? 0 : n);
	return true;
}

json_t *slurm_counts_json(struct slurm_backend *b)
{
	size_t c[5] = {0};

	if (!b)
		return json_pack("{s:s, s:i, s:i, s:i, s:i}", "backend", "slurm", "queued", 0,
				 "running", 0, "done", 0, "failed", 0);
	pthread_mutex_lock(&b->mu);
	for (size_t i = 0; i < b->n; i++)
		if (b->jobs[i].job.phase < 2) /* the hull is not a fitting job, as in the pool */
			c[b->jobs[i].state]++;
	size_t resub = b->resubmitted, errs = b->submit_errors;
	pthread_mutex_unlock(&b->mu);
	return json_pack("{s:s, s:I, s:I, s:I, s:I, s:I, s:I}", "backend", "slurm", "queued",
			 (json_int_t)(c[SJ_WAIT] + c[SJ_QUEUED]), "running", (json_int_t)c[SJ_RUNNING],
			 "done", (json_int_t)c[SJ_DONE], "failed", (json_int_t)c[SJ_FAILED],
			 "resubmitted", (json_int_t)resub, "submit_errors", (json_int_t)errs);
}

void slurm_step(struct slurm_backend *b, struct ctrl_server *ctrl)
{
	struct hull_event ev[8];
	size_t n;

	if (!b)
		return;
	pthread_mutex_lock(&b->mu);
	n = b->n_events;
	memcpy(ev, b->events, n * sizeof(ev[0]));
	b->n_events = 0;
	pthread_mutex_unlock(&b->mu);
	for (size_t i = 0; i < n; i++)
		ctrl_broadcast(ctrl, CTRL_EV_STATE, "scan.hull_done",
			       json_pack("{s:s, s:b, s:s, s:I, s:I, s:f, s:s}", "scan_id", ev[i].scan_id,
					 "ok", ev[i].ok, "message", ev[i].message, "points",
					 (json_int_t)ev[i].points, "views", (json_int_t)ev[i].views,
					 "seconds", ev[i].seconds, "backend", "slurm"));
}

bool slurm_idle(struct slurm_backend *b)
{
	bool idle = true;

	if (!b)
		return true;
	pthread_mutex_lock(&b->mu);
	for (size_t i = 0; i < b->n && idle; i++)
		idle = b->jobs[i].state >= SJ_DONE;
	pthread_mutex_unlock(&b->mu);
	return idle;
}
