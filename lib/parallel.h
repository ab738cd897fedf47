/*
 * parallel — run a loop over [0, n) on a few threads.
 *
 * Work is handed out in chunks of `grain` indices from an atomic counter, so
 * results never depend on which thread ran what as long as fn(i) depends only
 * on i. Threads are created per call (calls are coarse: a frame, a trace).
 * par_threads() is VT_THREADS from the environment, else the online CPU count
 * (read once per process: a CPU brought online later is not used).
 */
#ifndef VT_PARALLEL_H
#define VT_PARALLEL_H

#include <stddef.h>

/* fn(ctx, begin, end, thread_index) processes indices [begin, end). */
typedef void (*par_fn)(void *ctx, size_t begin, size_t end, int thread);

int par_threads(void);
/* Run fn over [0, n) in chunks of grain on nthreads threads (<= 0: par_threads()). */
void par_for(size_t n, size_t grain, int nthreads, par_fn fn, void *ctx);

#endif
