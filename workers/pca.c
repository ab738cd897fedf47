#include "workers/pca.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <cblas.h>
#include <lapacke.h>

#include "lib/blasthreads.h"
#include "lib/exrio.h"
#include "lib/parallel.h"
#include "workers/hdr.h"

void pca_opts_default(struct pca_opts *o)
{
	o->rms_rel = 0.01;
	o->noise_rms = 0;
	o->noise_var = NULL;
	o->noise_from_captures = true;
	o->global_budget = false;
	o->threads = 0;
}

/* ---- per-thread SVD workspace ------------------------------------------- */

struct svd_ws {
	size_t n, r;
	double *a, *copy, *s, *u, *vt, *work;
	lapack_int *iwork;
	lapack_int lwork, lwork_n;
	/* the Gram path (n <= 192): G = A^T A (n x n), its eigenvalues ev */
	double *g, *ev, *gwork;
	lapack_int *giwork;
	lapack_int glwork, gliwork;
	bool gram_failed;       /* this block fell back to the SVD */
};

static void ws_free(struct svd_ws *w)
{
	free(w->a);
	free(w->copy);
	free(w->s);
	free(w->u);
	free(w->vt);
	free(w->work);
	free(w->iwork);
	free(w->g);
	free(w->ev);
	free(w->gwork);
	free(w->giwork);
	memset(w, 0, sizeof(*w));
}

static int ws_init(struct svd_ws *w, size_t n)
{
	lapack_int m = PCA_DIM, nn = (lapack_int)n, r = (lapack_int)(n < PCA_DIM ? n : PCA_DIM);
	double q1 = 0, q2 = 0, q3 = 0;
	memset(w, 0, sizeof(*w));
	w->n = n;
	w->r = (size_t)r;
	w->a = malloc(PCA_DIM * n * sizeof(double));
	w->copy = malloc(PCA_DIM * n * sizeof(double));
	w->s = malloc((size_t)r * sizeof(double));
	w->u = malloc(PCA_DIM * (size_t)r * sizeof(double));
	w->vt = malloc((size_t)r * n * sizeof(double));
	w->iwork = malloc(8 * (size_t)r * sizeof(lapack_int));
	if (!w->a || !w->copy || !w->s || !w->u || !w->vt || !w->iwork)
		goto fail;
	/* workspace queries (lwork = -1) for every job this worker runs */
	if (LAPACKE_dgesdd_work(LAPACK_COL_MAJOR, 'S', m, nn, w->a, m, w->s, w->u, m, w->vt, r, &q1,
				-1, w->iwork) ||
	    LAPACKE_dgesdd_work(LAPACK_COL_MAJOR, 'N', m, nn, w->a, m, w->s, w->u, m, w->vt, r, &q2,
				-1, w->iwork) ||
	    LAPACKE_dgesvd_work(LAPACK_COL_MAJOR, 'S', 'S', m, nn, w->a, m, w->s, w->u, m, w->vt, r,
				&q3, -1))
		goto fail;
	w->lwork = (lapack_int)fmax(fmax(q1, q2), q3) + 1;
	w->work = malloc((size_t)w->lwork * sizeof(double));
	if (!w->work)
		goto fail;
	if (n <= PCA_DIM) { /* eigen-decomposition of the n x n Gram matrix: dsyevd queries */
		double gq = 0;
		lapack_int giq = 0;
		w->g = malloc(n * n * sizeof(double));
		w->ev = malloc(n * sizeof(double));
		if (!w->g || !w->ev ||
		    LAPACKE_dsyevd_work(LAPACK_COL_MAJOR, 'V', 'L', nn, w->g, nn, w->ev, &gq, -1, &giq,
					-1))
			goto fail;
		w->glwork = (lapack_int)gq + 1;
		w->gliwork = giq + 1;
		w->gwork = malloc((size_t)w->glwork * sizeof(double));
		w->giwork = malloc((size_t)w->gliwork * sizeof(lapack_int));
		if (!w->gwork || !w->giwork)
			goto fail;
	}
	return 0;
fail:
	ws_free(w);
	return -ENOMEM;
}

/*
 * SVD of the block in w->a (192 x n, column-major); vectors if `vec`. dgesdd
 * first; if it does not converge (info > 0), dgesvd on a saved copy.
 */
static int svd(struct svd_ws *w, double *copy, bool vec)
{
	lapack_int m = PCA_DIM, n = (lapack_int)w->n, r = (lapack_int)w->r, info;
	memcpy(copy, w->a, PCA_DIM * w->n * sizeof(double));
	info = LAPACKE_dgesdd_work(LAPACK_COL_MAJOR, vec ? 'S' : 'N', m, n, w->a, m, w->s, w->u, m,
				   w->vt, r, w->work, w->lwork, w->iwork);
	if (info < 0)
		return -VT_ELIBRARY; /* our bug: a bad argument */
	if (info == 0)
		return 0;
	memcpy(w->a, copy, PCA_DIM * w->n * sizeof(double));
	info = LAPACKE_dgesvd_work(LAPACK_COL_MAJOR, vec ? 'S' : 'N', vec ? 'S' : 'N', m, n, w->a,
				   m, w->s, w->u, m, w->vt, r, w->work, w->lwork);
	if (info < 0)
		return -VT_ELIBRARY;
	return info ? -VT_ENUMERIC : 0;
}

/*
 * The decomposition of the centred block in w->a (192 x n): singular values
 * into w->s (descending), and with vec the first k left vectors into w->u
 * (192 x k, column-major) and right vectors into w->vt (vt[j * r + i] = v_i[j]).
 * n <= 192: from the Gram matrix G = A^T A (dsyrk, ~10x fewer flops than the
 * SVD): G = V diag(s^2) V^T (dsyevd), u_i = A v_i / s_i. The eigenvalues are
 * accurate to eps ||A||^2, far below any RMS budget, and the components kept
 * have s_i^2 above the budget, so they are orthonormal to ~eps s_0^2 / s_i^2.
 * Otherwise, or if dsyevd fails, the SVD (dgesdd, then dgesvd).
 */
static int decompose(struct svd_ws *w, bool vec)
{
	size_t n = w->n, r = w->r;
	if (!w->g)
		return svd(w, w->copy, vec);
	lapack_int nn = (lapack_int)n;
	cblas_dsyrk(CblasColMajor, CblasLower, CblasTrans, nn, PCA_DIM, 1.0, w->a, PCA_DIM, 0.0, w->g,
		    nn);
	lapack_int info = LAPACKE_dsyevd_work(LAPACK_COL_MAJOR, vec ? 'V' : 'N', 'L', nn, w->g, nn,
					      w->ev, w->gwork, w->glwork, w->giwork, w->gliwork);
	if (info) {
		if (info < 0)
			return -VT_ELIBRARY;
		w->gram_failed = true;
		return svd(w, w->copy, vec);
	}
	w->gram_failed = false;
	for (size_t i = 0; i < r; i++) /* ascending eigenvalues: s_i from the top */
		w->s[i] = sqrt(fmax(w->ev[n - 1 - i], 0));
	if (vec)
		for (size_t i = 0; i < r; i++) {
			const double *v = w->g + (n - 1 - i) * n; /* eigenvector, column n-1-i */
			for (size_t j = 0; j < n; j++)
				w->vt[j * r + i] = v[j];
		}
	return 0;
}

/* After decompose(w, true): the first k left vectors u_i = A v_i / s_i into w->u. */
static void left_vectors(struct svd_ws *w, size_t k)
{
	size_t n = w->n, r = w->r;
	if (!w->g || w->gram_failed) /* the SVD computed them */
		return;
	if (k > r)
		k = r;
	for (size_t i = 0; i < k; i++) { /* column by column: u_i does not depend on k */
		double inv = w->s[i] > 0 ? 1.0 / w->s[i] : 0;
		cblas_dgemv(CblasColMajor, CblasNoTrans, PCA_DIM, (blasint)n, inv, w->a, PCA_DIM,
			    w->vt + i, (blasint)r, 0.0, w->u + i * PCA_DIM, 1);
	}
}

/* ---- fitting --------------------------------------------------------------- */

/*
 * Where the light images come from: read(ctx, y0, rows, out) fills out with
 * rows [y0, y0 + rows) of every image (image j at out + j * rows * W * 3,
 * row-major RGB). band_rows is a multiple of PCA_BLOCK: the fit holds one band
 * of all n images at a time, never the whole images.
 */
struct source {
	size_t W, H, n, band_rows;
	int (*read)(void *ctx, size_t y0, size_t rows, float *out, struct vt_err *err);
	void *ctx;
};

struct fit_ctx {
	const struct source *src;
	size_t n, y0, rows;     /* the band in buf */
	const float *buf;
	struct pca_model *m;
	struct svd_ws *ws;      /* per thread */
	double **sv2;           /* per block: squared singular values (r) */
	double *bsum;           /* per block: sum of its values (pass 1) */
	size_t *count;          /* per block: values inside the image (per image) */
	size_t *kk;             /* per block: k to keep (pass 2) */
	size_t b0;              /* first block of the band */
	enum { M_VALUES, M_PROV, M_FINAL } mode;
	/* M_VALUES: singular values and sums; M_PROV: also the components for a
	 * provisional k (budget prov_b2 per value); M_FINAL: components for kk
	 * (only the blocks with redo[b] if redo) */
	double prov_b2, run_sum;
	size_t run_vals;
	const bool *redo;
	int rc;                 /* first failure */
	size_t bad_block;
	size_t passes_read;     /* bands read */
	size_t bad_image;       /* with rc -VT_ERANGE: the image with a non-finite value */
};

/*
 * Fill ws->a with block b's centred matrix from the band; mean into mean
 * (192); returns the values' sum, NAN if one is not finite (*bad_image: which).
 */
static double load_block(const struct fit_ctx *c, size_t b, struct svd_ws *w, double *mean,
			 size_t *bad_image)
{
	const struct pca_block *bl = &c->m->block[b];
	size_t W = c->m->width, H = c->m->height;
	double sum = 0;
	for (size_t r = 0; r < PCA_DIM; r++)
		mean[r] = 0;
	for (size_t j = 0; j < c->n; j++) {
		double *col = w->a + j * PCA_DIM;
		const float *im = c->buf + j * c->rows * W * 3;
		for (size_t y = 0; y < PCA_BLOCK; y++)
			for (size_t x = 0; x < PCA_BLOCK; x++) {
				size_t px = bl->bx * PCA_BLOCK + x, py = bl->by * PCA_BLOCK + y;
				bool in = px < W && py < H;
				for (int ch = 0; ch < 3; ch++) {
					size_t r = (y * PCA_BLOCK + x) * 3 + ch;
					col[r] = in ? im[((py - c->y0) * W + px) * 3 + ch] : 0.0;
					mean[r] += col[r];
					sum += col[r];
				}
			}
	}
	if (!isfinite(sum)) {
		for (size_t j = 0; j < c->n; j++)
			for (size_t r = 0; r < PCA_DIM; r++)
				if (!isfinite(w->a[j * PCA_DIM + r])) {
					*bad_image = j;
					return NAN;
				}
	}
	for (size_t r = 0; r < PCA_DIM; r++)
		mean[r] /= (double)c->n;
	for (size_t j = 0; j < c->n; j++)
		for (size_t r = 0; r < PCA_DIM; r++)
			w->a[j * PCA_DIM + r] -= mean[r];
	return sum;
}

/* Store the first k components of the decomposition in w as block bl's (replacing any). */
static int store_block(const struct fit_ctx *c, struct pca_block *bl, const struct svd_ws *w,
		       const double *mean, size_t k)
{
	free(bl->mean);
	free(bl->pc);
	free(bl->coef);
	bl->k = (uint32_t)k;
	bl->mean = malloc(PCA_DIM * sizeof(float));
	bl->pc = malloc((k ? k : 1) * PCA_DIM * sizeof(float));
	bl->coef = malloc((k ? k : 1) * c->n * sizeof(float));
	if (!bl->mean || !bl->pc || !bl->coef)
		return -ENOMEM;
	for (size_t r = 0; r < PCA_DIM; r++)
		bl->mean[r] = (float)mean[r];
	for (size_t i = 0; i < k; i++)
		for (size_t r = 0; r < PCA_DIM; r++)
			bl->pc[i * PCA_DIM + r] = (float)w->u[i * PCA_DIM + r];
	for (size_t j = 0; j < c->n; j++)
		for (size_t i = 0; i < k; i++)
			bl->coef[j * k + i] = (float)(w->s[i] * w->vt[j * w->r + i]);
	return 0;
}

/* Smallest k whose discarded energy (sv2 sorted descending, r values) is within budget. */
static size_t rank_for(const double *sv2, size_t r, double budget)
{
	double tail = 0;
	size_t k = r;
	while (k > 0 && tail + sv2[k - 1] <= budget)
		tail += sv2[--k];
	return k;
}

/* z of the noise margin: P(chi^2 tail > mean + 3 sd) ~ 0.2 % a block */
#define PCA_NOISE_Z 3.0

/*
 * The rank against the noise: the fewest components whose discarded energy
 * is within the bound's budget (B^2 per value) plus what the noise puts in
 * the discarded directions. rows x n values, the block's mean over the
 * images taken out, noise variance f2 per value on average and q its mean
 * square: after k components of the signal the residual's noise is
 * ~f2 (rows - k)(n - 1 - k), with a standard deviation of
 * sqrt(2 q (rows - k)(n - 1 - k)) (chi^2 of that many degrees of freedom,
 * Gaussian noise); the budget allows its mean plus PCA_NOISE_Z of them, so
 * a component is kept when the signal it carries is above the bound and
 * above the noise's spread, as without noise (f2 = 0: rank_for).
 */
static size_t rank_for_noise(const double *sv2, size_t r, double budget, size_t rows, size_t n,
			     double f2, double q)
{
	double tail = 0;
	size_t k = r;
	while (k > 0) {
		double dof = (double)(rows > k - 1 ? rows - (k - 1) : 0) *
			     (double)(n > k ? n - k : 0);
		double allow = budget + f2 * dof + PCA_NOISE_Z * sqrt(2 * q * dof);
		if (!(tail + sv2[k - 1] <= allow))
			break;
		tail += sv2[--k];
	}
	return k;
}

static void fit_blocks(void *ctx, size_t begin, size_t end, int thread)
{
	struct fit_ctx *c = ctx;
	struct svd_ws *w = &c->ws[thread];
	double mean[PCA_DIM];
	for (size_t b = c->b0 + begin; b < c->b0 + end; b++) {
		struct pca_block *bl = &c->m->block[b];
		if (c->mode == M_FINAL && c->redo && !c->redo[b])
			continue;
		size_t bad = 0;
		double sum = load_block(c, b, w, mean, &bad);
		if (!isfinite(sum)) {
			if (!c->rc)
				c->rc = -VT_ERANGE, c->bad_block = b, c->bad_image = bad;
			continue;
		}
		bool vec = c->mode != M_VALUES;
		size_t k = 0;
		if (c->mode == M_FINAL)
			k = c->kk[b];
		int rc = decompose(w, vec);
		if (!rc && c->mode == M_PROV) { /* k from the provisional budget */
			for (size_t i = 0; i < w->r; i++)
				c->sv2[b][i] = w->s[i] * w->s[i];
			k = rank_for(c->sv2[b], w->r, c->prov_b2 * (double)(c->count[b] * c->n));
		}
		if (!rc && vec) {
			left_vectors(w, k);
			rc = store_block(c, bl, w, mean, k);
		}
		if (rc) {
			if (!c->rc)
				c->rc = rc, c->bad_block = b;
			continue;
		}
		if (c->mode != M_FINAL) {
			c->bsum[b] = sum;
			for (size_t i = 0; i < w->r; i++)
				c->sv2[b][i] = w->s[i] * w->s[i];
		}
	}
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/*
 * One pass over the bands: read each, check it, run fit_blocks over its blocks.
 * row_block[by] is the first block of block row by (row_block[bh] = n_blocks).
 * Bands without a block to work on are not read.
 */
static int pass(struct fit_ctx *c, float *buf, const size_t *row_block, int nt, double rms_rel,
		struct vt_err *err)
{
	const struct source *s = c->src;
	size_t bh = (s->H + PCA_BLOCK - 1) / PCA_BLOCK, rows_b = s->band_rows / PCA_BLOCK;
	int rc;
	for (size_t by0 = 0; by0 < bh; by0 += rows_b) {
		size_t by1 = by0 + rows_b < bh ? by0 + rows_b : bh;
		bool any = row_block[by0] < row_block[by1];
		if (any && c->mode == M_FINAL && c->redo) {
			any = false;
			for (size_t b = row_block[by0]; b < row_block[by1] && !any; b++)
				any = c->redo[b];
		}
		if (!any)
			continue;
		size_t y0 = by0 * PCA_BLOCK, rows = s->H - y0 < s->band_rows ? s->H - y0 : s->band_rows;
		if ((rc = s->read(s->ctx, y0, rows, buf, err)))
			return rc;
		c->passes_read++;
		c->buf = buf;
		c->y0 = y0;
		c->rows = rows;
		c->b0 = row_block[by0];
		size_t nb = row_block[by1] - row_block[by0];
		if (c->mode == M_PROV) {
			/* the provisional bound: half the mean radiance of the bands before
			 * (none yet: keep every component of this band's blocks) */
			double mp = c->run_vals ? 0.5 * fabs(c->run_sum) / (double)c->run_vals : 0;
			c->prov_b2 = rms_rel * mp * rms_rel * mp;
		}
		par_for(nb, 4, nt, fit_blocks, c);
		if (c->rc == -VT_ERANGE) {
			const struct pca_block *bl = &c->m->block[c->bad_block];
			return vt_errf(err, -VT_ERANGE,
				       "pca: light image %zu has a value that is not finite (saturated?) "
				       "in block (%u, %u), pixels (%u, %u) + 8x8",
				       c->bad_image, bl->bx, bl->by, bl->bx * PCA_BLOCK, bl->by * PCA_BLOCK);
		}
		if (c->rc)
			return c->rc;
		if (c->mode == M_PROV)
			for (size_t b = row_block[by0]; b < row_block[by1]; b++)
				c->run_sum += c->bsum[b], c->run_vals += c->count[b] * s->n;
	}
	return 0;
}

/* The inputs fit_source refuses, with a message naming what is wrong. */
static int check_inputs(const struct source *src, const struct vt_image *mask,
			const struct pca_opts *o, struct vt_err *err)
{
	size_t n = src->n, W = src->W, H = src->H;

	if (n == 0 || n > PCA_MAX_IMAGES)
		return vt_errf(err, -VT_EMISSING, "pca: %zu light images (1..%d needed)", n,
			       PCA_MAX_IMAGES);
	if (!(o->rms_rel > 0) || !isfinite(o->rms_rel))
		return vt_errf(err, -VT_ERANGE, "pca: RMS bound %g must be > 0", o->rms_rel);
	if (!(o->noise_rms >= 0) || !isfinite(o->noise_rms))
		return vt_errf(err, -VT_ERANGE, "pca: noise floor %g must be >= 0 and finite",
			       o->noise_rms);
	if (o->noise_var && (o->noise_var->width != W || o->noise_var->height != H ||
			     (o->noise_var->channels != 1 && o->noise_var->channels != 3)))
		return vt_errf(err, -VT_EFORMAT, "pca: noise variance is %zux%zux%zu, images %zux%zux3",
			       o->noise_var->width, o->noise_var->height, o->noise_var->channels, W, H);
	if (!W || !H || W > 65536 || H > 65536)
		return vt_errf(err, -VT_EFORMAT, "pca: light images are %zux%zu", W, H);
	if (mask && (mask->width != W || mask->height != H))
		return vt_errf(err, -VT_EFORMAT, "pca: mask is %zux%zu, images %zux%zu", mask->width,
			       mask->height, W, H);
	return 0;
}

/*
 * The stored blocks (those with an object pixel of mask; NULL: all) into
 * m->block, by row: count[b] their values per image, row_block[by] the first
 * block of block row by (bh + 1 entries). Returns the stored values of all
 * m->n_images images.
 */
static size_t select_blocks(struct pca_model *m, size_t *count, const struct vt_image *mask,
			    size_t *row_block)
{
	size_t W = m->width, H = m->height, n = m->n_images, nvals = 0;
	size_t bw = (W + PCA_BLOCK - 1) / PCA_BLOCK, bh = (H + PCA_BLOCK - 1) / PCA_BLOCK;

	for (size_t by = 0; by < bh; by++) {
		row_block[by] = m->n_blocks;
		for (size_t bx = 0; bx < bw; bx++) {
			size_t inside = 0;
			bool obj = !mask;
			for (size_t y = by * PCA_BLOCK; y < (by + 1) * PCA_BLOCK && y < H; y++)
				for (size_t x = bx * PCA_BLOCK; x < (bx + 1) * PCA_BLOCK && x < W; x++) {
					inside++;
					if (mask && mask->data[(y * W + x) * mask->channels] > 0.5f)
						obj = true;
				}
			if (!obj)
				continue;
			struct pca_block *bl = &m->block[m->n_blocks];
			bl->bx = (uint32_t)bx;
			bl->by = (uint32_t)by;
			count[m->n_blocks] = inside * 3;
			nvals += inside * 3 * n;
			m->n_blocks++;
		}
	}
	row_block[bh] = m->n_blocks;
	return nvals;
}

/*
 * Per block the noise floor f^2 and the mean square q of the variance
 * (nf[2b], nf[2b + 1], rank_for_noise), max(B^2, f^2) (t2[b]: the global
 * budget's per-value share) and *budget_all its sum over the stored values;
 * m->noise_rms the floor's RMS. A noise variance that is
 * negative or not finite is -VT_ERANGE, naming the block.
 */
static int block_targets(struct pca_model *m, const size_t *count, const struct pca_opts *o,
			 size_t nvals, double *t2, double *nf, double *budget_all, struct vt_err *err)
{
	size_t W = m->width, H = m->height, n = m->n_images;
	double B2 = m->rms_bound * m->rms_bound, floor_sum = 0;

	for (size_t b = 0; b < m->n_blocks; b++) {
		double f2 = o->noise_rms * o->noise_rms, q = f2 * f2;
		if (o->noise_var) {
			const struct vt_image *nv = o->noise_var;
			const struct pca_block *bl = &m->block[b];
			double vs = 0, vq = 0;
			size_t vc = 0;
			for (size_t y = bl->by * PCA_BLOCK; y < (bl->by + 1) * PCA_BLOCK && y < H; y++)
				for (size_t x = bl->bx * PCA_BLOCK; x < (bl->bx + 1) * PCA_BLOCK && x < W;
				     x++)
					for (size_t ch = 0; ch < nv->channels; ch++) {
						double v = nv->data[(y * W + x) * nv->channels + ch];
						vs += v, vq += v * v, vc++;
					}
			if (!(vs >= 0) || !isfinite(vs))
				return vt_errf(err, -VT_ERANGE,
					       "pca: noise variance negative or not finite in block (%u, %u)",
					       bl->bx, bl->by);
			if (vc && vs / (double)vc > f2)
				f2 = vs / (double)vc, q = vq / (double)vc;
		}
		nf[2 * b] = f2;
		nf[2 * b + 1] = q;
		floor_sum += f2 * (double)(count[b] * n);
		t2[b] = fmax(B2, f2);
		*budget_all += t2[b] * (double)(count[b] * n);
	}
	m->noise_rms = nvals ? sqrt(floor_sum / (double)nvals) : 0;
	return 0;
}

/*
 * Global budget: c->kk from dropping the globally smallest trailing energies
 * (r singular values squared per block) while the view's discarded energy
 * stays within budget. -ENOMEM.
 */
static int global_ranks(struct fit_ctx *c, size_t r, double budget)
{
	const struct pca_model *m = c->m;
	size_t total = m->n_blocks * r;
	double *all = malloc((total ? total : 1) * sizeof(double));
	if (!all)
		return -ENOMEM;
	for (size_t b = 0; b < m->n_blocks; b++)
		memcpy(all + b * r, c->sv2[b], r * sizeof(double));
	qsort(all, total, sizeof(double), cmp_double);
	double cum = 0, thr = -1;
	for (size_t i = 0; i < total && cum + all[i] <= budget; i++)
		cum += all[i], thr = all[i];
	free(all);
	/* drop values < thr, and values == thr as long as the budget allows */
	double used = 0;
	for (size_t b = 0; b < m->n_blocks; b++) {
		size_t k = r;
		while (k > 0 && c->sv2[b][k - 1] < thr)
			used += c->sv2[b][--k];
		c->kk[b] = k;
	}
	for (size_t b = 0; b < m->n_blocks; b++)
		while (c->kk[b] > 0 && c->sv2[b][c->kk[b] - 1] == thr && used + thr <= budget)
			used += c->sv2[b][--c->kk[b]];
	return 0;
}

/*
 * Truncate each block's provisional components to its final rank kk[b], or
 * mark it in redo where it has none or too few; returns how many are marked.
 */
static size_t truncate_or_redo(struct pca_model *m, const size_t *kk, bool *redo)
{
	size_t n = m->n_images, n_redo = 0;

	for (size_t b = 0; b < m->n_blocks; b++) {
		struct pca_block *bl = &m->block[b];
		size_t k = kk[b], kp = bl->k;
		if (bl->mean && k <= kp) {
			for (size_t j = 0; j < n; j++) /* coef n x kp -> n x k, in place */
				for (size_t i = 0; i < k; i++)
					bl->coef[j * k + i] = bl->coef[j * kp + i];
			bl->k = (uint32_t)k;
		} else {
			redo[b] = true;
			n_redo++;
		}
	}
	return n_redo;
}

/*
 * The per-image and per-block arrays of m (W x H, n images set) and c, and
 * row_block (block rows + 1), zeroed; the caller checks them all for NULL.
 */
static void alloc_blocks(struct pca_model *m, struct fit_ctx *c, size_t **row_block)
{
	size_t n = m->n_images, W = m->width, H = m->height;
	size_t bw = (W + PCA_BLOCK - 1) / PCA_BLOCK, bh = (H + PCA_BLOCK - 1) / PCA_BLOCK;

	m->light = calloc(n, sizeof(int32_t));
	m->rotation_deg = calloc(n, sizeof(float));
	m->block = calloc(bw * bh, sizeof(*m->block));
	c->sv2 = calloc(bw * bh, sizeof(double *));
	c->bsum = calloc(bw * bh, sizeof(double));
	c->count = calloc(bw * bh, sizeof(size_t));
	c->kk = calloc(bw * bh, sizeof(size_t));
	*row_block = calloc(bh + 1, sizeof(size_t));
}

/* Each block's RMS error from its discarded singular values, and the view's. */
static void final_errors(struct pca_model *m, const struct fit_ctx *c, size_t r, size_t nvals)
{
	size_t n = m->n_images;
	double sse = 0;

	for (size_t b = 0; b < m->n_blocks; b++) {
		double e = 0;
		for (size_t i = m->block[b].k; i < r; i++)
			e += c->sv2[b][i];
		m->block[b].rms_error = sqrt(e / (double)(c->count[b] * n));
		sse += e;
	}
	m->rms_error = nvals ? sqrt(sse / (double)nvals) : 0;
}

static int fit_source(const struct source *src, const int *light, const double *rotation_deg,
		      const struct vt_image *mask, const struct pca_opts *o, struct pca_model *m,
		      struct vt_err *err)
{
	struct pca_opts def;
	struct fit_ctx c = { 0 };
	size_t *row_block = NULL;
	float *buf = NULL;
	bool *redo = NULL;
	double *t2 = NULL;
	int nt = 0, rc = 0, blas_threads = 0;

	memset(m, 0, sizeof(*m));
	if (!o) {
		pca_opts_default(&def);
		o = &def;
	}
	size_t n = src->n, W = src->W, H = src->H;
	if ((rc = check_inputs(src, mask, o, err)))
		return rc;
	m->width = (uint32_t)W;
	m->height = (uint32_t)H;
	m->n_images = (uint32_t)n;
	m->global_budget = o->global_budget;
	alloc_blocks(m, &c, &row_block);
	size_t band = n * src->band_rows * W * 3; /* <= 1024 x 256 x 65536 x 3: no overflow */
	if (band > ((size_t)1 << 30)) {
		rc = vt_errf(err, -ENOMEM, "pca: a band of %zu images x %zu rows x %zu px is too large",
			     n, src->band_rows, W);
		goto out;
	}
	buf = malloc(band * sizeof(float));
	nt = o->threads > 0 ? o->threads : par_threads();
	c.ws = calloc((size_t)nt, sizeof(*c.ws));
	if (!m->light || !m->rotation_deg || !m->block || !c.sv2 || !c.bsum || !c.count || !c.kk ||
	    !row_block || !buf || !c.ws) {
		rc = -ENOMEM;
		goto out;
	}
	m->band_rows = src->band_rows;
	m->band_bytes = band * sizeof(float);
	for (size_t j = 0; j < n; j++) {
		m->light[j] = light ? light[j] : (int32_t)j;
		m->rotation_deg[j] = rotation_deg ? (float)rotation_deg[j] : 0.0f;
	}
	size_t nvals = select_blocks(m, c.count, mask, row_block);
	size_t r = n < PCA_DIM ? n : PCA_DIM;
	for (size_t b = 0; b < m->n_blocks; b++)
		if (!(c.sv2[b] = malloc(r * sizeof(double)))) {
			rc = -ENOMEM;
			goto out;
		}
	for (int t = 0; t < nt; t++)
		if ((rc = ws_init(&c.ws[t], n)))
			goto out;
	c.src = src;
	c.n = n;
	c.m = m;
	/* our threads parallelise over blocks: OpenBLAS's own threads on 192 x n
	 * matrices only contend (10x slower here) and make the sums' order vary */
	blas_threads = openblas_get_num_threads();
	openblas_set_num_threads(1);
	/*
	 * Per-block budget (default): one read of the bands computes the singular
	 * values and keeps the components for a provisional k (from half the mean
	 * radiance seen so far); the final k is never more for nearly every block,
	 * whose components are then truncated; the few others are redone in a
	 * second pass over their bands only. Global budget: values first, then a
	 * second pass for the components.
	 */
	c.mode = o->global_budget ? M_VALUES : M_PROV;
	if ((rc = pass(&c, buf, row_block, nt, o->rms_rel, err)))
		goto fail_pass;
	double sum = 0;
	for (size_t b = 0; b < m->n_blocks; b++)
		sum += c.bsum[b];
	m->mean_radiance = nvals ? sum / (double)nvals : 0;
	m->rms_bound = o->rms_rel * fabs(m->mean_radiance);
	/* per block the noise floor (rank_for_noise), and for the global budget
	 * max(B^2, floor) per value */
	double budget_all = 0;
	if (!(t2 = malloc((m->n_blocks ? m->n_blocks : 1) * 3 * sizeof(double)))) {
		rc = -ENOMEM;
		goto out;
	}
	double *nf = t2 + m->n_blocks; /* per block the noise's f2 and q (rank_for_noise) */
	if ((rc = block_targets(m, c.count, o, nvals, t2, nf, &budget_all, err)))
		goto out;
	if (!o->global_budget) {
		double B2 = m->rms_bound * m->rms_bound;
		for (size_t b = 0; b < m->n_blocks; b++)
			c.kk[b] = rank_for_noise(c.sv2[b], r, B2 * (double)(c.count[b] * n),
						 c.count[b], n, nf[2 * b], nf[2 * b + 1]);
	} else {
		bool floor = o->noise_rms > 0 || o->noise_var;
		double B2 = m->rms_bound * m->rms_bound;
		if ((rc = global_ranks(&c, r, floor ? budget_all : B2 * (double)nvals)))
			goto out;
	}
	/* numerically zero components carry nothing: a constant block has k = 0 */
	for (size_t b = 0; b < m->n_blocks; b++)
		while (c.kk[b] > 0 && !(c.sv2[b][c.kk[b] - 1] > 1e-14 * c.sv2[b][0]))
			c.kk[b]--;
	/* truncate the provisional components, or mark the block to be redone */
	redo = calloc(m->n_blocks ? m->n_blocks : 1, sizeof(bool));
	if (!redo) {
		rc = -ENOMEM;
		goto out;
	}
	size_t n_redo = truncate_or_redo(m, c.kk, redo);
	m->n_redone = n_redo;
	if (n_redo) {
		c.mode = M_FINAL;
		c.redo = o->global_budget ? NULL : redo;
		if ((rc = pass(&c, buf, row_block, nt, o->rms_rel, err)))
			goto fail_pass;
	}
	m->band_reads = c.passes_read;
	final_errors(m, &c, r, nvals);
	goto out;
fail_pass:
	if (c.rc && rc == c.rc && rc != -VT_ERANGE)
		rc = c.rc == -ENOMEM ? -ENOMEM
				     : vt_errf(err, c.rc, "pca: SVD of block (%u, %u) failed (%s)",
					       m->block[c.bad_block].bx, m->block[c.bad_block].by,
					       c.rc == -VT_ENUMERIC ? "no convergence" : "bad argument");
out:
	for (int t = 0; c.ws && t < nt; t++)
		ws_free(&c.ws[t]);
	free(c.ws);
	for (size_t b = 0; c.sv2 && b < m->n_blocks; b++)
		free(c.sv2[b]);
	free(c.sv2);
	free(c.bsum);
	free(c.count);
	free(c.kk);
	free(row_block);
	free(buf);
	free(redo);
	free(t2);
	if (blas_threads > 0) {
		openblas_set_num_threads(blas_threads);
		/* raising the count starts the server threads, which then spin idle:
		 * they come back with the next threaded call */
		blasthreads_park();
	}
	if (rc)
		pca_free(m);
	return rc;
}

/* ---- sources ---------------------------------------------------------------- */

struct mem_src {
	const struct vt_image *img;
	size_t n;
};

static int mem_read(void *ctx, size_t y0, size_t rows, float *out, struct vt_err *err)
{
	const struct mem_src *s = ctx;
	size_t W = s->img[0].width;
	(void)err;
	for (size_t j = 0; j < s->n; j++)
		memcpy(out + j * rows * W * 3, s->img[j].data + y0 * W * 3, rows * W * 3 * sizeof(float));
	return 0;
}

int pca_fit(const struct vt_image *img, size_t n, const int *light, const double *rotation_deg,
	    const struct vt_image *mask, const struct pca_opts *o, struct pca_model *m,
	    struct vt_err *err)
{
	memset(m, 0, sizeof(*m));
	if (n == 0 || n > PCA_MAX_IMAGES)
		return vt_errf(err, -VT_EMISSING, "pca: %zu light images (1..%d needed)", n,
			       PCA_MAX_IMAGES);
	size_t W = img[0].width, H = img[0].height;
	for (size_t j = 0; j < n; j++)
		if (img[j].width != W || img[j].height != H || img[j].channels != 3)
			return vt_errf(err, -VT_EFORMAT, "pca: light image %zu is %zux%zux%zu, not %zux%zux3",
				       j, img[j].width, img[j].height, img[j].channels, W, H);
	struct mem_src ms = { img, n };
	struct source src = { W, H, n, PCA_BLOCK, mem_read, &ms };
	return fit_source(&src, light, rotation_deg, mask, o, m, err);
}

/* Capture-set light images, read band by band (EXR regions: only the chunks of the band). */
struct cs_src {
	const struct capture_set *cs;
	const size_t *idx;
	size_t n, W;
	size_t y0, rows;
	float *out;
	struct vt_image *var;           /* W x H x 3: the mean over the images of their
					 * variance channels (NULL: not read) */
	unsigned char *var_seen;        /* per row: its variance is in var */
	int threads;
	int rc;
	struct vt_err err;
	pthread_mutex_t lock;
};

static void cs_read_some(void *ctx, size_t begin, size_t end, int thread)
{
	static const char *const rgb[7] = { "R", "G", "B", "variance.R", "variance.G",
					    "variance.B", "flags" };
	struct cs_src *s = ctx;
	/* the variance is read with the band's first read only (the second
	 * pass, where there is one, rereads the band) */
	bool want_var = s->var && !s->var_seen[s->y0];
	(void)thread;
	for (size_t j = begin; j < end; j++) {
		const struct cs_image *im = &s->cs->image[s->idx[j]];
		struct vt_image reg = { 0 };
		struct vt_err e = { "" };
		char path[PATH_MAX + 200];
		int rc;
		cs_path(s->cs, im->file, path, sizeof(path));
		if (im->linear_png) { /* PNG: no regions; the whole image, this band kept */
			if (!(rc = cs_read_image(s->cs, im, &reg, &e)))
				memcpy(s->out + j * s->rows * s->W * 3, reg.data + s->y0 * s->W * 3,
				       s->rows * s->W * 3 * sizeof(float));
		} else if (!(rc = exrio_read_region(path, rgb, want_var ? 7 : 3, 0, s->y0, s->W,
						    s->rows, &reg, NULL, &e))) {
			size_t nc = want_var ? 7 : 3, m = s->rows * s->W;
			if (reg.width != s->W || reg.height != s->rows || reg.channels != nc) {
				rc = vt_errf(&e, -VT_EFORMAT, "pca: %s: rows %zu..%zu read as %zux%zu", path,
					     s->y0, s->y0 + s->rows, reg.width, reg.height);
			} else if (!want_var) {
				memcpy(s->out + j * m * 3, reg.data, m * 3 * sizeof(float));
			} else {
				float *o = s->out + j * m * 3;
				for (size_t i = 0; i < m; i++)
					for (int c = 0; c < 3; c++)
						o[3 * i + c] = reg.data[7 * i + c];
				float *v = s->var->data + s->y0 * s->W * 3;
				float inv = 1.0f / (float)s->n;
				pthread_mutex_lock(&s->lock);
				/* a sample saturated in every exposure has the square of its
				 * lower bound as variance: a bound, not noise the rank should
				 * leave (a lamp's highlight would set its block's floor) */
				for (size_t i = 0; i < m; i++)
					if (!((int)reg.data[7 * i + 6] & HDR_SATURATED))
						for (int c = 0; c < 3; c++)
							v[3 * i + c] += inv * reg.data[7 * i + 3 + c];
				pthread_mutex_unlock(&s->lock);
			}
		}
		img_free(&reg);
		if (rc) {
			pthread_mutex_lock(&s->lock);
			if (!s->rc)
				s->rc = rc, s->err = e;
			pthread_mutex_unlock(&s->lock);
			return;
		}
	}
}

static int cs_read_band(void *ctx, size_t y0, size_t rows, float *out, struct vt_err *err)
{
	struct cs_src *s = ctx;
	s->y0 = y0;
	s->rows = rows;
	s->out = out;
	par_for(s->n, 1, s->threads, cs_read_some, s);
	if (s->var && !s->rc)
		memset(s->var_seen + y0, 1, rows);
	if (s->rc && err)
		*err = s->err;
	return s->rc;
}

int pca_run(const struct capture_set *cs, const struct vt_image *mask, const struct pca_opts *o,
	    struct pca_model *m, struct vt_err *err)
{
	size_t *idx = NULL, n = cs_select(cs, CS_LIGHT, &idx);
	struct vt_image var = { 0 };
	int *light = NULL;
	double *rot = NULL;
	int rc = 0;

	memset(m, 0, sizeof(*m));
	if (n == 0) {
		free(idx);
		return vt_errf(err, -VT_EMISSING, "pca: capture set %s has no light images", cs->dir);
	}
	light = calloc(n, sizeof(int));
	rot = calloc(n, sizeof(double));
	if (!light || !rot) {
		rc = -ENOMEM;
		goto out;
	}
	/* every light image must be there and of the set's size before any work */
	size_t band_rows = PCA_BLOCK;
	bool all_var = true; /* every light image carries the merge's variance */
	for (size_t j = 0; j < n; j++) {
		const struct cs_image *im = &cs->image[idx[j]];
		struct exrio_info info;
		char path[PATH_MAX + 200];
		light[j] = im->light;
		rot[j] = im->rotation_deg;
		if (im->linear_png) {
			all_var = false;
			continue;
		}
		cs_path(cs, im->file, path, sizeof(path));
		if ((rc = exrio_info(path, &info, err)))
			goto out;
		int nv = 0;
		for (size_t i = 0; i < info.n_channels; i++)
			nv += !strcmp(info.channel[i], "variance.R") ||
			      !strcmp(info.channel[i], "variance.G") ||
			      !strcmp(info.channel[i], "variance.B") || !strcmp(info.channel[i], "flags");
		all_var = all_var && nv == 4; /* spool_write_capture writes flags with the variance */
		if (info.width != cs->width || info.height != cs->height) {
			rc = vt_errf(err, -VT_EFORMAT, "%s: %zux%zu, but the capture set is %zux%zu", path,
				     info.width, info.height, cs->width, cs->height);
			goto out;
		}
		/* bands of whole chunks (tile rows), so no chunk is decoded twice per pass */
		size_t chunk = info.tiled ? info.tile_h : 32;
		size_t rows = (chunk + PCA_BLOCK - 1) / PCA_BLOCK * PCA_BLOCK;
		if (rows > band_rows && rows <= PCA_MAX_BAND)
			band_rows = rows;
	}
	struct cs_src s = { .cs = cs, .idx = idx, .n = n, .W = cs->width,
			    .threads = o && o->threads > 0 ? o->threads : par_threads() };
	struct pca_opts def, oo;
	if (!o) {
		pca_opts_default(&def);
		o = &def;
	}
	oo = *o;
	/* the noise floor from the captures' own variance (the merge's), read
	 * with the bands, unless the caller gave one */
	if (o->noise_from_captures && !o->noise_var && all_var) {
		if ((rc = img_alloc(&var, cs->width, cs->height, 3, err)))
			goto out;
		memset(var.data, 0, img_count(&var) * sizeof(float));
		if (!(s.var_seen = calloc(cs->height, 1))) {
			rc = -ENOMEM;
			goto out;
		}
		s.var = &var;
		oo.noise_var = &var;
	}
	pthread_mutex_init(&s.lock, NULL);
	struct source src = { cs->width, cs->height, n, band_rows, cs_read_band, &s };
	rc = fit_source(&src, light, rot, mask, &oo, m, err);
	pthread_mutex_destroy(&s.lock);
	m->noise_from_captures = s.var != NULL;
	free(s.var_seen);
out:
	img_free(&var);
	free(light);
	free(rot);
	free(idx);
	return rc;
}
