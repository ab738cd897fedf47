#include "workers/hdr.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Rounds of "weights from the estimate, estimate from the weights" (two settle it). */
#define HDR_VAR_ROUNDS 2
/* An exposure whose mean at the estimate is within this many sd of saturation is left out. */
#define HDR_SAT_MARGIN_SD 3
/* The floor's censoring is left out of an uncensored sample's weight where
 * the floor lies more than this many sd below the mean (it changes the
 * weight by < 1e-4 there). */
#define HDR_CENS_SD 3

/*
 * The camera's noise model: its "noise" block, or for a camera made in
 * code (no block loaded) the sensor fields it carries (lib/rig.h).
 */
static void noise_of(const struct rig_camera *cam, struct rig_noise *n)
{
	double maxdn = (double)((1u << cam->bits) - 1);

	*n = cam->noise;
	if (n->K_dn_per_e > 0 && n->saturation_dn > n->dark_dn)
		return;
	n->K_dn_per_e = maxdn / cam->full_well_e;
	n->read_noise_e = cam->read_noise_e;
	n->dark_dn = 0;
	n->saturation_dn = maxdn;
}

/*
 * The inverse response at raw sample dn: from lut (the curve at every whole
 * DN, which is what a camera delivers) when dn is whole, else computed;
 * *dx the inverse response's slope there, per DN. The same values either
 * way, so the table changes the speed only.
 */
struct inv_ctx {
	struct rig_curve resp;
	const double *lut, *slope;
	size_t n_lut;
	double dark, span;      /* y = (dn - dark) / span */
};

static double curve_slope(const struct inv_ctx *c, double y)
{
	double h = 0.5 / c->span, a = y - h < 0 ? 0 : y - h, b = y + h > 1 ? 1 : y + h;

	return (rig_curve_inverse(&c->resp, b) - rig_curve_inverse(&c->resp, a)) / ((b - a) * c->span);
}

static inline double inverse_at(const struct inv_ctx *c, double dn, double y, double *dx)
{
	if (dn >= 0 && dn < (double)c->n_lut && dn == floor(dn)) {
		*dx = c->slope[(size_t)dn];
		return c->lut[(size_t)dn];
	}
	*dx = curve_slope(c, y < 0 ? 0 : y > 1 ? 1 : y);
	return rig_curve_inverse(&c->resp, y < 0 ? 0 : y > 1 ? 1 : y);
}

/* One exposure's constants: radiance per unit of x, electrons per unit radiance. */
struct exp_k {
	double inv;             /* radiance of x = 1 */
	double a;               /* electrons per unit radiance (e_per_radiance_ms * t) */
	double fs;              /* electrons of x = 1 */
	double inv_a2;          /* 1 / a^2 */
	double L_clear;         /* radiance below which the mean is clear of saturation */
	double e_floor;         /* electrons below which the sensor reads its floor (dark level) */
	double w0, val0;        /* a censored sample's weight and value at L <= 0 (reading_weight) */
	double p0, fac0;        /* an uncensored sample's floor terms at L <= 0 (the same b for all) */
	const double *mt;       /* reading terms by electrons mu on [0, mu_hi] (mu_tab_init), or NULL */
	double mu_hi, inv_h;
};

/* Variance of one sample's radiance at true radiance L under the noise model. */
static inline double sample_var(const struct exp_k *k, double read2, double dx, double L)
{
	double q = k->fs * dx; /* electrons per DN step there */
	double ve = (L > 0 ? L * k->a : 0) + read2 + q * q / 12;

	return ve / (k->a * k->a);
}

/*
 * One exposure's reading at estimate L, where the sensor clips at its floor:
 * a sample at or below the dark level (censored) says only that the
 * electrons X ~ N(mu, s^2) before the DN rounding (mu = L a, s^2 = mu +
 * read^2) fell below e_floor, so it stands for E[X | X < e_floor] = mu -
 * s lambda (lambda = phi(b) / Phi(b), b = (e_floor - mu) / s: the truncated
 * normal's mean), written to *val (radiance). Dropping such samples, or
 * taking them as the floor, biases a dim pixel high: a black frame by ~0.4
 * sd, which every capture less the black frame then carries low (its dim
 * tails, which set a lobe's width). A reading is X where X >= e_floor and
 * the censored mean below: unbiased at the true L, with variance s^2 (1 -
 * Phi(b) (1 - b lambda - lambda^2)) (the censored part has no spread) plus
 * the DN step's q^2 / 12 where it is not censored. Returned is the weight,
 * its inverse in radiance (a^2 / (mu + e0) clear of the floor, e0 = read^2 +
 * q^2 / 12, as a sample's); L below 0 (an unbiased estimate near 0 can be)
 * is taken as 0.
 */
/* The truncated normal's terms at b = (floor - mean) / sd: Phi(b), lambda and
 * the reading's variance factor 1 - Phi(b) (1 - b lambda - lambda^2). */
static void cens_terms(double b, double *p, double *lam, double *fac)
{
	*p = 0.5 * erfc(-b * M_SQRT1_2);
	*lam = *p > 1e-300 ? exp(-0.5 * b * b) / (sqrt(2 * M_PI) * *p) : -b;
	*fac = 1 - *p * (1 - b * *lam - *lam * *lam);
}

/* cens_terms tabulated on [-HDR_CENS_SD, HDR_CENS_SD] (linear
 * interpolation, relative error < 1e-5): the merge evaluates them for
 * every dim sample in every round */
#define CENS_TAB_N 600
struct cens_tab {
	double p[CENS_TAB_N + 1], lam[CENS_TAB_N + 1], fac[CENS_TAB_N + 1];
};

static void cens_tab_init(struct cens_tab *t)
{
	for (int i = 0; i <= CENS_TAB_N; i++)
		cens_terms(-HDR_CENS_SD + 2.0 * HDR_CENS_SD * i / CENS_TAB_N, &t->p[i], &t->lam[i],
			   &t->fac[i]);
}

static inline void cens_lookup(const struct cens_tab *t, double b, double *p, double *lam,
			       double *fac)
{
	double u = (b + HDR_CENS_SD) * (CENS_TAB_N / (2.0 * HDR_CENS_SD));
	if (!(u >= 0 && u < CENS_TAB_N)) {
		cens_terms(b, p, lam, fac);
		return;
	}
	int i = (int)u;
	double f = u - i;
	*p = t->p[i] + f * (t->p[i + 1] - t->p[i]);
	*lam = t->lam[i] + f * (t->lam[i + 1] - t->lam[i]);
	*fac = t->fac[i] + f * (t->fac[i + 1] - t->fac[i]);
}

static inline double reading_weight(const struct exp_k *k, const struct cens_tab *t, double e0,
			     double read2, double L, bool cens, double *val)
{
	double mu = L > 0 ? L * k->a : 0, s2 = mu + read2, dm = mu - k->e_floor;
	if (!cens && dm > 0 && dm * dm > HDR_CENS_SD * HDR_CENS_SD * s2)
		return k->a * k->a / (mu + e0);
	if (mu == 0 && k->w0 > 0) { /* the common case: a dark pixel, terms computed once */
		if (!cens)
			return k->a * k->a / (read2 * k->fac0 + (1 - k->p0) * (e0 - read2));
		*val = k->val0;
		return k->w0;
	}
	double s = sqrt(s2), b = -dm / s, p, lam, fac;
	cens_lookup(t, b, &p, &lam, &fac);
	if (cens)
		*val = (mu - s * lam) / k->a;
	return k->a * k->a / (s2 * fac + (1 - p) * (e0 - read2));
}

/*
 * An exposure's reading terms as functions of the mean electrons mu alone
 * (b = (e_floor - mu) / sqrt(mu + read^2) is, per exposure), on [0, mu_hi]
 * where an uncensored sample is not clear of the floor: per node A = s^2 fac
 * - (1 - p) read^2, B = 1 - p, C = mu - s lambda, so a reading's weight is
 * a^2 / (A + B e0) and a censored one's value C / a (reading_weight without
 * its square root and divisions; linear interpolation, relative error
 * < 1e-5 at MU_TAB_N nodes over the few sd of mu_hi).
 */
#define MU_TAB_N 512
static bool mu_tab_init(struct exp_k *k, double read2, double *t)
{
	double r = (HDR_CENS_SD + sqrt(HDR_CENS_SD * HDR_CENS_SD + 4 * (read2 + k->e_floor))) / 2;
	k->mu_hi = r * r - read2;
	k->inv_h = MU_TAB_N / k->mu_hi;
	for (int j = 0; j <= MU_TAB_N; j++) {
		double mu = k->mu_hi * j / MU_TAB_N, s2 = mu + read2, sd = sqrt(s2), p, lam, fac;
		cens_terms((k->e_floor - mu) / sd, &p, &lam, &fac);
		t[3 * j] = s2 * fac - (1 - p) * read2;
		t[3 * j + 1] = 1 - p;
		t[3 * j + 2] = mu - sd * lam;
	}
	k->mt = t;
	return true;
}

/* kept results of channels near the floor (hdr_merge_var) */
#define MEMO_BITS 13
#define MEMO_N (1u << MEMO_BITS)
struct memo {
	uint64_t key;
	float L, V;
	int f;
};

/*
 * The variance merge averages, at estimate L, the samples the sensor did not
 * clip (use[]) from exposures whose distribution at L stays clear of
 * saturation (L < L_clear: mean + 3 sd below z_hi). Leaving out only the
 * samples that happen to clip would keep the low half of an exposure near
 * saturation and bias the mean low. The shortest usable exposure always
 * stays.
 */
int hdr_merge_var(const struct rig_camera *cam, const struct hdr_exposure *ex, size_t n,
		  const struct hdr_opts *opts, struct vt_image *radiance,
		  struct vt_image *variance, struct vt_image *flags, struct vt_err *err)
{
	double zlo = opts && opts->z_hi > 0 ? opts->z_lo : 0.02;
	double zhi = opts && opts->z_hi > 0 ? opts->z_hi : 0.98;
	bool hat = opts && opts->weighting == HDR_WEIGHT_HAT;
	double maxdn = (double)((1u << cam->bits) - 1);
	struct exp_k k[HDR_MAX_EXPOSURES];
	struct rig_noise nm;
	size_t shortest = 0, longest = 0, w, h;
	int rc;

	if (n < 1 || n > HDR_MAX_EXPOSURES)
		return vt_errf(err, -VT_ERANGE, "hdr: %zu exposures (1..%d)", n, HDR_MAX_EXPOSURES);
	if (!(zlo >= 0 && zlo < zhi && zhi <= 1))
		return vt_errf(err, -VT_ERANGE, "hdr: limits z_lo %g, z_hi %g (0 <= z_lo < z_hi <= 1)",
			       zlo, zhi);
	noise_of(cam, &nm);
	w = ex[0].dn->width;
	h = ex[0].dn->height;
	for (size_t i = 0; i < n; i++) {
		double g = ex[i].gain > 0 ? ex[i].gain : 1;
		if (ex[i].dn->width != w || ex[i].dn->height != h || ex[i].dn->channels != 3)
			return vt_errf(err, -VT_ERANGE, "hdr: exposure %zu is %zux%zux%zu, expected %zux%zux3",
				       i, ex[i].dn->width, ex[i].dn->height, ex[i].dn->channels, w, h);
		if (!(ex[i].exposure_ms > 0) || !isfinite(ex[i].exposure_ms))
			return vt_errf(err, -VT_ERANGE, "hdr: exposure %zu has time %g ms", i,
				       ex[i].exposure_ms);
		k[i].a = cam->e_per_radiance_ms * ex[i].exposure_ms;
		k[i].fs = (nm.saturation_dn - nm.dark_dn) / (nm.K_dn_per_e * g);
		k[i].inv = k[i].fs / k[i].a;
		/* the shortest exposure has the most radiance per unit of x */
		if (k[i].inv > k[shortest].inv)
			shortest = i;
		if (k[i].inv < k[longest].inv)
			longest = i;
	}
	struct inv_ctx ic = { .dark = nm.dark_dn, .span = nm.saturation_dn - nm.dark_dn };
	rig_curve_prepare(&cam->response, &ic.resp);
	/* worth its maxdn + 1 evaluations when the image has more samples than that */
	double *lut = NULL;
	if (cam->bits <= 16 && w * h * 3 * n > 4 * ((size_t)maxdn + 1) &&
	    (lut = malloc(2 * ((size_t)maxdn + 1) * sizeof(*lut)))) {
		double *slope = lut + (size_t)maxdn + 1;
		ic.n_lut = (size_t)maxdn + 1;
		for (size_t i = 0; i < ic.n_lut; i++) {
			double y = ((double)i - ic.dark) / ic.span;
			y = y < 0 ? 0 : y > 1 ? 1 : y;
			lut[i] = rig_curve_inverse(&ic.resp, y);
			slope[i] = curve_slope(&ic, y);
		}
		ic.lut = lut;
		ic.slope = slope;
	}
	if ((rc = img_alloc(radiance, w, h, 3, err))) {
		free(lut);
		return rc;
	}
	if (variance && (rc = img_alloc(variance, w, h, 3, err))) {
		img_free(radiance);
		free(lut);
		return rc;
	}
	if (flags && (rc = img_alloc(flags, w, h, 1, err))) {
		img_free(radiance);
		if (variance)
			img_free(variance);
		free(lut);
		return rc;
	}
	double read2 = nm.read_noise_e * nm.read_noise_e;
	struct cens_tab ct;
	double *mtab = NULL;
	if (!hat) {
		cens_tab_init(&ct);
		if (read2 > 0) /* any size of image: the same values */
			mtab = malloc(n * 3 * (MU_TAB_N + 1) * sizeof(*mtab));
	}
	double xhi = rig_curve_inverse(&ic.resp, zhi); /* saturation limit in irradiance */
	for (size_t i = 0; i < n; i++) {
		/* L a + 3 sqrt(L a + r^2) < xhi fs: with u = sqrt(L a + r^2), u^2 + 3u < xhi fs + r^2 */
		double c = xhi * k[i].fs + read2;
		double u = (-HDR_SAT_MARGIN_SD + sqrt(HDR_SAT_MARGIN_SD * HDR_SAT_MARGIN_SD + 4 * c)) / 2;
		k[i].inv_a2 = 1 / (k[i].a * k[i].a);
		k[i].L_clear = (u * u - read2) / k[i].a;
		/* the floor: the dark level reads where the response is below half a DN above it */
		k[i].e_floor = rig_curve_inverse(&ic.resp, 0.5 / ic.span) * k[i].fs;
		/* a censored sample (at the dark level's DN step) at L <= 0, computed once */
		double dx0, q0;
		inverse_at(&ic, nm.dark_dn, 0, &dx0);
		q0 = k[i].fs * dx0;
		k[i].w0 = 0;
		if (!hat && read2 > 0) { /* else no fast path (reading_weight as is) */
			double lam0;
			cens_lookup(&ct, k[i].e_floor / sqrt(read2), &k[i].p0, &lam0, &k[i].fac0);
			k[i].w0 = reading_weight(&k[i], &ct, read2 + q0 * q0 / 12, read2, 0, true,
						 &k[i].val0);
		}
		k[i].mt = NULL; /* made where first needed (mu_tab_init) */
	}
	/* A channel's result is a function of its raw samples alone; near the
	 * floor (the costly rounds) few tuples of whole DN occur (a dark frame,
	 * a black backdrop), so their results are kept: the same values, once */
	struct memo *memo = NULL;
	double dn_near[HDR_MAX_EXPOSURES]; /* a sample can make its channel near the floor below this DN */
	if (!hat && ic.lut && cam->bits * n <= 60 && (memo = calloc(MEMO_N, sizeof(*memo))))
		for (size_t i = 0; i < n; i++) {
			dn_near[i] = 0;
			for (size_t d = 0; d < ic.n_lut; d++) {
				double mu1 = ic.lut[d] * k[i].inv * k[i].a, dm1 = mu1 - k[i].e_floor;
				if (d <= ic.dark || !(dm1 > 0 && dm1 * dm1 > HDR_CENS_SD * HDR_CENS_SD * (mu1 + read2)))
					dn_near[i] = (double)d + 1;
			}
		}
	for (size_t p = 0; p < w * h; p++) {
		int f = HDR_OK;
		for (int c = 0; c < 3; c++) {
			double Li[HDR_MAX_EXPOSURES], dxi[HDR_MAX_EXPOSURES], hw[HDR_MAX_EXPOSURES];
			double e0[HDR_MAX_EXPOSURES]; /* electrons^2: read noise and the DN step */
			bool use[HDR_MAX_EXPOSURES], cens[HDR_MAX_EXPOSURES];
			bool all_sat = true, all_dark = true, near = false;
			int fc = HDR_OK; /* this channel's flags */
			size_t n_use = 0, n_cens = 0, first = n;
			uint64_t key = 0; /* 1 + the samples in base maxdn + 1; 0: not kept */
			struct memo *m = NULL;
			bool cand = false;
			for (size_t i = 0; memo && i < n && !cand; i++)
				cand = ex[i].dn->data[p * 3 + c] < dn_near[i];
			if (cand) {
				key = 1;
				for (size_t i = n; i-- > 0;) {
					double dn = ex[i].dn->data[p * 3 + c];
					if (!(dn >= 0 && dn <= maxdn && dn == (double)(uint32_t)dn)) {
						key = 0;
						break;
					}
					key = key * ((uint64_t)maxdn + 1) + (uint32_t)dn;
				}
				if (key) {
					m = &memo[(key * 0x9E3779B97F4A7C15ull) >> (64 - MEMO_BITS)];
					if (m->key == key) {
						f |= m->f;
						radiance->data[p * 3 + c] = m->L;
						if (variance)
							variance->data[p * 3 + c] = m->V;
						continue;
					}
				}
			}
			for (size_t i = 0; i < n; i++) {
				double dn = ex[i].dn->data[p * 3 + c];
				double y = isfinite(dn) ? (dn - ic.dark) / ic.span : 0;
				if (y < zhi)
					all_sat = false;
				if (y > zlo)
					all_dark = false;
				Li[i] = inverse_at(&ic, isfinite(dn) ? dn : 0, y, &dxi[i]) * k[i].inv;
				double q = k[i].fs * dxi[i];
				e0[i] = read2 + q * q / 12;
				hw[i] = fmin(y - zlo, zhi - y);
				/* the variance merge takes every sample the sensor did not clip:
				 * not saturated, and above the floor (a sample at the dark level
				 * may stand for negative electrons) */
				use[i] = hat ? hw[i] > 0 : y < zhi && y > 0;
				/* at or below the floor: censored (reading_weight), variance merge only */
				cens[i] = !hat && isfinite(dn) && y <= 0;
				n_cens += cens[i];
				if (use[i]) {
					n_use++;
					if (first == n || k[i].a < k[first].a)
						first = i;
				}
			}
			double L, V;
			if (n_use && hat) {
				double num = 0, den = 0, sw2v = 0;
				for (size_t i = 0; i < n; i++)
					if (use[i]) {
						num += hw[i] * Li[i];
						den += hw[i];
					}
				L = num / den;
				for (size_t i = 0; i < n; i++)
					if (use[i])
						sw2v += hw[i] * hw[i] * (L * k[i].a + e0[i]) * k[i].inv_a2;
				V = sw2v / (den * den);
			} else if (n_use || n_cens) {
				/* weights: the inverse of each exposure's reading variance at the
				 * estimate L (a^2 / (L a + e0) clear of the floor; reading_var
				 * near it, where a censored sample stands for its conditional
				 * mean); only exposures clear of saturation at L (the shortest
				 * usable always); a pixel at the floor everywhere starts at 0 */
				double den = 0;
				L = n_use ? Li[first] : 0;
				int rounds = HDR_VAR_ROUNDS;
				bool sec = false; /* secant steps, from (Lp, dp) */
				double Lp = 0, dp = 0;
				near = n_cens > 0;
				for (size_t i = 0; i < n && !near; i++) {
					double mu1 = Li[i] * k[i].a, dm1 = mu1 - k[i].e_floor;
					near = use[i] && !(dm1 > 0 && dm1 * dm1 > HDR_CENS_SD * HDR_CENS_SD * (mu1 + read2));
				}
				if (near) {
					/* near the floor: first the estimate from the weights at L <= 0
					 * (each exposure's constants); at or below 0 it is the fixed
					 * point (its weights are those at 0), else a start closer to
					 * it than one sample */
					double num = 0;
					for (size_t i = 0; i < n; i++) {
						if (!(use[i] || cens[i]) ||
						    (i != first && !cens[i] && !(0 < k[i].L_clear)))
							continue;
						double v = Li[i];
						double wt = reading_weight(&k[i], &ct, e0[i], read2, 0, cens[i], &v);
						num += wt * v;
						den += wt;
					}
					L = num / den;
					if (!(L > 0) || !n_use) /* at the floor everywhere: <= 0 */
						rounds = -1;
					sec = true; /* d(0) = L */
					dp = L;
				}
				for (int r = 0; r <= rounds; r++) {
					double num = 0;
					den = 0;
					for (size_t i = 0; i < n; i++) {
						if (!(use[i] || cens[i]) ||
						    (i != first && !cens[i] && !(L < k[i].L_clear)))
							continue;
						double v = Li[i], mu = L > 0 ? L * k[i].a : 0;
						double dm = mu - k[i].e_floor, wt;
						if (!cens[i] && dm > 0 &&
						    dm * dm > HDR_CENS_SD * HDR_CENS_SD * (mu + read2))
							wt = k[i].a * k[i].a / (mu + e0[i]); /* clear of the floor */
						else if (mtab && mu > 0 && k[i].e_floor >= 0 &&
							 (k[i].mt || mu_tab_init(&k[i], read2, mtab + i * 3 * (MU_TAB_N + 1))) &&
							 mu * k[i].inv_h < MU_TAB_N) {
							double u = mu * k[i].inv_h;
							int j = (int)u;
							double fr = u - j;
							const double *t0 = k[i].mt + 3 * j;
							double A = t0[0] + fr * (t0[3] - t0[0]);
							double B = t0[1] + fr * (t0[4] - t0[1]);
							wt = k[i].a * k[i].a / (A + B * e0[i]);
							if (cens[i])
								v = (t0[2] + fr * (t0[5] - t0[2])) / k[i].a;
						} else
							wt = reading_weight(&k[i], &ct, e0[i], read2, L, cens[i], &v);
						num += wt * v;
						den += wt;
					}
					if (r < rounds) {
						double Ln = num / den, d = Ln - L;
						/* settled: the estimate moved by under 1e-3 of its
						 * sd, so the weights at Ln are those at L */
						bool settled = d * d * den < 1e-6;
						if (!settled && sec && d != dp) {
							/* the secant on d(L) = Ln - L: near the floor the
							 * weights change with L, and the plain rounds
							 * creep */
							double Ls = L - d * (L - Lp) / (d - dp);
							Lp = L;
							dp = d;
							if (Ls > 0 && isfinite(Ls))
								Ln = Ls;
						}
						L = Ln;
						if (settled)
							break;
					}
				}
				V = 1 / den; /* at the final estimate's weights */
			} else if (all_sat) {
				L = k[shortest].inv;
				V = L * L; /* a lower bound: as uncertain as it is large */
				fc |= HDR_SATURATED;
			} else {
				/* nothing usable (at the floor, or outside the hat's limits
				 * everywhere): the longest exposure */
				L = Li[longest];
				V = (L * k[longest].a + e0[longest]) * k[longest].inv_a2;
			}
			if (all_dark && !all_sat)
				fc |= HDR_DARK;
			if (!isfinite(L) || !isfinite(V)) { /* cannot happen with finite input */
				L = 0;
				V = 0;
			}
			f |= fc;
			radiance->data[p * 3 + c] = (float)L;
			if (variance)
				variance->data[p * 3 + c] = (float)V;
			if (m && near)
				*m = (struct memo){ key, (float)L, (float)V, fc };
		}
		if (flags)
			flags->data[p] = (float)f;
	}
	free(memo);
	free(mtab);
	free(lut);
	return 0;
}

int hdr_merge(const struct rig_camera *cam, const struct hdr_exposure *ex, size_t n,
	      const struct hdr_opts *opts, struct vt_image *radiance, struct vt_image *flags,
	      struct vt_err *err)
{
	return hdr_merge_var(cam, ex, n, opts, radiance, NULL, flags, err);
}

double hdr_sample_variance(const struct rig_camera *cam, double exposure_ms, double gain,
			   double dn, double radiance)
{
	struct rig_noise nm;
	struct inv_ctx ic;
	struct exp_k k;
	double dx;

	noise_of(cam, &nm);
	memset(&ic, 0, sizeof(ic));
	ic.dark = nm.dark_dn;
	ic.span = nm.saturation_dn - nm.dark_dn;
	rig_curve_prepare(&cam->response, &ic.resp);
	inverse_at(&ic, -1, (dn - ic.dark) / ic.span, &dx);
	k.a = cam->e_per_radiance_ms * exposure_ms;
	k.fs = ic.span / (nm.K_dn_per_e * (gain > 0 ? gain : 1));
	k.inv = k.fs / k.a;
	return sample_var(&k, nm.read_noise_e * nm.read_noise_e, dx, radiance);
}
