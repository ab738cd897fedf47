#include "lib/parallel.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <unistd.h>

#define PAR_MAX_THREADS 64

struct job {
	size_t n, grain;
	atomic_size_t next;
	par_fn fn;
	void *ctx;
};

static atomic_long online_cpus; /* sysconf(_SC_NPROCESSORS_ONLN), once; 0 not yet read */

struct worker {
	struct job *job;
	int index;
};

int par_threads(void)
{
	const char *e = getenv("VT_THREADS");
	long n;

	if (e && (n = strtol(e, NULL, 10)) > 0)
		return n > PAR_MAX_THREADS ? PAR_MAX_THREADS : (int)n;
	/* sysconf reads /sys on every call (an open, a read and a close): once is enough */
	n = atomic_load_explicit(&online_cpus, memory_order_relaxed);
	if (n < 1) {
		n = sysconf(_SC_NPROCESSORS_ONLN);
		if (n < 1)
			n = 1;
		atomic_store_explicit(&online_cpus, n, memory_order_relaxed);
	}
	return n > PAR_MAX_THREADS ? PAR_MAX_THREADS : (int)n;
}

static void *run(void *arg)
{
	struct worker *w = arg;
	struct job *j = w->job;

	for (;;) {
		size_t b = atomic_fetch_add(&j->next, j->grain);
		if (b >= j->n)
			break;
		size_t e = b + j->grain < j->n ? b + j->grain : j->n;
		j->fn(j->ctx, b, e, w->index);
	}
	return NULL;
}

void par_for(size_t n, size_t grain, int nthreads, par_fn fn, void *ctx)
{
	pthread_t tid[PAR_MAX_THREADS];
	struct worker w[PAR_MAX_THREADS];
	struct job j = { .n = n, .grain = grain ? grain : 1, .fn = fn, .ctx = ctx };
	int started = 0;

	atomic_init(&j.next, 0);
	if (nthreads <= 0)
		nthreads = par_threads();
	if (nthreads > PAR_MAX_THREADS)
		nthreads = PAR_MAX_THREADS;
	if ((size_t)nthreads > (n + j.grain - 1) / j.grain)
		nthreads = (int)((n + j.grain - 1) / j.grain);
	for (int i = 1; i < nthreads; i++) {
		w[i] = (struct worker){ &j, i };
		if (pthread_create(&tid[i], NULL, run, &w[i]) != 0)
			break; /* fewer threads: the loop still completes on this one */
		started = i;
	}
	w[0] = (struct worker){ &j, 0 };
	run(&w[0]);
	for (int i = 1; i <= started; i++)
		pthread_join(tid[i], NULL);
}
