#ifndef VT_EM_SIZETEST_H
#define VT_EM_SIZETEST_H

/*
 * A weighted one-lobe fit's size against another (its footprint's, known only
 * once the neighbours are fitted): on sweeps far wider than the lobe each
 * response is linear in the covariance Sigma, so the weighted RSS is a
 * quadratic in dSigma = (suu, svv, suv) - the fit's, with the amplitude
 * profiled out. em_size_quadratic stores it at fit time; em_size_accept
 * evaluates it at the other covariance (BIC: the fit's three size parameters
 * must buy more than 3 ln n noise variances).
 */

#include <stdbool.h>
#include <stddef.h>

#include "workers/em_format.h"
#include "workers/em_solver.h"

/* q (EM_SIZEQ, em_format.h): [0] one sample's noise in RSS units, [1] n, [2..4] the fit's
 * Sigma, [5..7] g, [8..13] H (RSS = RSS_fit - 2 g.d + d'H d) */

/*
 * The quadratic of the weighted RSS of p (p->y, p->w over p->n sweeps) around
 * lobe x (solver layout) in q; pred (p->n) and col (3 p->n) scratch. s2 one sample's noise,
 * n the samples. Returns false (q unset) if the quadratic is not defined.
 */
bool em_size_quadratic(struct ems_problem *p, const double *x, double s2, size_t n,
		       double *pred, double *col, float *q);

/* Whether the RSS at covariance (suu, svv, suv) is within BIC of the fit's. */
bool em_size_accept(const float *q, double suu, double svv, double suv);

#endif
