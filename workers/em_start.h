/*
 * em_start — the closed-form start of the environment-matte fit (step 1 of
 * workers/envmatte.h): lobes from the sweeps' responses without iterating, so
 * that the solver (workers/em_solver.h) starts close and needs a few steps.
 *
 * Sweeps are grouped by (direction, sigma) (struct em_sweepset); in each
 * group the response to a lobe is a 1D Gaussian in the offset s whose mean is
 * the lobe centre projected on d and whose variance is sigma^2 + d^T (Sigma +
 * I/12) d. em_group_peaks fits up to two such peaks per group (Guo's weighted
 * log-parabola, exact for a noiseless Gaussian at any spacing); em_start_lobes
 * takes the centre from least squares over the groups' means (choosing one
 * peak per group so the projections agree best) and the covariance from
 * least squares over the groups' variances, projected to positive definite;
 * lobes narrower than a pixel come from a table that inverts the pixel-centre
 * moments (built once per process, thread-safe). em_moments_lobe is the same
 * from each group's whole-response mean and variance: one broad lobe.
 *
 * Lobes are in the solver's parameter layout (EMS_LOBE_PARAMS doubles).
 * Workload: a few microseconds per pixel and call; no allocation (the caller
 * passes scratch buffers).
 */
#ifndef VT_EM_START_H
#define VT_EM_START_H

#include <stdbool.h>
#include <stddef.h>

#include "workers/envmatte.h"

/* One response peak of a sweep group. */
struct em_peak {
	double m, V, h;         /* response mean (px along d), variance (px^2), height */
};

/* Up to two peaks of one group (p[0] the higher). */
struct em_gpeaks {
	int n;
	struct em_peak p[2];
};

/*
 * Up to two peaks of group g of responses y (sweep k at y[k], weight w[k]: 0
 * leaves it out) above 3 x noise; tbuf and ybuf hold ss->n doubles each
 * (scratch). Returns out->n.
 */
int em_group_peaks(const struct em_sweepset *ss, size_t g, const double *y, const double *w,
		   double noise, double *tbuf, double *ybuf, struct em_gpeaks *out);

/*
 * Lobes from one peak choice per group gp[0..ss->n_groups): xa from the
 * best-agreeing choice, xb from its complement where groups have two peaks.
 * Returns how many were found: 0, 1 (xa) or 2 (xa, xb).
 */
int em_start_lobes(const struct em_sweepset *ss, const struct em_gpeaks *gp, double *xa,
		   double *xb);

/* One lobe x from the mean and variance of each group's positive responses yv (weights wt). */
bool em_moments_lobe(const struct em_sweepset *ss, const double *yv, const double *wt, double *x);

/* Solve the 3x3 system A x = b (Gaussian elimination, partial pivoting; A, b overwritten). */
bool em_solve3(double A[3][3], double b[3], double x[3]);

#endif
