/*
 * commit — the sequencer's committer: makes written scan steps durable in
 * batches and only then journals them (DESIGN §3, §7).
 *
 * The writer (daemon/sequencer.c) merges a step and writes its files whole
 * under their temp names ("<path>.tmp", closed, not synced), then queues the
 * step here. The committer's thread takes everything queued as one batch and
 * runs the protocol of lib/atomic_file.h for all its files together: fsync
 * every temp file (side by side, daemon/parsync.h, so the file system
 * commits them at once), rename each, fsync each folder once; then it
 * appends a JR_STEP_DONE record per captured step of the batch with one
 * journal sync for all of them (a step's record is durable only after its
 * files are), and then hands each step back to the sequencer's hooks (status
 * counters; after a position's last step, its captures.json). When writing
 * keeps up a batch is one step; when the disk's syncs are slower than the
 * steps, batches grow and a sync costs the steps of a batch once, not each.
 *
 * Bounds: at most COMMIT_QUEUE steps and COMMIT_BYTES bytes (one step may
 * exceed it) wait in the queue; commit_push() blocks while it is full. A
 * crash loses at most the queued steps, which a resumed scan shoots again.
 * After a failed batch nothing more is journalled: its temp files and those
 * of every step queued later are removed, and the failure is reported once
 * to the batch_done hook.
 *
 * Threads: one producer (the writer) calls commit_push(); any thread may
 * call commit_flush(); commit_start() / commit_stop() from the thread that
 * owns the committer. While the scan runs the journal is appended only by
 * the committer thread (its hooks included). Workload: one batch per step at
 * best (56,000 per paper-density scan), a few files per step.
 */
#ifndef VT_COMMIT_H
#define VT_COMMIT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "daemon/journal.h"
#include "lib/error.h"
#include "lib/plan.h"

#define COMMIT_QUEUE 64         /* steps written and waiting to be committed, at most */
#define COMMIT_BYTES ((uint64_t)256 << 20) /* and their bytes, at most (one step may exceed) */

/*
 * A step merged and written but not yet durable: its files whole at
 * "<path>.tmp", waiting for the committer.
 */
struct commit_entry {
	struct plan_step st;
	bool capture;           /* false: only finish the position (a resumed scan) */
	size_t n_files;
	char **files;           /* final paths, malloc'd (owned); each written at "<path>.tmp" */
	uint64_t bytes, images;
};

/* Free e's paths (NULL-safe fields); with remove_tmp also remove their temp files. */
void commit_entry_free(struct commit_entry *e, bool remove_tmp);

/* The sequencer's side of a batch, called on the committer thread without its lock. */
struct commit_hooks {
	void *user;
	void (*thread_init)(void);  /* first on the committer and its sync threads (may be NULL) */
	/* after the batch's journal sync: each captured step, in order */
	void (*step_done)(void *user, const struct commit_entry *e);
	/* then every entry in order until one fails (0 or a negative code, err filled) */
	int (*after_step)(void *user, const struct commit_entry *e, struct vt_err *err);
	/* each batch of n steps, its wall time; rc != 0: it failed with msg (the first failure) */
	void (*batch_done)(void *user, size_t n, uint64_t ns, int rc, const char *msg);
};

struct committer;

/*
 * Start a committer journalling into jr (borrowed, appended by the committer
 * thread until commit_stop()); hooks copied. 0, -ENOMEM or -EAGAIN.
 */
int commit_start(struct journal *jr, const struct commit_hooks *hooks, struct committer **out);

/*
 * Queue *e (moved: *e is zeroed), waiting while the queue is full. After a
 * failed batch: -ECANCELED, *e untouched (the caller frees it, removing its
 * temp files).
 */
int commit_push(struct committer *c, struct commit_entry *e);

/* Wait until every queued step is committed (or dropped after a failure). */
void commit_flush(struct committer *c);

/* Flush, stop the thread, free. NULL is fine. */
void commit_stop(struct committer *c);

#endif
