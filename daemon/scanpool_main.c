/*
 * scanpool — fit capture sets through scannerd's worker pool (daemon/supervisor.h)
 * outside the daemon: re-fitting a spool's viewpoints in parallel, and the
 * pool's integration test (tests/integration/sup_fit.sh).
 *
 *   scanpool [--workers N] [--job-timeout-ms T] [--threads N] [--journal FILE]
 *            [--stages alpha,envmatte,pca] CAPTURE_SET --out FIT_DIR [CAPTURE_SET --out FIT_DIR ...]
 *
 * Per capture set the stages are queued as scannerd queues them, in the
 * order of workers/job.h's stage table (alpha, then envmatte and pca after
 * it: they read FIT_DIR/alpha.exr; the default list is the table's). One line per
 * finished job on stdout ("done ID STAGE INPUT SECONDS" / "failed ID ...:
 * MESSAGE"); exit status 0 if every job succeeded, 1 otherwise, 2 on usage
 * (numbers are parsed strictly, lib/cliarg.h: --workers 0..256,
 * --job-timeout-ms 0..7 days, --threads 0..256; 0 is the pool's default).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "daemon/supervisor.h"
#include "lib/cliarg.h"
#include "lib/log.h"
#include "workers/job.h"

static void print_usage(FILE *f)
{
	fprintf(f, "usage: scanpool [--workers N] [--job-timeout-ms T] [--threads N] "
		   "[--journal FILE] [--stages LIST] CAPTURE_SET --out FIT_DIR ...\n");
}

static int usage(void)
{
	print_usage(stderr);
	return 2;
}

/* An integer option value in [0, hi] (0: the pool's default); message printed if not. */
static int num_opt(const char *opt, const char *v, long hi, long *out)
{
	struct vt_err err = { { 0 } };
	int rc = cliarg_long(opt, v, 0, hi, out, &err);

	if (rc)
		fprintf(stderr, "scanpool: %s\n", err.msg);
	return rc;
}

static void on_result(void *user, const struct sup_result *r)
{
	int *failed = user;

	if (r->ok)
		printf("done %llu %s %s %.3f\n", (unsigned long long)r->id, r->stage, r->input,
		       r->elapsed_s);
	else {
		printf("failed %llu %s %s: %s\n", (unsigned long long)r->id, r->stage, r->input,
		       r->message);
		(*failed)++;
	}
	fflush(stdout);
}

int main(int argc, char **argv)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct vt_err err = {{0}};
	const char *journal = NULL;
	char stages[128] = "";
	const char *in[256], *out[256];
	size_t n = 0;
	int failed = 0, rc;

	sup_config_default(&cfg);
	if (argc == 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
		print_usage(stdout);
		return 0;
	}
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		long l;
		if (!strcmp(a, "--workers")) {
			if (num_opt(a, v, SUP_MAX_WORKERS, &l))
				return usage();
			cfg.workers = (size_t)l;
			i++;
		} else if (!strcmp(a, "--job-timeout-ms")) {
			if (num_opt(a, v, 7L * 24 * 3600 * 1000, &l))
				return usage();
			cfg.job_timeout_ms = l;
			i++;
		} else if (!strcmp(a, "--threads")) {
			if (num_opt(a, v, 256, &l))
				return usage();
			cfg.threads_per_job = (int)l;
			i++;
		} else if (!strcmp(a, "--journal") && v) {
			journal = v;
			i++;
		} else if (!strcmp(a, "--stages") && v) {
			snprintf(stages, sizeof(stages), "%s", v);
			i++;
		} else if (!strcmp(a, "--out") && v && n > 0 && !out[n - 1]) {
			out[n - 1] = v;
			i++;
		} else if (a[0] != '-' && n < 256 && (n == 0 || out[n - 1])) {
			in[n] = a;
			out[n++] = NULL;
		} else {
			return usage();
		}
	}
	if (!n || !out[n - 1])
		return usage();
	if (!stages[0]) /* every stage of a viewpoint */
		for (size_t i = 0; i < JOB_VIEWPOINT_STAGES; i++)
			snprintf(stages + strlen(stages), sizeof(stages) - strlen(stages), "%s%s",
				 i ? "," : "", job_viewpoint_stage(i)->name);
	/* fork before anything else exists, as scannerd does */
	if ((rc = sup_create(&cfg, &p, &err))) {
		fprintf(stderr, "scanpool: %s\n", err.msg);
		return 1;
	}
	sup_set_result_fn(p, on_result, &failed);
	for (size_t k = 0; k < n && !rc; k++) {
		uint64_t ids[JOB_VIEWPOINT_STAGES] = {0};
		char list[128];
		snprintf(list, sizeof(list), "%s", stages);
		for (char *save = NULL, *s = strtok_r(list, ",", &save); s && !rc;
		     s = strtok_r(NULL, ",", &save)) {
			/* each after the job of the stage it waits for, if queued */
			int vi = job_viewpoint_stage_index(s);
			/* a test stage waits for the first (alpha), as the fitting stages */
			int after = vi >= 0 ? job_viewpoint_stage((size_t)vi)->after : 0;
			struct sup_job_spec sp = {s, in[k], out[k], after >= 0 ? ids[after] : 0,
						   journal};
			uint64_t id;
			if ((rc = sup_submit(p, &sp, &id, &err)))
				fprintf(stderr, "scanpool: %s\n", err.msg);
			else if (vi >= 0)
				ids[vi] = id;
		}
	}
	if (!rc && (rc = sup_run_until_idle(p, 24L * 3600 * 1000, &err)))
		fprintf(stderr, "scanpool: %s\n", err.msg);
	sup_destroy(p);
	return rc || failed ? 1 : 0;
}
