#ifndef VT_EM_LOBE_H
#define VT_EM_LOBE_H

/*
 * An environment-matte lobe's parameters in the solver's layout (em_solver.h:
 * A, u, v, log sigma_u, log sigma_v, atanh of the correlation) against its
 * covariance and its major/minor/theta form (em_format.h); envmatte.c's fit
 * and em_start's starts convert between them.
 */

#include "workers/em_format.h"
#include "workers/em_solver.h"

#define EM_VAR_FLOOR 0.0025     /* px^2: sigma 0.05, the solver's lower clamp */

/* The covariance (px^2) of lobe parameters x (solver layout), clamped as the solver clamps. */
void em_cov_of_params(const double *x, double *suu, double *svv, double *suv);

/* Lobe parameters (em_solver layout, A ignored) <-> sigma major/minor/theta. */
void em_lobe_from_params(const double *x, struct em_lobe *l);
void em_params_from_lobe(const struct em_lobe *l, double A, double *x);

/*
 * Lobe parameters x[3..5] from a covariance (px^2), projected to positive
 * definite with eigenvalues >= EM_VAR_FLOOR.
 */
void em_params_from_cov(double suu, double svv, double suv, double *x);

#endif
