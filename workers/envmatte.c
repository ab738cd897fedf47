#include "workers/envmatte.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/kth.h"
#include "workers/em_lobe.h"
#include "workers/em_sizetest.h"
#include "workers/em_start.h"

#define MIN_VALID 8             /* usable sweeps below which a pixel is unfittable */
#define EDGE_MODEL_REL 2e-3    /* relative accuracy of the monitor-edge truncation model */
/* active sweeps: the lobe's centre within sqrt(ACTIVE_K2) response sigmas (the
 * lobe's variance inflated 4x, plus 2 px) of the stripe, then 2 more sweeps each
 * side along each group: 4+ sigmas of the response, relative weight < 1e-4 */
#define ACTIVE_K2 16
/* one peak lobe leaving more than this of the energy unexplained is compared
 * with the broad lobe of the responses' moments */
#define MESSY_REL 0.05
/* one lobe leaving more than this of the energy unexplained: a hard pixel,
 * given the two-lobe starts with a broad remainder and 3 x max_iter */
#define BROAD_REL 1e-3
#define NOISE_SDS 3 /* standard deviations of a chi^2 the noise may leave */

void em_opts_default(struct em_opts *o)
{
	memset(o, 0, sizeof(*o));
	o->max_iter = 10;
	o->rss_tol = 0.05;
	o->max_lobes = 2;
	o->noise_rel = 1.5e-4;
	o->noise_abs = 1e-5;
	o->dark = 1e-4;
	o->try2_rel = 1e-4;
	o->min_amp_frac = 0.02;
	o->active_set = true;
	o->threads = 0;
	o->sweep_step = 1;
	o->dir_mask = 0;
	o->split_direct = false;
	o->use_variance = true;
}

/* ---- per-pixel fit --------------------------------------------------------- */

struct em_work {
	struct ems_solver *solver;
	size_t n;
	double *ysum, *w, *pred, *basis, *tmp;
	double *wc;             /* 3n per-channel weights 1 / variance (with a variance) */
	double *vk;             /* n: each channel sum's variance (with a variance) */
	bool weighted;          /* this pixel's fit is weighted by its variance */
	double rss_unit;        /* one sample's variance in the units of the RSS */
	double noise_unit;      /* of which the noise (less than rss_unit with a model error) */
	double *yact, *wact;
	struct ems_sweep *sact;
	unsigned char *mark;
	size_t n_try2;          /* pixels where a second lobe was tried */
};

void em_work_free(struct em_work *w)
{
	if (!w)
		return;
	ems_free(w->solver);
	free(w->ysum);
	free(w->w);
	free(w->pred);
	free(w->basis);
	free(w->tmp);
	free(w->wc);
	free(w->vk);
	free(w->yact);
	free(w->wact);
	free(w->sact);
	free(w->mark);
	free(w);
}

struct em_work *em_work_new(const struct em_sweepset *ss)
{
	struct em_work *w = calloc(1, sizeof(*w));
	size_t n = ss->n ? ss->n : 1;
	if (!w)
		return NULL;
	w->n = n;
	w->solver = ems_new(n);
	w->ysum = malloc(n * sizeof(double));
	w->w = malloc(n * sizeof(double));
	w->pred = malloc(n * sizeof(double));
	w->basis = malloc(2 * n * sizeof(double));
	w->tmp = malloc(3 * n * sizeof(double)); /* 3n: em_size_quadratic */
	w->wc = malloc(3 * n * sizeof(double));
	w->vk = malloc(n * sizeof(double));
	w->yact = malloc(n * sizeof(double));
	w->wact = malloc(n * sizeof(double));
	w->sact = malloc(n * sizeof(struct ems_sweep));
	w->mark = malloc(n);
	if (!w->solver || !w->ysum || !w->w || !w->pred || !w->basis || !w->tmp || !w->wc || !w->vk || !w->yact ||
	    !w->wact || !w->sact || !w->mark) {
		em_work_free(w);
		return NULL;
	}
	return w;
}

/* One lobe from the mean and variance of each group's whole response. */
static bool moments_init(const struct em_sweepset *ss, const struct em_work *w, double *x)
{
	return em_moments_lobe(ss, w->ysum, w->w, x);
}

bool em_near_edge(const double *x, int nl, double W, double H)
{
	for (int l = 0; l < nl; l++) {
		const double *p = x + EMS_LOBE_PARAMS * l;
		double suu, svv, suv;
		em_cov_of_params(p, &suu, &svv, &suv);
		double su = 5 * sqrt(suu + EMS_BOX_VAR), sv = 5 * sqrt(svv + EMS_BOX_VAR);
		if (p[1] - su < 0 || p[1] + su > W || p[2] - sv < 0 || p[2] + sv > H)
			return true;
	}
	return false;
}

/* The sweeps that the lobes x (or the data) reach, dilated by two along each group. */
static void active_problem(const struct em_sweepset *ss, struct em_work *w, const double *x,
			   int nl, double noise, struct ems_problem *p)
{
	size_t n = ss->n, na = 0;
	double cov[EMS_MAX_LOBES][3];
	for (int l = 0; l < nl; l++)
		em_cov_of_params(x + EMS_LOBE_PARAMS * l, &cov[l][0], &cov[l][1], &cov[l][2]);
	memset(w->mark, 0, n);
	for (size_t k = 0; k < n; k++) {
		const struct ems_sweep *s = &ss->sweep[k];
		if (w->w[k] > 0 && fabs(w->ysum[k]) > 3 * noise) {
			w->mark[k] = 1;
			continue;
		}
		for (int l = 0; l < nl; l++) {
			const double *q = x + EMS_LOBE_PARAMS * l;
			double v = s->du * s->du * cov[l][0] + 2 * s->du * s->dv * cov[l][2] +
				   s->dv * s->dv * cov[l][1];
			double T2 = s->sigma2 + 4 * v + 4 + EMS_BOX_VAR;
			double r = q[1] * s->du + q[2] * s->dv - s->offset_px;
			if (r * r < ACTIVE_K2 * T2) {
				w->mark[k] = 1;
				break;
			}
		}
	}
	for (size_t g = 0; g < ss->n_groups; g++) {
		size_t a = ss->group_start[g], b = ss->group_start[g + 1];
		for (int pass = 0; pass < 2; pass++)
			for (size_t i = a; i < b; i++) {
				size_t k = ss->order[i];
				if (w->mark[k] != 1 + pass)
					continue;
				if (i > a && !w->mark[ss->order[i - 1]])
					w->mark[ss->order[i - 1]] = 2 + pass;
				if (i + 1 < b && !w->mark[ss->order[i + 1]]) {
					w->mark[ss->order[i + 1]] = 2 + pass;
					i++;
				}
			}
	}
	for (size_t k = 0; k < n; k++)
		if (w->mark[k]) {
			w->sact[na] = ss->sweep[k];
			w->yact[na] = w->ysum[k];
			w->wact[na] = w->w[k];
			na++;
		}
	p->n = na;
	p->sweep = w->sact;
	p->y = w->yact;
	p->w = w->wact;
	p->mon_w = ss->mon_w;
	p->mon_h = ss->mon_h;
	p->edge = false;
	p->rss_tol = 0;
}

/* Refine nl lobes x; returns the RSS over every sweep (INFINITY on failure). */
static double refine(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		     double *x, int nl, double noise)
{
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	struct ems_problem act;
	double rss;
	for (int round = 0; round < 2; round++) {
		bool edge = em_near_edge(x, nl, ss->mon_w, ss->mon_h);
		if (o->active_set)
			active_problem(ss, w, x, nl, noise, &act);
		else
			act = full;
		act.edge = edge;
		if (act.n < (size_t)(EMS_LOBE_PARAMS * nl + 2))
			act = full, act.edge = edge;
		/* weighted: one sample's variance, but never below the scatter the
		 * samples show (noise, as without a variance): where the variance
		 * leaves out what the data carry (the simulator's sampling, a model
		 * error), LM polished the RSS by steps far below what the data
		 * resolve (wine glass noisy: the stage's instructions 2.33e9 ->
		 * 2.14e9, composite PSNR 29.96 -> 29.99 dB) */
		act.rss_tol = o->rss_tol * (w->weighted ? fmax(w->rss_unit, noise * noise) : noise * noise);
		if (ems_refine(w->solver, &act, nl, x, o->max_iter, &rss))
			return INFINITY;
		if (em_near_edge(x, nl, ss->mon_w, ss->mon_h) == edge)
			break;
	}
	full.edge = em_near_edge(x, nl, ss->mon_w, ss->mon_h);
	if (act.n == ss->n && act.edge == full.edge) /* every sweep active: rss is full's */
		return rss;
	return ems_rss(w->solver, &full, nl, x);
}

static double rms_rgb(const struct em_sweepset *ss, const struct em_work *w, const float *y)
{
	double s = 0;
	size_t c = 0;
	for (size_t k = 0; k < ss->n; k++)
		if (w->w[k] > 0)
			for (int ch = 0; ch < 3; ch++)
				s += (double)y[3 * k + ch] * y[3 * k + ch], c++;
	return c ? sqrt(s / c) : 0;
}

/* RGB amplitudes for fixed geometry (non-negative least squares), and the residual. */
static double amplitudes(const struct em_sweepset *ss, struct em_work *w, const double *x,
			 int nl, const float *y, double a[2][3])
{
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	full.edge = em_near_edge(x, nl, ss->mon_w, ss->mon_h);
	for (int l = 0; l < nl; l++) {
		double xl[EMS_LOBE_PARAMS];
		memcpy(xl, x + EMS_LOBE_PARAMS * l, sizeof(xl));
		xl[0] = 1;
		ems_predict(&full, 1, xl, w->basis + (size_t)l * ss->n, NULL);
	}
	const double *R0 = w->basis, *R1 = w->basis + ss->n;
	double s2 = 0;
	size_t cnt = 0;
	for (int ch = 0; ch < 3; ch++) {
		double m00 = 0, m01 = 0, m11 = 0, b0 = 0, b1 = 0, yy = 0;
		for (size_t k = 0; k < ss->n; k++) {
			if (!(w->w[k] > 0))
				continue;
			/* weighted: each channel's samples by 1 / their variance */
			double yk = y[3 * k + ch], q = w->weighted ? w->wc[3 * k + ch] : 1.0;
			m00 += q * R0[k] * R0[k];
			b0 += q * R0[k] * yk;
			yy += q * yk * yk;
			if (nl == 2) {
				m01 += q * R0[k] * R1[k];
				m11 += q * R1[k] * R1[k];
				b1 += q * R1[k] * yk;
			}
			cnt++;
		}
		double a0 = 0, a1 = 0;
		if (nl == 2) {
			a0 = a1 = -1; /* singular (a lobe the sweeps do not see): one lobe */
			double det = m00 * m11 - m01 * m01;
			if (det > 1e-12 * m00 * m11) {
				a0 = (m11 * b0 - m01 * b1) / det;
				a1 = (m00 * b1 - m01 * b0) / det;
			}
			if (!(a0 >= 0 && a1 >= 0)) { /* best single non-negative */
				double s0 = m00 > 0 ? fmax(b0 / m00, 0) : 0;
				double s1 = m11 > 0 ? fmax(b1 / m11, 0) : 0;
				double r0 = yy - 2 * s0 * b0 + s0 * s0 * m00;
				double r1 = yy - 2 * s1 * b1 + s1 * s1 * m11;
				if (r0 <= r1)
					a0 = s0, a1 = 0;
				else
					a0 = 0, a1 = s1;
			}
		} else {
			a0 = m00 > 0 ? fmax(b0 / m00, 0) : 0;
		}
		if (!isfinite(a0) || !isfinite(a1))
			a0 = a1 = 0;
		a[0][ch] = a0;
		a[1][ch] = a1;
		for (size_t k = 0; k < ss->n; k++) {
			if (!(w->w[k] > 0))
				continue;
			double r = y[3 * k + ch] - a0 * R0[k] - (nl == 2 ? a1 * R1[k] : 0);
			s2 += r * r;
		}
	}
	return cnt ? sqrt(s2 / cnt) : 0;
}

/* Median of a[0..m) (reordered in place), m > 0. */
static double median_inplace(double *a, size_t m) { return kth_double(a, m, m / 2); }

/*
 * Noise variance from the sweeps the lobe x does not reach (robust: 1.4826 *
 * median |y|, squared); 0 if there are too few of them.
 */
static double far_noise2(const struct em_sweepset *ss, struct em_work *w, const double *x,
			 double peak)
{
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	ems_predict(&full, 1, x, w->pred, NULL);
	size_t m = 0;
	for (size_t k = 0; k < ss->n; k++)
		if (w->w[k] > 0 && fabs(w->pred[k]) < 1e-4 * peak)
			w->tmp[m++] = fabs(w->ysum[k]);
	if (m < 16)
		return 0;
	double med = median_inplace(w->tmp, m);
	double s = 1.4826 * med;
	return s * s;
}

/* One pixel's fit in progress (em_fit_pixel's steps share it). */
struct pixel_fit {
	const struct em_sweepset *ss;
	const struct em_opts *o;
	struct em_work *w;
	const float *y;                 /* ss->n RGB responses */
	const float *var;               /* their variances, or NULL */
	size_t valid;                   /* usable sweeps */
	double peak, yy, noise;         /* peak and energy of the channel sums; noise level */
	int ninit;                      /* closed-form lobes found (x1, xb); 0 after the moments lobe */
	bool have_x0;
	double x0[EMS_LOBE_PARAMS];     /* the closed-form peak lobe, before refinement */
	double x1[EMS_LOBE_PARAMS];     /* the one-lobe fit */
	double xb[EMS_LOBE_PARAMS];     /* the closed form's second lobe (ninit == 2) */
	double x2[2 * EMS_LOBE_PARAMS]; /* the two-lobe fit */
	double rss1;                    /* x1's RSS over every sweep */
};

/*
 * Residual weights sqrt(vbar / v_k) of the valid samples from their variances
 * w->vk, vbar the harmonic mean: the weighted RSS stays in radiance^2 and one
 * sample's noise in it is vbar (chi^2 = RSS / vbar, w->rss_unit). Returns the
 * weighted energy sum w_k^2 y_k^2.
 */
static double set_weights(const struct em_sweepset *ss, struct em_work *w, size_t valid)
{
	double inv = 0, yy = 0;
	for (size_t k = 0; k < ss->n; k++)
		if (w->w[k] > 0)
			inv += 1 / w->vk[k];
	double vbar = (double)valid / inv;
	w->rss_unit = w->noise_unit = vbar;
	for (size_t k = 0; k < ss->n; k++)
		if (w->w[k] > 0) {
			w->w[k] = sqrt(vbar / w->vk[k]);
			yy += w->w[k] * w->w[k] * w->ysum[k] * w->ysum[k];
		}
	return yy;
}

/*
 * Weighted fits where one lobe leaves more than the noise (chi^2 per degree
 * of freedom > 2, p < 0.002 at 24 of them): the residual is then mostly the
 * model's (a transport no Gaussian matches, the simulator's sampling), and
 * weights from the noise alone would let the quietest samples, the dim
 * tails, decide. The model's error is taken as one variance m^2 per sample
 * (the residual energy the noise does not explain over the degrees of
 * freedom: the variance-component estimate), added to each sample's
 * variance, and the one lobe refitted with those weights: where the model
 * error dominates they tend to equal weights (the fit without a variance),
 * where the noise does, to 1 / variance. The second lobe is still judged
 * against the noise alone (w->noise_unit) and the residual it leaves, as
 * without a variance. false if the refit fails.
 */
static bool fit_one_lobe(struct pixel_fit *pf);
static void residual_of(const struct pixel_fit *pf, const double *x);

static bool add_model_error(struct pixel_fit *pf)
{
	const struct em_sweepset *ss = pf->ss;
	struct em_work *w = pf->w;
	size_t n = ss->n;
	double chi = pf->rss1 / w->rss_unit / (double)(pf->valid - EMS_LOBE_PARAMS);
	if (!(chi > 2) || pf->valid <= EMS_LOBE_PARAMS + 2)
		return true;
	residual_of(pf, pf->x1);
	double e = 0;
	for (size_t k = 0; k < n; k++)
		if (w->w[k] > 0)
			e += w->pred[k] * w->pred[k] - w->vk[k];
	double m2 = e / (double)(pf->valid - EMS_LOBE_PARAMS);
	if (!(m2 > 0))
		return true;
	/* w->pred keeps each sample's noise variance while the weights change */
	for (size_t k = 0; k < n; k++) {
		w->pred[k] = w->vk[k];
		if (!(w->w[k] > 0))
			continue;
		w->vk[k] += m2;
		for (int c = 0; c < 3; c++)
			w->wc[3 * k + c] = 1 / (1 / w->wc[3 * k + c] + m2 / 3);
	}
	pf->yy = set_weights(ss, w, pf->valid);
	double frac = 0;
	for (size_t k = 0; k < n; k++)
		if (w->w[k] > 0)
			frac += w->pred[k] / w->vk[k];
	w->noise_unit = w->rss_unit * frac / (double)pf->valid;
	return fit_one_lobe(pf);
}

/*
 * Channel sums and weights of the usable samples, the residual without a
 * lobe and the noise level; false when the pixel gets no lobe (saturated:
 * residual EM_RESIDUAL_SATURATED, or dark).
 */
static bool fit_prepare(struct pixel_fit *pf, struct em_fit *out)
{
	const struct em_sweepset *ss = pf->ss;
	struct em_work *w = pf->w;
	const float *y = pf->y, *var = pf->var;
	const struct em_opts *o = pf->o;
	size_t n = ss->n, valid = 0;
	double peak = 0, yy = 0, inv_sum = 0;

	w->weighted = var != NULL;
	w->rss_unit = 0;
	for (size_t k = 0; k < n; k++) {
		float r = y[3 * k], g = y[3 * k + 1], b = y[3 * k + 2];
		bool ok = isfinite(r) && isfinite(g) && isfinite(b) && fabsf(r) < 1e30f &&
			  fabsf(g) < 1e30f && fabsf(b) < 1e30f;
		double vk = 0;
		if (ok && var) {
			/* each channel's variance, plus the floor the file adds (half
			 * rounding of the sample, the absolute floor); the channel sum's
			 * is their sum (independent channels) */
			for (int c = 0; c < 3 && ok; c++) {
				double v = var[3 * k + c], yc = y[3 * k + c];
				ok = isfinite(v) && v >= 0 && v < 1e30;
				v += o->noise_abs * o->noise_abs / 3 + o->noise_rel * o->noise_rel * yc * yc;
				w->wc[3 * k + c] = 1 / v;
				vk += v;
			}
		}
		if (ok) {
			w->w[k] = var ? 1 / vk : 1; /* weighted: 1 / variance here, scaled below */
			w->vk[k] = vk;
			inv_sum += w->w[k];
			w->ysum[k] = (double)r + g + b;
			peak = fmax(peak, w->ysum[k]);
			valid++;
		} else {
			w->w[k] = 0;
			w->vk[k] = 0;
			w->ysum[k] = 0;
		}
	}
	(void)inv_sum;
	pf->valid = valid;
	yy = var && valid ? set_weights(ss, w, valid) : 0;
	if (!var)
		for (size_t k = 0; k < n; k++)
			yy += w->w[k] * w->w[k] * w->ysum[k] * w->ysum[k];
	pf->peak = peak;
	pf->yy = yy;
	if (valid < MIN_VALID) {
		out->residual = EM_RESIDUAL_SATURATED;
		return false;
	}
	out->residual = rms_rgb(ss, w, y);
	if (!(peak > pf->o->dark))
		return false;
	/* noise: the floor, or the robust spread of all samples (most sweeps miss the lobe) */
	size_t m = 0;
	for (size_t g = 0; g < ss->n_groups; g++)
		for (size_t i = ss->group_start[g] + 1; i < ss->group_start[g + 1]; i++) {
			size_t a = ss->order[i - 1], b = ss->order[i];
			if (w->w[a] > 0 && w->w[b] > 0)
				w->tmp[m++] = fabs(w->ysum[b] - w->ysum[a]);
		}
	double noise = pf->o->noise_abs + pf->o->noise_rel * peak;
	if (m >= 16) /* differences of neighbours: the smooth response cancels */
		noise = fmax(noise, 1.4826 * M_SQRT1_2 * median_inplace(w->tmp, m));
	pf->noise = noise;
	return true;
}

/*
 * The one-lobe fit x1 (and its RSS): the closed-form peak lobe refined, or
 * the broad moments lobe where that is out of bounds or explains the
 * response badly; false if there is neither.
 */
static bool fit_one_lobe(struct pixel_fit *pf)
{
	const struct em_sweepset *ss = pf->ss;
	const struct em_opts *o = pf->o;
	struct em_work *w = pf->w;
	struct em_gpeaks gp[EM_MAX_GROUPS];
	size_t n = ss->n;

	for (size_t g = 0; g < ss->n_groups; g++)
		em_group_peaks(ss, g, w->ysum, w->w, pf->noise, w->tmp, w->tmp + n, &gp[g]);
	pf->ninit = em_start_lobes(ss, gp, pf->x1, pf->xb);
	pf->have_x0 = pf->ninit > 0;
	if (pf->have_x0)
		memcpy(pf->x0, pf->x1, sizeof(pf->x0));
	pf->rss1 = INFINITY;
	if (pf->ninit)
		pf->rss1 = o->max_iter > 0 ? refine(ss, o, w, pf->x1, 1, pf->noise) : 0;
	bool bad1 = !pf->ninit || !isfinite(pf->rss1) || !em_lobe_plausible(pf->x1, ss->mon_w, ss->mon_h);
	if (bad1 || (o->max_iter > 0 && pf->rss1 > MESSY_REL * pf->yy)) {
		/* no peak lobe, a lobe beyond the bounds, or a response that one peak
		 * lobe explains badly (many narrow peaks: a rough surface seen
		 * through a few rays of the light spread over a wide area): one broad
		 * lobe from each group's whole-response moments, refined (or as it
		 * is if refining leaves the bounds); the better of the two */
		double xm[EMS_LOBE_PARAMS], xr[EMS_LOBE_PARAMS];
		if (moments_init(ss, w, xm)) {
			memcpy(xr, xm, sizeof(xm));
			double rm = o->max_iter > 0 ? refine(ss, o, w, xr, 1, pf->noise) : 0;
			if (!isfinite(rm) || !em_lobe_plausible(xr, ss->mon_w, ss->mon_h)) {
				struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w,
							    ss->mon_h, false, 0 };
				full.edge = em_near_edge(xm, 1, ss->mon_w, ss->mon_h);
				memcpy(xr, xm, sizeof(xm));
				rm = o->max_iter > 0 ? ems_rss(w->solver, &full, 1, xr) : 0;
			}
			if (em_lobe_plausible(xr, ss->mon_w, ss->mon_h) && isfinite(rm) &&
			    (bad1 || rm < pf->rss1)) {
				memcpy(pf->x1, xr, sizeof(xr));
				pf->rss1 = rm;
				pf->ninit = 0;
				bad1 = false;
			}
		}
		if (bad1)
			return false;
	}
	return true;
}

/* w->pred = the channel sums less lobe x's predicted response. */
static void residual_of(const struct pixel_fit *pf, const double *x)
{
	const struct em_sweepset *ss = pf->ss;
	struct em_work *w = pf->w;
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	full.edge = em_near_edge(x, 1, ss->mon_w, ss->mon_h);
	ems_predict(&full, 1, x, w->pred, NULL);
	for (size_t k = 0; k < ss->n; k++)
		w->pred[k] = w->ysum[k] - w->pred[k];
}

/*
 * Two-lobe start number `start` into cand (x1 and a second lobe): 0 the
 * closed form's other peaks, 1 the residual's peaks, 2 x1 split along its
 * major axis into two round lobes, 3 x1 and the moments of what it leaves,
 * 4 the same from the closed-form lobe before refinement, 5 x1 split into
 * its two halves along the major axis. false if the start does not exist.
 */
static bool two_lobe_start(struct pixel_fit *pf, int start, double *cand)
{
	const struct em_sweepset *ss = pf->ss;
	struct em_work *w = pf->w;
	size_t n = ss->n;

	memcpy(cand, pf->x1, sizeof(pf->x1));
	if (start == 0) {
		if (pf->ninit < 2)
			return false;
		memcpy(cand + EMS_LOBE_PARAMS, pf->xb, sizeof(pf->xb));
	} else if (start == 1) { /* the residual's peaks */
		residual_of(pf, pf->x1);
		struct em_gpeaks rp[EM_MAX_GROUPS];
		for (size_t g = 0; g < ss->n_groups; g++) {
			em_group_peaks(ss, g, w->pred, w->w, pf->noise, w->tmp, w->tmp + n, &rp[g]);
			rp[g].n = rp[g].n ? 1 : 0;
		}
		double dummy[EMS_LOBE_PARAMS];
		if (!em_start_lobes(ss, rp, cand + EMS_LOBE_PARAMS, dummy))
			return false;
	} else if (start == 3 || start == 4) {
		/* a sharp lobe (the refined one, or the peak lobe before
		 * refinement smeared it) and the moments of what it leaves:
		 * a broad remainder beside it (thin glass at low resolution) */
		if (start == 4) {
			if (!pf->have_x0)
				return false;
			memcpy(cand, pf->x0, sizeof(pf->x0));
		}
		residual_of(pf, cand);
		if (!em_moments_lobe(ss, w->pred, w->w, cand + EMS_LOBE_PARAMS))
			return false;
	} else if (start == 5) {
		/* a one-lobe fit of two sources is a lobe elongated along the line
		 * through them, often a line itself (minor axis at the floor on the
		 * demo's sparse sweeps); start 2's round points lose that shape,
		 * and which basin LM then reaches changed with the sensor's noise
		 * (wine glass (94,35): RSS 0.261 noisy against 0.165 noiseless, 1
		 * lobe against 2; from this start 0.064 and 0.157) */
		em_lobe_halves(pf->x1, cand);
	} else {
		em_lobe_split_round(pf->x1, cand);
	}
	return true;
}

/*
 * Step 3 of workers/envmatte.h: whether a second lobe is tried, the search
 * over the starts into x2, and whether it earns its keep. Returns the number
 * of lobes to keep, 1 or 2.
 */
static int fit_two_lobes(struct pixel_fit *pf)
{
	const struct em_sweepset *ss = pf->ss;
	const struct em_opts *o = pf->o;
	struct em_work *w = pf->w;
	size_t valid = pf->valid;
	double rss1 = pf->rss1, yy = pf->yy;
	int nl = 1;
	double p1 = EMS_LOBE_PARAMS, p2 = 2 * EMS_LOBE_PARAMS, ln_n = log((double)valid);
	/* floor: half-float rounding of each sample, plus the absolute floor */
	double floor2 = o->noise_abs * o->noise_abs + o->noise_rel * o->noise_rel * yy / (double)valid;
	if (w->weighted) /* the floor is in each sample's variance already */
		floor2 = 0;
	if (em_near_edge(pf->x1, 1, ss->mon_w, ss->mon_h)) /* the edge model's own error (~1e-3) */
		floor2 += EDGE_MODEL_REL * EDGE_MODEL_REL * yy / (double)valid;
	/* the noise a lobe must beat: with a variance, known (one weighted sample's
	 * is rss_unit, wherever it is: shot noise is largest at the peak, which the
	 * far sweeps do not see); without, the far sweeps' spread */
	double s2_far = w->weighted ? w->noise_unit + floor2
				    : fmax(far_noise2(ss, w, pf->x1, pf->peak), floor2);
#ifdef EM_TRACE
	fprintf(stderr, "gate: rss1 %g yy %g s2far %g floor2 %g valid %zu\n", rss1, yy, s2_far,
		floor2, valid);
#endif
	if (!(o->max_lobes >= 2 && rss1 > o->try2_rel * yy &&
	      rss1 > ((double)valid - p1 + (p2 - p1) * ln_n) * s2_far && valid > (size_t)p2 + 2))
		return nl;
	w->n_try2++;
	double best = INFINITY, cand[2 * EMS_LOBE_PARAMS];
	/* with a variance the closed-form lobe's start (4) and x1's halves (5)
	 * follow the residual's peaks: on a hard pixel the search does not stop
	 * before the halves have run unless the noise explains the pair (below),
	 * and a model error keeps every start above the noise, so with the
	 * halves fourth starts 3 and 4 ran there on every such pixel */
	static const int order[6] = { 1, 3, 4, 5, 0, 2 }, order_var[6] = { 1, 4, 5, 3, 0, 2 };
	const int *ord = w->weighted ? order_var : order;
	/* a response one lobe explains badly (thin glass, rough surfaces at
	 * low resolution: a sharp lobe beside a broad remainder, or two
	 * sources one elongated lobe spans) gets the starts with a broad
	 * remainder, x1's halves and more steps (12 parameters from rough
	 * starts); the others the three classic starts as they were */
	bool hard = rss1 >= BROAD_REL * yy;
	struct em_opts o2 = *o;
	if (hard)
		o2.max_iter = 3 * o->max_iter;
	/* a start run only because the pair left more than the noise (the
	 * margin below already cleared) checks for a better basin: max_iter
	 * steps, not 3x */
	bool cleared = false;
	/* hard: x1's halves (5) stand for its round split (2), both on its major axis
	 * (without: composites within 0.03 dB, 8-17 % fewer instructions) */
	for (int si = 0; si < 6; si++) {
		int start = ord[si];
		if ((start >= 3 && !hard) || (start == 2 && hard))
			continue;
		if (!two_lobe_start(pf, start, cand))
			continue;
		double rss2 = refine(ss, cleared ? o : &o2, w, cand, 2, pf->noise);
		if (rss2 < best && em_lobe_plausible(cand, ss->mon_w, ss->mon_h) &&
		    em_lobe_plausible(cand + EMS_LOBE_PARAMS, ss->mon_w, ss->mon_h)) {
			best = rss2;
			memcpy(pf->x2, cand, sizeof(pf->x2));
		}
		/* a start that clearly earns its keep ends the search; with a
		 * variance, before start 5 has run on a hard pixel, only if it
		 * also leaves no more than the noise explains (chi^2 of
		 * valid - p2 degrees of freedom: mean + NOISE_SDS sds). Under
		 * noise an earlier start can clear the first test from a worse
		 * basin (mirror ball (74,54): start 3 left RSS 0.012 and ended the
		 * search; noiseless, start 5 reached 0.0005) */
		double dof2 = (double)(valid - (size_t)p2);
		double s2e = fmax(best / dof2, s2_far);
		cleared = cleared || (isfinite(best) && (rss1 - best) / s2e > 4 * (p2 - p1) * ln_n);
		if (cleared && (!w->weighted || !hard || start == 5 ||
		     best <= s2_far * (dof2 + NOISE_SDS * sqrt(2 * dof2))))
			break;
	}
#ifdef EM_TRACE
	fprintf(stderr, "rss1 %g yy %g best2 %g s2far %g floor2 %g valid %zu\n", rss1, yy, best,
		s2_far, floor2, valid);
#endif
	if (!isfinite(best))
		return nl;
	double s2 = fmax(best / (double)(valid - (size_t)p2), s2_far);
	/* each lobe's light as the sweeps see it (none beyond the monitor's edge,
	 * whatever its amplitude); the pair is then the other alone, if better */
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	full.edge = em_near_edge(pf->x2, 2, ss->mon_w, ss->mon_h);
	double A1 = em_lobe_seen(&full, pf->x2, w->pred);
	double A2 = em_lobe_seen(&full, pf->x2 + EMS_LOBE_PARAMS, w->pred);
	bool both = A1 >= o->min_amp_frac * (A1 + A2) && A2 >= o->min_amp_frac * (A1 + A2);
	if (!both && A1 + A2 > 0) {
		double *xo = pf->x2 + (A1 >= A2 ? 0 : EMS_LOBE_PARAMS);
		double rr = ems_rss(w->solver, &full, 1, xo);
		if (rr < rss1 && em_lobe_plausible(xo, ss->mon_w, ss->mon_h)) {
			memcpy(pf->x1, xo, sizeof(pf->x1));
			pf->rss1 = rr;
		}
	}
	if (!(both && (rss1 - best) / s2 > (p2 - p1) * ln_n))
		return nl;
	/* the test compares both models at their best: before the second lobe
	 * is kept, the one lobe is refined again from the two lobes' moments
	 * (their merge), with the two's steps. The closed-form start of a
	 * one-lobe fit is from the noisy responses; where it led LM into a
	 * worse basin, the second lobe took up what the first had not reached
	 * (one Gaussian on sparse sweeps under honest noise: the one-lobe chi^2
	 * had a tail to 10x its degrees of freedom, and 11 of 1200 draws got 2
	 * lobes; with this start 0; the stronger lobe alone as a further start
	 * changed 2 of ~5000 real pixels for +5 % of the stage's CPU) */
	if (o->max_iter > 0 && A1 > 0 && A2 > 0) {
		double xr[EMS_LOBE_PARAMS];
		em_lobe_merge(pf->x2, pf->x2 + EMS_LOBE_PARAMS, xr);
		double rr = refine(ss, &o2, w, xr, 1, pf->noise);
		if (rr < rss1 && em_lobe_plausible(xr, ss->mon_w, ss->mon_h)) {
			memcpy(pf->x1, xr, sizeof(xr));
			pf->rss1 = rss1 = rr;
		}
		/* one lobe narrower than a pixel is stuck (em_lobe_unfreeze; mirror
		 * ball noisy (77,55): 11 px off, RSS 8.5e-6, 5.8e-7 from here) */
		if ((rss1 - best) / s2 > (p2 - p1) * ln_n && em_lobe_unfreeze(pf->x1, xr)) {
			rr = refine(ss, &o2, w, xr, 1, pf->noise);
			if (rr < rss1 && em_lobe_plausible(xr, ss->mon_w, ss->mon_h)) {
				memcpy(pf->x1, xr, sizeof(xr));
				pf->rss1 = rss1 = rr;
			}
		}
	}
	if ((rss1 - best) / s2 > (p2 - p1) * ln_n)
		nl = 2;
	return nl;
}

/*
 * Step 4: RGB amplitudes of the nl lobes (x2 or x1) into out; a lobe outside
 * the bounds (em_lobe_valid) sends a two-lobe fit back to the one-lobe one,
 * that to one lobe from the moments of the whole responses (the part of the
 * light that reaches the monitor: a lobe cut by the edge stays on it),
 * refined if that stays in bounds, that to the one-lobe geometry clamped
 * into the bounds, and that to no lobe.
 */
static void fit_amplitudes(struct pixel_fit *pf, int nl, struct em_fit *out)
{
	const struct em_sweepset *ss = pf->ss;
	const struct em_opts *o = pf->o;
	struct em_work *w = pf->w;
	double *x1 = pf->x1, *x2 = pf->x2;
	double *x = nl == 2 ? x2 : x1;
	if (nl == 2 && x2[EMS_LOBE_PARAMS] > x2[0]) { /* stronger first */
		double t[EMS_LOBE_PARAMS];
		memcpy(t, x2, sizeof(t));
		memcpy(x2, x2 + EMS_LOBE_PARAMS, sizeof(t));
		memcpy(x2 + EMS_LOBE_PARAMS, t, sizeof(t));
	}
	double xm[EMS_LOBE_PARAMS], xp[EMS_LOBE_PARAMS];
	bool moments_tried = false, projected = false, clamp_amp = false;
	memcpy(xp, x1, sizeof(xp));
	for (;;) {
		double a[2][3];
		double res = amplitudes(ss, w, x, nl, pf->y, a);
		if (clamp_amp)
			for (int c = 0; c < 3; c++)
				a[0][c] = fmin(a[0][c], EM_AMP_MAX);
		int kept = 0;
		bool bad = false;
		for (int l = 0; l < nl; l++) {
			if (!(a[l][0] + a[l][1] + a[l][2] > 0))
				continue; /* NNLS gave it nothing: the other lobe alone */
			struct em_lobe *lo = &out->lobe[kept];
			em_lobe_from_params(x + EMS_LOBE_PARAMS * l, lo);
			memcpy(lo->a, a[l], sizeof(lo->a));
			if (!em_lobe_valid(lo, ss->mon_w, ss->mon_h))
				bad = true;
			kept++;
		}
		if (bad || !isfinite(res)) {
			memset(out->lobe, 0, sizeof(out->lobe));
			if (nl == 2) {
				nl = 1;
				x = x1;
				continue;
			}
			if (!moments_tried) {
				moments_tried = true;
				memcpy(xp, x1, sizeof(xp));
				if (moments_init(ss, w, xm)) {
					memcpy(x1, xm, sizeof(xm));
					double r1 = o->max_iter > 0 ? refine(ss, o, w, x1, 1, pf->noise) : 0;
					x = isfinite(r1) && em_lobe_plausible(x1, ss->mon_w, ss->mon_h) ? x1 : xm;
					continue;
				}
			}
			if (!projected && em_lobe_clamp(xp, ss->mon_w, ss->mon_h)) {
				/* last: the one-lobe geometry clamped into the bounds, its
				 * amplitudes clamped to EM_AMP_MAX (a lobe beyond the edge
				 * trades amplitude for distance; compositing sees the rest) */
				projected = true;
				x = xp;
				clamp_amp = true;
				continue;
			}
			kept = 0;
		}
		out->count = kept;
		if (kept)
			out->residual = res;
		return;
	}
}

/* Weighted RSS over the sweeps of p of one lobe x with its grey amplitude
 * x[0] refitted by linear least squares (x[0] is set). */
static double rss_amp(const struct pixel_fit *pf, struct ems_problem *p, double *x)
{
	const struct em_sweepset *ss = pf->ss;
	double *pred = pf->w->pred;
	p->edge = em_near_edge(x, 1, ss->mon_w, ss->mon_h);
	x[0] = 1;
	ems_predict(p, 1, x, pred, NULL);
	double rr = 0, ry = 0, yy = 0;
	for (size_t k = 0; k < p->n; k++) {
		double q = p->w[k] * p->w[k];
		rr += q * pred[k] * pred[k];
		ry += q * pred[k] * p->y[k];
		yy += q * p->y[k] * p->y[k];
	}
	x[0] = rr > 0 ? fmax(ry / rr, 0) : 0;
	return yy - 2 * x[0] * ry + x[0] * x[0] * rr;
}

/*
 * Weighted fits: a round lobe unless its elongation earns its keep. On
 * sweeps much wider than the lobe (the demo's 36 px against a few px) each
 * direction's response variance s_p^2 + d'Sigma d measures d'Sigma d to a
 * few px^2 under the sensor's noise, about Sigma's own size; the three
 * directions' noise then puts one eigenvalue of the fitted Sigma near 0 (the
 * least eigenvalue of a noisy matrix is biased low), and the lobe comes out
 * a line (sigma_minor at the solver's floor: on the noisy glass sphere the
 * widths were 0.4x the noiseless fit's). The round lobe (Sigma = s^2 I, its
 * s by golden section on the weighted RSS, the centre kept, the amplitude
 * refitted) has two parameters fewer; it replaces x1 unless the elongated
 * one is better by more than BIC's 2 ln n noise variances (the noise known:
 * w->rss_unit, or the residual's if larger).
 */
/*
 * Where the one lobe's minor axis came out narrower than a monitor pixel
 * (the solver's floor, where the noise sends the least eigenvalue; or a true
 * line) and its major variance is within 5 % of the narrowest sweep's (the
 * sweeps see the lobe's size only as a small change of their response's
 * width, linear in it: the regime of prefer_round's parabola), the fit sits
 * on the boundary of its parameters and the round lobe is the alternative
 * to test. A wider lobe (a mirror's, cut by the monitor's edge) is measured,
 * and left as fitted.
 */
static bool round_candidate(const struct em_sweepset *ss, const double *x)
{
	struct em_lobe l;
	em_lobe_from_params(x, &l);
	return l.sigma_minor < 0.5 && l.sigma_major * l.sigma_major <= 0.05 * em_sweepset_min_var(ss);
}

static void prefer_round(struct pixel_fit *pf)
{
	const struct em_sweepset *ss = pf->ss;
	struct em_lobe l;
	struct ems_problem act = { ss->n, ss->sweep, pf->w->ysum, pf->w->w, ss->mon_w, ss->mon_h,
				   false, 0 };
	double x[EMS_LOBE_PARAMS], xf[EMS_LOBE_PARAMS];
	em_lobe_from_params(pf->x1, &l);
	/* both lobes on the sweeps the elongated one reaches (the others see
	 * neither; the round one is no wider) */
	if (pf->o->active_set)
		active_problem(ss, pf->w, pf->x1, 1, pf->noise, &act);
	memcpy(xf, pf->x1, sizeof(xf));
	double rf = rss_amp(pf, &act, xf);
	/* the RSS is quadratic in the round lobe's variance v where v is far
	 * below the sweeps' (the response linear in it): a parabola through v
	 * at the elongated lobe's two eigenvalues and their mean */
	double sp2 = em_sweepset_min_var(ss);
	/* spread to 1 % of the narrowest sweep's variance at least (still far
	 * below it), so that the parabola is defined where both eigenvalues sit
	 * at the floor */
	double v0 = fmax(l.sigma_minor * l.sigma_minor, 1.0001 * EM_SIGMA_MIN * EM_SIGMA_MIN);
	double v2 = fmax(l.sigma_major * l.sigma_major, v0 + 0.01 * sp2), v1 = 0.5 * (v0 + v2);
	double vv[4] = { v0, v1, v2, 0 }, fv[4];
	memcpy(x, pf->x1, sizeof(x));
	x[5] = 0;
	for (int i = 0; i < 3; i++) {
		x[3] = x[4] = 0.5 * log(vv[i]);
		fv[i] = rss_amp(pf, &act, x);
	}
	double d1 = (fv[1] - fv[0]) / (v1 - v0), d2 = (fv[2] - fv[1]) / (v2 - v1);
	double curv = (d2 - d1) / (v2 - v0), vf = 1.0001 * EM_SIGMA_MIN * EM_SIGMA_MIN;
	double s2 = fmax(pf->rss1 / (double)(pf->valid - EMS_LOBE_PARAMS), pf->w->rss_unit);
	int ib = fv[1] < fv[0] ? 1 : 0;
	ib = fv[2] < fv[ib] ? 2 : ib;
	double rmin = fv[ib], v = vv[ib];
	if (curv > 0) {
		/* the vertex vx (below 0 where the noise says "narrower than
		 * nothing") has standard error tau = sqrt(s2 / curv); the width
		 * kept is v's posterior mean given vx under a flat prior on v >=
		 * the floor, vx + tau phi(z) / Phi(z): where the noise cannot
		 * resolve the width it is not sent to the floor (the least-squares
		 * v clipped there is biased low: glass lobes of 1-2 px came out at
		 * 0.1-0.3 on the demo's sweeps) */
		double vx = 0.5 * (v0 + v1) - d1 / (2 * curv), vc = fmax(vx, vf);
		double tau = sqrt(s2 / curv), z = (vx - vf) / tau;
		double p = 0.5 * erfc(-z * M_SQRT1_2);
		double lam = p > 1e-300 ? exp(-0.5 * z * z) / (sqrt(2 * M_PI) * p) : -z;
		rmin = fmin(rmin, fv[0] + d1 * (vc - v0) + curv * (vc - v0) * (vc - v1));
		v = fmin(fmax(vx + tau * lam, vf), 4 * v2 + 1);
	}
	x[3] = x[4] = 0.5 * log(v);
	double rr = rss_amp(pf, &act, x);
	/* the test at each model's best fit */
	if (isfinite(rr) && isfinite(rf) && x[0] > 0 && em_lobe_plausible(x, ss->mon_w, ss->mon_h) &&
	    (rmin - rf) / s2 <= 2 * log((double)pf->valid)) {
		memcpy(pf->x1, x, sizeof(x));
		pf->rss1 += rr - rf;
	}
}

/* A one-lobe fit below the sweeps' resolution, sized: the quadratic em_run tests its footprint by */
static void size_quadratic(struct pixel_fit *pf, struct em_fit *out)
{
	const struct em_sweepset *ss = pf->ss;
	struct ems_problem p = { ss->n, ss->sweep, pf->w->ysum, pf->w->w, ss->mon_w, ss->mon_h,
				 false, 0 };
	struct em_lobe l;
	em_lobe_from_params(pf->x1, &l);
	double s2 = fmax(pf->rss1 / (double)(pf->valid - EMS_LOBE_PARAMS), pf->w->rss_unit);
	out->size_test = l.sigma_major * l.sigma_major <= 0.05 * em_sweepset_min_var(ss) &&
			 em_size_quadratic(&p, pf->x1, s2, pf->valid, pf->w->pred, pf->w->tmp,
					   out->size_q);
}

int em_fit_pixel(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		 const float *y, struct em_fit *out)
{
	return em_fit_pixel_var(ss, o, w, y, NULL, out);
}

int em_fit_pixel_var(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		     const float *y, const float *var, struct em_fit *out)
{
	struct pixel_fit pf = { .ss = ss, .o = o, .w = w, .y = y, .var = var };

	memset(out, 0, sizeof(*out));
	if (!w || w->n < ss->n)
		return -VT_ERANGE;
	if (!fit_prepare(&pf, out))
		return 0;
	if (!fit_one_lobe(&pf) || (w->weighted && !add_model_error(&pf))) {
		/* no weighted lobe (the weights can leave a start out of the bounds
		 * or too few active samples): the fit without the variance */
		if (w->weighted)
			return em_fit_pixel_var(ss, o, w, y, NULL, out);
		return 0;
	}
	if (w->weighted) {
		/* the first lobe must earn its keep too: no lobe where the noise
		 * explains the response (BIC, 6 parameters against none, noise
		 * known): a pixel that sees no monitor is not fitted to its noise */
		double s2 = fmax(pf.rss1 / (double)(pf.valid - EMS_LOBE_PARAMS), w->noise_unit);
		if ((pf.yy - pf.rss1) / s2 <= EMS_LOBE_PARAMS * log((double)pf.valid))
			return 0;
	}
	int nl = fit_two_lobes(&pf);
	bool size_free = w->weighted && nl == 1 && round_candidate(ss, pf.x1);
	if (size_free)
		prefer_round(&pf);
	fit_amplitudes(&pf, nl, out);
	out->size_free = size_free && out->count == 1;
	if (w->weighted && nl == 1 && !size_free && out->count == 1)
		size_quadratic(&pf, out);
	return 0;
}

void em_work_counts(const struct em_work *w, size_t *solves, size_t *evals, size_t *jac,
		    size_t *try2)
{
	ems_counts(w->solver, solves, evals, jac);
	*try2 = w->n_try2;
}
