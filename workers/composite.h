/*
 * composite — put a fitted viewpoint in front of a new monitor image
 * (Zongker / Chuang environment compositing; DESIGN §4 Compositing):
 *   C = F + (1 - alpha) B(D) + sum_i a_i integral G_i(x) B(x) dx
 * with B the backdrop in monitor pixels (constant per pixel, zero off the
 * monitor), D the pixel's straight-through monitor position, F the pixel
 * with the monitor black, and the lobes from envmatte.
 *
 * The integral is a sum over monitor pixels of B times the lobe's mass in
 * each pixel, so a lobe narrower than a pixel keeps its whole weight:
 *  - lobes with sigma_minor < 2 px: exact per-column masses of the u
 *    marginal (erf), and in each column the v mass of the conditional
 *    Gaussian at the column's truncated-normal centroid, its variance widened
 *    by the column's spread (exact for axis-aligned lobes; moment-matched
 *    otherwise);
 *  - wider lobes: the density of G convolved with the pixel box, summed on a
 *    box pyramid of B (sums of 2^L x 2^L pixels, zero padded at the monitor
 *    edge) at the level where sigma_minor / 2^L is in [2, 4), so every lobe
 *    costs O(1000) terms whatever its width.
 * Workload: per camera pixel 0-2 lobes; a 640x480 composite in well under a second.
 */
#ifndef VT_COMPOSITE_H
#define VT_COMPOSITE_H

#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "workers/em_format.h"

#define COMP_MAX_LEVELS 16

/* A backdrop prepared for compositing: its box-sum pyramid. */
struct comp_backdrop {
	size_t n_levels;
	size_t w[COMP_MAX_LEVELS], h[COMP_MAX_LEVELS];
	double *sum[COMP_MAX_LEVELS]; /* level L: w x h x 3 sums of 4^L pixels, owned */
};

/* Build from a monitor image (W x H x 3, copied). Free with comp_backdrop_free. */
int comp_backdrop_init(struct comp_backdrop *bd, const struct vt_image *B, struct vt_err *err);
void comp_backdrop_free(struct comp_backdrop *bd);

/* sum_i a_i integral G_i B over the monitor pixels, RGB into out. */
void comp_lobes(const struct comp_backdrop *bd, const struct em_fit *f, double out[3]);

/* The mass of a unit lobe in monitor pixel (i, j) by the same rules (tests, tools). */
double comp_lobe_mass(const struct em_lobe *l, long i, long j);

/*
 * Composite a fitted view: alpha (W x H x >= 1, channel 0 = alpha; NULL = 0),
 * em (W x H x EM_CHANNELS, NULL = no lobes, no D, no F), B the new monitor
 * image. out: W x H x 3 allocated here. Non-finite results are an error (never
 * written).
 */
int comp_view(const struct vt_image *alpha, const struct vt_image *em, const struct vt_image *B,
	      struct vt_image *out, struct vt_err *err);

/* PSNR (DESIGN §9) of a against truth over mask (W x H x 1 > 0.5; NULL = all). */
double comp_psnr(const struct vt_image *a, const struct vt_image *truth,
		 const struct vt_image *mask);

#endif
