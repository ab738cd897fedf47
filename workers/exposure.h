/*
 * exposure — the noise-optimal choice of a capture's exposures (issue 16;
 * Hasinoff et al., "Noise-optimal capture for high dynamic range
 * photography", CVPR 2010), for plans with "exposure": {"mode": "adaptive"}.
 *
 * Before a capture, what an earlier capture of the same pattern kind showed
 * (its merged radiance and variance: the metering) is summarised as a
 * histogram of the radiances of the pixels that matter: those whose metered
 * radiance stands above its own noise (L > 3 sd), so a black frame has none.
 * The choice is a subset of the plan's bracket (the times the camera is set
 * to, so a chosen set is a bit mask the journal can record): of the subsets
 * that meet the target, the one with the shortest total time (then the
 * fewest exposures, then the shorter ones). A subset meets the target when
 *  - the brightest pixel that matters, at headroom times its metered
 *    radiance, is clear of saturation (mean + 3 sd below z_hi) in one of its
 *    exposures (a pixel saturated when metered is
 *    a lower bound: the bracket's shortest exposure must be in the subset);
 *  - every histogram bin's radiance L has, under the inverse-variance merge
 *    of the subset (workers/hdr.h, the same noise model), a standard
 *    deviation <= rel_sd * max(L, floor_frac * L_rms), L_rms the RMS
 *    radiance of the pixels that matter: rel_sd relative on the bright
 *    pixels, and on the dim ones a bound on the noise relative to the
 *    frame's signal, as the fits judge it (PCA's bound is relative to the
 *    mean radiance, PSNR to the peak); a 1 % target on a pixel 1000 times
 *    dimmer than the brightest would ask for more light than the sensor
 *    can take in the plan's time.
 * With vs_fixed > 0 the bound at every bin is instead vs_fixed times the
 * merged sd of the whole bracket at that radiance: at 1, no pixel that
 * matters gets a noisier estimate than the fixed bracket gives it (equal
 * error by construction, up to what the metering frame misses), so only
 * exposures that saturate on (or add nothing to) every such pixel are left
 * out. mask_frac, mask_min narrow the pixels that matter to those an error
 * measure counts (bench_hdr's: >= 1 % of the frame's brightest, >= 1e-3).
 * Nothing that matters: the shortest exposure alone. No subset meets the
 * target: the one that comes nearest (the worst bin's ratio), in practice
 * the whole bracket.
 */
#ifndef VT_EXPOSURE_H
#define VT_EXPOSURE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/image.h"
#include "lib/rig.h"

#define EXPO_BINS 48
#define EXPO_MAX 8              /* exposures in a bracket the chooser handles */

struct expo_target {
	double rel_sd;          /* e.g. 0.01 */
	double floor_frac;      /* e.g. 1: the dim pixels' noise bound, times L_rms */
	double z_hi;            /* saturation limit on the normalised value (0 = 0.98, the merge's) */
	double headroom;        /* the brightest kept clear of saturation at this many times
				 * its metered radiance (the next frame may be brighter); 0 = 1 */
	double vs_fixed;        /* > 0: the bound at each bin is this many times the whole
				 * bracket's merged sd there, not rel_sd's (1: equal error) */
	double mask_frac;       /* pixels that matter: metered L >= mask_frac * L_hi ... */
	double mask_min;        /* ... and >= mask_min (radiance); 0, 0 = every one above its noise */
};

struct expo_meter {
	size_t n;               /* pixels (channels) that matter */
	double L_hi;            /* the brightest of them */
	double L_rms;           /* their RMS radiance */
	bool sat;               /* some pixel was saturated: L_hi is a lower bound */
	double lo, step;        /* bins: log10 L from lo, step wide */
	double count[EXPO_BINS];
};

/*
 * Summarise a merged capture (W x H x 3 radiance, its variance W x H x 3 or
 * NULL, its flags W x H x 1 or NULL). Without a variance, a pixel matters
 * when it is above 1e-6 of the frame's brightest.
 */
void expo_meter_image(const struct vt_image *rad, const struct vt_image *var,
		      const struct vt_image *flags, struct expo_meter *m);

/*
 * The subset of bracket_ms[0..n) (ascending) to shoot, as a bit mask (bit i:
 * exposure i). *worst (may be NULL): the worst bin's sd / bound of that
 * subset (<= 1 when the target is met).
 */
uint32_t expo_choose(const struct rig_camera *cam, double gain, const double *bracket_ms,
		     size_t n, const struct expo_meter *m, const struct expo_target *t,
		     double *worst);

/* The standard deviation of the inverse-variance merge of the exposures in mask at radiance L. */
double expo_merged_sd(const struct rig_camera *cam, double gain, const double *bracket_ms,
		      size_t n, uint32_t mask, double L, double z_hi);

#endif
