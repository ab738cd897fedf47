#ifndef VT_EM_LOBE_H
#define VT_EM_LOBE_H

/*
 * An environment-matte lobe's parameters in the solver's layout (em_solver.h:
 * A, u, v, log sigma_u, log sigma_v, atanh of the correlation) against its
 * covariance and its major/minor/theta form (em_format.h); envmatte.c's fit
 * and em_start's starts convert between them. Also the bounds the fit keeps
 * its lobes in, and the lobes its two-lobe search makes from others.
 */

#include <stdbool.h>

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

/* A plausible lobe x during the fit's search (monitor W x H px): finite, within em_lobe_valid's bounds. */
bool em_lobe_plausible(const double *x, double W, double H);

/* Clamp lobe x into em_lobe_valid's geometric bounds (amplitude set to 1); false if not finite. */
bool em_lobe_clamp(double *x, double W, double H);

/*
 * Lobes made from lobes, for the fit's two-lobe search (envmatte.h step 3;
 * pair: 2 EMS_LOBE_PARAMS, each lobe half of x's amplitude):
 * em_lobe_split_round: x split along its major axis into two round lobes of
 * its minor width (of sqrt(3/4) of it where x is nearly round).
 * em_lobe_halves: the halves of x cut through its centre across the major
 * axis, each the Gaussian of its moments: centres at +-sigma_major sqrt(2 /
 * pi), major variance (1 - 2 / pi) sigma_major^2 (at least the minor's), the
 * minor axis and the orientation kept, so the pair has x's mean and
 * covariance.
 * em_lobe_merge: one lobe x with the amplitude, mean and covariance of the
 * pair xa, xb together (amplitudes > 0).
 */
void em_lobe_split_round(const double *x, double *pair);
void em_lobe_halves(const double *x, double *pair);
void em_lobe_merge(const double *xa, const double *xb, double *x);

/* The sum of lobe x's predicted responses to the valid sweeps of p (pred: p->n scratch). */
double em_lobe_seen(const struct ems_problem *p, const double *x, double *pred);

/*
 * A lobe narrower than a pixel is modelled by the pixel masses it covers
 * (em_solver.h), which move in steps as it moves, and below the solver's
 * clamp its width has no derivative: LM cannot move it. Where x's minor
 * sigma is below EM_UNFREEZE_SIGMA, out = x widened to at least that on both
 * axes (a start LM can move from; true), else false.
 */
#define EM_UNFREEZE_SIGMA 1.0
bool em_lobe_unfreeze(const double *x, double *out);

#endif
