#include "workers/composite.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NARROW_SIGMA 2.0 /* below: exact column masses; above: pyramid densities */
#define REACH 6.0        /* sigmas of support */

void comp_backdrop_free(struct comp_backdrop *bd)
{
	if (!bd)
		return;
	for (size_t l = 0; l < bd->n_levels; l++)
		free(bd->sum[l]);
	memset(bd, 0, sizeof(*bd));
}

int comp_backdrop_init(struct comp_backdrop *bd, const struct vt_image *B, struct vt_err *err)
{
	memset(bd, 0, sizeof(*bd));
	if (!B || B->channels != 3 || !B->width || !B->height)
		return vt_errf(err, -VT_EFORMAT, "composite: the backdrop must be an RGB image");
	size_t w = B->width, h = B->height;
	for (size_t l = 0; l < COMP_MAX_LEVELS; l++) {
		bd->w[l] = w;
		bd->h[l] = h;
		bd->sum[l] = malloc(w * h * 3 * sizeof(double));
		if (!bd->sum[l]) {
			comp_backdrop_free(bd);
			return -ENOMEM;
		}
		bd->n_levels = l + 1;
		if (l == 0) {
			for (size_t i = 0; i < w * h * 3; i++) {
				double v = B->data[i];
				if (!isfinite(v)) {
					comp_backdrop_free(bd);
					return vt_errf(err, -VT_ERANGE,
						       "composite: backdrop pixel %zu is not finite", i / 3);
				}
				bd->sum[0][i] = v;
			}
		} else {
			const double *p = bd->sum[l - 1];
			size_t pw = bd->w[l - 1], ph = bd->h[l - 1];
			for (size_t y = 0; y < h; y++)
				for (size_t x = 0; x < w; x++)
					for (int c = 0; c < 3; c++) {
						double s = 0;
						for (size_t q = 0; q < 4; q++) {
							size_t xx = 2 * x + (q & 1), yy = 2 * y + (q >> 1);
							if (xx < pw && yy < ph)
								s += p[(yy * pw + xx) * 3 + c];
						}
						bd->sum[l][(y * w + x) * 3 + c] = s;
					}
		}
		if (w == 1 && h == 1)
			break;
		w = (w + 1) / 2;
		h = (h + 1) / 2;
	}
	return 0;
}

static double phic(double z) { return 0.5 * erfc(z * M_SQRT1_2); } /* 1 - Phi(z) */
static double npdf(double z) { return 0.3989422804014327 * exp(-0.5 * z * z); }

/* Phi(b) - Phi(a) for a <= b without cancellation in either tail. */
static double pmass(double a, double b)
{
	if (a > 0)
		return phic(a) - phic(b);
	if (b < 0)
		return phic(-b) - phic(-a);
	return 1 - phic(b) - phic(-a);
}

struct cov {
	double uu, vv, uv;
};

static struct cov lobe_cov(const struct em_lobe *l)
{
	double c = cos(l->theta), s = sin(l->theta);
	double a2 = l->sigma_major * l->sigma_major, b2 = l->sigma_minor * l->sigma_minor;
	struct cov k = { a2 * c * c + b2 * s * s, a2 * s * s + b2 * c * c, (a2 - b2) * c * s };
	return k;
}

/*
 * Visit the monitor pixels of a narrow lobe with their masses: fn(ctx, i, j, mass).
 * Columns: exact u-marginal mass; rows: conditional at the column centroid.
 */
typedef void (*mass_fn)(void *ctx, long i, long j, double mass);

static void narrow_masses(const struct em_lobe *l, long W, long H, mass_fn fn, void *ctx)
{
	struct cov k = lobe_cov(l);
	double su = sqrt(fmax(k.uu, 1e-12)), beta = k.uv / fmax(k.uu, 1e-12);
	double cv = fmax(k.vv - k.uv * beta, 1e-12);
	long i0 = (long)floor(l->u - REACH * su), i1 = (long)floor(l->u + REACH * su);
	if (i0 < 0)
		i0 = 0;
	if (i1 > W - 1)
		i1 = W - 1;
	for (long i = i0; i <= i1; i++) {
		double a = (i - l->u) / su, b = (i + 1 - l->u) / su;
		double M = pmass(a, b);
		if (!(M > 1e-14))
			continue;
		double pa = npdf(a), pb = npdf(b);
		double mean = (pa - pb) / M;
		double var = 1 + (a * pa - b * pb) / M - mean * mean;
		double ub = l->u + su * mean;
		double mv = l->v + beta * (ub - l->u);
		double sv = sqrt(cv + beta * beta * su * su * fmax(var, 0));
		long j0 = (long)floor(mv - REACH * sv), j1 = (long)floor(mv + REACH * sv);
		if (j0 < 0)
			j0 = 0;
		if (j1 > H - 1)
			j1 = H - 1;
		for (long j = j0; j <= j1; j++) {
			double m = M * pmass((j - mv) / sv, (j + 1 - mv) / sv);
			if (m > 0)
				fn(ctx, i, j, m);
		}
	}
}

struct acc {
	const double *img;
	long w;
	double s[3];
};

static void acc_fn(void *ctx, long i, long j, double mass)
{
	struct acc *a = ctx;
	const double *p = a->img + (j * a->w + i) * 3;
	a->s[0] += mass * p[0];
	a->s[1] += mass * p[1];
	a->s[2] += mass * p[2];
}

/* Wide lobe: density of G conv box at the centres of level-L pixels times their sums. */
static void wide_sum(const struct comp_backdrop *bd, const struct em_lobe *l, double out[3])
{
	size_t L = 0;
	while (L + 1 < bd->n_levels && l->sigma_minor / (double)(1u << (L + 1)) >= 4.0)
		L++;
	double s = (double)(1u << L);
	struct cov k = lobe_cov(l);
	k.uu += s * s / 12;
	k.vv += s * s / 12;
	double det = k.uu * k.vv - k.uv * k.uv;
	double iu = k.vv / det, iv = k.uu / det, iuv = -k.uv / det, norm = 1 / (2 * M_PI * sqrt(det));
	double su = sqrt(k.uu), beta = k.uv / k.uu, cv = sqrt(fmax(k.vv - k.uv * beta, 1e-12));
	long W = (long)bd->w[L], H = (long)bd->h[L];
	const double *img = bd->sum[L];
	long i0 = (long)floor((l->u - REACH * su) / s), i1 = (long)floor((l->u + REACH * su) / s);
	if (i0 < 0)
		i0 = 0;
	if (i1 > W - 1)
		i1 = W - 1;
	double FW = (double)bd->w[0], FH = (double)bd->h[0];
	for (long i = i0; i <= i1; i++) {
		/* centre of the part of the coarse pixel on the monitor */
		double cu = 0.5 * (i * s + fmin((i + 1) * s, FW)), du = cu - l->u;
		double mv = l->v + beta * du;
		long j0 = (long)floor((mv - REACH * cv) / s), j1 = (long)floor((mv + REACH * cv) / s);
		if (j0 < 0)
			j0 = 0;
		if (j1 > H - 1)
			j1 = H - 1;
		for (long j = j0; j <= j1; j++) {
			double dv = 0.5 * (j * s + fmin((j + 1) * s, FH)) - l->v;
			double d = norm * exp(-0.5 * (iu * du * du + 2 * iuv * du * dv + iv * dv * dv));
			const double *p = img + (j * W + i) * 3;
			out[0] += d * p[0];
			out[1] += d * p[1];
			out[2] += d * p[2];
		}
	}
}

void comp_lobes(const struct comp_backdrop *bd, const struct em_fit *f, double out[3])
{
	out[0] = out[1] = out[2] = 0;
	for (int n = 0; n < f->count && n < EM_MAX_LOBES; n++) {
		const struct em_lobe *l = &f->lobe[n];
		double s[3] = { 0, 0, 0 };
		if (!(l->sigma_minor > 0) || !isfinite(l->u) || !isfinite(l->v))
			continue;
		if (l->sigma_minor < NARROW_SIGMA) {
			struct acc a = { bd->sum[0], (long)bd->w[0], { 0, 0, 0 } };
			narrow_masses(l, (long)bd->w[0], (long)bd->h[0], acc_fn, &a);
			memcpy(s, a.s, sizeof(s));
		} else {
			wide_sum(bd, l, s);
		}
		for (int c = 0; c < 3; c++)
			out[c] += l->a[c] * s[c];
	}
}

struct one {
	long i, j;
	double m;
};

static void one_fn(void *ctx, long i, long j, double mass)
{
	struct one *o = ctx;
	if (i == o->i && j == o->j)
		o->m += mass;
}

double comp_lobe_mass(const struct em_lobe *l, long i, long j)
{
	if (l->sigma_minor < NARROW_SIGMA) {
		struct one o = { i, j, 0 };
		narrow_masses(l, i + 1, j + 1, one_fn, &o);
		return o.m;
	}
	struct cov k = lobe_cov(l);
	k.uu += 1.0 / 12;
	k.vv += 1.0 / 12;
	double det = k.uu * k.vv - k.uv * k.uv, du = i + 0.5 - l->u, dv = j + 0.5 - l->v;
	return exp(-0.5 * (k.vv * du * du - 2 * k.uv * du * dv + k.uu * dv * dv) / det) /
	       (2 * M_PI * sqrt(det));
}

/* B at monitor position (u, v) (pixel centres at +0.5), bilinear, 0 off the monitor. */
static void sample(const struct vt_image *B, double u, double v, double out[3])
{
	double x = u - 0.5, y = v - 0.5;
	long x0 = (long)floor(x), y0 = (long)floor(y);
	double fx = x - x0, fy = y - y0;
	out[0] = out[1] = out[2] = 0;
	for (int q = 0; q < 4; q++) {
		long xx = x0 + (q & 1), yy = y0 + (q >> 1);
		double w = ((q & 1) ? fx : 1 - fx) * ((q >> 1) ? fy : 1 - fy);
		if (xx < 0 || yy < 0 || xx >= (long)B->width || yy >= (long)B->height || w == 0)
			continue;
		const float *p = img_px(B, (size_t)xx, (size_t)yy);
		for (int c = 0; c < 3; c++)
			out[c] += w * p[c];
	}
}

int comp_view(const struct vt_image *alpha, const struct vt_image *em, const struct vt_image *B,
	      struct vt_image *out, struct vt_err *err)
{
	struct comp_backdrop bd;
	int rc;
	const struct vt_image *ref = em ? em : alpha;

	memset(out, 0, sizeof(*out));
	if (!ref)
		return vt_errf(err, -VT_EMISSING, "composite: neither alpha nor envmatte given");
	size_t W = ref->width, H = ref->height;
	if ((alpha && (alpha->width != W || alpha->height != H)) ||
	    (em && em->channels != EM_CHANNELS))
		return vt_errf(err, -VT_EFORMAT,
			       "composite: alpha %zux%zu and envmatte %zux%zux%zu do not match",
			       alpha ? alpha->width : 0, alpha ? alpha->height : 0, W, H,
			       em ? em->channels : 0);
	if ((rc = comp_backdrop_init(&bd, B, err)))
		return rc;
	if ((rc = img_alloc(out, W, H, 3, err)))
		goto out;
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			double a = alpha ? alpha->data[(y * W + x) * alpha->channels] : 0;
			double C[3] = { 0, 0, 0 }, d[3];
			if (!isfinite(a))
				a = 1;
			a = fmin(fmax(a, 0), 1);
			if (em) {
				const float *px = img_px(em, x, y);
				struct em_fit f;
				em_unpack(px, &f);
				comp_lobes(&bd, &f, C);
				for (int c = 0; c < 3; c++)
					if (isfinite(px[EM_CH_F + c]))
						C[c] += px[EM_CH_F + c];
				if (px[EM_CH_DU] >= 0 && px[EM_CH_DV] >= 0 && isfinite(px[EM_CH_DU]) && isfinite(px[EM_CH_DV])) {
					sample(B, px[EM_CH_DU], px[EM_CH_DV], d);
					for (int c = 0; c < 3; c++)
						C[c] += (1 - a) * d[c];
				}
			}
			float *o = img_px(out, x, y);
			for (int c = 0; c < 3; c++) {
				if (!isfinite(C[c])) {
					rc = vt_errf(err, -VT_ENUMERIC,
						     "composite: pixel (%zu, %zu) is not finite", x, y);
					img_free(out);
					goto out;
				}
				o[c] = (float)C[c];
			}
		}
out:
	comp_backdrop_free(&bd);
	return rc;
}

double comp_psnr(const struct vt_image *a, const struct vt_image *truth,
		 const struct vt_image *mask)
{
	double mx = 0, se = 0;
	size_t n = 0, np = truth->width * truth->height;
	for (size_t p = 0; p < np; p++) {
		if (mask && !(mask->data[p * mask->channels] > 0.5f))
			continue;
		for (int c = 0; c < 3; c++) {
			double t = truth->data[p * truth->channels + c];
			double d = a->data[p * a->channels + c] - t;
			mx = fmax(mx, fabs(t));
			se += d * d;
			n++;
		}
	}
	if (!n || !(mx > 0))
		return 0;
	double psnr = se > 0 ? 10 * log10(mx * mx / (se / (double)n)) : 300;
	return psnr > 300 ? 300 : psnr; /* identical images: capped, never Inf */
}
