#include "workers/em_run.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "lib/exrio.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/parallel.h"
#include "lib/rig.h"
#include "workers/alpha.h"
#include "workers/em_sizetest.h"
#include "workers/em_start.h"
#include "workers/hdr.h"

#define CHUNK_W 256

struct run_ctx {
	const struct capture_set *cs;
	const struct em_sweepset *ss;
	const struct em_opts *o;
	struct em_opts obg;             /* background pixels: one lobe */
	const size_t *img_idx;          /* sweep k -> capture-set image */
	size_t W, H;
	size_t cx, cy, cw, ch;          /* the chunk */
	size_t n_slots;
	size_t *slot_px;                /* slot -> chunk pixel (y * cw + x) */
	size_t *px_slot;                /* chunk pixel -> slot or SIZE_MAX */
	signed char *role;              /* chunk pixel: -1 skip, 0 background, 1 object */
	float *buf;                     /* n_slots x n x 3 */
	float *vbuf;                    /* the same, the samples' variances (has_var) */
	const float *black_var;         /* W x H x 3, the black frame's (has_var) */
	const struct vt_image *alpha;
	const float *black;             /* W x H x 3 or NULL */
	struct vt_image *res;
	unsigned char *size_free;       /* W x H: object pixels whose fit left the size free
					 * (1), or sized it below the sweeps' resolution (2) */
	float *size_q;                  /* W x H x EM_SIZEQ: the latter's em_fit.size_q */
	struct em_work *work[64];
	int fit_role;
	bool has_flags;                 /* sweeps carry the HDR merge's "flags" channel */
	bool has_var;                   /* every sweep (and the black frame) carries the
					 * merge's variance: the fit is weighted by it */
	pthread_mutex_t lock;
	int rc;
	struct vt_err err;
};

static void set_fail(struct run_ctx *c, int rc, const struct vt_err *e)
{
	pthread_mutex_lock(&c->lock);
	if (!c->rc) {
		c->rc = rc;
		if (e)
			c->err = *e;
	}
	pthread_mutex_unlock(&c->lock);
}

/* Read the chunk of sweep image k and scatter it into the slots. */
static void read_sweeps(void *ctx, size_t begin, size_t end, int thread)
{
	struct run_ctx *c = ctx;
	static const char *const rgb[7] = { "R", "G", "B", "flags", "variance.R", "variance.G",
					    "variance.B" };
	size_t n = c->ss->n;
	for (size_t k = begin; k < end && !c->rc; k++) {
		const struct cs_image *im = &c->cs->image[c->img_idx[k]];
		struct vt_image reg = { 0 }, whole = { 0 };
		struct vt_err e = { "" };
		char path[PATH_MAX + 200];
		int rc;
		cs_path(c->cs, im->file, path, sizeof(path));
		const float *src;
		size_t stride;
		if (im->linear_png) {
			if ((rc = cs_read_image(c->cs, im, &whole, &e))) {
				set_fail(c, rc, &e);
				return;
			}
			src = whole.data + (c->cy * c->W + c->cx) * 3;
			stride = c->W;
		} else {
			rc = exrio_read_region(path, rgb, c->has_var ? 7 : c->has_flags ? 4 : 3, c->cx,
					       c->cy, c->cw, c->ch, &reg, NULL, &e);
			if (rc == -VT_EMISSING && c->has_flags && !c->has_var) /* this file has no flags */
				rc = exrio_read_region(path, rgb, 3, c->cx, c->cy, c->cw, c->ch, &reg,
						       NULL, &e);
			if (rc) {
				set_fail(c, rc, &e);
				return;
			}
			if (reg.width != c->cw || reg.height != c->ch) {
				vt_errf(&e, -VT_EFORMAT, "envmatte: %s: region read returned %zux%zu", path,
					reg.width, reg.height);
				img_free(&reg);
				set_fail(c, -VT_EFORMAT, &e);
				return;
			}
			src = reg.data;
			stride = c->cw;
		}
		size_t nc = im->linear_png ? 3 : reg.channels;
		for (size_t s = 0; s < c->n_slots; s++) {
			size_t p = c->slot_px[s], x = p % c->cw, y = p / c->cw;
			const float *v = src + (y * stride + x) * nc;
			float *d = c->buf + (s * n + k) * 3;
			bool sat = nc == 4 && ((int)v[3] & HDR_SATURATED);
			d[0] = sat ? NAN : v[0]; /* flagged saturated: left out of the fit */
			d[1] = sat ? NAN : v[1];
			d[2] = sat ? NAN : v[2];
			if (c->has_var) {
				float *dv = c->vbuf + (s * n + k) * 3;
				dv[0] = v[4];
				dv[1] = v[5];
				dv[2] = v[6];
			}
		}
		img_free(&reg);
		img_free(&whole);
	}
}

static double alpha_at(const struct run_ctx *c, size_t gp)
{
	if (!c->alpha)
		return 1;
	double a = c->alpha->data[gp * c->alpha->channels];
	return isfinite(a) ? fmin(fmax(a, 0), 1) : 1;
}

/*
 * Straight-through position of chunk pixel (x, y) from the background fits
 * within 3 px (local affine map; nearest when fewer than 3), with the mean
 * background lobe size and amplitude. false if no background neighbour.
 */
static bool local_direct(const struct run_ctx *c, size_t x, size_t y, double D[2],
			 double *sigma, double amp[3])
{
	double sx = 0, sy = 0, su = 0, sv = 0, sxx = 0, sxy = 0, syy = 0, sxu = 0, syu = 0,
	       sxv = 0, syv = 0, ss = 0, sa[3] = { 0 }, best = INFINITY;
	size_t m = 0;
	for (long dy = -3; dy <= 3; dy++)
		for (long dx = -3; dx <= 3; dx++) {
			long xx = (long)x + dx, yy = (long)y + dy;
			if (xx < 0 || yy < 0 || xx >= (long)c->cw || yy >= (long)c->ch)
				continue;
			size_t q = (size_t)yy * c->cw + (size_t)xx;
			if (c->role[q] != 0)
				continue;
			const float *r = img_px(c->res, c->cx + (size_t)xx, c->cy + (size_t)yy);
			if (r[EM_CH_COUNT] < 1 || !(r[5] < 3))
				continue;
			double u = r[3], v = r[4], fx = (double)dx, fy = (double)dy;
			sx += fx, sy += fy, su += u, sv += v;
			sxx += fx * fx, sxy += fx * fy, syy += fy * fy;
			sxu += fx * u, syu += fy * u, sxv += fx * v, syv += fy * v;
			ss += r[5];
			for (int ch = 0; ch < 3; ch++)
				sa[ch] += r[ch];
			double d2 = fx * fx + fy * fy;
			if (d2 < best)
				best = d2, D[0] = u, D[1] = v;
			m++;
		}
	if (!m)
		return false;
	*sigma = ss / (double)m;
	for (int ch = 0; ch < 3; ch++)
		amp[ch] = sa[ch] / (double)m;
	if (m >= 3) { /* [m sx sy; sx sxx sxy; sy sxy syy] [a0 a1 a2] = [su sxu syu] */
		double A[3][3] = { { (double)m, sx, sy }, { sx, sxx, sxy }, { sy, sxy, syy } };
		double B[3][3];
		double bu[3] = { su, sxu, syu }, bv[3] = { sv, sxv, syv }, ku[3], kv[3];
		memcpy(B, A, sizeof(A));
		if (em_solve3(A, bu, ku) && em_solve3(B, bv, kv)) {
			D[0] = ku[0];
			D[1] = kv[0];
		}
	}
	return true;
}

static void fit_slots(void *ctx, size_t begin, size_t end, int thread)
{
	struct run_ctx *c = ctx;
	size_t n = c->ss->n;
	struct em_work *w = c->work[thread];
	float *y = malloc(n * 3 * sizeof(float));
	float *var = c->has_var ? malloc(n * 3 * sizeof(float)) : NULL;
	double *pred = malloc(n * sizeof(double));
	if (!y || !pred || (c->has_var && !var)) {
		set_fail(c, -ENOMEM, NULL);
		goto out;
	}
	for (size_t s = begin; s < end; s++) {
		size_t p = c->slot_px[s], x = p % c->cw, yy = p / c->cw;
		if (c->role[p] != c->fit_role)
			continue;
		size_t gx = c->cx + x, gy = c->cy + yy, gp = gy * c->W + gx;
		const float *src = c->buf + s * n * 3;
		for (size_t i = 0; i < 3 * n; i++)
			y[i] = src[i] - (c->black ? c->black[gp * 3 + i % 3] : 0.0f);
		if (var) { /* y = capture - black: their variances add */
			const float *vs = c->vbuf + s * n * 3;
			for (size_t i = 0; i < 3 * n; i++)
				var[i] = vs[i] + (c->black_var ? c->black_var[gp * 3 + i % 3] : 0.0f);
		}
		float *out = img_px(c->res, gx, gy);
		double D[2] = { -1, -1 }, sig = 0.3, amp[3];
		bool haveD = false;
		double a = alpha_at(c, gp);
		if (c->fit_role == 1 && c->alpha && c->o->split_direct)
			haveD = local_direct(c, x, yy, D, &sig, amp);
		if (haveD && a < 1) { /* remove (1 - alpha) x the straight-through response */
			struct em_lobe l = { { 1, 1, 1 }, D[0], D[1], fmax(sig, 0.05), fmax(sig, 0.05), 0 };
			double xl[EMS_LOBE_PARAMS];
			struct ems_problem pb = { n, c->ss->sweep, NULL, NULL, c->ss->mon_w,
						  c->ss->mon_h, false, 0 };
			em_params_from_lobe(&l, 1, xl);
			pb.edge = em_near_edge(xl, 1, c->ss->mon_w, c->ss->mon_h);
			ems_predict(&pb, 1, xl, pred, NULL);
			for (size_t k = 0; k < n; k++)
				for (int ch = 0; ch < 3; ch++)
					y[3 * k + ch] -= (float)((1 - a) * amp[ch] * pred[k]);
		}
		struct em_fit f;
		int rc = em_fit_pixel_var(c->ss, c->fit_role ? c->o : &c->obg, w, y, var, &f);
		if (rc) {
			set_fail(c, rc, NULL);
			break;
		}
		if (c->fit_role == 0) { /* background: only where it looks through */
			em_pack(&f, out);
			if (f.count) {
				out[EM_CH_DU] = (float)f.lobe[0].u;
				out[EM_CH_DV] = (float)f.lobe[0].v;
			}
			/* keep the lobe in the channels for the neighbours, flagged by count */
		} else {
			em_pack(&f, out);
			if (c->size_free) {
				c->size_free[gp] = f.size_free ? 1 : f.size_test ? 2 : 0;
				if (f.size_test)
					memcpy(c->size_q + gp * EM_SIZEQ, f.size_q, sizeof(f.size_q));
			}
			if (haveD) {
				out[EM_CH_DU] = (float)D[0];
				out[EM_CH_DV] = (float)D[1];
			} else if (!f.count) {
				out[EM_CH_DU] = out[EM_CH_DV] = -2; /* no response: not looking at this monitor */
			}
		}
		if (c->black)
			for (int ch = 0; ch < 3; ch++)
				out[EM_CH_F + ch] = c->black[gp * 3 + ch];
	}
out:
	free(y);
	free(var);
	free(pred);
}

/* Cubic polynomial map (x, y) -> D fitted to the background pixels; fills unknown D. */
static void global_direct(struct vt_image *res, const struct vt_image *alpha,
			  const unsigned char *is_bg)
{
	size_t W = res->width, H = res->height;
	enum { NT = 10 };
	double sx = 2.0 / (double)W, sy = 2.0 / (double)H;
	double coef[2][NT] = { { 0 } };
	for (int pass = 0; pass < 2; pass++) {
		static double M[NT][NT + 2];
		memset(M, 0, sizeof(M));
		size_t m = 0;
		for (size_t p = 0; p < W * H; p++) {
			const float *r = res->data + p * EM_CHANNELS;
			if (!is_bg[p] || r[EM_CH_COUNT] < 1 || !(r[EM_CH_DU] >= 0))
				continue;
			double x = (double)(p % W) * sx - 1, y = (double)(p / W) * sy - 1;
			double t[NT] = { 1, x, y, x * x, x * y, y * y, x * x * x, x * x * y, x * y * y,
					 y * y * y };
			if (pass) {
				double eu = r[EM_CH_DU], ev = r[EM_CH_DV];
				for (int i = 0; i < NT; i++)
					eu -= coef[0][i] * t[i], ev -= coef[1][i] * t[i];
				if (eu * eu + ev * ev > 9)
					continue; /* outlier (another monitor, a reflection) */
			}
			for (int i = 0; i < NT; i++) {
				for (int j = 0; j < NT; j++)
					M[i][j] += t[i] * t[j];
				M[i][NT] += t[i] * r[EM_CH_DU];
				M[i][NT + 1] += t[i] * r[EM_CH_DV];
			}
			m++;
		}
		if (m < 3 * NT)
			return;
		for (int i = 0; i < NT; i++)
			M[i][i] += 1e-9 * (M[0][0] + 1);
		/* Gauss–Jordan on the normal equations, two right-hand sides */
		for (int col = 0; col < NT; col++) {
			int piv = col;
			for (int r = col + 1; r < NT; r++)
				if (fabs(M[r][col]) > fabs(M[piv][col]))
					piv = r;
			if (!(fabs(M[piv][col]) > 1e-300))
				return;
			for (int k = 0; k < NT + 2; k++) {
				double t = M[col][k];
				M[col][k] = M[piv][k];
				M[piv][k] = t;
			}
			for (int r = 0; r < NT; r++) {
				if (r == col)
					continue;
				double f = M[r][col] / M[col][col];
				for (int k = col; k < NT + 2; k++)
					M[r][k] -= f * M[col][k];
			}
		}
		for (int i = 0; i < NT; i++) {
			coef[0][i] = M[i][NT] / M[i][i];
			coef[1][i] = M[i][NT + 1] / M[i][i];
		}
	}
	for (size_t p = 0; p < W * H; p++) {
		float *r = res->data + p * EM_CHANNELS;
		if (is_bg[p] || r[EM_CH_DU] != -1)
			continue; /* known, or -2: the pixel sees no sweep */
		if (alpha && alpha->data[p * alpha->channels] >= 1.0f)
			continue;
		double x = (double)(p % W) * sx - 1, y = (double)(p / W) * sy - 1;
		double t[NT] = { 1, x, y, x * x, x * y, y * y, x * x * x, x * x * y, x * y * y,
				 y * y * y };
		double u = 0, v = 0;
		for (int i = 0; i < NT; i++)
			u += coef[0][i] * t[i], v += coef[1][i] * t[i];
		if (isfinite(u) && isfinite(v) && u >= 0 && v >= 0) {
			r[EM_CH_DU] = (float)u;
			r[EM_CH_DV] = (float)v;
		}
	}
}

/* Whether sweep image im was shown on `monitor` ("all" counts as the back monitor, as before). */
static bool on_monitor(const struct cs_image *im, int monitor)
{
	return monitor == RIG_BOTTOM ? im->monitor == RIG_BOTTOM : im->monitor != RIG_BOTTOM;
}

size_t em_count_sweeps(const struct capture_set *cs, int monitor)
{
	size_t n = 0;

	for (size_t i = 0; i < cs->n_images; i++)
		n += cs->image[i].kind == CS_SWEEP && on_monitor(&cs->image[i], monitor);
	return n;
}

int em_run(const struct capture_set *cs, const struct vt_image *alpha, const struct em_opts *o,
	   struct vt_image *result, struct vt_image *block_used, struct em_stats *stats,
	   struct vt_err *err)
{
	return em_run_monitor(cs, RIG_BACK, alpha, o, result, block_used, stats, err);
}

/*
 * Whether pixel p is an object pixel of alpha (S > 0.5; A alone: A >
 * ALPHA_T_DEFAULT, as workers/fitio.h fitio_read_alpha_or_a; no alpha: every pixel).
 */
static bool is_object(const struct vt_image *alpha, size_t p)
{
	return !alpha || (alpha->channels > 1 ? alpha->data[p * alpha->channels + 1] > 0.5f
					      : alpha->data[p] > (float)ALPHA_T_DEFAULT);
}

/*
 * The sweeps of cs shown on `monitor`, every sweep_step-th of the chosen
 * direction groups (the options' speed/error settings), grouped into ss;
 * *img_idx (ss->n entries, allocated here, the caller frees it) maps each to
 * its capture-set image.
 */
static int select_sweeps(const struct capture_set *cs, int monitor, const struct em_opts *o,
			 struct em_sweepset *ss, size_t **img_idx_out, struct vt_err *err)
{
	struct em_sweepset all = { 0 };
	struct ems_sweep *sw = NULL;
	size_t *idx = NULL, *img_idx = NULL, *keep = NULL, nsel;
	int rc = 0;

	nsel = cs_select(cs, CS_SWEEP, &idx);
	sw = calloc(nsel + 1, sizeof(*sw));
	img_idx = calloc(nsel + 1, sizeof(size_t));
	keep = calloc(nsel + 1, sizeof(size_t));
	if (!idx || !sw || !img_idx || !keep) {
		rc = -ENOMEM;
		goto out;
	}
	size_t n = 0;
	for (size_t i = 0; i < nsel; i++) {
		const struct cs_image *im = &cs->image[idx[i]];
		if (!on_monitor(im, monitor))
			continue;
		sw[n].du = im->pat.dir[0];
		sw[n].dv = im->pat.dir[1];
		sw[n].offset_px = im->pat.offset_px;
		sw[n].sigma2 = im->pat.sigma_px * im->pat.sigma_px;
		sw[n].gain = (im->pat.c1[0] + im->pat.c1[1] + im->pat.c1[2]) / 3;
		img_idx[n++] = idx[i];
	}
	double mw = (double)cs->monitor[monitor].width_px, mh = (double)cs->monitor[monitor].height_px;
	if (!n) {
		rc = vt_errf(err, -VT_EMISSING, "envmatte: %s/captures.json has no sweep on the %s monitor",
			     cs->dir, monitor == RIG_BACK ? "back" : "bottom");
		goto out;
	}
	if ((rc = em_sweepset_init(&all, sw, n, mw, mh, err)))
		goto out;
	size_t nk = 0, step = o->sweep_step ? o->sweep_step : 1;
	for (size_t g = 0; g < all.n_groups; g++) {
		if (o->dir_mask && !(o->dir_mask & (1u << g)))
			continue;
		for (size_t i = all.group_start[g]; i < all.group_start[g + 1]; i++)
			if ((i - all.group_start[g]) % step == 0)
				keep[nk++] = all.order[i];
	}
	for (size_t i = 0; i < nk; i++) {
		sw[i] = all.sweep[keep[i]];
		keep[i] = img_idx[keep[i]];
	}
	memcpy(img_idx, keep, nk * sizeof(size_t));
	rc = em_sweepset_init(ss, sw, nk, mw, mh, err);
out:
	em_sweepset_free(&all);
	free(sw);
	free(idx);
	free(keep);
	if (rc) {
		free(img_idx);
		img_idx = NULL;
	}
	*img_idx_out = img_idx;
	return rc;
}

/* Whether an EXR carries the HDR merge's flags and variance channels (lib/capture_set.h). */
static bool info_has_var(const struct exrio_info *info)
{
	static const char *const want[4] = { "flags", "variance.R", "variance.G", "variance.B" };
	int found = 0;
	for (int j = 0; j < 4; j++)
		for (size_t i = 0; i < info->n_channels; i++)
			if (!strcmp(info->channel[i], want[j])) {
				found++;
				break;
			}
	return found == 4;
}

/*
 * The set's black frame (black level and F) into black, and with want_var
 * its variance into black_var (left empty when the file has none: *has_var
 * then becomes false); left empty if the set has none.
 */
static int read_black(const struct capture_set *cs, struct vt_image *black,
		      struct vt_image *black_var, bool *has_var, struct vt_err *err)
{
	static const char *const vnames[3] = { "variance.R", "variance.G", "variance.B" };
	size_t *bidx = NULL, nb = cs_select(cs, CS_BLACK, &bidx);
	int rc = 0;

	if (nb)
		rc = cs_read_image(cs, &cs->image[bidx[0]], black, err);
	if (nb && !rc && *has_var) {
		const struct cs_image *im = &cs->image[bidx[0]];
		char path[PATH_MAX + 200];
		struct exrio_info info;
		cs_path(cs, im->file, path, sizeof(path));
		if (im->linear_png || exrio_info(path, &info, NULL) || !info_has_var(&info))
			*has_var = false;
		else
			rc = exrio_read(path, vnames, 3, black_var, err);
	}
	free(bidx);
	return rc;
}

/* Every pixel of result as a pixel without lobes. */
static void fill_empty(struct vt_image *result)
{
	struct em_fit f = { 0 };
	float empty[EM_CHANNELS];

	em_pack(&f, empty);
	for (size_t p = 0; p < result->width * result->height; p++)
		memcpy(result->data + p * EM_CHANNELS, empty, sizeof(empty));
}

/*
 * 1 in block_used for the 8x8 blocks that hold an object pixel or one of its
 * 8-neighbours; returns how many. The ring of background pixels around the
 * silhouette then always has its straight-through D: an edge pixel that a
 * noisy alpha leaves out composites as B(D), what its coverage costs, not as
 * a pixel without data (a block of zeros would read as D = (0, 0)).
 */
static size_t mark_blocks(const struct vt_image *alpha, size_t W, size_t H,
			  struct vt_image *block_used)
{
	size_t n_blocks = 0, bw = block_used->width;

	memset(block_used->data, 0, bw * block_used->height * sizeof(float));
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			if (!is_object(alpha, y * W + x))
				continue;
			size_t x0 = x ? x - 1 : 0, x1 = x + 1 < W ? x + 1 : x;
			size_t y0 = y ? y - 1 : 0, y1 = y + 1 < H ? y + 1 : y;
			for (size_t by = y0 / 8; by <= y1 / 8; by++)
				for (size_t bx = x0 / 8; bx <= x1 / 8; bx++)
					block_used->data[by * bw + bx] = 1.0f;
		}
	for (size_t i = 0; i < bw * block_used->height; i++)
		n_blocks += block_used->data[i] > 0.5f;
	return n_blocks;
}

/*
 * Every sweep image must be there and of the camera's size (region reads
 * would not notice a bigger one).
 */
static int check_sweep_files(const struct capture_set *cs, const size_t *img_idx, size_t nk,
			     size_t W, size_t H, bool *has_var, struct vt_err *err)
{
	*has_var = nk > 0;
	for (size_t k = 0; k < nk; k++) {
		const struct cs_image *im = &cs->image[img_idx[k]];
		char path[PATH_MAX + 200];
		struct exrio_info info;
		int rc;
		if (im->linear_png) {
			*has_var = false;
			continue; /* whole-image reads check the size */
		}
		cs_path(cs, im->file, path, sizeof(path));
		if ((rc = exrio_info(path, &info, err)))
			return rc;
		*has_var = *has_var && info_has_var(&info);
		if (info.width != W || info.height != H)
			return vt_errf(err, -VT_EFORMAT, "envmatte: %s is %zux%zu, the capture set %zux%zu",
				       path, info.width, info.height, W, H);
	}
	return 0;
}

/* Chunk geometry from image im's file: its tile size (64 x 64 if untiled) and whether it has "flags". */
static void tile_geometry(const struct capture_set *cs, const struct cs_image *im, size_t *th,
			  size_t *tw, bool *has_flags)
{
	char path[PATH_MAX + 200];
	struct exrio_info info;

	*th = *tw = 64;
	cs_path(cs, im->file, path, sizeof(path));
	if (!im->linear_png && exrio_info(path, &info, NULL) == 0) {
		if (info.tiled && info.tile_h && info.tile_w)
			*th = info.tile_h, *tw = info.tile_w;
		for (size_t i = 0; i < info.n_channels; i++)
			*has_flags |= !strcmp(info.channel[i], "flags");
	}
}

/* The chunk buffers of c for chunks of up to chunk_px pixels and nk sweeps. */
static int alloc_chunk_buffers(struct run_ctx *c, size_t chunk_px, size_t nk)
{
	size_t bufn;
	void *bufp = NULL;

	c->px_slot = malloc(chunk_px * sizeof(size_t));
	c->slot_px = malloc(chunk_px * sizeof(size_t));
	c->role = malloc(chunk_px);
	if (!img_mul_ok(chunk_px, nk * 3, sizeof(float), &bufn) ||
	    posix_memalign(&bufp, (size_t)2 << 20, bufn) || !c->px_slot || !c->slot_px || !c->role) {
		free(bufp);
		return -ENOMEM;
	}
	c->buf = bufp;
	if (c->has_var && !(c->vbuf = malloc(bufn)))
		return -ENOMEM;
	/* the scatter of each sweep into the slots strides by 3 n floats: huge
	 * pages spare a TLB miss per sample (advice only) */
	(void)madvise(bufp, bufn, MADV_HUGEPAGE);
	return 0;
}

/*
 * The next chunk of tile row cy (chh rows) from column cx: the run of
 * consecutive tiles that hold stored blocks, at most cwmax wide, so that
 * only those tiles are decoded; false if there is none in the rest of the row.
 */
static bool next_chunk(const struct vt_image *block_used, size_t W, size_t cx, size_t cy,
		       size_t chh, size_t cwmax, size_t tw, size_t *x0_out, size_t *x1_out)
{
	size_t x0 = W, x1 = cx;

	for (size_t tx = cx; tx < W && tx - (x0 < W ? x0 : tx) < cwmax; tx += tw) {
		bool need = false;
		size_t bx1 = (tx + tw < W ? tx + tw : W) - 1;
		for (size_t by = cy / 8; by <= (cy + chh - 1) / 8 && !need; by++)
			for (size_t bx = tx / 8; bx <= bx1 / 8 && !need; bx++)
				need = block_used->data[by * block_used->width + bx] >= 0.5f;
		if (!need && x0 < W)
			break;
		if (need && x0 == W)
			x0 = tx;
		x1 = tx + tw < W ? tx + tw : W;
	}
	*x0_out = x0;
	*x1_out = x1;
	return x0 != W;
}

/* The slots of c's chunk: its pixels in stored blocks, object (1) or background (0). */
static void chunk_slots(struct run_ctx *c, const struct vt_image *block_used, unsigned char *is_bg)
{
	c->n_slots = 0;
	for (size_t y = 0; y < c->ch; y++)
		for (size_t x = 0; x < c->cw; x++) {
			size_t gx = c->cx + x, gy = c->cy + y, gp = gy * c->W + gx, q = y * c->cw + x;
			c->role[q] = -1;
			if (block_used->data[(gy / 8) * block_used->width + gx / 8] < 0.5f)
				continue;
			bool obj = is_object(c->alpha, gp);
			c->role[q] = obj ? 1 : 0;
			is_bg[gp] = obj ? 0 : 1;
			c->slot_px[c->n_slots++] = q;
		}
}

/* Count the fitted pixels of c's chunk into st. */
static void count_chunk(const struct run_ctx *c, struct em_stats *st)
{
	for (size_t s = 0; s < c->n_slots; s++) {
		size_t q = c->slot_px[s];
		const float *r = img_px(c->res, c->cx + q % c->cw, c->cy + q / c->cw);
		if (c->role[q] == 0) {
			st->n_background++;
		} else {
			st->n_object++;
			st->lobes[(int)r[EM_CH_COUNT] > 2 ? 2 : (int)r[EM_CH_COUNT]]++;
			st->n_saturated += r[EM_CH_RESIDUAL] == (float)EM_RESIDUAL_SATURATED;
			struct em_fit f;
			em_unpack(r, &f);
			for (int l = 0; l < f.count; l++) {
				double sh = em_lobe_share_on(&f.lobe[l], c->ss->mon_w, c->ss->mon_h);
				st->n_lobes_cut += sh < EM_CUT_SHARE;
				st->n_lobes_off += sh < 0.5;
			}
		}
	}
}

/*
 * Read and fit every chunk, a tile row of chmax rows after another, on nt
 * threads: background pixels first (their D serves the object pixels).
 * A failure is left in c->rc (and ends the row).
 */
static void run_chunks(struct run_ctx *c, const struct vt_image *block_used, unsigned char *is_bg,
		       size_t chmax, size_t cwmax, size_t tw, size_t nk, int nt, struct em_stats *st)
{
	size_t W = c->W, H = c->H;

	for (size_t cy = 0; cy < H; cy += chmax)
		for (size_t cx = 0; cx < W;) {
			size_t chh = cy + chmax <= H ? chmax : H - cy, x0, x1;
			if (!next_chunk(block_used, W, cx, cy, chh, cwmax, tw, &x0, &x1))
				break; /* nothing in the rest of the row */
			cx = x1;
			c->cx = x0;
			c->cy = cy;
			c->cw = x1 - x0;
			c->ch = chh;
			chunk_slots(c, block_used, is_bg);
			if (!c->n_slots)
				continue;
			double t0 = mono_s();
			par_for(nk, 4, nt, read_sweeps, c);
			double t1 = mono_s();
			st->seconds_read += t1 - t0;
			if (c->rc)
				break;
			c->fit_role = 0;
			par_for(c->n_slots, 16, nt, fit_slots, c);
			c->fit_role = 1;
			par_for(c->n_slots, 8, nt, fit_slots, c);
			st->seconds_fit += mono_s() - t1;
			if (c->rc)
				break;
			count_chunk(c, st);
		}
}

/* The one-lobe centre of pixel (x, y) into c; false if it has no single lobe. */
static bool centre_at(const struct vt_image *res, size_t x, size_t y, double *c)
{
	struct em_fit f;
	em_unpack(img_px(res, x, y), &f);
	c[0] = f.lobe[0].u;
	c[1] = f.lobe[0].v;
	return f.count == 1;
}

/*
 * The lobes the weighted fit could not size (size_free: sweeps far wider
 * than the lobe, whose noise sends its size to the solver's floor or to the
 * noise's own scale) get the covariance of the pixel's footprint on the
 * monitor, J J^T / 12 (a camera pixel's box mapped by the optics), J the
 * change of the lobe centre per camera pixel from the 4-neighbours' one-lobe
 * centres (central differences, one-sided where one side has none); the
 * centre and amplitudes stay. On smooth glass a pixel's lobe is its
 * footprint: the noiseless demo fits (160x120) match it to a median log
 * ratio of -0.02 / 0.00 / 0.01 (wine glass, glass sphere, beer), where the
 * noisy fits came out 1.7x it or at the floor. Left as fitted without a
 * neighbour in x or y, or where the footprint is not itself below the
 * sweeps' resolution (major variance within 5 % of the narrowest sweep's,
 * as envmatte.c round_candidate: the sweeps would have seen it).
 * A lobe the fit did size below that resolution (size_free 2: its minor
 * axis 0.5 px or more) takes the footprint only where the data do not
 * prefer the fitted size by BIC (em_sizetest.h): a size a few px wide on
 * 36 px sweeps is barely measured, and the noisy wine glass's came out
 * 1.25x too wide.
 */
static void footprint_sizes(struct vt_image *res, const unsigned char *size_free,
			    const float *size_q, const struct em_sweepset *ss)
{
	size_t W = res->width, H = res->height;
	double sp2 = INFINITY;
	for (size_t k = 0; k < ss->n; k++)
		sp2 = fmin(sp2, ss->sweep[k].sigma2);
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			double c[2], a[2], b[2], J[2][2];
			if (!size_free[y * W + x] || !centre_at(res, x, y, c))
				continue;
			bool ok = true;
			for (int ax = 0; ax < 2 && ok; ax++) {
				size_t px = ax ? x : x - 1, py = ax ? y - 1 : y;
				size_t qx = ax ? x : x + 1, qy = ax ? y + 1 : y;
				bool ha = (ax ? y > 0 : x > 0) && centre_at(res, px, py, a);
				bool hb = (ax ? y + 1 < H : x + 1 < W) && centre_at(res, qx, qy, b);
				for (int i = 0; i < 2; i++)
					J[ax][i] = ha && hb ? 0.5 * (b[i] - a[i]) : hb ? b[i] - c[i]
								    : c[i] - a[i];
				ok = ha || hb;
			}
			if (!ok)
				continue;
			double suu = (J[0][0] * J[0][0] + J[1][0] * J[1][0]) / 12;
			double svv = (J[0][1] * J[0][1] + J[1][1] * J[1][1]) / 12;
			double suv = (J[0][0] * J[0][1] + J[1][0] * J[1][1]) / 12;
			double xp[EMS_LOBE_PARAMS];
			float *px = img_px(res, x, y), keep[EM_CH_TAIL];
			struct em_fit f;
			em_unpack(px, &f);
			em_params_from_cov(suu, svv, suv, xp);
			struct em_lobe l = f.lobe[0];
			em_lobe_from_params(xp, &l);
			l.u = f.lobe[0].u;
			l.v = f.lobe[0].v;
			memcpy(l.a, f.lobe[0].a, sizeof(l.a));
			if (!(l.sigma_major * l.sigma_major <= 0.05 * sp2) ||
			    !em_lobe_valid(&l, ss->mon_w, ss->mon_h) ||
			    (size_free[y * W + x] == 2 &&
			     !em_size_accept(size_q + (y * W + x) * EM_SIZEQ, suu, svv, suv)))
				continue;
			f.lobe[0] = l;
			memcpy(keep, px + EM_CH_DU, sizeof(keep));
			em_pack(&f, px);
			memcpy(px + EM_CH_DU, keep, sizeof(keep));
		}
}

/*
 * Background pixels carry no lobe in the result (their C is (1 - 0) B(D)):
 * only D and F stay; with split_direct the unknown D of the edge band first
 * come from the cubic map over the background.
 */
static void clear_background(struct vt_image *result, const struct vt_image *alpha,
			     const unsigned char *is_bg, bool split_direct)
{
	size_t W = result->width, H = result->height;

	if (split_direct)
		global_direct(result, alpha, is_bg);
	for (size_t p = 0; p < W * H; p++)
		if (is_bg[p]) {
			float *r = result->data + p * EM_CHANNELS;
			float keep[EM_CH_TAIL];
			struct em_fit f = { 0 };
			memcpy(keep, r + EM_CH_DU, sizeof(keep));
			em_pack(&f, r);
			memcpy(r + EM_CH_DU, keep, sizeof(keep));
		}
}

int em_run_monitor(const struct capture_set *cs, int monitor, const struct vt_image *alpha,
		   const struct em_opts *o, struct vt_image *result, struct vt_image *block_used,
		   struct em_stats *stats, struct vt_err *err)
{
	struct em_opts def;
	struct em_sweepset ss = { 0 };
	size_t *img_idx = NULL;
	struct vt_image black = { 0 }, black_var = { 0 };
	struct run_ctx c;
	unsigned char *is_bg = NULL;
	struct em_stats st = { 0 };
	int rc = 0, nt;

	memset(result, 0, sizeof(*result));
	memset(block_used, 0, sizeof(*block_used));
	memset(&c, 0, sizeof(c));
	pthread_mutex_init(&c.lock, NULL);
	if (!o) {
		em_opts_default(&def);
		o = &def;
	}
	size_t W = cs->width, H = cs->height;
	if (monitor != RIG_BACK && monitor != RIG_BOTTOM)
		return vt_errf(err, -VT_ERANGE, "envmatte: monitor %d is not back (0) or bottom (1)",
			       monitor);
	if (monitor == RIG_BOTTOM && (cs->n_monitors <= RIG_BOTTOM ||
				      !cs->monitor[RIG_BOTTOM].width_px ||
				      !cs->monitor[RIG_BOTTOM].height_px))
		return vt_errf(err, -VT_EFORMAT,
			       "envmatte: %s/captures.json has bottom-monitor sweeps but no bottom "
			       "monitor size", cs->dir);
	if (alpha && (alpha->width != W || alpha->height != H))
		return vt_errf(err, -VT_EFORMAT, "envmatte: alpha is %zux%zu, the capture set %zux%zu",
			       alpha->width, alpha->height, W, H);
	if ((rc = select_sweeps(cs, monitor, o, &ss, &img_idx, err)))
		goto out;
	size_t nk = ss.n;
	st.n_sweeps = nk;
	if ((rc = check_sweep_files(cs, img_idx, nk, W, H, &c.has_var, err)))
		goto out;
	c.has_var = c.has_var && o->use_variance;
	if ((rc = read_black(cs, &black, &black_var, &c.has_var, err)))
		goto out;
	st.weighted = c.has_var;
	if ((rc = img_alloc(result, W, H, EM_CHANNELS, err)) ||
	    (rc = img_alloc(block_used, (W + 7) / 8, (H + 7) / 8, 1, err)))
		goto out;
	fill_empty(result);
	/* roles: object (S > 0.5) and background pixels of blocks with an object pixel */
	is_bg = calloc(W * H, 1);
	if (!is_bg) {
		rc = -ENOMEM;
		goto out;
	}
	st.n_blocks = mark_blocks(alpha, W, H, block_used);
	nt = o->threads > 0 ? o->threads : par_threads();
	if (nt > 64)
		nt = 64;
	c.cs = cs;
	c.ss = &ss;
	c.o = o;
	c.obg = *o;
	c.obg.max_lobes = 1;
	c.obg.max_iter = 0; /* background: the closed form is enough for D */
	c.img_idx = img_idx;
	c.W = W;
	c.H = H;
	c.alpha = alpha;
	c.black = black.data;
	c.black_var = black_var.data;
	if (c.has_var && (!(c.size_free = calloc(W * H, 1)) ||
			  !(c.size_q = malloc(W * H * EM_SIZEQ * sizeof(float))))) {
		rc = -ENOMEM;
		goto out;
	}
	c.res = result;
	for (int t = 0; t < nt; t++)
		if (!(c.work[t] = em_work_new(&ss))) {
			rc = -ENOMEM;
			goto out;
		}
	/* chunk geometry: tile rows of the first sweep's file */
	size_t th, tw;
	tile_geometry(cs, &cs->image[img_idx[0]], &th, &tw, &c.has_flags);
	size_t chmax = th, cwmax = tw >= CHUNK_W ? tw : CHUNK_W / tw * tw;
	if ((rc = alloc_chunk_buffers(&c, cwmax * chmax, nk)))
		goto out;
	run_chunks(&c, block_used, is_bg, chmax, cwmax, tw, nk, nt, &st);
	if (c.rc) {
		rc = c.rc;
		if (err && c.err.msg[0])
			*err = c.err;
		else
			vt_errf(err, rc, "envmatte: %s", vt_strerror(rc));
		goto out;
	}
	if (alpha)
		clear_background(result, alpha, is_bg, o->split_direct);
	if (c.size_free)
		footprint_sizes(result, c.size_free, c.size_q, &ss);
out:
	for (int t = 0; t < 64; t++) {
		if (!c.work[t])
			continue;
		size_t a, b, d, t2;
		em_work_counts(c.work[t], &a, &b, &d, &t2);
		st.n_solves += a;
		st.n_evals += b;
		st.n_jac += d;
		st.n_try2 += t2;
		em_work_free(c.work[t]);
	}
	free(c.buf);
	free(c.vbuf);
	free(c.px_slot);
	free(c.slot_px);
	free(c.role);
	free(c.size_free);
	free(c.size_q);
	free(is_bg);
	img_free(&black);
	img_free(&black_var);
	em_sweepset_free(&ss);
	free(img_idx);
	pthread_mutex_destroy(&c.lock);
	if (rc) {
		img_free(result);
		img_free(block_used);
	}
	if (stats)
		*stats = st;
	return rc;
}
