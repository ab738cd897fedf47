/*
 * em_solver — the environment-matte sweep model and its non-linear least
 * squares refinement (Ceres TinySolver behind a C interface; no printing).
 *
 * The model (paper §3 eq. 3, §5.3; DESIGN §4): a pixel's transport from the
 * back monitor is a sum of unit-integral oriented 2D Gaussians G_i(x; mu_i,
 * Sigma_i) with amplitude A_i. A sweep stripe P(x) = exp(-(x.d - s)^2 / 2 s_p^2)
 * is shown constant per monitor pixel (its value at the pixel centre), so the
 * response is sum_pix P(c_pix) * integral_pix G. That is the Riemann sum of
 * P * (G conv box) over pixel centres, and because the stripe is smooth (s_p of
 * a few pixels) the sum equals the integral up to aliasing terms that vanish
 * with the box's sinc at integer frequencies; so the response is exactly the
 * 1D convolution along d of the stripe with G conv box:
 *   R = gain * A * s_p / sqrt(s_p^2 + v) * exp(-(mu.d - s)^2 / (2 (s_p^2 + v)))
 *   v = d^T (Sigma + I/12) d
 * (the pixel box has covariance I/12). For lobes narrower than a pixel the
 * sum is a mixture over the few pixels the lobe touches; it is modelled by its
 * moments: the mean and variance of the pixel centres under the lobe's
 * per-axis pixel masses (ems_moments) replace mu and Sigma + I/12 on the
 * diagonal (Sheppard: identical to 1e-8 for sigma >= 1 px). This is also what
 * compositing uses
 * (workers/composite.h integrates G over monitor pixels), so a lobe narrower
 * than a pixel keeps its whole weight in both places.
 *
 * Lobes near the monitor edge (`edge`): only the part of the product G * P
 * over the monitor [0, W] x [0, H] emits, so R is multiplied by the product
 * Gaussian's mass inside the monitor (stripes along an axis: erf product of
 * the marginals; oblique stripes: 5-point Gauss–Hermite across the stripe and
 * an exact clip of each line along it), evaluated only for the sweeps whose
 * product reaches an edge. The Jacobian is analytic; with truncation the
 * factor's own derivative is left out (LM converges on the exact residuals
 * all the same, a little slower).
 *
 * Lobe parameters (EMS_LOBE_PARAMS doubles per lobe):
 *   [A, mu_u, mu_v, lu, lv, rc]   Sigma_uu = e^{2 lu}, Sigma_vv = e^{2 lv},
 *   Sigma_uv = tanh(rc) e^{lu + lv}   (always positive definite).
 * Workload: one solve per object pixel, ~300 residuals, 6 or 12 parameters,
 * ~100 us per pixel budget; a solver object is allocated once per worker thread.
 */
#ifndef VT_EM_SOLVER_H
#define VT_EM_SOLVER_H

#include <stdbool.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define EMS_LOBE_PARAMS 6
#define EMS_MAX_LOBES 2
#define EMS_BOX_VAR (1.0 / 12.0) /* variance of a unit pixel box, px^2 */
#define EMS_LOG_SIGMA_MIN (-3.0) /* sigma >= 0.05 px inside the model */
#define EMS_LOG_SIGMA_MAX 9.0    /* sigma <= 8100 px */

struct ems_sweep {
	double du, dv;          /* unit direction on the monitor */
	double offset_px;       /* stripe centre s along d, px */
	double sigma2;          /* stripe variance s_p^2, px^2 */
	double gain;            /* stripe colour (grey level, 1 = full white) */
};

struct ems_problem {
	size_t n;                       /* sweeps (residuals) */
	const struct ems_sweep *sweep;  /* n, borrowed */
	const double *y;                /* n observations (black subtracted), borrowed */
	const double *w;                /* n weights (0 = masked sample) or NULL = all 1 */
	double mon_w, mon_h;            /* monitor size, px */
	bool edge;                      /* model truncation by the monitor edges */
	double rss_tol;                 /* ems_refine stops when a step changes the RSS by
					 * less than this (0: 2e-10) */
};

struct ems_solver;

/* A solver for problems of up to max_n sweeps; NULL on allocation failure. */
struct ems_solver *ems_new(size_t max_n);
void ems_free(struct ems_solver *s);

/*
 * Predicted responses of n_lobes (1 or 2) lobes x (n_lobes * 6) for every
 * sweep into pred (n); if jac != NULL also the analytic Jacobian of the
 * non-edge model, column-major n x (6 n_lobes). Weights are not applied.
 */
void ems_predict(const struct ems_problem *p, int n_lobes, const double *x, double *pred,
		 double *jac);

/*
 * Refine x in place by Levenberg–Marquardt for at most max_iter iterations.
 * *rss receives the final weighted sum of squared residuals. Returns 0, or
 * -VT_ENUMERIC if the solve produced a non-finite value (x is then restored).
 */
int ems_refine(struct ems_solver *s, const struct ems_problem *p, int n_lobes, double *x,
	       int max_iter, double *rss);

/*
 * The moments of pixel centres (i + 0.5) under the mass of N(m, s^2) in the
 * pixels of [0, L): what a sweep sees of a lobe along one monitor axis
 * (m and s^2 + 1/12 for s >= 1; the exact sums below).
 */
void ems_moments(double m, double s, double L, double *E, double *V);

/* Work done by s so far: solves, model evaluations, of which with the Jacobian. */
void ems_counts(const struct ems_solver *s, size_t *solves, size_t *evals, size_t *jac_evals);

/* Weighted RSS of x without refining. */
double ems_rss(struct ems_solver *s, const struct ems_problem *p, int n_lobes, const double *x);

#ifdef __cplusplus
}
#endif

#endif
