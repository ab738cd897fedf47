/*
 * em_run — the environment-matte stage over a capture set (DESIGN §4): which
 * pixels are fitted (the object pixels of the alpha matte and the background
 * pixels of the 8x8 blocks that hold them or their 8-neighbours), the sweep images read tile by tile into
 * per-pixel response vectors, the per-pixel fit (workers/envmatte.h) on
 * par_for threads with one workspace each, and the straight-through
 * direction D of the background; the result is an EM_CHANNELS image
 * (workers/em_format.h) that workers/fitio.h writes as envmatte.exr.
 *
 * Workload: as workers/envmatte.h (a 1-megapixel view, 300 sweeps, <= 15 s on
 * 2 cores); memory: one chunk of 256 x tile-height pixels x all sweeps in
 * flight (~59 MB for 300 sweeps of 64-px tiles), never whole stacks.
 */
#ifndef VT_EM_RUN_H
#define VT_EM_RUN_H

#include <stddef.h>

#include "lib/capture_set.h"
#include "lib/error.h"
#include "lib/image.h"
#include "workers/envmatte.h"

/* What a run did (workers/fitio.h records most of it in envmatte.json). */
struct em_stats {
	size_t n_sweeps;        /* sweeps used */
	size_t n_object;        /* object pixels fitted */
	size_t n_background;    /* background pixels fitted for D */
	size_t n_blocks;        /* stored 8x8 blocks */
	size_t lobes[3];        /* object pixels with 0, 1, 2 lobes */
	size_t n_saturated;     /* object pixels unfittable (saturated) */
	size_t n_lobes_cut;     /* lobes of object pixels with less than EM_CUT_SHARE of their
				 * Gaussian on the monitor (em_format.h em_lobe_share_on) */
	size_t n_lobes_off;     /* of those, lobes with less than half on it: the bundle leaves
				 * the monitor; what is off it is extrapolated, not measured */
	size_t n_try2;          /* pixels where a second lobe was tried */
	bool weighted;          /* the fit was weighted by the captures' variance */
	size_t n_solves;        /* LM solves, over all pixels */
	size_t n_evals;         /* model evaluations in them (with the Jacobian: n_jac) */
	size_t n_jac;
	double seconds_read, seconds_fit;
};

/*
 * The stage over a capture set. alpha (W x H x 2: "A", "S" as from the alpha
 * stage; NULL = fit every pixel with a response) selects the object pixels
 * (S > 0.5); 8x8 blocks with none and no 8-neighbour of one are skipped (so
 * the ring of background pixels around the silhouette always has its D: an
 * edge pixel a noisy alpha leaves out composites as B(D)). In the stored blocks the
 * background pixels (S = 0) get the closed-form lobe only, to find where they
 * look straight through (D; their composite is B(D)). Object pixels of the
 * edge band (alpha < 1) are fitted on their whole response by default: their
 * straight-through light becomes one of the lobes and D is not stored, so
 * compositing's (1 - alpha) B term is 0 for them and nothing is counted twice
 * (on glass edges the measured alpha is too noisy to split the light by it).
 * With split_direct, (1 - alpha) x the straight-through response (a lobe at D,
 * D from the neighbouring background pixels by a local affine map, else a
 * cubic map over the view) is subtracted before fitting instead. Where every
 * sweep (and the black frame, if any) carries the HDR merge's "variance"
 * channels (lib/capture_set.h) and o->use_variance, each pixel is fitted by
 * weighted least squares against them (em_fit_pixel_var; stats->weighted),
 * and a one-lobe fit the sweeps cannot size (em_fit.size_free) is given the
 * covariance of the pixel's footprint on the monitor, J J^T / 12 from the
 * 4-neighbours' lobe centres (em_run.c footprint_sizes), as is one the
 * sweeps did size below their resolution (em_fit.size_test) unless its data
 * prefer the fitted size by BIC (em_sizetest.h); otherwise
 * unweighted, as before. Sweeps are read tile
 * by tile (chunks of 256 x tile-height pixels), never whole stacks.
 * result: W x H x EM_CHANNELS (allocated here; free with img_free);
 * block_used: ceil(W/8) x ceil(H/8) x 1, 1 for the stored blocks. stats (may be
 * NULL) receives counts.
 * Channels: workers/em_format.h.
 */

int em_run(const struct capture_set *cs, const struct vt_image *alpha, const struct em_opts *o,
	   struct vt_image *result, struct vt_image *block_used, struct em_stats *stats,
	   struct vt_err *err);

/*
 * em_run over the sweeps shown on one monitor: RIG_BACK (sweeps with
 * "monitor" "back" or "all"; em_run is this with RIG_BACK) or RIG_BOTTOM
 * (the bottom monitor, lib/plan.h "monitors"), with lobe centres, bounds
 * and D in that monitor's pixels; the same black frame (both monitors off)
 * and the same object pixels. The two monitors are fitted apart, each
 * against the other monitor black, so a pixel's transport is the sum of its
 * back and its bottom lobes (the fit folder's envmatte.exr and
 * envmatte-bottom.exr, workers/fitio.h). No sweep on the monitor:
 * -VT_EMISSING; a set with bottom sweeps but no bottom monitor size:
 * -VT_EFORMAT.
 */
int em_run_monitor(const struct capture_set *cs, int monitor, const struct vt_image *alpha,
		   const struct em_opts *o, struct vt_image *result, struct vt_image *block_used,
		   struct em_stats *stats, struct vt_err *err);

/* Sweep images of the capture set shown on monitor (RIG_BACK counts "all" too). */
size_t em_count_sweeps(const struct capture_set *cs, int monitor);

#endif
