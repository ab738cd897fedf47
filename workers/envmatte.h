/*
 * envmatte — the environment-matte fit of one pixel (paper §3 eq. 3, §5.3;
 * Chuang et al. 2000): 0, 1 or 2 oriented elliptical Gaussians on a monitor
 * (workers/em_format.h), with RGB amplitudes, from its responses to stripe
 * sweeps in any set of directions. The stage over a capture set (sweep I/O,
 * threads, the straight-through direction D) is workers/em_run.h; the file
 * format is workers/em_format.h; the closed-form start workers/em_start.h.
 *
 * Per pixel:
 *  1. Closed-form start. Sweeps are grouped by (direction, sigma); in each group
 *     the response to a lobe is a 1D Gaussian in the offset s whose mean is the
 *     lobe centre projected on d and whose variance is sigma^2 + d^T (Sigma +
 *     I/12) d (workers/em_solver.h, workers/em_start.h). Up to two peaks per group are fitted by a
 *     weighted log-parabola (Guo's estimator, exact for a noiseless Gaussian at
 *     any spacing). Centres come from least squares over the groups' means
 *     (choosing one peak per group so the projections agree best), covariances
 *     from least squares over the groups' variances (3 unknowns; with only two
 *     directions the cross term is 0), projected to positive definite.
 *  2. Refinement by Levenberg–Marquardt (em_solver, Ceres TinySolver) of the
 *     geometry and a grey amplitude on the channel sum, over the active sweeps
 *     (those the start lobe or the data reach; the others are 0 to 1e-20).
 *  3. A second lobe is tried when one lobe leaves more than `try2_rel` (1e-4)
 *     of the signal energy unexplained, from six starts (the other peaks, the
 *     residual's peaks, the refined or the closed-form first lobe with the
 *     moments lobe of what it leaves, the first lobe cut into its two halves
 *     along its major axis (each the Gaussian of its moments), the first lobe
 *     split along its major axis into two round lobes; the two with the moments
 *     lobe, the halves, and 3 x max_iter, only where one lobe leaves more than
 *     1e-3 of the energy unexplained), and only if
 *     RSS1 exceeds what noise explains ((n - 6 + 6 ln n) s_far^2, s_far from
 *     the median |y| of the sweeps the lobe does not reach, at least the floor
 *     noise_abs^2 + noise_rel^2 mean(y^2), plus (2e-3)^2 mean(y^2) for lobes cut by
 *     the monitor edge, the accuracy of the truncation model). It is kept only when it earns its keep: the
 *     Bayesian information criterion with noise variance s2 = max(RSS2 / (n - 12),
 *     s_far^2), i.e. keep iff (RSS1 - RSS2) / s2 > 6 ln n, and each lobe carries
 *     >= min_amp_frac of the total amplitude. A start that beats one lobe by
 *     4x that margin ends the search; with a variance, on those 1e-3 pixels
 *     before the halves have run, only if its weighted RSS is also within what
 *     the noise explains (n - 12 + 3 sqrt(2 (n - 12)) variances: chi^2 mean +
 *     3 sd), as under noise an earlier start can clear the margin from a worse basin;
 *     with a variance the closed-form lobe's start and the halves come right after
 *     the residual's peaks, and a start run past that margin gets max_iter, not 3x.
 *     Where one peak lobe leaves > 5 % of the energy (many narrow peaks: rough
 *     glass seen through a few rays), the broad lobe of the responses' moments
 *     is refined too and the better one kept.
 *  4. RGB amplitudes by non-negative linear least squares with the geometry
 *     fixed. A lobe outside the bounds (em_lobe_valid) sends a two-lobe fit
 *     back to one lobe, then to the moments lobe, then to the one-lobe
 *     geometry clamped into the bounds with its amplitudes clamped; never an
 *     out-of-bounds lobe.
 * LM stops when a step changes the RSS by < rss_tol noise^2 (weighted: by
 * < rss_tol x one sample's variance, at least rss_tol noise^2), and solves over
 * the active sweeps only (~40 of 300 for a sharp lobe).
 * Samples that are not finite, or flagged HDR_SATURATED in the sweep files'
 * optional "flags" channel (workers/hdr.h: saturated in every exposure), are
 * left out of the fit; a pixel with fewer than 8 usable sweeps gets
 * count 0 and residual -1 (EM_RESIDUAL_SATURATED). A pixel whose peak response is
 * below `dark` gets count 0 and residual = its RMS response.
 *
 * Workload: a 1-megapixel view at 30 % coverage and 300 sweeps in <= 15 s on
 * 2 cores, so ~100 us per pixel: the closed form is already close and the
 * solver runs a few iterations over ~40 active sweeps (measured: ~60 us CPU
 * per object pixel on the 1-megapixel glass sphere, tests/bench/bench_fit.sh).
 * Sweeps are read as runs of the tiles that hold stored blocks only.
 */
#ifndef VT_ENVMATTE_H
#define VT_ENVMATTE_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "workers/em_format.h"
#include "workers/em_lobe.h"
#include "workers/em_solver.h"
#include "workers/em_sweepset.h"

_Static_assert(EM_MAX_LOBES == EMS_MAX_LOBES, "the format stores what the solver fits");

struct em_opts {
	int max_iter;           /* LM iterations per solve (default 10) */
	double rss_tol;         /* a solve stops when a step changes the RSS by less than
				 * rss_tol x noise^2 (default 0.05) */
	int max_lobes;          /* 1 or 2 (default 2) */
	double noise_rel;       /* noise floor relative to the peak response (default 1.5e-4: half-float rounding) */
	double noise_abs;       /* absolute noise floor, radiance (default 1e-5) */
	double dark;            /* peak channel-sum response below this: no lobe (default 1e-4) */
	double try2_rel;        /* try a 2nd lobe only when RSS1 > try2_rel * sum y^2 (default
				 * 1e-4: one lobe reproduces the sweeps to 1 % RMS; a second
				 * lobe apart from the first with min_amp_frac = 2 % of the
				 * amplitude leaves ~(0.02)^2 = 4e-4 unexplained, so it is
				 * still tried; 0 tries wherever noise allows, e.g. to resolve
				 * two lobes a sigma apart, which one lobe fits to 0.2 % RMS) */
	double min_amp_frac;    /* each kept lobe >= this fraction of the amplitude (default 0.02) */
	bool active_set;        /* solve over the active sweeps only (default true) */
	int threads;            /* 0: par_threads() */
	size_t sweep_step;      /* use every sweep_step-th sweep of each group (default 1) */
	unsigned dir_mask;      /* bit g: use direction group g (default all: 0 means all) */
	bool use_variance;      /* em_run: weight by the captures' "variance" channels
				 * where every sweep has them (default true; false, or a set
				 * without them: unweighted, as before) */
	bool split_direct;      /* edge band: subtract (1 - alpha) x the straight-through
				 * response and store D (default false: see em_run) */
};

void em_opts_default(struct em_opts *o);

/* Per-thread workspace for em_fit_pixel; NULL on allocation failure. */
struct em_work *em_work_new(const struct em_sweepset *ss);
void em_work_free(struct em_work *w);

/*
 * Per-thread solver statistics of w (solves, model evaluations, Jacobians,
 * pixels where a second lobe was tried), summed over its life.
 */
void em_work_counts(const struct em_work *w, size_t *solves, size_t *evals, size_t *jac,
		    size_t *try2);

/*
 * Fit one pixel. y holds ss->n RGB responses (sweep k at y[3k..3k+2]), black
 * level already subtracted. Never fails on data: saturated/dark pixels give
 * count 0. Returns 0, or a negative code for a bad workspace.
 */
int em_fit_pixel(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		 const float *y, struct em_fit *out);
/*
 * The same, weighted: var holds each response's variance (ss->n RGB, as y;
 * the HDR merge's "variance" channels, the black frame's added). Weighted
 * least squares: the geometry by the channel sum with weights 1 / (sum of the
 * channels' variances + the floor), the RGB amplitudes by each channel's
 * 1 / variance; the second lobe is tried and kept against that known noise
 * (step 3 with s_far^2 replaced by one sample's weighted variance), and so
 * is the first (BIC, 6 parameters against none: a pixel seeing no monitor
 * gets no lobe fitted to its noise), so no lobe the noise explains. Where
 * one lobe leaves more than the noise (chi^2/dof > 2: the model's error, not
 * the noise, dominates) one variance per sample for the model's error (the
 * variance-component estimate) is added to the weights and the lobe
 * refitted, so the quiet dim tails do not decide alone. A one-lobe fit
 * whose minor axis is below a pixel and whose major variance is within 5 %
 * of the narrowest sweep's is made round (Sigma = v I) unless its elongation beats the round lobe by
 * BIC's 2 ln n noise variances: on sweeps far wider than the lobe the noise
 * otherwise sends the least eigenvalue to the solver's floor; v is the
 * posterior mean given the weighted RSS's parabola in v (its vertex and
 * standard error) under a flat prior on v >= the floor, so a width the noise
 * cannot resolve is not sent there either (envmatte.c prefer_round); such a
 * lobe is flagged out->size_free (em_run gives it its footprint's size); a
 * one-lobe fit below that resolution with a minor axis of 0.5 px or more is
 * flagged out->size_test, its RSS's quadratic in the covariance in
 * out->size_q (em_run tests the footprint's size by it). A pixel the weighted
 * fit gives no lobe for other reasons (the starts out of the bounds) is
 * fitted without the variance. var NULL is em_fit_pixel.
 */
int em_fit_pixel_var(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		     const float *y, const float *var, struct em_fit *out);

/*
 * Whether any of the nl lobes x (solver layout) reaches within 5 sigma of the
 * edge of a W x H monitor: then the solver models the truncation (ems_problem
 * "edge").
 */
bool em_near_edge(const double *x, int nl, double W, double H);

#endif
