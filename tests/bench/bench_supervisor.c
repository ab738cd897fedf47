/*
 * bench_supervisor — the worker pool's overhead and what busy workers cost the
 * daemon (daemon/supervisor.h).
 *
 *  1. Dispatch: trivial jobs (the test stage, VT_POOL_TEST_STAGES=1) through
 *     N workers: jobs per second and the round trip per job.
 *  2. Priority: a "sequencer" thread of this process (nice 0) wakes every
 *     5 ms and does 1 ms of work, as the capture loop does around a frame;
 *     (sleeps of 4 ms from the end of its work); its wake-up lateness and
 *     the stretch of its 1 ms of work are measured
 *     with the pool idle, with one CPU-bound job per core at the pool's
 *     default (nice +10, SCHED_BATCH), and with the same jobs at nice 0.
 * Medians and tails in ms; `build/bench/bench_supervisor [--quick]`.
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "daemon/supervisor.h"

#include "lib/monoclock.h"

static int cmp_d(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static double pct(double *v, size_t n, double q)
{
	qsort(v, n, sizeof(*v), cmp_d);
	size_t i = (size_t)(q * (double)(n - 1) + 0.5);
	return v[i < n ? i : n - 1];
}

struct probe {
	size_t n;
	double *late_ms, *work_ms;
};

static void *probe_main(void *arg)
{
	struct probe *pr = arg;
	struct timespec next;
	volatile double x = 1;

	for (size_t k = 0; k < pr->n; k++) {
		/* each period from now: lateness never accumulates into a backlog */
		clock_gettime(CLOCK_MONOTONIC, &next);
		next.tv_nsec += 4000000L;
		if (next.tv_nsec >= 1000000000L) {
			next.tv_nsec -= 1000000000L;
			next.tv_sec++;
		}
		clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
		double t0 = mono_s();
		pr->late_ms[k] = (t0 - ((double)next.tv_sec + 1e-9 * (double)next.tv_nsec)) * 1e3;
		/* 1 ms of CPU work when alone: a fixed iteration count, calibrated below */
		for (long i = 0; i < 200000; i++)
			x = x * 1.0000001 + 1e-9;
		pr->work_ms[k] = (mono_s() - t0) * 1e3;
	}
	return NULL;
}

static int scenario(const char *name, int nice_inc, bool busy, size_t n_probe, long cores)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct vt_err err = {{0}};
	struct probe pr = {n_probe, calloc(n_probe, sizeof(double)), calloc(n_probe, sizeof(double))};
	pthread_t th;
	char in[64];

	sup_config_default(&cfg);
	cfg.workers = (size_t)cores;
	cfg.nice = nice_inc;
	if (sup_create(&cfg, &p, &err)) {
		fprintf(stderr, "bench_supervisor: %s\n", err.msg);
		return 1;
	}
	snprintf(in, sizeof(in), "/bench/spin-%zu", n_probe * 5 + 500);
	for (long c = 0; busy && c < cores; c++) {
		struct sup_job_spec sp = {"crash-test", in, "/tmp/vt-bench-pool-unused", 0, NULL};
		sup_submit(p, &sp, NULL, &err);
	}
	sup_handle(p, NULL, 0);
	if (busy) { /* let the workers start spinning first */
		struct sup_counts c;
		struct pollfd fds[SUP_MAX_WORKERS + 1];
		for (int i = 0; i < 500; i++) {
			sup_get_counts(p, &c);
			if (c.running == (size_t)cores)
				break;
			size_t n = sup_fill(p, fds, SUP_MAX_WORKERS + 1);
			poll(fds, n, 10);
			sup_handle(p, fds, n);
		}
	}
	pthread_create(&th, NULL, probe_main, &pr);
	pthread_join(th, NULL);
	sup_run_until_idle(p, 120000, &err);
	sup_destroy(p);
	printf("| %-34s | %6.3f | %6.3f | %6.3f | %6.3f | %6.3f |\n", name,
	       pct(pr.late_ms, n_probe, 0.5), pct(pr.late_ms, n_probe, 0.99),
	       pct(pr.late_ms, n_probe, 1.0), pct(pr.work_ms, n_probe, 0.5),
	       pct(pr.work_ms, n_probe, 0.99));
	free(pr.late_ms);
	free(pr.work_ms);
	return 0;
}

int main(int argc, char **argv)
{
	bool quick = argc > 1 && !strcmp(argv[1], "--quick");
	long cores = sysconf(_SC_NPROCESSORS_ONLN);
	size_t n_jobs = quick ? 300 : 2000, n_probe = quick ? 100 : 400;
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct vt_err err = {{0}};
	int rc = 0;

	setenv("VT_POOL_TEST_STAGES", "1", 1);
	if (cores < 1)
		cores = 1;
	sup_config_default(&cfg);
	cfg.workers = (size_t)cores;
	if (sup_create(&cfg, &p, &err)) {
		fprintf(stderr, "bench_supervisor: %s\n", err.msg);
		return 1;
	}
	for (size_t i = 0; i < n_jobs; i++) {
		struct sup_job_spec sp = {"crash-test", "/bench/ok", "/tmp/vt-bench-pool-unused", 0,
					   NULL};
		sup_submit(p, &sp, NULL, &err);
	}
	double t0 = mono_s();
	rc |= sup_run_until_idle(p, 120000, &err) != 0;
	double dt = mono_s() - t0;
	sup_destroy(p);
	printf("dispatch: %zu trivial jobs on %ld workers in %.3f s: %.0f jobs/s, %.1f us per "
	       "job round trip per worker\n\n", n_jobs, cores, dt, (double)n_jobs / dt,
	       dt / (double)n_jobs * 1e6 * (double)cores);

	printf("sequencer-like thread (nice 0): sleep 4 ms, then 1 ms of work; %zu periods\n",
	       n_probe);
	printf("| %-34s | late p50 | late p99 | late max | work p50 | work p99 |\n", "workers");
	printf("| --- | --- | --- | --- | --- | --- |\n");
	rc |= scenario("idle pool", 10, false, n_probe, cores);
	rc |= scenario("1 spin job/core, nice +10 + BATCH", 10, true, n_probe, cores);
	rc |= scenario("1 spin job/core, nice 0 (contrast)", 0, true, n_probe, cores);
	return rc;
}
