/*
 * envmatte — the environment-matte stage (paper §3 eq. 3, §5.3; Chuang et al.
 * 2000): per object pixel 0, 1 or 2 oriented elliptical Gaussians on the back
 * monitor, with RGB amplitudes, from stripe sweeps in any set of directions;
 * the same, apart, for the sweeps shown on the bottom monitor (em_run_monitor).
 *
 * Per pixel:
 *  1. Closed-form start. Sweeps are grouped by (direction, sigma); in each group
 *     the response to a lobe is a 1D Gaussian in the offset s whose mean is the
 *     lobe centre projected on d and whose variance is sigma^2 + d^T (Sigma +
 *     I/12) d (workers/em_solver.h). Up to two peaks per group are fitted by a
 *     weighted log-parabola (Guo's estimator, exact for a noiseless Gaussian at
 *     any spacing). Centres come from least squares over the groups' means
 *     (choosing one peak per group so the projections agree best), covariances
 *     from least squares over the groups' variances (3 unknowns; with only two
 *     directions the cross term is 0), projected to positive definite.
 *  2. Refinement by Levenberg–Marquardt (em_solver, Ceres TinySolver) of the
 *     geometry and a grey amplitude on the channel sum, over the active sweeps
 *     (those the start lobe or the data reach; the others are 0 to 1e-20).
 *  3. A second lobe is tried when one lobe leaves more than `try2_rel` (1e-4)
 *     of the signal energy unexplained, from five starts (the other peaks, the
 *     residual's peaks, the refined or the closed-form first lobe with the
 *     moments lobe of what it leaves, the first lobe split along its major
 *     axis; the two with the moments lobe, and 3 x max_iter, only where one
 *     lobe leaves more than 1e-3 of the energy unexplained), and only if
 *     RSS1 exceeds what noise explains ((n - 6 + 6 ln n) s_far^2, s_far from
 *     the median |y| of the sweeps the lobe does not reach, at least the floor
 *     noise_abs^2 + noise_rel^2 mean(y^2), plus (2e-3)^2 mean(y^2) for lobes cut by
 *     the monitor edge, the accuracy of the truncation model). It is kept only when it earns its keep: the
 *     Bayesian information criterion with noise variance s2 = max(RSS2 / (n - 12),
 *     s_far^2), i.e. keep iff (RSS1 - RSS2) / s2 > 6 ln n, and each lobe carries
 *     >= min_amp_frac of the total amplitude.
 *     Where one peak lobe leaves > 5 % of the energy (many narrow peaks: rough
 *     glass seen through a few rays), the broad lobe of the responses' moments
 *     is refined too and the better one kept.
 *  4. RGB amplitudes by non-negative linear least squares with the geometry
 *     fixed. A lobe outside the bounds (em_lobe_valid) sends a two-lobe fit
 *     back to one lobe, then to the moments lobe, then to the one-lobe
 *     geometry clamped into the bounds with its amplitudes clamped; never an
 *     out-of-bounds lobe.
 * LM stops when a step changes the RSS by < rss_tol noise^2, and solves over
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

#include "lib/capture_set.h"
#include "lib/error.h"
#include "lib/image.h"
#include "workers/em_solver.h"

#define EM_RESIDUAL_SATURATED (-1.0)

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
	bool split_direct;      /* edge band: subtract (1 - alpha) x the straight-through
				 * response and store D (default false: see em_run) */
};

void em_opts_default(struct em_opts *o);

/* One Gaussian (DESIGN §3). */
struct em_lobe {
	double a[3];            /* RGB amplitude: fraction of the backdrop's light, >= 0 */
	double u, v;            /* centre on the monitor, px (u right, v down) */
	double sigma_major;     /* px, >= sigma_minor */
	double sigma_minor;     /* px, > 0 */
	double theta;           /* major axis angle from +u towards +v, radians, (-pi/2, pi/2] */
};

struct em_fit {
	int count;              /* lobes kept: 0, 1, 2 (lobe[0] the stronger) */
	struct em_lobe lobe[EMS_MAX_LOBES];
	double residual;        /* RMS RGB residual over the sweeps, radiance; -1 saturated */
};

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

/* Per-thread workspace for em_fit_pixel; NULL on allocation failure. */
struct em_work *em_work_new(const struct em_sweepset *ss);
void em_work_free(struct em_work *w);

/*
 * Fit one pixel. y holds ss->n RGB responses (sweep k at y[3k..3k+2]), black
 * level already subtracted. Never fails on data: saturated/dark pixels give
 * count 0. Returns 0, or a negative code for a bad workspace.
 */
int em_fit_pixel(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		 const float *y, struct em_fit *out);

/*
 * The bounds every output lobe meets (em_fit_pixel drops a two-lobe fit to one
 * lobe, and a one-lobe fit to none, rather than store a lobe outside them):
 * finite; amplitudes in [0, EM_AMP_MAX] per channel, not all 0 (radiance is
 * conserved through passive optics, so at most the monitor's light reaches a
 * pixel: a <= 1, with room for noise and the HDR merge); centre within
 * EM_CENTRE_MARGIN of the monitor's size outside it (a lobe beyond that sends
 * too little of its light onto the monitor to be measured); sigma_minor >=
 * EM_SIGMA_MIN px, sigma_major <= EM_SIGMA_MAX_FRAC x the monitor's larger
 * side; theta in (-pi/2, pi/2] (1e-6 allowed for float storage).
 */
#define EM_AMP_MAX 2.0
#define EM_CENTRE_MARGIN 0.25
#define EM_SIGMA_MIN 0.05
#define EM_SIGMA_MAX_FRAC 1.0
bool em_lobe_valid(const struct em_lobe *l, double mon_w, double mon_h);

/* Lobe parameters (em_solver layout, A ignored) <-> sigma major/minor/theta. */
void em_lobe_from_params(const double *x, struct em_lobe *l);
void em_params_from_lobe(const struct em_lobe *l, double A, double *x);

/*
 * The stage over a capture set. alpha (W x H x 2: "A", "S" as from the alpha
 * stage; NULL = fit every pixel with a response) selects the object pixels
 * (S > 0.5); 8x8 blocks with none are skipped. In the stored blocks the
 * background pixels (S = 0) get the closed-form lobe only, to find where they
 * look straight through (D; their composite is B(D)). Object pixels of the
 * edge band (alpha < 1) are fitted on their whole response by default: their
 * straight-through light becomes one of the lobes and D is not stored, so
 * compositing's (1 - alpha) B term is 0 for them and nothing is counted twice
 * (on glass edges the measured alpha is too noisy to split the light by it).
 * With split_direct, (1 - alpha) x the straight-through response (a lobe at D,
 * D from the neighbouring background pixels by a local affine map, else a
 * cubic map over the view) is subtracted before fitting instead. Sweeps are read tile
 * by tile (chunks of 256 x tile-height pixels), never whole stacks.
 * result: W x H x EM_CHANNELS (allocated here; free with img_free);
 * block_used: ceil(W/8) x ceil(H/8) x 1, 1 for the stored blocks. stats (may be
 * NULL) receives counts.
 * Channels: per lobe i (0, 1) "g<i>.aR/aG/aB/u/v/smaj/smin/theta", then
 * "residual", "count", "Du", "Dv": where the pixel looks on the monitor
 * straight through (-1 where unknown), used by compositing for the
 * (1 - alpha) B term, and "FR", "FG", "FB": the pixel with the monitor black
 * (the black image; 0 if the set has none), the foreground F of compositing.
 */
#define EM_CHANNELS 23
extern const char *const em_channel_names[EM_CHANNELS];

struct em_stats {
	size_t n_sweeps;        /* sweeps used */
	size_t n_object;        /* object pixels fitted */
	size_t n_background;    /* background pixels fitted for D */
	size_t n_blocks;        /* stored 8x8 blocks */
	size_t lobes[3];        /* object pixels with 0, 1, 2 lobes */
	size_t n_saturated;     /* object pixels unfittable (saturated) */
	size_t n_try2;          /* pixels where a second lobe was tried */
	size_t n_solves;        /* LM solves, over all pixels */
	size_t n_evals;         /* model evaluations in them (with the Jacobian: n_jac) */
	size_t n_jac;
	double seconds_read, seconds_fit;
};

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

/* Pack/unpack one pixel of an EM_CHANNELS result. */
void em_pack(const struct em_fit *f, float *px);
void em_unpack(const float *px, struct em_fit *f);

#endif
