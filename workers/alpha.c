#include "workers/alpha.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/exrio.h"
#include "lib/kth.h"
#include "workers/alpha_hole.h"
#include "workers/hdr.h"

void alpha_opts_default(struct alpha_opts *o)
{
	o->alpha_t = ALPHA_T_DEFAULT;
	o->n_e = ALPHA_AUTO;
	o->diff_thr = 0.02;
	o->resid_thr = 0.1;
	o->n_speck = ALPHA_AUTO;
	o->diff_k = 4;
	o->diff_min = 0.005;
	o->alpha_z = 3;
	o->join_k = 10;
	o->join_cov = true;
	o->local_noise = true;
	o->grad_noise = true;
	o->use_variance = true;
	o->spur_alpha = 0.5;
	o->spur_z = 15;
	o->rim_z = 0;
	o->hole_z = 0;
}

/* A pixel count given per 640x480 (ALPHA_REF_AREA) scaled to a W x H image, at least lo. */
static size_t scaled_count(size_t per_ref, size_t W, size_t H, size_t lo)
{
	double v = ceil((double)per_ref * (double)W * (double)H / ALPHA_REF_AREA);
	return v < (double)lo ? lo : (size_t)v;
}

size_t alpha_n_e(const struct alpha_opts *o, size_t W, size_t H)
{
	return o->n_e == ALPHA_AUTO ? scaled_count(ALPHA_N_E_REF, W, H, 1) : o->n_e;
}

size_t alpha_n_speck(const struct alpha_opts *o, size_t W, size_t H)
{
	return o->n_speck == ALPHA_AUTO ? scaled_count(ALPHA_N_SPECK_REF, W, H, ALPHA_N_SPECK_REF) : o->n_speck;
}

void alpha_result_free(struct alpha_result *res)
{
	if (!res)
		return;
	img_free(&res->alpha);
	img_free(&res->fg);
	img_free(&res->raw);
}

/* Measured alpha and F of one pixel (K backdrops); see alpha.h. */
static void fit_pixel(const struct vt_image *obs, const struct vt_image *ref, size_t K,
		      size_t p, const struct alpha_opts *o, double diff_thr, float *alpha, float F[3],
		      bool *unexplained, float *diff_out, float *den_out)
{
	double mc[3] = { 0 }, mb[3] = { 0 }, num = 0, den = 0, diff = 0;
	size_t cnt[3] = { 0 }, n_use = 0;
	bool sat = false, info = false;

/* a sample pair is used if both are finite: saturated samples (non-finite, or
 * flagged HDR_SATURATED and made NAN by alpha_run) are left out of the fit */
#define USE(k, c) (isfinite(obs[k].data[3 * p + (c)]) && isfinite(ref[k].data[3 * p + (c)]))
	for (size_t k = 0; k < K; k++)
		for (int c = 0; c < 3; c++) {
			if (!USE(k, c)) {
				sat = true;
				continue;
			}
			mc[c] += obs[k].data[3 * p + c];
			mb[c] += ref[k].data[3 * p + c];
			cnt[c]++;
		}
	for (int c = 0; c < 3; c++) {
		if (cnt[c])
			mc[c] /= cnt[c], mb[c] /= cnt[c];
		info |= cnt[c] >= 2;
		n_use += cnt[c];
	}
	if (!info) { /* nothing to fit: saturated (or all but one backdrop) */
		*alpha = sat ? 1 : 0;
		*unexplained = sat;
		*diff_out = sat ? INFINITY : 0;
		*den_out = sat ? INFINITY : 0;
		for (int c = 0; c < 3; c++)
			F[c] = (float)fmax(mc[c], 0);
		return;
	}
	for (size_t k = 0; k < K; k++)
		for (int c = 0; c < 3; c++) {
			if (!USE(k, c))
				continue;
			double dC = obs[k].data[3 * p + c] - mc[c], dB = ref[k].data[3 * p + c] - mb[c];
			num += dC * dB;
			den += dB * dB;
			diff += fabs(obs[k].data[3 * p + c] - ref[k].data[3 * p + c]);
		}
	double beta;
	*unexplained = false;
	*diff_out = (float)(diff / (double)n_use);
	*den_out = (float)den;
	if (den > 1e-8 * (double)n_use) {
		beta = num / den;
		/* F >= 0: a channel whose F would be negative has F = 0, and there
		 * beta fits C = beta B itself (light cannot be taken away); at most 3 rounds */
		bool zero[3] = { false, false, false };
		for (int round = 0; round < 3; round++) {
			bool changed = false;
			for (int c = 0; c < 3; c++)
				if (!zero[c] && mc[c] - beta * mb[c] < 0)
					zero[c] = changed = true;
			if (!changed)
				break;
			double nu = 0, de = 0;
			for (size_t k = 0; k < K; k++)
				for (int c = 0; c < 3; c++) {
					if (!USE(k, c))
						continue;
					double C = obs[k].data[3 * p + c], B = ref[k].data[3 * p + c];
					if (zero[c])
						nu += C * B, de += B * B;
					else
						nu += (C - mc[c]) * (B - mb[c]), de += (B - mb[c]) * (B - mb[c]);
				}
			if (!(de > 0))
				break;
			beta = nu / de;
		}
		beta = fmin(fmax(beta, 0), 1);
		/* residual of C = F + beta B: light the backdrop behind cannot explain */
		double res = 0, var = 0;
		for (size_t k = 0; k < K; k++)
			for (int c = 0; c < 3; c++) {
				if (!USE(k, c))
					continue;
				double dC = obs[k].data[3 * p + c] - mc[c];
				double dB = ref[k].data[3 * p + c] - mb[c];
				res += (dC - beta * dB) * (dC - beta * dB);
				var += dC * dC;
			}
		*unexplained = den > 1e-3 * (double)n_use && res > o->resid_thr * fmax(var, den);
	} else {
		beta = diff / (double)n_use > diff_thr ? 0 : 1;
	}
#undef USE
	*alpha = (float)(1 - beta);
	for (int c = 0; c < 3; c++)
		F[c] = (float)fmax(mc[c] - beta * mb[c], 0);
}

/* Median of v[0..n-1] (n > 0; v is reordered). */
static double median(float *v, size_t n)
{
	return kth_float(v, n, n / 2);
}

/* The 4-neighbours of pixel q in a W x H image into nb; returns their number. */
static int neighbours4(size_t q, size_t W, size_t H, size_t nb[4])
{
	size_t x = q % W, y = q / W;
	int m = 0;

	if (x > 0)
		nb[m++] = q - 1;
	if (x + 1 < W)
		nb[m++] = q + 1;
	if (y > 0)
		nb[m++] = q - W;
	if (y + 1 < H)
		nb[m++] = q + W;
	return m;
}

/* Which pixels a region is made of (flip_regions, join_evidence). */
struct region_rule {
	const float *S, *D, *NL;
	float val;                      /* by value: S == val */
	bool evidence;                  /* by evidence: S empty and D > max(lo, k NL, cov_t Dcov) */
	double k, lo;
	const float *Dcov;              /* evidence: the most D that full coverage can give (or NULL) */
	double cov_t;
};

static bool region_member(const struct region_rule *r, size_t q)
{
	if (r->evidence)
		return r->S[q] == 0.0f && r->D[q] > fmax(r->lo, r->k * r->NL[q]) &&
		       (!r->Dcov || r->D[q] > r->cov_t * r->Dcov[q]);
	return r->S[q] == r->val;
}

/*
 * Grow the 4-connected region of seed s (a member, not yet seen) into comp;
 * returns its size. border: it reaches the image border; touches: one of its
 * neighbours is silhouette (S == 1). stack and comp hold W x H entries.
 */
static size_t grow_region(const struct region_rule *r, size_t W, size_t H, size_t s,
			  unsigned char *seen, size_t *stack, size_t *comp, bool *border,
			  bool *touches)
{
	size_t sp = 0, nc = 0;

	*border = *touches = false;
	stack[sp++] = s;
	seen[s] = 1;
	while (sp) {
		size_t q = stack[--sp], x = q % W, y = q / W, nb[4];
		int m = neighbours4(q, W, H, nb);
		comp[nc++] = q;
		if (x == 0 || y == 0 || x == W - 1 || y == H - 1)
			*border = true;
		for (int i = 0; i < m; i++) {
			*touches |= r->S[nb[i]] == 1.0f;
			if (!seen[nb[i]] && region_member(r, nb[i])) {
				seen[nb[i]] = 1;
				stack[sp++] = nb[i];
			}
		}
	}
	return nc;
}

/* The evidence that fills a hole whatever its size (fill_holes). */
struct hole_evidence {
	const float *D, *NL;            /* altered: sum D > sum max(lo, k NL) */
	double k, lo;
	double z;                       /* or (z > 0) sum (D - NL) > z of its noise (alpha_hole.h) */
	const struct vt_image *obs, *ref; /* the samples (z > 0: each pixel's count) */
	size_t K;
	const unsigned char *flat;      /* pixels alpha cannot be resolved at */
	size_t blind_limit;             /* holes all flat and below this are filled */
	size_t *glass, *blind;          /* pixels filled for each reason */
};

/*
 * Flip 4-connected regions of pixels equal to `val` (0 = empty, 1 = silhouette)
 * with fewer than `limit` pixels to the other value; empty regions touching the
 * image border are never filled (they are the background).
 */
static int flip_regions(float *S, size_t W, size_t H, float val, size_t limit,
			const struct hole_evidence *ev, size_t *flipped)
{
	size_t n = W * H, *stack = NULL, *comp = NULL;
	unsigned char *seen = NULL;
	int rc = 0;

	*flipped = 0;
	if (!limit && !ev)
		return 0;
	stack = malloc(n * sizeof(size_t));
	comp = malloc(n * sizeof(size_t));
	seen = calloc(n, 1);
	if (!stack || !comp || !seen) {
		rc = -ENOMEM;
		goto out;
	}
	const struct region_rule rule = { .S = S, .val = val };
	for (size_t s = 0; s < n; s++) {
		if (seen[s] || S[s] != val)
			continue;
		bool border, touches;
		size_t nc = grow_region(&rule, W, H, s, seen, stack, comp, &border, &touches);
		if (val == 0 && border)
			continue;
		bool flip = nc < limit;
		if (!flip && ev && ev->D) { /* the backdrop seen through it is altered: glass */
			double d = 0, t = 0;
			for (size_t i = 0; i < nc; i++)
				d += ev->D[comp[i]], t += fmax(ev->lo, ev->k * ev->NL[comp[i]]);
			if (d > t || (ev->z > 0 && alpha_hole_region_z(ev->D, ev->NL, ev->obs, ev->ref,
								       ev->K, comp, nc) > ev->z)) {
				flip = true;
				*ev->glass += nc;
			}
		}
		if (!flip && ev && ev->flat && nc < ev->blind_limit) {
			/* nothing is seen through it: no backdrop behind any pixel */
			size_t i = 0;
			while (i < nc && ev->flat[comp[i]])
				i++;
			if (i == nc) {
				flip = true;
				*ev->blind += nc;
			}
		}
		if (flip) {
			for (size_t i = 0; i < nc; i++)
				S[comp[i]] = 1 - val;
			*flipped += nc;
		}
	}
out:
	free(stack);
	free(comp);
	free(seen);
	return rc;
}

/*
 * The most mean |C - B| that full coverage can give at each pixel, into out:
 * C = (1 - a) B + a X with 0 <= X <= M, M the brightest level the pixel's
 * backdrops reach, so |C - B| <= a max(B, M - B); mean over backdrops and
 * channels as D. Evidence below alpha_t x this cannot show coverage above
 * alpha_t (a frosted rim pixel covered 2 %: noiseless, its scattered light
 * is plainly significant, yet the pixel is outside the silhouette).
 */
static void cover_bound(const struct vt_image *ref, size_t K, size_t n, float *out)
{
	for (size_t p = 0; p < n; p++) {
		double m[3] = { 0, 0, 0 }, sum = 0;
		size_t cnt = 0;
		for (size_t k = 0; k < K; k++)
			for (int c = 0; c < 3; c++) {
				double B = ref[k].data[3 * p + c];
				if (isfinite(B))
					m[c] = fmax(m[c], B);
			}
		for (size_t k = 0; k < K; k++)
			for (int c = 0; c < 3; c++) {
				double B = ref[k].data[3 * p + c];
				if (isfinite(B))
					sum += fmax(B, m[c] - B), cnt++;
			}
		out[p] = cnt ? (float)(sum / (double)cnt) : INFINITY;
	}
}

/*
 * Evidence regions: 4-connected regions of empty pixels whose backdrop is
 * altered (D > thr) that touch the silhouette and not the image border join
 * it (a glass rim refracting a dark, low-contrast part of the backdrop: its
 * alpha is not significant there, but the pixel is plainly not background).
 * Regions reaching the border are left alone (a monitor seam, a row of
 * render noise across the image).
 */
static int join_evidence(float *S, size_t W, size_t H, const float *D, const float *NL, double k,
			 double lo, const float *Dcov, double cov_t, size_t *joined)
{
	size_t n = W * H, *stack = NULL, *comp = NULL;
	unsigned char *seen = NULL;
	int rc = 0;

	*joined = 0;
	stack = malloc(n * sizeof(size_t));
	comp = malloc(n * sizeof(size_t));
	seen = calloc(n, 1);
	if (!stack || !comp || !seen) {
		rc = -ENOMEM;
		goto out;
	}
	const struct region_rule rule = { .S = S, .D = D, .NL = NL, .evidence = true, .k = k,
					  .lo = lo, .Dcov = Dcov, .cov_t = cov_t };
	for (size_t s = 0; s < n; s++) {
		if (seen[s] || !region_member(&rule, s))
			continue;
		bool border, touches;
		size_t nc = grow_region(&rule, W, H, s, seen, stack, comp, &border, &touches);
		if (border || !touches)
			continue;
		for (size_t i = 0; i < nc; i++)
			S[comp[i]] = 1.0f;
		*joined += nc;
	}
out:
	free(stack);
	free(comp);
	free(seen);
	return rc;
}

static int flip_small(float *S, size_t W, size_t H, float val, size_t limit, size_t *flipped)
{
	return flip_regions(S, W, H, val, limit, NULL, flipped);
}

/* Holes: enclosed empty regions below limit pixels, or whose mean difference D
 * exceeds their mean max(diff_min, diff_k NL) (the backdrop seen through them
 * is altered: glass), or, with the sensor's variance, whose summed excess
 * over the noise is more than hole_z of its standard deviations
 * (alpha_hole.h), or below blind_limit pixels and flat at every pixel
 * (no backdrop behind: nothing shows them to be holes). */
static int fill_holes(float *S, size_t W, size_t H, size_t limit, size_t blind_limit,
		      const float *D, const float *NL, const unsigned char *flat,
		      const struct vt_image *obs, const struct vt_image *ref, size_t K,
		      const struct alpha_opts *o, struct alpha_result *res)
{
	struct hole_evidence ev = { o->diff_k > 0 ? D : NULL, NL, o->diff_k, o->diff_min,
				    res->from_variance ? o->hole_z : 0, obs, ref, K, flat,
				    blind_limit, &res->n_glass, &res->n_blind };
	res->n_filled = res->n_glass = res->n_blind = 0;
	if (!limit) /* no filling at all */
		return 0;
	return flip_regions(S, W, H, 0.0f, limit, &ev, &res->n_filled);
}

/* The standard error of a measured alpha a at noise nl (mean |C - B|) and
 * backdrop contrast den (sum dB^2): sigma sqrt((1 + beta^2) / den), sigma =
 * sqrt(pi)/2 nl for Gaussian noise in C and B. */
static double alpha_se(double a, double nl, double den)
{
	double beta = 1 - a;
	return 0.886226925 * nl * sqrt((1 + beta * beta) / fmax(den, 1e-30));
}

/*
 * The silhouette before specks and holes, from the measured alpha, the
 * difference D, the backdrops' contrast DEN and the local noise NL (alpha.h).
 * count: record the rule counts in res.
 */
static void silhouette(struct alpha_result *res, const struct alpha_opts *o, const float *D,
		       const float *DEN, const float *NL, const bool *unexp, size_t n, float *S,
		       unsigned char *flat, bool count)
{
	for (size_t p = 0; p < n; p++) {
		/* alpha counts where it is significant: its standard error from the
		 * noise (sigma = sqrt(pi)/2 E|C - B| for Gaussian noise in C and B) and
		 * the backdrops' contrast (den = sum dB^2) is sigma sqrt((1 + beta^2) / den);
		 * where the backdrops hardly vary, the least-squares alpha is noise */
		double a = res->raw.data[p], se = alpha_se(a, NL[p], DEN[p]);
		if (flat)
			flat[p] = o->alpha_z * se >= 0.5;
		if (o->alpha_z * se >= 0.5) { /* too flat to resolve alpha: the difference decides */
			res->n_flat += count;
			S[p] = unexp[p] || D[p] > fmax(o->diff_min, o->diff_k * NL[p]) ? 1.0f : 0.0f;
			continue;
		}
		bool sig = a > o->alpha_z * se;
		/* with the sensor's noise, a significant alpha within one standard
		 * error below alpha_t is not shown to be below it and counts: an
		 * edge pixel left out composites as the backdrop straight through
		 * (glass that sends half its light elsewhere, as if it sent none),
		 * one taken in is fitted and finds its straight-through light
		 * (noiseless, se is the render noise's and the rule is alpha_t) */
		double at = res->from_variance ? o->alpha_t - se : o->alpha_t;
		res->n_insignificant += count && !unexp[p] && a > at && !sig;
		S[p] = unexp[p] || (a > at && sig) ? 1.0f : 0.0f;
	}
}

/*
 * The local noise NL (W x H): per tile of T = max(8, W / 20) pixels, the
 * median of D over the background pixels in it (the empty region of S that
 * reaches the image border), if they fill a quarter of the tile; other tiles
 * take the mean of their valid 8-neighbours, repeatedly (bounded); never
 * below the image's median (global): the local estimate only raises the
 * thresholds where the view is noisier.
 */
static int noise_map(const float *S, const float *D, size_t W, size_t H, double global, float *NL)
{
	size_t n = W * H, T = W / 20 > 8 ? W / 20 : 8, tw = (W + T - 1) / T, th = (H + T - 1) / T;
	unsigned char *bg = calloc(n, 1);
	size_t *stack = malloc(n * sizeof(size_t));
	float *buf = malloc(T * T * sizeof(float));
	double *tile = malloc(tw * th * sizeof(double)), *next = malloc(tw * th * sizeof(double));
	int rc = 0;
	if (!bg || !stack || !buf || !tile || !next) {
		rc = -ENOMEM;
		goto out;
	}
	/* the background: flood fill of empty pixels from the border */
	size_t sp = 0;
	for (size_t p = 0; p < n; p++) {
		size_t x = p % W, y = p / W;
		if ((x == 0 || y == 0 || x == W - 1 || y == H - 1) && S[p] == 0.0f && !bg[p])
			bg[p] = 1, stack[sp++] = p;
	}
	while (sp) {
		size_t q = stack[--sp], nb[4];
		int m = neighbours4(q, W, H, nb);
		for (int i = 0; i < m; i++)
			if (!bg[nb[i]] && S[nb[i]] == 0.0f)
				bg[nb[i]] = 1, stack[sp++] = nb[i];
	}
	size_t valid = 0;
	for (size_t ty = 0; ty < th; ty++)
		for (size_t tx = 0; tx < tw; tx++) {
			size_t m = 0, tot = 0;
			for (size_t y = ty * T; y < (ty + 1) * T && y < H; y++)
				for (size_t x = tx * T; x < (tx + 1) * T && x < W; x++, tot++)
					if (bg[y * W + x] && isfinite(D[y * W + x]))
						buf[m++] = D[y * W + x];
			tile[ty * tw + tx] = m && 4 * m >= tot ? median(buf, m) : -1;
			valid += tile[ty * tw + tx] >= 0;
		}
	for (size_t it = 0; valid && valid < tw * th && it < tw + th; it++) {
		memcpy(next, tile, tw * th * sizeof(double));
		for (size_t ty = 0; ty < th; ty++)
			for (size_t tx = 0; tx < tw; tx++) {
				if (tile[ty * tw + tx] >= 0)
					continue;
				double sum = 0;
				int k = 0;
				for (long dy = -1; dy <= 1; dy++)
					for (long dx = -1; dx <= 1; dx++) {
						long yy = (long)ty + dy, xx = (long)tx + dx;
						if (yy >= 0 && xx >= 0 && yy < (long)th && xx < (long)tw &&
						    tile[yy * (long)tw + xx] >= 0)
							sum += tile[yy * (long)tw + xx], k++;
					}
				if (k)
					next[ty * tw + tx] = sum / k, valid++;
			}
		memcpy(tile, next, tw * th * sizeof(double));
	}
	for (size_t p = 0; p < n; p++) {
		double v = tile[(p / W / T) * tw + (p % W) / T];
		NL[p] = (float)fmax(global, v);
	}
out:
	free(bg);
	free(stack);
	free(buf);
	free(tile);
	free(next);
	return rc;
}

/*
 * The local gradient of backdrops k0..k1-1 at (x, y): the RMS over them, the
 * channels and the four one-sided differences to the 4-neighbours of the
 * references (non-finite samples left out): how much the backdrop changes
 * across one camera pixel. One-sided, not central: where one pixel spans
 * about a stripe of the backdrop (a monitor seen at a grazing angle) the
 * central difference can vanish on a steep backdrop.
 */
static double grad_px(const struct vt_image *ref, size_t k0, size_t k1, size_t W, size_t H,
		      size_t x, size_t y)
{
	size_t p = y * W + x, nb[4];
	int kn = neighbours4(p, W, H, nb);
	size_t m = 0;
	double g2 = 0;

	for (size_t k = k0; k < k1; k++)
		for (int c = 0; c < 3; c++)
			for (int i = 0; i < kn; i++) {
				double d = ref[k].data[3 * nb[i] + c] - ref[k].data[3 * p + c];
				if (isfinite(d))
					g2 += d * d, m++;
			}
	/* the mean of the squared one-sided differences is |grad|^2 / 2 for a
	 * smooth backdrop */
	return m ? sqrt(2 * g2 / (double)m) : 0;
}

/* G (W x H): grad_px over all K backdrops. */
static void ref_gradient(const struct vt_image *ref, size_t K, size_t W, size_t H, float *G)
{
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++)
			G[y * W + x] = (float)grad_px(ref, 0, K, W, H, x, y);
}

/*
 * The misregistration term of the noise, c in NG = max(NL, c G): over the
 * background pixels bg[0..n-1] (D their differences, G their gradients), the
 * median difference of the steepest quarter against that of the flattest
 * quarter; c = sqrt(Dhi^2 - Dlo^2) / Ghi (Ghi the steep quarter's median
 * gradient) if the steep quarter differs by more than 1.5x, else 0 (the noise
 * does not follow the gradient). work holds n floats.
 */
static double grad_coeff(const float *D, const float *G, const size_t *bg, size_t n, float *work)
{
	if (n < 16)
		return 0;
	for (size_t i = 0; i < n; i++)
		work[i] = G[bg[i]];
	float g_lo = (float)kth_float(work, n, n / 4), g_hi = (float)kth_float(work, n, n - n / 4);
	size_t m = 0;
	for (size_t i = 0; i < n; i++)
		if (G[bg[i]] <= g_lo)
			work[m++] = D[bg[i]];
	double d_lo = m ? median(work, m) : 0;
	m = 0;
	for (size_t i = 0; i < n; i++)
		if (G[bg[i]] >= g_hi)
			work[m++] = D[bg[i]];
	double d_hi = m ? median(work, m) : 0;
	m = 0;
	for (size_t i = 0; i < n; i++)
		if (G[bg[i]] >= g_hi)
			work[m++] = G[bg[i]];
	double gm = m ? median(work, m) : 0;
	if (!(gm > 0) || !(d_hi > 1.5 * d_lo))
		return 0;
	return sqrt(d_hi * d_hi - d_lo * d_lo) / gm;
}

/*
 * Raise the noise NL to c G where the backdrops are steep (grad_coeff over the
 * preliminary background: not unexplained, raw alpha <= alpha_t); res->grad_c = c.
 */
static int grad_noise(const struct vt_image *ref, size_t K, size_t W, size_t H, const float *D,
		      const bool *unexp, struct alpha_result *res, const struct alpha_opts *o,
		      float *NL)
{
	size_t n = W * H, nbg = 0, *bg = malloc(n * sizeof(size_t));
	float *G = malloc(n * sizeof(float)), *work = malloc(n * sizeof(float));
	int rc = 0;

	if (!bg || !G || !work) {
		rc = -ENOMEM;
		goto out;
	}
	ref_gradient(ref, K, W, H, G);
	for (size_t p = 0; p < n; p++)
		if (!unexp[p] && res->raw.data[p] <= o->alpha_t && isfinite(D[p]))
			bg[nbg++] = p;
	res->grad_c = grad_coeff(D, G, bg, nbg, work);
	for (size_t p = 0; p < n; p++)
		NL[p] = fmaxf(NL[p], (float)(res->grad_c * G[p]));
out:
	free(bg);
	free(G);
	free(work);
	return rc;
}

/*
 * Spurs: silhouette pixels with at most one 4-neighbour in the silhouette
 * whose measured alpha is below `below` and under z_keep standard errors
 * (DEN, NL as in silhouette()), decided on S as it stands (one pass, so a
 * thin line loses at most its end pixels) and dropped. The silhouette of a
 * smooth outline has none; they are stray alphas stuck to its edge.
 */
static int drop_spurs(float *S, size_t W, size_t H, const float *raw, const float *DEN,
		      const float *NL, double below, double z_keep, size_t *dropped)
{
	size_t n = W * H, m = 0, *list = malloc(n * sizeof(size_t));

	*dropped = 0;
	if (!list)
		return -ENOMEM;
	for (size_t p = 0; p < n; p++) {
		size_t nb[4];
		int k = neighbours4(p, W, H, nb), in = 0;
		if (S[p] != 1.0f || !(raw[p] < below) ||
		    (z_keep > 0 && raw[p] >= z_keep * alpha_se(raw[p], NL[p], DEN[p])))
			continue;
		for (int i = 0; i < k; i++)
			in += S[nb[i]] == 1.0f;
		if (in <= 1)
			list[m++] = p;
	}
	for (size_t i = 0; i < m; i++)
		S[list[i]] = 0.0f;
	*dropped = m;
	free(list);
	return 0;
}

/*
 * Rim pixels: an empty pixel with at least two 4-neighbours in the silhouette
 * (a notch in the outline) joins it if one backdrop alone shows it altered:
 * that backdrop's mean |C - B| exceeds z times its noise, max(NL0, c G_k)
 * (NL0 the local noise, G_k that backdrop's gradient). A glass or mirror rim
 * that maps almost straight through alters the backdrop little, and often in
 * one backdrop only (the one whose stripes run across the displacement), so
 * the mean over backdrops misses it. The alteration must also exceed alpha_t
 * x the backdrop's brightest level, what more than alpha_t of coverage can
 * at least do. Decided on S as it stands (one pass).
 */
static int join_rim(float *S, size_t W, size_t H, const struct vt_image *obs,
		    const struct vt_image *ref, size_t K, const float *NL0, double c, double z,
		    double alpha_t, size_t *joined)
{
	size_t n = W * H, m = 0, *list = malloc(n * sizeof(size_t));
	double *floor_k = calloc(K, sizeof(double));

	*joined = 0;
	if (!list || !floor_k) {
		free(list);
		free(floor_k);
		return -ENOMEM;
	}
	/* coverage a changes a channel by at most a x the brightest the backdrop
	 * gets (C = (1 - a) B + a X, 0 <= X <= max B): below alpha_t x that, the
	 * pixel cannot be covered by more than alpha_t */
	for (size_t k = 0; k < K; k++)
		for (int ch = 0; ch < 3; ch++) {
			float mx = 0;
			for (size_t p = 0; p < n; p++)
				if (isfinite(ref[k].data[3 * p + ch]))
					mx = fmaxf(mx, ref[k].data[3 * p + ch]);
			floor_k[k] += alpha_t * mx / 3;
		}
	for (size_t p = 0; p < n; p++) {
		size_t nb[4], x = p % W, y = p / W;
		int kn = neighbours4(p, W, H, nb), in = 0;
		if (S[p] != 0.0f)
			continue;
		for (int i = 0; i < kn; i++)
			in += S[nb[i]] == 1.0f;
		if (in < 2)
			continue;
		bool alt = false;
		for (size_t k = 0; k < K && !alt; k++) {
			double d = 0;
			int cnt = 0;
			for (int ch = 0; ch < 3; ch++) {
				double v = fabs(obs[k].data[3 * p + ch] - ref[k].data[3 * p + ch]);
				if (isfinite(v))
					d += v, cnt++;
			}
			if (!cnt)
				continue;
			double nk = fmax(NL0[p], c * grad_px(ref, k, k + 1, W, H, x, y));
			alt = d / cnt > fmax(z * nk, floor_k[k]);
		}
		if (alt)
			list[m++] = p;
	}
	for (size_t i = 0; i < m; i++)
		S[list[i]] = 1.0f;
	*joined = m;
	free(list);
	free(floor_k);
	return 0;
}

/* The sensor's noise per pixel in the units of D (alpha.h, alpha_noise_add). */
void alpha_noise_add(const struct vt_image *obs, const struct vt_image *ref, const float *vobs,
		     size_t so, const float *vref, size_t sr, double *s, uint32_t *m)
{
	size_t n = obs->width * obs->height;
	for (size_t p = 0; p < n; p++)
		for (int c = 0; c < 3; c++) {
			size_t i = 3 * p + (size_t)c;
			if (!isfinite(obs->data[i]) || !isfinite(ref->data[i]))
				continue;
			double v = (double)vobs[so * p + (size_t)c] + vref[sr * p + (size_t)c];
			s[p] += sqrt(fmax(v, 0)), m[p]++;
		}
}

void alpha_noise_finish(const double *s, const uint32_t *m, size_t n, float *Ns)
{
	for (size_t p = 0; p < n; p++)
		Ns[p] = m[p] ? (float)(0.797884561 * s[p] / (double)m[p]) : 0.0f;
}

int alpha_fit(const struct vt_image *obs, const struct vt_image *ref, size_t K,
	      const struct alpha_opts *o, struct alpha_result *res, struct vt_err *err)
{
	return alpha_fit_noise(obs, ref, K, NULL, o, res, err);
}

int alpha_fit_var(const struct vt_image *obs, const struct vt_image *ref,
		  const struct vt_image *obs_var, const struct vt_image *ref_var, size_t K,
		  const struct alpha_opts *o, struct alpha_result *res, struct vt_err *err)
{
	if (!obs_var || !ref_var)
		return alpha_fit_noise(obs, ref, K, NULL, o, res, err);
	if (K < 1)
		return vt_errf(err, -VT_EMISSING,
			       "alpha: %zu backdrop(s); at least 2 with references are needed", K);
	size_t W = obs[0].width, H = obs[0].height, n = W * H;
	for (size_t k = 0; k < K; k++)
		if (obs[k].width != W || obs[k].height != H || ref[k].width != W ||
		    ref[k].height != H || obs[k].channels != 3 || ref[k].channels != 3)
			return vt_errf(err, -VT_EFORMAT,
				       "alpha: backdrop %zu or its reference is not %zux%zu RGB", k, W, H);
	for (size_t k = 0; k < K; k++)
		if (obs_var[k].width != W || obs_var[k].height != H || obs_var[k].channels != 3 ||
		    ref_var[k].width != W || ref_var[k].height != H || ref_var[k].channels != 3)
			return vt_errf(err, -VT_EFORMAT,
				       "alpha: the variance of backdrop %zu or its reference is not %zux%zu RGB",
				       k, W, H);
	double *s = calloc(n, sizeof(double));
	uint32_t *m = calloc(n, sizeof(uint32_t));
	float *Ns = malloc(n * sizeof(float));
	int rc = -ENOMEM;
	if (s && m && Ns) {
		for (size_t k = 0; k < K; k++)
			alpha_noise_add(&obs[k], &ref[k], obs_var[k].data, 3, ref_var[k].data, 3, s, m);
		alpha_noise_finish(s, m, n, Ns);
		rc = alpha_fit_noise(obs, ref, K, Ns, o, res, err);
	}
	free(s);
	free(m);
	free(Ns);
	return rc;
}

int alpha_fit_noise(const struct vt_image *obs, const struct vt_image *ref, size_t K,
		    const float *Ns_in, const struct alpha_opts *o, struct alpha_result *res,
		    struct vt_err *err)
{
	struct alpha_opts def, ov;
	float *S = NULL, *D = NULL, *N = NULL, *NL = NULL, *NL0 = NULL, *Ns = NULL;
	bool *sel = NULL;
	int rc;

	memset(res, 0, sizeof(*res));
	if (!o) {
		alpha_opts_default(&def);
		o = &def;
	}
	if (K < 2)
		return vt_errf(err, -VT_EMISSING,
			       "alpha: %zu backdrop(s); at least 2 with references are needed", K);
	size_t W = obs[0].width, H = obs[0].height;
	for (size_t k = 0; k < K; k++)
		if (obs[k].width != W || obs[k].height != H || ref[k].width != W ||
		    ref[k].height != H || obs[k].channels != 3 || ref[k].channels != 3)
			return vt_errf(err, -VT_EFORMAT,
				       "alpha: backdrop %zu or its reference is not %zux%zu RGB", k, W, H);
	bool have_var = Ns_in != NULL;
	if ((rc = img_alloc(&res->alpha, W, H, 2, err)) || (rc = img_alloc(&res->fg, W, H, 3, err)) ||
	    (rc = img_alloc(&res->raw, W, H, 1, err)))
		goto fail;
	size_t n = W * H;
	S = malloc(n * sizeof(float));
	D = malloc(n * sizeof(float));
	sel = malloc(n * sizeof(bool));
	N = malloc(n * sizeof(float));
	NL = malloc(n * sizeof(float));
	NL0 = malloc(n * sizeof(float));
	Ns = have_var ? malloc(n * sizeof(float)) : NULL;
	if (!S || !D || !sel || !N || !NL || !NL0 || (have_var && !Ns)) {
		rc = -ENOMEM;
		goto fail;
	}
	if (have_var) {
		/* thresholds from the noise: the sensor's, per pixel, is a floor
		 * under the measured noise everywhere, and replaces the absolute
		 * radiance floors (diff_min; diff_thr becomes diff_k x it) */
		memcpy(Ns, Ns_in, n * sizeof(float));
		ov = *o;
		ov.diff_min = 0;
		o = &ov;
	}
	res->from_variance = have_var;
	bool *unexp = sel;
	for (size_t p = 0; p < n; p++) {
		float a, F[3];
		double dthr = have_var ? o->diff_k * Ns[p] : o->diff_thr;
		fit_pixel(obs, ref, K, p, o, dthr, &a, F, &unexp[p], &D[p], &N[p]);
		res->raw.data[p] = a;
	}
	/* the noise: the median difference over the preliminary background */
	size_t nbg = 0;
	for (size_t p = 0; p < n; p++)
		if (!unexp[p] && res->raw.data[p] <= o->alpha_t && isfinite(D[p]))
			S[nbg++] = D[p];
	res->noise = nbg ? median(S, nbg) : 0;
	res->glass_thr = fmax(o->diff_min, o->diff_k * res->noise);
	res->join_thr = fmax(o->diff_min, o->join_k * res->noise);
	/* a first silhouette with the image's noise gives the background (the
	 * empty region reaching the border: no glass interior), whose local noise
	 * then sets every threshold (the noise varies over the view: a monitor
	 * seen at a grazing angle, a seam) */
	for (size_t p = 0; p < n; p++)
		NL[p] = Ns ? fmaxf((float)res->noise, Ns[p]) : (float)res->noise;
	if (o->local_noise) {
		silhouette(res, o, D, N, NL, unexp, n, S, NULL, false);
		if ((rc = noise_map(S, D, W, H, res->noise, NL)))
			goto fail;
		for (size_t p = 0; Ns && p < n; p++)
			NL[p] = fmaxf(NL[p], Ns[p]);
	}
	memcpy(NL0, NL, n * sizeof(float));
	if (o->grad_noise && (rc = grad_noise(ref, K, W, H, D, unexp, res, o, NL)))
		goto fail;
	unsigned char *flat = malloc(n);
	if (!flat) {
		rc = -ENOMEM;
		goto fail;
	}
	silhouette(res, o, D, N, NL, unexp, n, S, flat, true);
	res->n_e = alpha_n_e(o, W, H);
	res->n_speck = alpha_n_speck(o, W, H);
	/* the area scaling of n_e keeps holes one sees through open (a mug's
	 * handle at small sizes); a hole with no backdrop behind it shows nothing */
	size_t blind = o->n_e == ALPHA_AUTO ? ALPHA_N_E_REF : o->n_e;
	if ((rc = flip_small(S, W, H, 1.0f, res->n_speck, &res->n_removed)) == 0)
		rc = fill_holes(S, W, H, res->n_e, blind, D, NL, flat, obs, ref, K, o, res);
	free(flat);
	if (rc)
		goto fail;
	if (o->join_k > 0) {
		float *Dc = o->join_cov ? malloc(n * sizeof(float)) : NULL;
		if (o->join_cov && !Dc) {
			rc = -ENOMEM;
			goto fail;
		}
		if (Dc)
			cover_bound(ref, K, n, Dc);
		rc = join_evidence(S, W, H, D, NL, o->join_k, o->diff_min, Dc, o->alpha_t,
				   &res->n_joined);
		free(Dc);
		if (rc)
			goto fail;
	}
	if (o->rim_z > 0 && (rc = join_rim(S, W, H, obs, ref, K, NL0, res->grad_c, o->rim_z,
					   o->alpha_t, &res->n_rim)))
		goto fail;
	if (o->spur_alpha > 0 && (rc = drop_spurs(S, W, H, res->raw.data, N, NL, o->spur_alpha,
						  o->spur_z, &res->n_spurs)))
		goto fail;
	for (size_t p = 0; p < n; p++) {
		size_t x = p % W, y = p / W;
		float a = 0;
		if (S[p] > 0.5f) {
			bool inside = (x == 0 || S[p - 1] > 0.5f) && (x + 1 == W || S[p + 1] > 0.5f) &&
				      (y == 0 || S[p - W] > 0.5f) && (y + 1 == H || S[p + W] > 0.5f);
			a = inside ? 1.0f : fmaxf(res->raw.data[p], (float)o->alpha_t);
			res->n_object++;
		}
		res->alpha.data[2 * p] = a;
		res->alpha.data[2 * p + 1] = S[p];
		/* F with the final alpha: mean_k(C - (1 - alpha) B) */
		for (int c = 0; c < 3; c++) {
			double mc = 0, mb = 0;
			size_t cnt = 0;
			for (size_t k = 0; k < K; k++) {
				double C = obs[k].data[3 * p + c], B = ref[k].data[3 * p + c];
				if (isfinite(C) && isfinite(B))
					mc += C, mb += B, cnt++;
			}
			double f = cnt ? (mc - (1 - a) * mb) / (double)cnt : 0;
			res->fg.data[3 * p + c] = (float)fmax(f, 0);
		}
	}
	free(S);
	free(D);
	free(sel);
	free(N);
	free(NL);
	free(NL0);
	free(Ns);
	return 0;
fail:
	free(S);
	free(D);
	free(sel);
	free(N);
	free(NL);
	free(NL0);
	free(Ns);
	alpha_result_free(res);
	return rc;
}

double alpha_iou(const struct vt_image *a, size_t ca, const struct vt_image *b, size_t cb,
		 double thr)
{
	size_t inter = 0, uni = 0, n = a->width * a->height;
	if (a->width != b->width || a->height != b->height)
		return 0;
	for (size_t p = 0; p < n; p++) {
		bool x = a->data[p * a->channels + ca] > thr, y = b->data[p * b->channels + cb] > thr;
		inter += x && y;
		uni += x || y;
	}
	return uni ? (double)inter / (double)uni : 1.0;
}
