/*
 * bench_pca — helper for tests/bench/bench_pca.sh (the PCA stage on a
 * 1-megapixel view of 44 light images, issue 5):
 *   bench_pca fit CAPTURE_SET_DIR [ALPHA.exr]   pca_run as the stage runs it
 *       (silhouette channel S of ALPHA.exr as the mask), then the figures:
 *       blocks, blocks over the bound, mean k, compression, seconds, the band
 *       (rows, MiB: the memory bound), bands read, blocks redone; and relight,
 *       the largest difference between relighting in coefficient space (eq. 6,
 *       pca_relight) and reconstruct-then-relight (sum_j w_j pca_reconstruct(j)),
 *       relative to the largest relit value, over 3 seeded random weightings
 *   bench_pca relight PCA.bin   the relight check alone on a stored model
 * Output: one "key value" per line. Without arguments (as run-bench.sh runs
 * every bench_* binary) it only says so: the table comes from bench_pca.sh.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "lib/capture_set.h"
#include "lib/exrio.h"
#include "lib/rng.h"
#include "workers/fitio.h"
#include "workers/pca.h"

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int fail(const char *what, int rc, const struct vt_err *e)
{
	fprintf(stderr, "bench_pca: %s: %s\n", what, vt_err_msg(e, rc));
	return 1;
}

/* Largest |coefficient-space - reconstruct-then-relight| / largest |relit|. */
static int relight_check(const struct pca_model *m, double *worst_out)
{
	struct vt_err err = { "" };
	size_t n = m->n_images, npx = (size_t)m->width * m->height * 3;
	double *w = malloc(3 * n * sizeof(double)), *ref = malloc(npx * sizeof(double));
	struct rng r;
	int rc = 0;
	*worst_out = 0;
	if (!w || !ref) {
		free(w);
		free(ref);
		return fail("relight", -12, &err);
	}
	rng_seed(&r, 6);
	for (int trial = 0; trial < 3 && !rc; trial++) {
		struct vt_image out = { 0 }, rec = { 0 };
		for (size_t j = 0; j < 3 * n; j++)
			w[j] = rng_uniform(&r);
		if ((rc = pca_relight(m, w, &out, &err)))
			return fail("pca_relight", rc, &err);
		memset(ref, 0, npx * sizeof(double));
		for (size_t j = 0; j < n; j++) {
			if ((rc = pca_reconstruct(m, j, &rec, &err)))
				return fail("pca_reconstruct", rc, &err);
			for (size_t i = 0; i < npx; i++)
				ref[i] += w[3 * j + i % 3] * rec.data[i];
			img_free(&rec);
		}
		double worst = 0, scale = 0;
		for (size_t i = 0; i < npx; i++)
			scale = fmax(scale, fabs(ref[i]));
		for (size_t i = 0; i < npx; i++)
			worst = fmax(worst, fabs(out.data[i] - ref[i]) / (scale > 0 ? scale : 1));
		*worst_out = fmax(*worst_out, worst);
		img_free(&out);
	}
	free(w);
	free(ref);
	return 0;
}

static int cmd_fit(const char *dir, const char *alpha_path)
{
	struct vt_err err = { "" };
	struct capture_set cs;
	struct vt_image alpha = { 0 }, mask = { 0 };
	struct pca_model m;
	int rc;
	if ((rc = cs_load(dir, &cs, &err)))
		return fail(dir, rc, &err);
	if (alpha_path) {
		if ((rc = fitio_read_alpha(alpha_path, &alpha, &err)) ||
		    (rc = img_alloc(&mask, alpha.width, alpha.height, 1, &err)))
			return fail(alpha_path, rc, &err);
		for (size_t p = 0; p < alpha.width * alpha.height; p++)
			mask.data[p] = alpha.data[2 * p + 1];
	}
	double t0 = now_s();
	if ((rc = pca_run(&cs, alpha_path ? &mask : NULL, NULL, &m, &err)))
		return fail("pca_run", rc, &err);
	double t1 = now_s();
	size_t over = 0;
	for (size_t b = 0; b < m.n_blocks; b++)
		over += m.block[b].rms_error > m.rms_bound * (1 + 1e-6);
	printf("size %ux%u\nimages %u\nblocks %zu\nover %zu\nmean_k %.3f\ncompression %.2f\n"
	       "rms %.4g\nbound %.4g\nseconds %.3f\nband_rows %zu\nband_mib %.1f\n"
	       "whole_images_mib %.1f\nband_reads %zu\nredone %zu\n",
	       m.width, m.height, m.n_images, m.n_blocks, over, pca_mean_k(&m),
	       pca_compression_ratio(&m), m.rms_error, m.rms_bound, t1 - t0, m.band_rows,
	       (double)m.band_bytes / 1048576.0,
	       (double)m.n_images * m.width * m.height * 3 * sizeof(float) / 1048576.0, m.band_reads,
	       m.n_redone);
	double worst;
	if (!(rc = relight_check(&m, &worst)))
		printf("relight %.3g\n", worst);
	pca_free(&m);
	img_free(&alpha);
	img_free(&mask);
	cs_free(&cs);
	return rc;
}

int main(int argc, char **argv)
{
	if ((argc == 3 || argc == 4) && !strcmp(argv[1], "fit"))
		return cmd_fit(argv[2], argc == 4 ? argv[3] : NULL);
	if (argc == 3 && !strcmp(argv[1], "relight")) {
		struct vt_err err = { "" };
		struct pca_model m;
		double worst;
		int rc = pca_read(argv[2], &m, &err);
		if (rc)
			return fail(argv[2], rc, &err);
		rc = relight_check(&m, &worst);
		if (!rc)
			printf("relight %.3g\n", worst);
		pca_free(&m);
		return rc;
	}
	if (argc <= 2) {
		printf("bench_pca: helper of tests/bench/bench_pca.sh (run that script)\n");
		return 0;
	}
	fprintf(stderr, "usage: bench_pca fit CAPTURE_SET_DIR [ALPHA.exr] | relight PCA.bin\n");
	return 2;
}
