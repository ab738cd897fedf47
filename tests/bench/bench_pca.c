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
 *   bench_pca noise CS ALPHA.exr CS2 [CS3 CS4]   PCA against capture noise
 *       (tests/bench/bench_pca_noise.sh): CS, CS2 (CS3, CS4) the same captures
 *       traced with independent seeds (CS3 and CS4 give the per-pixel noise
 *       variance for the noise floor, else CS and CS2), PCA_HI=DIR optionally
 *       the same at more samples per pixel; fits CS
 *       (silhouette mask) and prints k and the RMS error against the data and
 *       against the truth (estimated with CS2: E|R - CS2|^2 = |R - T|^2 +
 *       sigma^2), fixed-k truncations, the noise-floor rule, a one-capture
 *       noise estimate (median singular value), the spectra of the blocks
 *       with the largest k (PCA_SHOW, default 4) against those of the pure
 *       noise and the signal's cross spectrum, and one "summary" line;
 *       PCA_RMS overrides the 1 % bound
 * Output: one "key value" per line. Without arguments (as run-bench.sh runs
 * every bench_* binary) it only says so: the table comes from bench_pca.sh.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <lapacke.h>

#include "lib/capture_set.h"
#include "lib/exrio.h"
#include "lib/monoclock.h"
#include "lib/rng.h"
#include "workers/fitio.h"
#include "workers/pca.h"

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
	double t0 = mono_s();
	if ((rc = pca_run(&cs, alpha_path ? &mask : NULL, NULL, &m, &err)))
		return fail("pca_run", rc, &err);
	double t1 = mono_s();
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


static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* ---- noise study: k and error against independent / converged captures ---- */

struct lightset {
	size_t n;
	struct vt_image *img;
	int *light;
	double *rot;
};

static void ls_free(struct lightset *s)
{
	for (size_t j = 0; s->img && j < s->n; j++)
		img_free(&s->img[j]);
	free(s->img);
	free(s->light);
	free(s->rot);
	memset(s, 0, sizeof(*s));
}

static int ls_load(const char *dir, struct lightset *s)
{
	struct vt_err err = { "" };
	struct capture_set cs;
	size_t *idx = NULL;
	int rc;
	memset(s, 0, sizeof(*s));
	if ((rc = cs_load(dir, &cs, &err)))
		return fail(dir, rc, &err);
	s->n = cs_select(&cs, CS_LIGHT, &idx);
	s->img = calloc(s->n ? s->n : 1, sizeof(*s->img));
	s->light = calloc(s->n ? s->n : 1, sizeof(int));
	s->rot = calloc(s->n ? s->n : 1, sizeof(double));
	for (size_t j = 0; j < s->n && !rc; j++) {
		const struct cs_image *im = &cs.image[idx[j]];
		s->light[j] = im->light;
		s->rot[j] = im->rotation_deg;
		if ((rc = cs_read_image(&cs, im, &s->img[j], &err)))
			fail(im->file, rc, &err);
	}
	free(idx);
	cs_free(&cs);
	return rc ? 1 : 0;
}

/* per stored value of model m: sum of squares of (a - b) and count, optionally object pixels only */
static void sse_blocks(const struct pca_model *m, const struct lightset *a, const struct vt_image *ra,
		       const struct lightset *b, const struct vt_image *mask, double *sse, double *cnt,
		       double *sum)
{
	*sse = *cnt = 0;
	if (sum)
		*sum = 0;
	for (size_t j = 0; j < m->n_images; j++)
		for (size_t q = 0; q < m->n_blocks; q++) {
			const struct pca_block *bl = &m->block[q];
			for (size_t y = bl->by * 8; y < bl->by * 8 + 8 && y < m->height; y++)
				for (size_t x = bl->bx * 8; x < bl->bx * 8 + 8 && x < m->width; x++) {
					if (mask && !(img_px(mask, x, y)[0] > 0.5f))
						continue;
					const float *pa = ra ? img_px(&ra[j], x, y) : img_px(&a->img[j], x, y);
					const float *pb = img_px(&b->img[j], x, y);
					for (int c = 0; c < 3; c++) {
						double d = (double)pa[c] - pb[c];
						*sse += d * d;
						*cnt += 1;
						if (sum)
							*sum += pb[c];
					}
				}
		}
}

/*
 * Block (bx, by) of s as a 192 x n column-major matrix (column j = image j,
 * zero beyond the image), minus s2 scaled by sqrt(scale2) if s2, each row
 * centred over the images.
 */
static void centred_block(const struct lightset *s, const struct lightset *s2, double scale2,
			  size_t bx, size_t by, double *a)
{
	size_t n = s->n, W = s->img[0].width, H = s->img[0].height;
	for (size_t j = 0; j < n; j++)
		for (size_t y = 0; y < 8; y++)
			for (size_t x = 0; x < 8; x++)
				for (int c = 0; c < 3; c++) {
					size_t px = bx * 8 + x, py = by * 8 + y;
					double v = 0;
					if (px < W && py < H) {
						v = img_px(&s->img[j], px, py)[c];
						if (s2)
							v = (v - img_px(&s2->img[j], px, py)[c]) * sqrt(scale2);
					}
					a[j * PCA_DIM + (y * 8 + x) * 3 + c] = v;
				}
	for (size_t r = 0; r < PCA_DIM; r++) {
		double mu = 0;
		for (size_t j = 0; j < n; j++)
			mu += a[j * PCA_DIM + r];
		mu /= (double)n;
		for (size_t j = 0; j < n; j++)
			a[j * PCA_DIM + r] -= mu;
	}
}

/* singular values^2 / (192 n) of block (bx, by) of s (centred over the images), descending */
static void block_spectrum(const struct lightset *s, const struct lightset *s2, double scale2,
			   size_t bx, size_t by, double *out)
{
	size_t n = s->n;
	double *a = calloc(PCA_DIM * n, sizeof(double)), sv[PCA_DIM], superb[PCA_DIM];
	if (!a) {
		fprintf(stderr, "bench_pca: out of memory\n");
		exit(1);
	}
	centred_block(s, s2, scale2, bx, by, a);
	size_t r = n < PCA_DIM ? n : PCA_DIM;
	LAPACKE_dgesvd(LAPACK_COL_MAJOR, 'N', 'N', PCA_DIM, (lapack_int)n, a, PCA_DIM, sv, NULL, 1,
		       NULL, 1, superb);
	for (size_t i = 0; i < r; i++)
		out[i] = sv[i] * sv[i] / (double)(PCA_DIM * n);
	free(a);
}


/*
 * The signal spectrum of block (bx, by) from two independent realisations a, b
 * of the same captures: the eigenvalues of the symmetrised cross-Gram matrix
 * (A^T B + B^T A) / 2 of the centred blocks, whose expectation is S^T S (the
 * noise of a and b is independent and zero-mean), / (192 n), descending; they
 * may be negative where there is no signal.
 */
static void cross_spectrum(const struct lightset *a, const struct lightset *b, size_t bx, size_t by,
			   double *out)
{
	size_t n = a->n;
	double *xa = calloc(PCA_DIM * n, sizeof(double)), *xb = calloc(PCA_DIM * n, sizeof(double));
	double *g = calloc(n * n, sizeof(double)), *ev = calloc(n, sizeof(double));
	if (!xa || !xb || !g || !ev) {
		fprintf(stderr, "bench_pca: out of memory\n");
		exit(1);
	}
	centred_block(a, NULL, 0, bx, by, xa);
	centred_block(b, NULL, 0, bx, by, xb);
	for (size_t i = 0; i < n; i++)
		for (size_t j = 0; j < n; j++) {
			double s = 0;
			for (size_t r = 0; r < PCA_DIM; r++)
				s += xa[i * PCA_DIM + r] * xb[j * PCA_DIM + r] +
				     xb[i * PCA_DIM + r] * xa[j * PCA_DIM + r];
			g[j * n + i] = 0.5 * s;
		}
	LAPACKE_dsyev(LAPACK_COL_MAJOR, 'N', 'L', (lapack_int)n, g, (lapack_int)n, ev);
	for (size_t i = 0; i < n; i++)
		out[i] = ev[n - 1 - i] / (double)(PCA_DIM * n);
	free(xa);
	free(xb);
	free(g);
	free(ev);
}


/*
 * Error against truth of fixed-k truncations of a full fit of a, measured
 * against the independent realisation b: E|R_k(a) - b|^2 = |R_k(a) - T|^2 +
 * sigma^2 (b's noise independent of R_k(a)), so the truth's RMS is
 * sqrt(mse_b - sigma2). Also the noise-floor rule: per block the smallest k
 * whose RMS against a is within max(B, that block's noise sigma).
 */
/* the figures of one noise study, printed as one "summary" line at the end */
static struct {
	double sigma_pct, k, data_pct, truth_pct, k0_truth_pct, fk, fdata_pct, ftruth_pct, gd_data,
		gd_noise;
	size_t blocks, fover;
} sum_;

static void truncation_table(const struct lightset *a, const struct lightset *b,
			     const struct vt_image *mask, double rms_rel)
{
	struct vt_err err = { "" };
	struct pca_opts o;
	struct pca_model m;
	pca_opts_default(&o);
	o.rms_rel = 1e-9; /* every component */
	if (pca_fit(a->img, a->n, a->light, a->rot, mask, &o, &m, &err)) {
		fail("pca_fit", -1, &err);
		return;
	}
	size_t n = a->n, W = m.width, H = m.height, K = n;
	double *sse_b = calloc(K + 1, sizeof(double)), *sse_a = calloc(K + 1, sizeof(double));
	double sum = 0, cnt = 0, nse = 0, nfloor_k = 0, floor_b = 0, floor_a = 0, bound_k = 0;
	double *eb = calloc(K + 1, sizeof(double)), *ea = calloc(K + 1, sizeof(double));
	double *d = malloc(PCA_DIM * sizeof(double)), *da = malloc(PCA_DIM * sizeof(double));
	for (size_t q = 0; q < m.n_blocks; q++) { /* first pass: the mean radiance */
		const struct pca_block *bl = &m.block[q];
		for (size_t j = 0; j < n; j++)
			for (size_t r = 0; r < PCA_DIM; r++) {
				size_t px = bl->bx * 8 + (r / 3) % 8, py = bl->by * 8 + r / 24;
				if (px < W && py < H)
					sum += img_px(&a->img[j], px, py)[r % 3], cnt++;
			}
	}
	double B = rms_rel * sum / cnt;
	for (size_t q = 0; q < m.n_blocks; q++) {
		const struct pca_block *bl = &m.block[q];
		double bn = 0, bc = 0;
		memset(eb, 0, (K + 1) * sizeof(double));
		memset(ea, 0, (K + 1) * sizeof(double));
		for (size_t j = 0; j < n; j++) {
			for (size_t r = 0; r < PCA_DIM; r++) {
				size_t px = bl->bx * 8 + (r / 3) % 8, py = bl->by * 8 + r / 24;
				bool in = px < W && py < H;
				double vb = in ? img_px(&b->img[j], px, py)[r % 3] : 0;
				double va = in ? img_px(&a->img[j], px, py)[r % 3] : 0;
				d[r] = bl->mean[r] - vb;
				da[r] = bl->mean[r] - va;
				if (in)
					bn += (va - vb) * (va - vb), bc++;
			}
			for (size_t k = 0; k <= K; k++) {
				if (k > 0 && k <= bl->k)
					for (size_t r = 0; r < PCA_DIM; r++) {
						double c = (double)bl->coef[j * bl->k + k - 1] * bl->pc[(k - 1) * PCA_DIM + r];
						d[r] += c;
						da[r] += c;
					}
				for (size_t r = 0; r < PCA_DIM; r++)
					eb[k] += d[r] * d[r], ea[k] += da[r] * da[r];
			}
		}
		for (size_t k = 0; k <= K; k++)
			sse_b[k] += eb[k], sse_a[k] += ea[k];
		nse += bn;
		/* the block's noise variance per value, and the rules */
		double s2 = bc ? bn / bc / 2 : 0, vals = (double)PCA_DIM * n;
		double fl = fmax(B * B, s2);
		size_t kf = 0, kb = 0;
		while (kf < K && ea[kf] > fl * vals)
			kf++;
		while (kb < K && ea[kb] > B * B * vals * (1 + 1e-9))
			kb++;
		nfloor_k += (double)kf, bound_k += (double)kb;
		floor_b += eb[kf], floor_a += ea[kf];
	}
	double vals = (double)m.n_blocks * PCA_DIM * n, sigma2 = nse / cnt / 2;
	printf("truncations (all blocks the same k; RMS as %% of the mean radiance %.4g; noise sigma %.3g %%):\n",
	       sum / cnt, 100 * sqrt(sigma2) / (sum / cnt));
	printf("| k | RMS vs data | RMS vs truth (seed-2 estimate) |\n| ---: | ---: | ---: |\n");
	for (size_t k = 0; k <= K; k++)
		if (k <= 8 || k % 4 == 0 || k == K)
			printf("| %zu | %.3g %% | %.3g %% |\n", k, 100 * sqrt(sse_a[k] / vals) / (sum / cnt),
			       100 * sqrt(fmax(sse_b[k] / vals - sigma2, 0)) / (sum / cnt));
	sum_.k0_truth_pct = 100 * sqrt(fmax(sse_b[0] / vals - sigma2, 0)) / (sum / cnt);
	printf("bound rule (per block, as pca): mean k %.3f\n", bound_k / (double)m.n_blocks);
	printf("noise-floor rule (per block RMS <= max(B, its noise sigma)): mean k %.3f, RMS vs data %.3g %%, "
	       "vs truth %.3g %%\n", nfloor_k / (double)m.n_blocks, 100 * sqrt(floor_a / vals) / (sum / cnt),
	       100 * sqrt(fmax(floor_b / vals - sigma2, 0)) / (sum / cnt));
	free(sse_b);
	free(sse_a);
	free(eb);
	free(ea);
	free(d);
	free(da);
	pca_free(&m);
}

/* bench_pca noise CS ALPHA CS2 [CS3 CS4]: see the file comment. */
static int cmd_noise(int argc, char **argv)
{
	struct vt_err err = { "" };
	struct lightset A, A2, HI = { 0 }, AV, V3 = { 0 }, V4 = { 0 };
	struct vt_image alpha = { 0 }, mask = { 0 };
	int rc;
	const char *hi_dir = getenv("PCA_HI");
	bool hi = hi_dir && *hi_dir, v34 = argc == 7;
	double rms_rel = getenv("PCA_RMS") ? atof(getenv("PCA_RMS")) : 0.01;
	if (ls_load(argv[2], &A) || ls_load(argv[4], &A2) || (hi && ls_load(hi_dir, &HI)) ||
	    (v34 && (ls_load(argv[5], &V3) || ls_load(argv[6], &V4))))
		return 1;
	if (A.n != A2.n || (hi && HI.n != A.n) || (v34 && (V3.n != A.n || V4.n != A.n)))
		return fail("noise: light image counts differ", -VT_EFORMAT, NULL);
	if ((rc = fitio_read_alpha(argv[3], &alpha, &err)) ||
	    (rc = img_alloc(&mask, alpha.width, alpha.height, 1, &err)))
		return fail(argv[3], rc, &err);
	for (size_t p = 0; p < alpha.width * alpha.height; p++)
		mask.data[p] = alpha.data[2 * p + 1];
	/* the average of the two seeds: half the noise variance */
	AV.n = A.n;
	AV.img = calloc(A.n, sizeof(*AV.img));
	AV.light = A.light, AV.rot = A.rot;
	for (size_t j = 0; j < A.n; j++) {
		img_alloc(&AV.img[j], A.img[j].width, A.img[j].height, 3, NULL);
		for (size_t i = 0; i < img_count(&AV.img[j]); i++)
			AV.img[j].data[i] = 0.5f * (A.img[j].data[i] + A2.img[j].data[i]);
	}
	struct { const char *name; struct lightset *s; } sets[4] = {
		{ "seed1", &A }, { "seed2", &A2 }, { "mean12", &AV }, { "hi", &HI } };
	struct pca_opts o;
	pca_opts_default(&o);
	o.rms_rel = rms_rel;
	struct pca_model m1 = { 0 };
	for (int si = 0; si < (hi ? 4 : 3); si++) {
		struct pca_model m;
		if ((rc = pca_fit(sets[si].s->img, A.n, A.light, A.rot, &mask, &o, &m, &err)))
			return fail("pca_fit", rc, &err);
		size_t over = 0;
		for (size_t b = 0; b < m.n_blocks; b++)
			over += m.block[b].rms_error > m.rms_bound * (1 + 1e-6);
		printf("fit %s: blocks %zu images %u mean_k %.3f over %zu mean_radiance %.5g bound %.4g "
		       "rms_vs_data %.4g compression %.2f\n",
		       sets[si].name, m.n_blocks, m.n_images, pca_mean_k(&m), over, m.mean_radiance,
		       m.rms_bound, m.rms_error, pca_compression_ratio(&m));
		if (si == 0)
			m1 = m;
		else
			pca_free(&m);
	}
	/* errors of the seed-1 fit: against its data, the independent seed, the hi-spp set */
	struct vt_image *rec = calloc(A.n, sizeof(*rec));
	for (size_t j = 0; j < A.n; j++)
		if ((rc = pca_reconstruct(&m1, j, &rec[j], &err)))
			return fail("pca_reconstruct", rc, &err);
	for (int obj = 0; obj < 2; obj++) {
		const struct vt_image *mk = obj ? &mask : NULL;
		double sse, cnt, sum, nse, ncnt;
		sse_blocks(&m1, &A, NULL, &A2, mk, &nse, &ncnt, NULL);
		double sigma2 = nse / ncnt / 2; /* per-value noise variance of one seed */
		sse_blocks(&m1, &A, rec, &A, mk, &sse, &cnt, &sum);
		double mean = sum / cnt;
		printf("%s: values %.0f mean_radiance %.5g bound(1%% of it) %.4g noise_sigma %.4g (%.2f %% of mean)\n",
		       obj ? "object pixels" : "stored blocks", cnt, mean, rms_rel * mean, sqrt(sigma2),
		       100 * sqrt(sigma2) / mean);
		printf("  rms fit-vs-data(seed1) %.4g\n", sqrt(sse / cnt));
		if (!obj)
			sum_.sigma_pct = 100 * sqrt(sigma2) / mean,
			sum_.data_pct = 100 * m1.rms_error / m1.mean_radiance;
		sse_blocks(&m1, &A, rec, &A2, mk, &sse, &cnt, NULL);
		if (!obj)
			sum_.truth_pct = 100 * sqrt(fmax(sse / cnt - sigma2, 0)) / mean;
		printf("  rms fit-vs-seed2 %.4g -> vs truth (unbiased: minus seed2 noise) %.4g\n",
		       sqrt(sse / cnt), sqrt(fmax(sse / cnt - sigma2, 0)));
		if (hi) {
			sse_blocks(&m1, &A, rec, &HI, mk, &sse, &cnt, NULL);
			double ds, dc;
			sse_blocks(&m1, &A, NULL, &HI, mk, &ds, &dc, NULL);
			printf("  rms fit-vs-hi %.4g, data(seed1)-vs-hi %.4g\n", sqrt(sse / cnt), sqrt(ds / dc));
		}
	}
	truncation_table(&A, &A2, &mask, rms_rel);
	{ /* pca with the noise floor at the measured sigma (one value for the view) */
		double nse, ncnt;
		sse_blocks(&m1, &A, NULL, &A2, NULL, &nse, &ncnt, NULL);
		double sigma2 = nse / ncnt / 2, sse, cnt;
		struct pca_model mf;
		struct pca_opts of = o;
		/* the per-pixel noise variance: mean over the images of (x - y)^2 / 2, x
		 * and y seeds 3 and 4 if given (then independent of the fit and of
		 * seed 2, the truth estimate), else seeds 1 and 2 */
		struct vt_image var;
		const struct lightset *vx = v34 ? &V3 : &A, *vy = v34 ? &V4 : &A2;
		img_alloc(&var, A.img[0].width, A.img[0].height, 3, NULL);
		for (size_t j = 0; j < A.n; j++)
			for (size_t i = 0; i < img_count(&var); i++) {
				double dd = (double)vx->img[j].data[i] - vy->img[j].data[i];
				var.data[i] += (float)(dd * dd / 2 / (double)A.n);
			}
		printf("noise variance image from %s\n", v34 ? "seeds 3 and 4" : "seeds 1 and 2");
		for (int g = 0; g < 3; g++) {
			static const char *const gname[3] = { "one sigma for the view, per block",
							      "per-pixel variance, per block",
							      "per-pixel variance, global" };
			of.noise_rms = g == 0 ? sqrt(sigma2) : 0;
			of.noise_var = g ? &var : NULL;
			of.global_budget = g == 2;
			if ((rc = pca_fit(A.img, A.n, A.light, A.rot, &mask, &of, &mf, &err)))
				return fail("pca_fit", rc, &err);
			struct vt_image *rf = calloc(A.n, sizeof(*rf));
			for (size_t j = 0; j < A.n; j++)
				pca_reconstruct(&mf, j, &rf[j], NULL);
			size_t over = 0;
			for (size_t b = 0; b < mf.n_blocks; b++)
				over += mf.block[b].rms_error > mf.rms_bound * (1 + 1e-6);
			sse_blocks(&mf, &A, rf, &A2, NULL, &sse, &cnt, NULL);
			printf("pca noise floor (%s; RMS %.4g): mean k %.3f, %zu of %zu blocks over the bound, "
			       "RMS vs data %.3g %% of the mean, vs truth %.3g %%, compression %.2f\n",
			       gname[g], mf.noise_rms, pca_mean_k(&mf), over, mf.n_blocks,
			       100 * mf.rms_error / mf.mean_radiance,
			       100 * sqrt(fmax(sse / cnt - sigma2, 0)) / mf.mean_radiance,
			       pca_compression_ratio(&mf));
			if (g == 1) {
				sum_.fk = pca_mean_k(&mf), sum_.fover = over;
				sum_.fdata_pct = 100 * mf.rms_error / mf.mean_radiance;
				sum_.ftruth_pct = 100 * sqrt(fmax(sse / cnt - sigma2, 0)) / mf.mean_radiance;
			}
			for (size_t j = 0; j < A.n; j++)
				img_free(&rf[j]);
			free(rf);
			pca_free(&mf);
		}
		img_free(&var);
	}
	{ /* a noise estimate from one capture: Gavish-Donoho's hard threshold at
	   * omega(beta) x the median singular value (white noise: nothing above it) */
		size_t rr = A.n - 1 < PCA_DIM ? A.n - 1 : PCA_DIM; /* centred: rank <= n - 1 */
		double beta = (double)rr / PCA_DIM;
		double om = 0.56 * beta * beta * beta - 0.95 * beta * beta + 1.82 * beta + 1.43;
		double kd = 0, kn = 0;
		double *sp2 = malloc(A.n * sizeof(double));
		double *ratio = malloc((m1.n_blocks ? m1.n_blocks : 1) * sizeof(double));
		size_t nratio = 0;
		for (size_t b = 0; b < m1.n_blocks; b++)
			for (int v = 0; v < 2; v++) {
				block_spectrum(&A, v ? &A2 : NULL, 0.5, m1.block[b].bx, m1.block[b].by, sp2);
				double med = sqrt(sp2[rr / 2]); /* descending: the median of rr values */
				size_t k = 0;
				while (k < rr && med > 0 && sqrt(sp2[k]) > om * med)
					k++;
				if (v) {
					kn += (double)k;
					size_t lo = rr; /* the smallest of the values above round-off */
					while (lo > 1 && !(sp2[lo - 1] > 1e-9 * sp2[0]))
						lo--;
					ratio[nratio++] = sp2[lo - 1] > 0 ? sp2[0] / sp2[lo - 1] : 1;
				} else {
					kd += (double)k;
				}
			}
		double mp = pow((1 + sqrt(beta)) / (1 - sqrt(beta)), 2);
		qsort(ratio, nratio, sizeof(double), cmp_dbl);
		double spread = nratio ? ratio[nratio / 2] : 0;
		free(ratio);
		printf("median-singular-value threshold (omega %.3f): mean k of the data %.2f, of the pure "
		       "noise (seed1 - seed2)/sqrt2 %.2f (white noise: 0); pure noise's energy spread, largest / "
		       "smallest component, median over blocks %.3g (Marchenko-Pastur, white noise: %.3g)\n",
		       om, kd / (double)m1.n_blocks, kn / (double)m1.n_blocks, spread, mp);
		sum_.gd_data = kd / (double)m1.n_blocks, sum_.gd_noise = kn / (double)m1.n_blocks;
		free(sp2);
	}
	/* spectra of the blocks with the largest k */
	size_t nshow = getenv("PCA_SHOW") ? (size_t)atol(getenv("PCA_SHOW")) : 4;
	size_t r = A.n < PCA_DIM ? A.n : PCA_DIM;
	double B2 = m1.rms_bound * m1.rms_bound;
	double *sp = malloc(A.n * sizeof(double));
	bool *shown = calloc(m1.n_blocks, 1);
	/* k histogram */
	size_t hist[PCA_DIM + 1] = { 0 };
	for (size_t b = 0; b < m1.n_blocks; b++)
		hist[m1.block[b].k]++;
	printf("k histogram (seed1):");
	for (size_t k = 0; k <= r; k++)
		printf(" %zu:%zu", k, hist[k]);
	printf("\n");
	{ /* the signal's rank per block from the cross spectrum (values per block: 192 n) */
		double *cs = malloc(A.n * sizeof(double)), ksum = 0;
		size_t shist[PCA_DIM + 1] = { 0 };
		for (size_t b = 0; b < m1.n_blocks; b++) {
			cross_spectrum(&A, &A2, m1.block[b].bx, m1.block[b].by, cs);
			double tail = 0;
			size_t k = A.n;
			while (k > 0 && tail + cs[k - 1] <= B2)
				tail += cs[--k];
			shist[k]++;
			ksum += (double)k;
		}
		printf("signal k (cross spectrum of seed1 x seed2, same bound): mean %.3f, histogram:",
		       ksum / (double)m1.n_blocks);
		for (size_t k = 0; k <= A.n; k++)
			printf(" %zu:%zu", k, shist[k]);
		printf("\n");
		free(cs);
	}
	for (size_t t = 0; t < nshow && t < m1.n_blocks; t++) {
		size_t best = 0;
		uint32_t bk = 0;
		bool any = false;
		for (size_t b = 0; b < m1.n_blocks; b++)
			if (!shown[b] && (!any || m1.block[b].k > bk ||
					  (m1.block[b].k == bk && (t & 1) && b > best)))
				best = b, bk = m1.block[b].k, any = true;
		shown[best] = true;
		const struct pca_block *bl = &m1.block[best];
		size_t objpx = 0;
		for (size_t y = bl->by * 8; y < bl->by * 8 + 8 && y < mask.height; y++)
			for (size_t x = bl->bx * 8; x < bl->bx * 8 + 8 && x < mask.width; x++)
				objpx += img_px(&mask, x, y)[0] > 0.5f;
		printf("block (%u,%u) k %u, %zu object px; per-component energy / B^2 (s_i^2/(192n)/B^2):\n",
		       bl->bx, bl->by, bl->k, objpx);
		const char *nm[5] = { "seed1", "noise", "signal", "hi", "hi-seed1" };
		for (int v = 0; v < (hi ? 5 : 3); v++) {
			if (v == 2)
				cross_spectrum(&A, &A2, bl->bx, bl->by, sp);
			else if (v == 0)
				block_spectrum(&A, NULL, 0, bl->bx, bl->by, sp);
			else if (v == 1)
				block_spectrum(&A, &A2, 0.5, bl->bx, bl->by, sp);
			else if (v == 3)
				block_spectrum(&HI, NULL, 0, bl->bx, bl->by, sp);
			else
				block_spectrum(&A, &HI, 1, bl->bx, bl->by, sp);
			printf("  %-8s", nm[v]);
			double tail = 0;
			for (size_t i = 0; i < r; i++)
				tail += sp[i];
			for (size_t i = 0; i < r; i++)
				printf(" %.3g", sp[i] / B2);
			printf("   (total %.3g)\n", tail / B2);
		}
	}
	free(sp);
	free(shown);
	sum_.k = pca_mean_k(&m1), sum_.blocks = m1.n_blocks;
	printf("summary images %zu blocks %zu sigma_pct %.4g k %.3f data_pct %.3g truth_pct %.4g "
	       "k0_truth_pct %.4g floor_k %.3f floor_over %zu floor_data_pct %.4g floor_truth_pct %.4g "
	       "gd_k_data %.2f gd_k_noise %.2f\n",
	       A.n, sum_.blocks, sum_.sigma_pct, sum_.k, sum_.data_pct, sum_.truth_pct,
	       sum_.k0_truth_pct, sum_.fk, sum_.fover, sum_.fdata_pct, sum_.ftruth_pct, sum_.gd_data,
	       sum_.gd_noise);
	for (size_t j = 0; j < A.n; j++)
		img_free(&rec[j]);
	free(rec);
	pca_free(&m1);
	for (size_t j = 0; j < AV.n; j++)
		img_free(&AV.img[j]);
	free(AV.img);
	ls_free(&A);
	ls_free(&A2);
	ls_free(&HI);
	ls_free(&V3);
	ls_free(&V4);
	img_free(&alpha);
	img_free(&mask);
	return 0;
}

int main(int argc, char **argv)
{
	if ((argc == 5 || argc == 7) && !strcmp(argv[1], "noise"))
		return cmd_noise(argc, argv);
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
	fprintf(stderr, "usage: bench_pca fit CAPTURE_SET_DIR [ALPHA.exr] | relight PCA.bin | "
			"noise CS ALPHA.exr CS2 [CS3 CS4]\n");
	return 2;
}
