/*
 * parsync — fsync many files, or the folders holding them, side by side.
 *
 * The sequencer's committer (daemon/commit.c) makes a batch of scan steps
 * durable at once: issuing the fsyncs from a few threads together lets the
 * file system commit them in one go, where one after another each waits for
 * its own journal commit. The threads live as long as the parsync (a thread per
 * batch would cost a clone, a stack madvise and a TLB shootdown on every
 * commit). One psync_sync() at a time per pool; a NULL pool (or one that
 * could start no thread) syncs the paths one after another.
 */
#ifndef VT_PARSYNC_H
#define VT_PARSYNC_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"

#define SYNCPOOL_MAX_THREADS 16

struct parsync;

/* Up to `threads` helper threads (the caller syncs too), each running
 * thread_init (may be NULL) first, e.g. to lower its priority. NULL when out
 * of memory: psync_sync(NULL, ...) still works, serially. */
struct parsync *psync_start(int threads, void (*thread_init)(void));
void psync_stop(struct parsync *p);

/* fsync n paths (dirs: the folders holding them); the first failure in err. */
int psync_sync(struct parsync *p, char **paths, size_t n, bool dirs, struct vt_err *err);

#endif
