/*
 * supervisor — scannerd's worker supervisor, the "worker pool" of the docs
 * (DESIGN §2, §7): N forked fitting workers (workers/job.h), a job queue,
 * retries, timeouts and job counts.
 *
 * Process model. sup_create() forks one small fork server while the daemon
 * is still single-threaded, before libusb and Aravis are initialised (libusb
 * is not fork-safe, and both hold fds and sessions a child must not inherit).
 * The fork server forks the N workers, and every replacement later, from
 * that clean image, so the daemon itself never forks once its threads run.
 * Each worker has its own SOCK_SEQPACKET socketpair to the daemon (the fork
 * server passes the daemon's end over with SCM_RIGHTS); messages are
 * proto/jobmsg.h. The fork server reaps its workers and reports each exit
 * (signal or status) to the daemon, so scannerd's own waitpid(-1, WNOHANG)
 * loop never steals a worker's status. Workers close every fd but their
 * socket, run nice'd below the daemon (config nice), die with their parent
 * (PR_SET_PDEATHSIG), and see EOF when the daemon goes away.
 *
 * Jobs. A job is a stage name, a capture-set folder and a fit folder,
 * optionally after another job (envmatte and pca read the fit folder's
 * alpha.exr, so they run after that viewpoint's alpha job; if it fails they
 * fail too, naming it). Jobs run first-in first-out on idle workers. A
 * worker that dies with a job (signal, exit, EOF, a malformed message) or
 * overruns job_timeout_ms (then it is killed) is replaced and the job is
 * retried, up to max_attempts runs in all; then the job is failed with the
 * signal and the input folder named. A stage's own error (bad capture set)
 * fails the job at once: it would fail the same way again. Each finished
 * job is reported to the result callback and, when its spec names a journal,
 * appended there as a JR_JOB_DONE record (daemon/journal.h), fsynced.
 *
 * Driving. Everything on the daemon side is non-blocking and runs in the
 * caller's loop: sup_fill() adds the pool's fds to a pollfd array,
 * sup_handle() serves what poll() reported, checks timeouts and hands out
 * work. Single-threaded: call every function from one thread.
 *
 * Workload: a few workers, one job at a time each (seconds to minutes), a
 * few thousand jobs per scan; every job is kept (about 200 bytes + paths)
 * for the counts until sup_destroy().
 */
#ifndef VT_SUPERVISOR_H
#define VT_SUPERVISOR_H

#include <poll.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

#include <jansson.h>

#include "lib/error.h"

#define SUP_MAX_WORKERS 256

struct sup_config {
	size_t workers;         /* worker processes, 0 = one per online core (1..256) */
	int nice;               /* added to the daemon's nice value for workers, 0..19 (default 10) */
	long job_timeout_ms;    /* a job running longer is killed and retried, ms; 0 = never (default 1800000) */
	unsigned max_attempts;  /* runs of a job whose worker dies before it fails, 1..10 (default 3) */
	int threads_per_job;    /* threads a stage may use, 0 = max(1, cores / workers) (default 0) */
};

void sup_config_default(struct sup_config *cfg);

struct supervisor;

/* What one job is; every string is copied. */
struct sup_job_spec {
	const char *stage;      /* "alpha", "envmatte", "pca" (workers/job.h) */
	const char *input;      /* capture-set folder, < JM_MAX_PATH bytes */
	const char *output;     /* fit folder, < JM_MAX_PATH bytes */
	uint64_t after;         /* run only after this job succeeded; 0 = no dependency */
	const char *journal;    /* append the result to this journal file; NULL = none */
};

/* A finished job, as the result callback sees it (strings borrowed for the call). */
struct sup_result {
	uint64_t id;
	const char *stage, *input, *output;
	bool ok;
	int status;             /* 0, the stage's code, or -VT_EDEVICE (worker died) / -VT_ETIMEOUT */
	unsigned attempts;      /* runs started */
	double elapsed_s;       /* the last run's wall time, s */
	const char *message;    /* "" when ok; else what failed, the input named */
};

typedef void (*sup_result_fn)(void *user, const struct sup_result *r);

/*
 * Fork the fork server and ask it for the workers (they come up in the
 * background; jobs wait for them). Call before any thread is started. The
 * environment at this moment is the workers' (VT_POOL_TEST_STAGES). Errors:
 * bad config (-VT_ERANGE), socketpair/fork failures.
 */
int sup_create(const struct sup_config *cfg, struct supervisor **out, struct vt_err *err);

/*
 * Close every worker's socket and the fork server's (workers still running
 * a job are killed), wait for the fork server to reap them and exit
 * (bounded: after 5 s it is killed), free. NULL is fine.
 */
void sup_destroy(struct supervisor *p);

/* Called for every finished job (done or failed); fn may be NULL. */
void sup_set_result_fn(struct supervisor *p, sup_result_fn fn, void *user);

/*
 * Queue a job; *id (may be NULL) gets its id (1, 2, ...). Errors: unknown
 * stage, paths too long or empty, `after` not an earlier job (-VT_ERANGE).
 */
int sup_submit(struct supervisor *p, const struct sup_job_spec *spec, uint64_t *id,
		struct vt_err *err);

/*
 * A viewpoint's fits: alpha, then envmatte and pca after it, input the
 * capture-set folder, output its fit folder, results into journal (may be
 * NULL). A stage already queued, running or finished for this input in this
 * pool is not queued again (viewpoint events may repeat). Returns how many
 * jobs were queued, or a negative code (err says why).
 */
int sup_submit_viewpoint(struct supervisor *p, const char *input, const char *output,
			  const char *journal, struct vt_err *err);

/*
 * After a restart: for every SCAN_DIR/captures/pPPP/cC/captures.json, queue
 * the stages that have no result in SCAN_DIR/jobs.journal yet (their fit
 * folder SCAN_DIR/fit/pPPP/cC, as scannerd uses). A missing journal means
 * nothing is done. Returns how many jobs were queued, or a negative code.
 */
int sup_resume_scan(struct supervisor *p, const char *scan_dir, struct vt_err *err);

/* Upper bound on the fds sup_fill() adds. */
size_t sup_max_fds(const struct supervisor *p);
/* Add the pool's fds (POLLIN) to fds[0..cap); returns how many. */
size_t sup_fill(struct supervisor *p, struct pollfd *fds, size_t cap);
/*
 * Serve what poll() reported on fds[0..n) (fds not the pool's are ignored,
 * so the caller may pass its whole array), then check job timeouts and hand
 * queued jobs to idle workers. Never blocks.
 */
void sup_handle(struct supervisor *p, const struct pollfd *fds, size_t n);
/* Milliseconds until the next job timeout, -1 if none is running (a poll timeout). */
int sup_next_timeout_ms(const struct supervisor *p);

struct sup_counts {
	size_t queued;          /* waiting for a worker or for the job they run after */
	size_t running;
	size_t done;
	size_t failed;
	size_t workers;         /* workers up now */
	size_t restarts;        /* workers replaced after dying */
	size_t retries;         /* job runs restarted after a worker died or timed out */
};
void sup_get_counts(const struct supervisor *p, struct sup_counts *c);
/* {"queued", "running", "done", "failed", "workers", "restarts"}; zeros for NULL. Caller owns. */
json_t *sup_counts_json(const struct supervisor *p);

/* Jobs queued or running of stage (NULL: any) whose input starts with input_prefix (NULL: any). */
size_t sup_pending(const struct supervisor *p, const char *stage, const char *input_prefix);

/* True when no job is queued or running. */
bool sup_idle(const struct supervisor *p);

/*
 * Drive the pool on its own (tools, tests): poll and handle until it is idle
 * or timeout_ms passed (-VT_ETIMEOUT). Not for scannerd's main loop.
 */
int sup_run_until_idle(struct supervisor *p, long timeout_ms, struct vt_err *err);

/* The pids of the workers up now into pids (cap entries); returns how many (tests). */
size_t sup_worker_pids(const struct supervisor *p, pid_t *pids, size_t cap);
/* The fork server's pid (tests). */
pid_t sup_server_pid(const struct supervisor *p);

#endif
