/*
 * em_sweepset — the back monitor's Gaussian sweeps of a capture set grouped
 * by direction and width, each group ordered by offset: what envmatte's fit
 * (workers/envmatte.h) walks a pixel's responses by.
 */
#ifndef VT_EM_SWEEPSET_H
#define VT_EM_SWEEPSET_H

#include <stddef.h>

#include "lib/error.h"
#include "workers/em_solver.h"

#define EM_MAX_GROUPS 16        /* sweep groups (direction, sigma) at most */

/* The sweeps of a capture set, grouped by direction. */
struct em_sweepset {
	size_t n;
	struct ems_sweep *sweep;        /* n, owned */
	size_t n_groups;
	size_t *group_start;            /* n_groups + 1 offsets into order, owned */
	size_t *order;                  /* n sweep indices, by group then offset, owned */
	double mon_w, mon_h;            /* back monitor, px */
};

/*
 * Group n sweeps (copied) by direction and sigma. Errors: fewer than two
 * non-parallel directions, sigma <= 0, duplicate offsets, non-unit directions.
 * Free with em_sweepset_free.
 */
int em_sweepset_init(struct em_sweepset *ss, const struct ems_sweep *sw, size_t n,
		     double mon_w, double mon_h, struct vt_err *err);
void em_sweepset_free(struct em_sweepset *ss);

/* The narrowest sweep's variance (px^2): the sweeps resolve a lobe's size only well above it. */
double em_sweepset_min_var(const struct em_sweepset *ss);

#endif
