/*
 * alpha_run — the alpha stage over a capture set (workers/alpha.h is the fit):
 * its "backdrop" images and their references read from the set, samples the
 * HDR merge flagged saturated left out (NAN), the merge's variance used where
 * every image carries it.
 */
#ifndef VT_ALPHA_RUN_H
#define VT_ALPHA_RUN_H

#include "lib/capture_set.h"
#include "lib/error.h"
#include "workers/alpha.h"

/* alpha_fit_var where every backdrop and reference carries the merge's
 * variance and o->use_variance (o may be NULL: defaults), else alpha_fit. */
int alpha_run(const struct capture_set *cs, const struct alpha_opts *o,
	      struct alpha_result *res, struct vt_err *err);

#endif
