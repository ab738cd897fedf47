/* supervisor — the worker supervisor (daemon/supervisor.h). */
#include "daemon/supervisor.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "daemon/forkserver.h"
#include "daemon/journal.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/spool_layout.h"
#include "proto/jobmsg.h"
#include "workers/job.h"
#include "workers/joblist.h"

/* ---- daemon-side state ---- */

enum job_state { J_QUEUED, J_RUNNING, J_DONE, J_FAILED };

struct job {
	enum job_state state;
	char *stage, *input, *output, *journal; /* owned */
	uint64_t after;
	unsigned attempts;
	double elapsed_s;
	int status;
	char message[JM_MAX_MESSAGE];
};

enum worker_state { W_SPAWNING, W_STARTING, W_IDLE, W_BUSY, W_EXITING, W_DEAD };

struct worker {
	enum worker_state state;
	pid_t pid;
	int fd;                 /* our end of its socketpair, -1 when closed */
	uint64_t job;           /* running job id, 0 = none */
	long long job_start_ms;
	bool killing;           /* FS_KILL sent */
	bool hello;             /* HELLO received: the worker came up */
	char why[256];          /* why it is being killed / what went wrong */
	unsigned early_deaths;  /* consecutive deaths before HELLO */
};

struct supervisor {
	struct sup_config cfg;
	pid_t server_pid;
	int ctl;                /* fork server socket, -1 when gone */
	int threads;            /* per job */
	size_t n_workers;
	struct worker w[SUP_MAX_WORKERS];
	struct job *jobs;       /* jobs[id - 1] */
	size_t n_jobs, cap_jobs;
	size_t first_open;      /* jobs before this index are finished */
	size_t restarts, retries;
	sup_result_fn fn;
	void *user;
	struct journal *jr;     /* the journal last appended to, kept open */
	char *jr_path;
};

static int online_cores(void)
{
	long n = sysconf(_SC_NPROCESSORS_ONLN);
	return n < 1 ? 1 : n > SUP_MAX_WORKERS ? SUP_MAX_WORKERS : (int)n;
}

void sup_config_default(struct sup_config *cfg)
{
	memset(cfg, 0, sizeof(*cfg));
	cfg->nice = 10;
	cfg->job_timeout_ms = 1800000;
	cfg->max_attempts = 3;
}

/* ---- daemon side ---- */

static int ask_server(struct supervisor *p, enum fs_op op, size_t slot)
{
	struct fs_msg m = {op, (uint32_t)slot, p->w[slot].pid, 0};

	if (p->ctl < 0)
		return -EPIPE;
	return fsrv_send(p->ctl, &m, -1);
}

static void spawn(struct supervisor *p, size_t s)
{
	struct worker *w = &p->w[s];

	w->state = W_SPAWNING;
	w->pid = 0;
	w->fd = -1;
	w->job = 0;
	w->killing = false;
	w->hello = false;
	w->why[0] = 0;
	if (ask_server(p, FS_SPAWN, s)) {
		vt_error("pool", "cannot ask the fork server for worker %zu: it is gone", s);
		w->state = W_DEAD;
	}
}

int sup_create(const struct sup_config *cfg, struct supervisor **out, struct vt_err *err)
{
	struct supervisor *p;
	int sv[2];
	pid_t c;

	*out = NULL;
	if (cfg->workers > SUP_MAX_WORKERS)
		return vt_errf(err, -VT_ERANGE, "pool: workers %zu outside [0, %d]", cfg->workers,
			       SUP_MAX_WORKERS);
	if (cfg->nice < 0 || cfg->nice > 19)
		return vt_errf(err, -VT_ERANGE, "pool: nice %d outside [0, 19]", cfg->nice);
	if (cfg->job_timeout_ms < 0)
		return vt_errf(err, -VT_ERANGE, "pool: job_timeout_ms %ld < 0", cfg->job_timeout_ms);
	if (cfg->max_attempts < 1 || cfg->max_attempts > 10)
		return vt_errf(err, -VT_ERANGE, "pool: max_attempts %u outside [1, 10]",
			       cfg->max_attempts);
	if (cfg->threads_per_job < 0 || cfg->threads_per_job > 256)
		return vt_errf(err, -VT_ERANGE, "pool: threads_per_job %d outside [0, 256]",
			       cfg->threads_per_job);
	p = calloc(1, sizeof(*p));
	if (!p)
		return vt_errf(err, -ENOMEM, "pool: out of memory");
	p->cfg = *cfg;
	p->n_workers = cfg->workers ? cfg->workers : (size_t)online_cores();
	p->threads = cfg->threads_per_job ? cfg->threads_per_job
					  : (int)((size_t)online_cores() / p->n_workers);
	if (p->threads < 1)
		p->threads = 1;
	if (socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) < 0) {
		int e = errno;
		free(p);
		return vt_errf(err, -e, "pool: socketpair: %s", strerror(e));
	}
	fflush(NULL); /* no buffered output duplicated into the child */
	c = fork();
	if (c < 0) {
		int e = errno;
		close(sv[0]);
		close(sv[1]);
		free(p);
		return vt_errf(err, -e, "pool: fork: %s", strerror(e));
	}
	if (c == 0) {
		close(sv[0]);
		fsrv_main(sv[1], cfg->nice);
	}
	close(sv[1]);
	fcntl(sv[0], F_SETFL, fcntl(sv[0], F_GETFL) | O_NONBLOCK);
	p->ctl = sv[0];
	p->server_pid = c;
	for (size_t s = 0; s < p->n_workers; s++)
		spawn(p, s);
	vt_info("pool", "%zu workers (nice +%d, %d threads per job, timeout %ld ms), fork server "
		"pid %d", p->n_workers, cfg->nice, p->threads, cfg->job_timeout_ms, (int)c);
	*out = p;
	return 0;
}

void sup_set_result_fn(struct supervisor *p, sup_result_fn fn, void *user)
{
	p->fn = fn;
	p->user = user;
}

static struct job *job_get(struct supervisor *p, uint64_t id)
{
	return id >= 1 && id <= p->n_jobs ? &p->jobs[id - 1] : NULL;
}

int sup_submit(struct supervisor *p, const struct sup_job_spec *spec, uint64_t *id,
		struct vt_err *err)
{
	struct job *j;

	if (!spec->stage || !job_stage_known(spec->stage))
		return vt_errf(err, -VT_ERANGE, "pool: unknown stage \"%.40s\"",
			       spec->stage ? spec->stage : "(null)");
	if (!spec->input || !*spec->input || strlen(spec->input) >= JM_MAX_PATH ||
	    !spec->output || !*spec->output || strlen(spec->output) >= JM_MAX_PATH)
		return vt_errf(err, -VT_ERANGE, "pool: %s job: input and output folders must be "
				"1 to %d bytes", spec->stage, JM_MAX_PATH - 1);
	if (spec->after > p->n_jobs)
		return vt_errf(err, -VT_ERANGE, "pool: %s job after job %llu, which does not exist",
			       spec->stage, (unsigned long long)spec->after);
	if (p->n_jobs == p->cap_jobs) {
		size_t cap = p->cap_jobs ? 2 * p->cap_jobs : 64;
		struct job *nj = realloc(p->jobs, cap * sizeof(*nj));
		if (!nj)
			return vt_errf(err, -ENOMEM, "pool: out of memory for %zu jobs", cap);
		p->jobs = nj;
		p->cap_jobs = cap;
	}
	j = &p->jobs[p->n_jobs];
	memset(j, 0, sizeof(*j));
	j->stage = strdup(spec->stage);
	j->input = strdup(spec->input);
	j->output = strdup(spec->output);
	j->journal = spec->journal ? strdup(spec->journal) : NULL;
	if (!j->stage || !j->input || !j->output || (spec->journal && !j->journal)) {
		free(j->stage);
		free(j->input);
		free(j->output);
		free(j->journal);
		return vt_errf(err, -ENOMEM, "pool: out of memory");
	}
	j->after = spec->after;
	j->state = J_QUEUED;
	p->n_jobs++;
	if (id)
		*id = p->n_jobs;
	vt_debug("pool", "job %zu queued: %s on %s", p->n_jobs, j->stage, j->input);
	return 0;
}

static bool have_job(const struct supervisor *p, const char *stage, const char *input)
{
	for (size_t i = 0; i < p->n_jobs; i++)
		if (!strcmp(p->jobs[i].input, input) && !strcmp(p->jobs[i].stage, stage))
			return true;
	return false;
}

/*
 * Whether input/captures.json lists images of `kind`, the kind stage `stage`
 * needs (workers/job.h needs_kind): a scan without alpha references
 * (scannerd's allow_no_references) has no "backdrop" images, and a camera
 * outside the plan's envmatte stage no "sweep" images; then that fit is
 * skipped, not failed. An unreadable file, or one without images, says yes
 * (the job reports why).
 */
static bool lists_kind(const char *input, const char *kind, const char *stage)
{
	bool any = jl_lists_kind(input, kind); /* the job list's test (workers/joblist.h) */

	if (!any)
		vt_info("pool", "%s: no %s images: %s fit skipped", input, kind, stage);
	return any;
}

/*
 * Queue the viewpoint's stages (workers/job.h job_viewpoint_stage, in their
 * order) of want[] that are not already in the pool, each after the job of
 * the stage it waits for if that was queued here.
 */
static int submit_stages(struct supervisor *p, const char *input, const char *output,
			 const char *journal, const bool want[JOB_VIEWPOINT_STAGES],
			 struct vt_err *err)
{
	uint64_t ids[JOB_VIEWPOINT_STAGES] = {0};
	const struct job_stage *st;
	int n = 0, rc;

	for (size_t i = 0; (st = job_viewpoint_stage(i)) != NULL; i++) {
		struct sup_job_spec sp = {st->name, input, output,
					   st->after >= 0 ? ids[st->after] : 0, journal};
		uint64_t id;
		if (!want[i] || have_job(p, st->name, input))
			continue;
		if (st->needs_kind && !lists_kind(input, st->needs_kind, st->name))
			continue;
		if ((rc = sup_submit(p, &sp, &id, err)))
			return rc;
		ids[i] = id;
		n++;
	}
	return n;
}

int sup_submit_viewpoint(struct supervisor *p, const char *input, const char *output,
			  const char *journal, struct vt_err *err)
{
	bool all[JOB_VIEWPOINT_STAGES];

	for (size_t i = 0; i < JOB_VIEWPOINT_STAGES; i++)
		all[i] = true;
	return submit_stages(p, input, output, journal, all, err);
}

struct recorded {
	char **key;     /* "stage\ninput", owned */
	size_t n, cap;
};

static void record_fn(void *user, uint64_t seq, enum jr_type type, const void *payload,
		      size_t len)
{
	struct recorded *r = user;
	json_t *o;
	const char *st, *in;

	(void)seq;
	if (type != JR_JOB_DONE || !(o = json_loadb(payload, len, 0, NULL)))
		return;
	st = json_string_value(json_object_get(o, "stage"));
	in = json_string_value(json_object_get(o, "input"));
	if (st && in) {
		char *k = NULL;
		if (r->n == r->cap) {
			size_t cap = r->cap ? 2 * r->cap : 64;
			char **nk = realloc(r->key, cap * sizeof(*nk));
			if (nk) {
				r->key = nk;
				r->cap = cap;
			}
		}
		if (r->n < r->cap && asprintf(&k, "%s\n%s", st, in) >= 0)
			r->key[r->n++] = k;
	}
	json_decref(o);
}

static bool recorded_has(const struct recorded *r, const char *stage, const char *input)
{
	size_t ls = strlen(stage);

	for (size_t i = 0; i < r->n; i++)
		if (!strncmp(r->key[i], stage, ls) && r->key[i][ls] == '\n' &&
		    !strcmp(r->key[i] + ls + 1, input))
			return true;
	return false;
}

static bool numbered(const char *name, char lead)
{
	if (name[0] != lead || !name[1])
		return false;
	for (const char *c = name + 1; *c; c++)
		if (*c < '0' || *c > '9')
			return false;
	return true;
}

int sup_resume_scan(struct supervisor *p, const char *scan_dir, struct vt_err *err)
{
	struct recorded rec = {NULL, 0, 0};
	char caps[PATH_MAX], path[PATH_MAX], in[PATH_MAX], out[PATH_MAX], journal[PATH_MAX];
	DIR *pd, *cd;
	struct dirent *pe, *ce;
	int queued = 0, rc = 0;

	if (!sl_path(scan_dir, SL_JOBS_JOURNAL, journal, sizeof(journal)))
		return vt_errf(err, -ENAMETOOLONG, "pool: scan folder path too long");
	if (access(journal, F_OK) == 0 && (rc = jr_scan(journal, record_fn, &rec, NULL, err)))
		goto out_free;
	sl_tree_dir(scan_dir, SL_CAPTURES, caps, sizeof(caps));
	if (!(pd = opendir(caps)))
		goto out_free; /* nothing captured yet */
	while (rc >= 0 && (pe = readdir(pd)) != NULL) {
		if (!numbered(pe->d_name, 'p'))
			continue;
		snprintf(path, sizeof(path), "%s/%s", caps, pe->d_name);
		if (!(cd = opendir(path)))
			continue;
		while ((ce = readdir(cd)) != NULL) {
			bool want[JOB_VIEWPOINT_STAGES] = {false};
			int n;
			if (!numbered(ce->d_name, 'c'))
				continue;
			if (!sl_viewpoint_named(scan_dir, SL_CAPTURES, pe->d_name, ce->d_name, in,
						sizeof(in)) ||
			    !sl_viewpoint_named(scan_dir, SL_FIT, pe->d_name, ce->d_name, out,
						sizeof(out)) ||
			    (size_t)snprintf(path, sizeof(path), "%s/captures.json", in) >=
				    sizeof(path) ||
			    access(path, F_OK))
				continue; /* the viewpoint is not complete */
			for (size_t i = 0; job_viewpoint_stage(i); i++)
				want[i] = !recorded_has(&rec, job_viewpoint_stage(i)->name, in);
			if ((n = submit_stages(p, in, out, journal, want, err)) < 0) {
				rc = n;
				break;
			}
			queued += n;
		}
		closedir(cd);
	}
	closedir(pd);
	if (queued)
		vt_info("pool", "%s: %d unfinished fitting jobs queued again", scan_dir, queued);
out_free:
	for (size_t i = 0; i < rec.n; i++)
		free(rec.key[i]);
	free(rec.key);
	return rc < 0 ? rc : queued;
}

static void journal_result(struct supervisor *p, uint64_t id, const struct job *j)
{
	struct vt_err err = {{0}};
	json_t *o;
	char *s;

	if (!j->journal)
		return;
	if (!p->jr_path || strcmp(p->jr_path, j->journal)) {
		jr_close(p->jr);
		p->jr = NULL;
		free(p->jr_path);
		p->jr_path = NULL;
		if (jr_open(j->journal, NULL, NULL, &p->jr, NULL, &err)) {
			vt_error("pool", "job %llu: journal: %s", (unsigned long long)id, err.msg);
			return;
		}
		p->jr_path = strdup(j->journal);
	}
	o = json_pack("{s:I, s:s, s:s, s:s, s:b, s:i, s:i, s:f, s:s}", "job", (json_int_t)id,
		      "stage", j->stage, "input", j->input, "output", j->output, "ok",
		      j->state == J_DONE, "status", j->status, "attempts", (int)j->attempts,
		      "elapsed_s", j->elapsed_s, "message", j->message);
	s = o ? json_dumps(o, JSON_COMPACT) : NULL;
	if (!s || jr_append(p->jr, JR_JOB_DONE, s, strlen(s), true, &err))
		vt_error("pool", "job %llu: journal: %s", (unsigned long long)id,
			 s ? err.msg : "out of memory");
	free(s);
	json_decref(o);
}

static void finish(struct supervisor *p, uint64_t id, bool ok, int status, const char *fmt, ...)
	__attribute__((format(printf, 5, 6)));
static void finish(struct supervisor *p, uint64_t id, bool ok, int status, const char *fmt, ...)
{
	struct job *j = job_get(p, id);
	struct sup_result r;
	va_list ap;

	j->state = ok ? J_DONE : J_FAILED;
	j->status = status;
	va_start(ap, fmt);
	vsnprintf(j->message, sizeof(j->message), fmt, ap);
	va_end(ap);
	if (ok)
		vt_info("pool", "job %llu done: %s on %s in %.2f s", (unsigned long long)id, j->stage,
			j->input, j->elapsed_s);
	else
		vt_error("pool", "job %llu failed: %s", (unsigned long long)id, j->message);
	journal_result(p, id, j);
	if (p->fn) {
		r.id = id;
		r.stage = j->stage;
		r.input = j->input;
		r.output = j->output;
		r.ok = ok;
		r.status = status;
		r.attempts = j->attempts;
		r.elapsed_s = j->elapsed_s;
		r.message = j->message;
		p->fn(p->user, &r);
	}
}

/* A run of job id ended with its worker (why); retry or fail it. */
static void run_lost(struct supervisor *p, uint64_t id, int status, const char *why)
{
	struct job *j = job_get(p, id);

	if (j->attempts < p->cfg.max_attempts) {
		vt_warn("pool", "job %llu (%s on %s): worker %s; retrying (attempt %u of %u)",
			(unsigned long long)id, j->stage, j->input, why, j->attempts + 1,
			p->cfg.max_attempts);
		j->state = J_QUEUED;
		p->retries++;
		return;
	}
	finish(p, id, false, status, "%s on %s: worker %s (attempt %u of %u)", j->stage, j->input,
	       why, j->attempts, p->cfg.max_attempts);
}

/* Kill slot s's worker through the server (the EXITED report finishes the job). */
static void kill_worker(struct supervisor *p, size_t s, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
static void kill_worker(struct supervisor *p, size_t s, const char *fmt, ...)
{
	struct worker *w = &p->w[s];
	va_list ap;

	if (w->killing)
		return;
	va_start(ap, fmt);
	vsnprintf(w->why, sizeof(w->why), fmt, ap);
	va_end(ap);
	w->killing = true;
	if (ask_server(p, FS_KILL, s))
		vt_error("pool", "worker %zu (pid %d): cannot ask for the kill: fork server gone", s,
			 (int)w->pid);
}

static void close_worker_fd(struct worker *w)
{
	if (w->fd >= 0)
		close(w->fd);
	w->fd = -1;
}

/* The server reaped slot s's worker with wait status st. */
static void worker_exited(struct supervisor *p, size_t s, int st)
{
	struct worker *w = &p->w[s];
	char how[128], why[400];
	bool early = !w->hello;

	close_worker_fd(w);
	fsrv_describe_status(st, how, sizeof(how));
	if (w->job) {
		bool timeout = w->killing && !strncmp(w->why, "timed out", 9);
		if (w->killing)
			snprintf(why, sizeof(why), "%s, %s", w->why, how);
		else
			snprintf(why, sizeof(why), "%s", how);
		run_lost(p, w->job, timeout ? -VT_ETIMEOUT : -VT_EDEVICE, why);
		w->job = 0;
	} else if (!early) {
		vt_warn("pool", "worker %zu (pid %d) %s while idle%s%s", s, (int)w->pid, how,
			w->killing ? ": " : "", w->killing ? w->why : "");
	}
	w->early_deaths = early ? w->early_deaths + 1 : 0;
	if (w->early_deaths >= 3) {
		vt_error("pool", "worker %zu dies at start-up (%s, 3 times): not replaced", s, how);
		w->state = W_DEAD;
		return;
	}
	p->restarts++;
	spawn(p, s);
}

static void server_gone(struct supervisor *p)
{
	vt_error("pool", "the fork server (pid %d) is gone: no more workers",
		 (int)p->server_pid);
	close(p->ctl);
	p->ctl = -1;
	for (size_t s = 0; s < p->n_workers; s++) {
		struct worker *w = &p->w[s];
		close_worker_fd(w);
		if (w->job) {
			struct job *j = job_get(p, w->job);
			j->attempts = p->cfg.max_attempts; /* nobody can run it again */
			run_lost(p, w->job, -VT_EDEVICE, "lost with the fork server");
			w->job = 0;
		}
		w->state = W_DEAD;
	}
}

static void handle_ctl(struct supervisor *p)
{
	for (int guard = 0; guard < 4 * SUP_MAX_WORKERS && p->ctl >= 0; guard++) {
		struct fs_msg m;
		struct iovec iov = {&m, sizeof(m)};
		union {
			char buf[CMSG_SPACE(sizeof(int))];
			struct cmsghdr align;
		} u;
		struct msghdr mh;
		int fd = -1;
		ssize_t n;

		memset(&mh, 0, sizeof(mh));
		mh.msg_iov = &iov;
		mh.msg_iovlen = 1;
		mh.msg_control = u.buf;
		mh.msg_controllen = sizeof(u.buf);
		do
			n = recvmsg(p->ctl, &mh, MSG_DONTWAIT | MSG_CMSG_CLOEXEC);
		while (n < 0 && errno == EINTR);
		if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
			return;
		if (n <= 0) {
			server_gone(p);
			return;
		}
		for (struct cmsghdr *c = CMSG_FIRSTHDR(&mh); c; c = CMSG_NXTHDR(&mh, c))
			if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_RIGHTS &&
			    c->cmsg_len == CMSG_LEN(sizeof(int)))
				memcpy(&fd, CMSG_DATA(c), sizeof(int));
		if (n != sizeof(m) || m.slot >= p->n_workers) {
			if (fd >= 0)
				close(fd);
			vt_error("pool", "fork server sent a malformed message (%zd bytes)", n);
			continue;
		}
		struct worker *w = &p->w[m.slot];
		switch (m.op) {
		case FS_SPAWNED:
			if (fd < 0 || w->state != W_SPAWNING) {
				if (fd >= 0)
					close(fd);
				vt_error("pool", "worker %u: unexpected spawn report", m.slot);
				break;
			}
			fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
			w->fd = fd;
			w->pid = m.pid;
			w->state = W_STARTING;
			break;
		case FS_SPAWN_FAILED:
			vt_error("pool", "worker %u: fork failed: %s", m.slot, strerror(m.status));
			w->state = W_DEAD;
			break;
		case FS_EXITED:
			if (fd >= 0)
				close(fd);
			if (m.pid == w->pid)
				worker_exited(p, m.slot, m.status);
			break;
		default:
			if (fd >= 0)
				close(fd);
			break;
		}
	}
}

/* Read what worker s sent. */
static void handle_worker(struct supervisor *p, size_t s)
{
	struct worker *w = &p->w[s];
	unsigned char buf[JM_MAX_BYTES + 1];

	for (int guard = 0; guard < 16 && w->fd >= 0; guard++) {
		struct vt_err err = {{0}};
		struct jm_msg m;
		ssize_t n;
		do
			n = recv(w->fd, buf, sizeof(buf), MSG_DONTWAIT | MSG_TRUNC);
		while (n < 0 && errno == EINTR);
		if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
			return;
		if (n <= 0) { /* EOF: dying, or alive and deaf; the exit report finishes the job */
			close_worker_fd(w);
			kill_worker(p, s, "closed its socket");
			w->state = W_EXITING;
			return;
		}
		if ((size_t)n > JM_MAX_BYTES) {
			kill_worker(p, s, "sent a %zd-byte message (limit %u)", n, JM_MAX_BYTES);
			close_worker_fd(w);
			w->state = W_EXITING;
			return;
		}
		if (jm_decode(buf, (size_t)n, &m, &err)) {
			kill_worker(p, s, "sent a malformed message: %s", err.msg);
			close_worker_fd(w);
			w->state = W_EXITING;
			return;
		}
		if (m.type == JM_HELLO && w->state == W_STARTING && (pid_t)m.pid == w->pid) {
			w->state = W_IDLE;
			w->hello = true;
			w->early_deaths = 0;
			continue;
		}
		if (m.type == JM_RESULT && w->state == W_BUSY && m.job_id == w->job) {
			struct job *j = job_get(p, w->job);
			uint64_t id = w->job;
			j->elapsed_s = (double)m.elapsed_us * 1e-6;
			w->job = 0;
			w->state = W_IDLE;
			if (m.status == 0)
				finish(p, id, true, 0, "%s", "");
			else /* the stage's own error: the same input fails the same way again */
				finish(p, id, false, m.status, "%s", m.message);
			continue;
		}
		kill_worker(p, s, "sent an unexpected %s message (job %llu) while %s",
			    jm_type_name(m.type), (unsigned long long)m.job_id,
			    w->state == W_BUSY ? "busy" : "idle");
		close_worker_fd(w);
		w->state = W_EXITING;
		return;
	}
}

static bool job_runnable(struct supervisor *p, struct job *j, size_t idx)
{
	struct job *dep;

	if (j->state != J_QUEUED)
		return false;
	dep = job_get(p, j->after);
	if (!dep)
		return true;
	if (dep->state == J_FAILED) {
		finish(p, idx + 1, false, -VT_EMISSING, "%s on %s: not run: job %llu (%s) failed",
		       j->stage, j->input, (unsigned long long)j->after, dep->stage);
		return false;
	}
	return dep->state == J_DONE;
}

static int send_job(struct supervisor *p, size_t s, uint64_t id)
{
	struct worker *w = &p->w[s];
	struct job *j = job_get(p, id);
	unsigned char buf[JM_MAX_BYTES];
	struct jm_msg m;
	size_t len;
	ssize_t n;
	int rc;

	memset(&m, 0, sizeof(m));
	m.type = JM_JOB;
	m.job_id = id;
	snprintf(m.stage, sizeof(m.stage), "%s", j->stage);
	snprintf(m.input, sizeof(m.input), "%s", j->input);
	snprintf(m.output, sizeof(m.output), "%s", j->output);
	m.threads = (uint32_t)p->threads;
	if ((rc = jm_encode(&m, buf, sizeof(buf), &len, NULL)))
		return rc;
	do
		n = send(w->fd, buf, len, MSG_DONTWAIT | MSG_NOSIGNAL);
	while (n < 0 && errno == EINTR);
	if (n == (ssize_t)len)
		return 0;
	return n < 0 ? -errno : -EIO;
}

static void dispatch(struct supervisor *p)
{
	size_t alive = 0;

	while (p->first_open < p->n_jobs && p->jobs[p->first_open].state >= J_DONE)
		p->first_open++;
	for (size_t s = 0; s < p->n_workers; s++)
		alive += p->w[s].state != W_DEAD;
	if (!alive) { /* nobody will ever run them */
		for (size_t i = p->first_open; i < p->n_jobs; i++)
			if (p->jobs[i].state == J_QUEUED)
				finish(p, i + 1, false, -VT_EDEVICE, "%s on %s: no worker left",
				       p->jobs[i].stage, p->jobs[i].input);
		return;
	}
	for (size_t i = p->first_open, s = 0; i < p->n_jobs; i++) {
		struct job *j = &p->jobs[i];
		if (!job_runnable(p, j, i))
			continue;
		while (s < p->n_workers && p->w[s].state != W_IDLE)
			s++;
		if (s == p->n_workers)
			return;
		int rc = send_job(p, s, i + 1);
		if (rc == -EAGAIN || rc == -EWOULDBLOCK)
			return; /* try again on the next round */
		j->attempts++;
		j->state = J_RUNNING;
		p->w[s].job = i + 1;
		p->w[s].job_start_ms = mono_ms();
		p->w[s].state = W_BUSY;
		if (rc) { /* the worker is gone: its exit report retries the job */
			kill_worker(p, s, "could not be sent the job: %s", strerror(-rc));
			close_worker_fd(&p->w[s]);
			p->w[s].state = W_EXITING;
		}
		s++;
	}
}

static void check_timeouts(struct supervisor *p)
{
	long long t = mono_ms();

	if (!p->cfg.job_timeout_ms)
		return;
	for (size_t s = 0; s < p->n_workers; s++) {
		struct worker *w = &p->w[s];
		if (w->job && !w->killing && t - w->job_start_ms > p->cfg.job_timeout_ms)
			kill_worker(p, s, "timed out after %ld ms", p->cfg.job_timeout_ms);
	}
}

size_t sup_max_fds(const struct supervisor *p)
{
	return p ? p->n_workers + 1 : 0;
}

size_t sup_fill(struct supervisor *p, struct pollfd *fds, size_t cap)
{
	size_t n = 0;

	if (!p)
		return 0;
	if (p->ctl >= 0 && n < cap)
		fds[n++] = (struct pollfd){p->ctl, POLLIN, 0};
	for (size_t s = 0; s < p->n_workers && n < cap; s++)
		if (p->w[s].fd >= 0)
			fds[n++] = (struct pollfd){p->w[s].fd, POLLIN, 0};
	return n;
}

void sup_handle(struct supervisor *p, const struct pollfd *fds, size_t n)
{
	if (!p)
		return;
	for (size_t i = 0; i < n; i++) {
		if (!fds[i].revents || fds[i].fd < 0)
			continue;
		if (fds[i].fd == p->ctl) {
			handle_ctl(p);
			continue;
		}
		for (size_t s = 0; s < p->n_workers; s++)
			if (p->w[s].fd == fds[i].fd) {
				handle_worker(p, s);
				break;
			}
	}
	check_timeouts(p);
	dispatch(p);
}

int sup_next_timeout_ms(const struct supervisor *p)
{
	long long t = mono_ms(), best = -1;

	if (!p || !p->cfg.job_timeout_ms)
		return -1;
	for (size_t s = 0; s < p->n_workers; s++) {
		const struct worker *w = &p->w[s];
		if (w->job && !w->killing) {
			long long left = w->job_start_ms + p->cfg.job_timeout_ms - t + 1;
			if (left < 0)
				left = 0;
			if (best < 0 || left < best)
				best = left;
		}
	}
	return best > INT_MAX ? INT_MAX : (int)best;
}

void sup_get_counts(const struct supervisor *p, struct sup_counts *c)
{
	memset(c, 0, sizeof(*c));
	if (!p)
		return;
	for (size_t i = 0; i < p->n_jobs; i++)
		switch (p->jobs[i].state) {
		case J_QUEUED: c->queued++; break;
		case J_RUNNING: c->running++; break;
		case J_DONE: c->done++; break;
		case J_FAILED: c->failed++; break;
		}
	for (size_t s = 0; s < p->n_workers; s++)
		c->workers += p->w[s].state == W_IDLE || p->w[s].state == W_BUSY;
	c->restarts = p->restarts;
	c->retries = p->retries;
}

json_t *sup_counts_json(const struct supervisor *p)
{
	struct sup_counts c;

	sup_get_counts(p, &c);
	return json_pack("{s:I, s:I, s:I, s:I, s:I, s:I}", "queued", (json_int_t)c.queued,
			 "running", (json_int_t)c.running, "done", (json_int_t)c.done, "failed",
			 (json_int_t)c.failed, "workers", (json_int_t)c.workers, "restarts",
			 (json_int_t)c.restarts);
}

size_t sup_pending(const struct supervisor *p, const char *stage, const char *input_prefix)
{
	size_t n = 0, lp = input_prefix ? strlen(input_prefix) : 0;

	if (!p)
		return 0;
	for (size_t i = 0; i < p->n_jobs; i++) {
		const struct job *j = &p->jobs[i];
		if ((j->state == J_QUEUED || j->state == J_RUNNING) &&
		    (!stage || !strcmp(j->stage, stage)) &&
		    (!lp || !strncmp(j->input, input_prefix, lp)))
			n++;
	}
	return n;
}

bool sup_idle(const struct supervisor *p)
{
	struct sup_counts c;

	sup_get_counts(p, &c);
	return c.queued == 0 && c.running == 0;
}

int sup_run_until_idle(struct supervisor *p, long timeout_ms, struct vt_err *err)
{
	struct pollfd fds[SUP_MAX_WORKERS + 1];
	long long end = mono_ms() + timeout_ms;

	sup_handle(p, NULL, 0);
	while (!sup_idle(p)) {
		long long left = end - mono_ms();
		int t = sup_next_timeout_ms(p);
		size_t n;
		if (left <= 0) {
			struct sup_counts c;
			sup_get_counts(p, &c);
			return vt_errf(err, -VT_ETIMEOUT, "pool: %zu jobs queued and %zu running "
					"after %ld ms", c.queued, c.running, timeout_ms);
		}
		if (t < 0 || t > left)
			t = (int)left;
		n = sup_fill(p, fds, SUP_MAX_WORKERS + 1);
		if (poll(fds, n, t) < 0 && errno != EINTR)
			return vt_errf(err, -errno, "pool: poll: %s", strerror(errno));
		sup_handle(p, fds, n);
	}
	return 0;
}

size_t sup_worker_pids(const struct supervisor *p, pid_t *pids, size_t cap)
{
	size_t n = 0;

	for (size_t s = 0; p && s < p->n_workers && n < cap; s++)
		if (p->w[s].state == W_IDLE || p->w[s].state == W_BUSY)
			pids[n++] = p->w[s].pid;
	return n;
}

pid_t sup_server_pid(const struct supervisor *p)
{
	return p ? p->server_pid : -1;
}

void sup_destroy(struct supervisor *p)
{
	if (!p)
		return;
	for (size_t s = 0; s < p->n_workers; s++)
		close_worker_fd(&p->w[s]);
	if (p->ctl >= 0)
		close(p->ctl);
	if (p->server_pid > 0) {
		/* the server kills and reaps its workers on EOF; bounded wait, then kill */
		for (int i = 0; i < 500; i++) {
			pid_t r = waitpid(p->server_pid, NULL, WNOHANG);
			if (r == p->server_pid || (r < 0 && errno == ECHILD))
				goto out_reaped;
			struct timespec ts = {0, 10000000L};
			nanosleep(&ts, NULL);
		}
		vt_error("pool", "fork server pid %d did not exit in 5 s: killing it",
			 (int)p->server_pid);
		kill(p->server_pid, SIGKILL);
		while (waitpid(p->server_pid, NULL, 0) < 0 && errno == EINTR)
			;
	}
out_reaped:
	for (size_t i = 0; i < p->n_jobs; i++) {
		free(p->jobs[i].stage);
		free(p->jobs[i].input);
		free(p->jobs[i].output);
		free(p->jobs[i].journal);
	}
	free(p->jobs);
	jr_close(p->jr);
	free(p->jr_path);
	free(p);
}
