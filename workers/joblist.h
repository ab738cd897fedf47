/*
 * joblist — a spool's fitting work as a list of jobs that run one by one,
 * anywhere the spool is mounted (issue 18): `scanfit jobs` / `scanfit run`,
 * the Slurm job arrays (etc/slurm/fit.sbatch) and scannerd's Slurm backend
 * (daemon/slurm.h).
 *
 * A job is a viewpoint stage of the one stage table (workers/job.h) on one
 * viewpoint, "alpha p000 c3", or the scan's opacity hull, "hull". A spool
 * still needs a viewpoint job when its capture set is complete
 * (captures/pPPP/cC/captures.json, written whole at the viewpoint's end),
 * the set holds the images the stage needs (job_stage.needs_kind; else the
 * pool skips it too), and jobs.journal has no result for it yet (done or
 * failed: the pool would not queue it again either). It needs the hull when
 * the scan has ended "done" (its journal's SCAN_END; a spool without a
 * journal counts as ended) and model/hull.bin is absent. The list is in
 * phases: the stages that wait for no other (alpha), then the ones that
 * read their results (envmatte, pca), then the hull, which needs every
 * silhouette: the hull job follows the alpha jobs.
 *
 * Running a job (jl_run) is the worker pool's code (job_run_opts), made safe
 * to run twice at once, on one machine or on two nodes of a shared
 * filesystem: it holds an exclusive flock(2) on the job's own lock file
 * (SPOOL/jobs.locks/STAGE-pPPP-cC.lock; on NFS Linux maps flock to byte-range
 * locks the server arbitrates) while it runs, so a second run waits for the
 * first, then finds its result in jobs.journal and does nothing. The kernel
 * drops the lock when the process dies, so a crashed run blocks nobody.
 * Outputs are atomic already (lib/atomic_file.h). Results go to
 * jobs.journal as the pool's JR_JOB_DONE records, appended under an
 * exclusive flock on the journal file, so that several writers (array tasks,
 * scannerd's Slurm backend) never interleave sequence numbers. Whoever
 * appends there must do it through jl_journal_append; the local pool owns the
 * jobs.journal of the scans it runs itself.
 *
 * Records are matched to viewpoints by the input's last two components
 * (pPPP/cC), not the whole path, so that a spool mounted elsewhere on a
 * cluster node is still the same spool.
 *
 * Workload: a few thousand jobs per spool; each call reads the folder tree
 * and the journals once (a paper-density spool: 432 viewpoints, ~1 MB of
 * journal).
 */
#ifndef VT_JOBLIST_H
#define VT_JOBLIST_H

#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "lib/error.h"
#include "workers/job.h"

#define JL_HULL "hull"

struct jl_job {
	char stage[32];         /* a viewpoint stage (workers/job.h) or JL_HULL */
	char pos_dir[24];       /* "p000" as the spool names it; "" for the hull */
	char cam_dir[24];       /* "c3"; "" for the hull */
	long position;          /* from pos_dir, -1 for the hull */
	int camera;             /* from cam_dir, -1 for the hull */
	int phase;              /* 0: waits for no job, 1: after its viewpoint's alpha, 2: hull */
};

struct jl_list {
	struct jl_job *job;
	size_t n, cap;
};

void jl_list_free(struct jl_list *l);

/* What the journals say, for jl_needed's callers that want the counts too. */
struct jl_counts {
	size_t queued;          /* still needed, nobody holds its lock */
	size_t running;         /* still needed, its lock is held (a run is on it) */
	size_t done;            /* recorded ok in jobs.journal */
	size_t failed;          /* recorded failed */
};

/*
 * The jobs spool still needs, in phase order, then by position and camera.
 * counts (may be NULL) gets the spool's counts; running is only tested when
 * counts is given. Errors: an unreadable or damaged journal (-VT_ECORRUPT),
 * out of memory.
 */
int jl_needed(const char *spool, struct jl_list *out, struct jl_counts *counts,
	      struct vt_err *err);

/* {"queued", "running", "done", "failed"} of c. Caller owns. */
json_t *jl_counts_json(const struct jl_counts *c);

/*
 * A job from its words: "STAGE pPPP cC" (as listed, also "STAGE/pPPP/cC")
 * or "hull". -VT_EUSAGE naming what is wrong.
 */
int jl_parse(const char *text, struct jl_job *job, struct vt_err *err);
/* The job as listed: "alpha p000 c3", "hull". */
void jl_format(const struct jl_job *job, char *buf, size_t size);
/* One job as JSON: stage, position, camera, phase, input, output (spool-based paths). */
json_t *jl_job_json(const char *spool, const struct jl_job *job);

/* Whether input/captures.json lists images of kind (unreadable or empty: yes, the job says why). */
bool jl_lists_kind(const char *input, const char *kind);

struct jl_run_opts {
	int threads;            /* 0: the stages' default */
	long wait_s;            /* how long to wait for another run's lock, s */
	const char *backend;    /* recorded with the result: "slurm", "cli" */
	const char *backend_id; /* e.g. the Slurm job id, NULL: none */
};

/* What jl_run did. */
enum jl_outcome {
	JL_RAN,                 /* ran it now (ok or failed: the return code says) */
	JL_ALREADY,             /* its result was in jobs.journal already */
	JL_SKIPPED,             /* the capture set lacks the stage's images */
};

/*
 * Run one job of spool (an existing folder): under its lock, unless done,
 * the stage into the viewpoint's fit folder (or the hull into model/), the
 * result appended to jobs.journal. A dependent stage whose alpha job is still
 * to run is refused (-VT_EMISSING, nothing recorded); one whose alpha failed
 * is failed and recorded, as in the pool; the hull is refused while alpha
 * jobs remain. summary (may be NULL) gets the stage's line.
 */
int jl_run(const char *spool, const struct jl_job *job, const struct jl_run_opts *o,
	   enum jl_outcome *outcome, char *summary, size_t summary_size, struct vt_err *err);

/*
 * Mark the model complete: model/complete.json (atomic) with the counts and
 * the failed jobs named, once no job is needed, the scan has ended done (or
 * has no journal) and its hull is built; -EBUSY (err says which) before.
 */
int jl_complete(const char *spool, struct vt_err *err);

/*
 * What jobs.journal says of job (the hull: whether model/hull.bin exists):
 * *result 1 done, 0 failed (message gets why, may be NULL), -1 no result yet.
 */
int jl_result(const char *spool, const struct jl_job *job, int *result, char *message,
	      size_t message_size, struct vt_err *err);

/*
 * Append one record to SPOOL/jobs.journal under its exclusive lock (created
 * if absent): replay to the tail, append, fsync, close.
 */
int jl_journal_append(const char *spool, int type, const char *payload, struct vt_err *err);

#endif
