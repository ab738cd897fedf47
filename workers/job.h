/*
 * job — the worker side of scannerd's fitting pool (DESIGN §2, §7): the job
 * loop a forked worker runs, and the table of stages it can run by name.
 *
 * A worker talks to the daemon only over its own SOCK_SEQPACKET socket
 * (proto/jobmsg.h), never stdout: it sends HELLO once, then for every JOB
 * runs the stage on the capture-set folder into the fit folder and answers
 * RESULT (status, elapsed time, the error message). A malformed message is
 * answered with a RESULT of -VT_EFORMAT naming the fault, and the loop goes
 * on. EOF (the daemon went away) ends the loop; so does any send error.
 *
 * Stages, each a pure function of a capture-set folder to result files in a
 * fit folder (workers/fitio.h); this table is the only one: `scanfit` runs
 * its stages through job_run_opts() too, and the pool (daemon/supervisor.h) and
 * `scanpool` queue a viewpoint's stages in its order (job_viewpoint_stage):
 *   alpha      alpha.exr, fg.exr
 *   envmatte   envmatte.exr, envmatte.json (object pixels from OUT/alpha.exr
 *              when present, else every pixel with a response); and when
 *              the set has bottom-monitor sweeps, envmatte-bottom.exr/.json
 *              from them (a set with only those writes only that)
 *   pca        pca.bin (blocks from OUT/alpha.exr's silhouette when present)
 * and, only when VT_POOL_TEST_STAGES=1 is in the worker's environment, the
 * test stage "crash-test", whose input names what it does: "segv", "abort",
 * "kill" (raise that signal), "exit" (_exit(3) mid-job), "hang" (never
 * returns), "fail" (returns -VT_EDEVICE), "sleep-MS" (sleeps MS ms, then
 * succeeds), "spin-MS" (keeps a core busy MS ms, then succeeds), "garbage"
 * and "oversize" (send a malformed / too long message to the daemon first),
 * "close" (close the socket, then hang),
 * anything else: succeeds at once. Memory stays bounded because
 * envmatte reads sweeps tile by tile (workers/em_run.h) and pca reads the
 * light images by bands of rows (workers/pca.h).
 *
 * Workload: one job at a time per worker, seconds to minutes each.
 */
#ifndef VT_JOB_H
#define VT_JOB_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "workers/alpha.h"
#include "workers/envmatte.h"
#include "workers/pca.h"

/* The stages' options: the pool runs the defaults; scanfit sets them from its CLI. */
struct job_opts {
	struct alpha_opts alpha;
	struct em_opts em;
	struct pca_opts pca;
	const char *alpha_file; /* envmatte: the silhouette from this file, not OUT/alpha.exr */
	const char *mask_file;  /* pca: likewise */
	int threads;            /* > 0: overrides em.threads and pca.threads */
};

void job_opts_default(struct job_opts *o);

/* Whether name is a stage this process would run (test stages per the environment). */
bool job_stage_known(const char *name);

/* What the pool and the tools need to know of a viewpoint's stage. */
struct job_stage {
	const char *name;       /* "alpha", "envmatte", "pca" */
	const char *needs_kind; /* capture-set image kind (lib/capture_set.h) without which
				 * the stage is skipped, not failed: "backdrop" (a scan without
				 * alpha references), "sweep" (a camera outside the plan's
				 * envmatte stage); NULL: always run */
	int after;              /* index of the stage whose job this one waits for (it
				 * reads that stage's results: alpha.exr), -1: none */
};

/*
 * Stage i (from 0) of a viewpoint's fit, in the order they are queued and
 * run; NULL from JOB_VIEWPOINT_STAGES on (test stages are not among them).
 */
#define JOB_VIEWPOINT_STAGES 3
const struct job_stage *job_viewpoint_stage(size_t i);
/* The index of stage name among them, -1 if it is not one. */
int job_viewpoint_stage_index(const char *name);

/*
 * Run stage name on the capture set in input, results into output (created
 * if absent), with at most threads threads (0: par_threads()). Returns 0 or a
 * negative code with err naming the stage and input.
 */
int job_run(const char *name, const char *input, const char *output, int threads,
	    struct vt_err *err);

/*
 * The same with options: the one table of stages scanfit and the pool share.
 * summary (may be NULL) receives the stage's one-line summary (no newline),
 * "" on failure.
 */
int job_run_opts(const char *name, const char *input, const char *output,
		 const struct job_opts *o, char *summary, size_t summary_size, struct vt_err *err);

/*
 * The worker loop on fd (a connected SOCK_SEQPACKET socket, owned: closed on
 * return). Returns 0 on EOF, a negative code if the socket failed.
 */
int job_serve(int fd);

#endif
