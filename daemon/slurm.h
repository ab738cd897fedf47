/*
 * slurm — scannerd's second fitting backend (config `pool = slurm`, issue 18):
 * a finished viewpoint's jobs go to a Slurm cluster instead of the forked
 * worker pool (daemon/supervisor.h).
 *
 * Each job is `scanfit run SCAN STAGE pPPP cC` (workers/joblist.h: the pool's
 * code, idempotent, under the job's lock, its result appended to
 * SCAN/jobs.journal by the task itself), submitted with `sbatch --parsable
 * --wrap` (partition, account, time limit, cpus per task from the config),
 * its log SCAN/slurm/logs/vt-STAGE-pPPP-cC-JOBID.log. A stage that reads
 * another's results (envmatte, pca after alpha) is submitted once that job is
 * done; the hull is submitted once the scan is done and its alpha jobs are
 * finished (`scanfit run SCAN hull`). Every submission is journaled in
 * jobs.journal first-hand (a JR_NOTE {"event": "slurm.submitted", stage,
 * input, slurm_job, attempt}, under the journal's lock).
 *
 * Following. Every slurm_poll_ms, `squeue --me -h -a -t all -o %i|%T` gives
 * the state of every job of scannerd's user the controller still knows (queued, running, and
 * finished ones for MinJobAge). A job that left the queue is judged by
 * jobs.journal: a result there is the job's outcome (a stage error fails at
 * once, as in the pool); none means the task died (node failure, time limit,
 * cancel, OOM: `sacct` names the state when accounting is on): it is
 * resubmitted until it has run job_attempts times, then failed with a
 * JR_JOB_DONE record naming the Slurm job, its state and the input.
 *
 * Restart. When a scan resumes (or the newest scan is done without a hull),
 * its viewpoints' jobs that have no result are taken up again: one with a
 * submission note is followed under its recorded Slurm job id (still queued
 * or running, or finished while scannerd was away: its result is read as
 * above), not submitted again; the rest are submitted.
 *
 * Threads. sbatch, squeue and sacct run on the backend's own thread
 * (posix_spawn through /bin/sh, each bounded by a 60 s timeout, their exit
 * code read from their output, since scannerd's main loop reaps children),
 * so a slow controller never stalls the main loop. The functions below are
 * called from the main loop; they only queue work and read counts, under the
 * backend's mutex. The thread is started by slurm_create, after the worker
 * pool's fork: the daemon itself never forks a process that goes on running
 * its code.
 *
 * Workload: a few thousand jobs per scan, one squeue call per poll.
 */
#ifndef VT_SLURM_H
#define VT_SLURM_H

#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "daemon/config.h"
#include "daemon/control.h"
#include "lib/error.h"

struct slurm_backend;

/* Start the backend's thread with cfg's slurm_* settings. Errors: config, thread. */
int slurm_create(const struct scannerd_config *cfg, struct slurm_backend **out,
		 struct vt_err *err);
/* Stop the thread (jobs on the cluster keep running: a restart follows them), free. NULL is fine. */
void slurm_destroy(struct slurm_backend *b);

/*
 * The sequencer's events (scan.viewpoint_done: queue the viewpoint's jobs;
 * scan.state_changed to "running": take up a resumed scan's unfinished jobs;
 * to "done": its hull after its alpha jobs). params borrowed.
 */
void slurm_on_event(struct slurm_backend *b, const char *spool_root, const char *method,
		    json_t *params);

/*
 * After a restart: the newest scan, done but without its hull, gets its
 * unfinished jobs taken up and its hull wanted. Returns whether it did.
 */
bool slurm_resume_done(struct slurm_backend *b, const char *spool_root);

/*
 * {"backend": "slurm", "queued", "running", "done", "failed", "resubmitted",
 * "submit_errors"}; caller owns.
 */
json_t *slurm_counts_json(struct slurm_backend *b);

/*
 * From every main loop pass: the hulls whose Slurm job ended since, notified
 * as "scan.hull_done" (as daemon/hullbuild.h's, plus "backend": "slurm";
 * seconds 0: the build's time is in the job's log).
 */
void slurm_step(struct slurm_backend *b, struct ctrl_server *ctrl);

/* True when no job is waiting, queued or running (tests, shutdown logs). */
bool slurm_idle(struct slurm_backend *b);

#endif
