#ifndef VT_ALPHA_HOLE_H
#define VT_ALPHA_HOLE_H

/*
 * Whether an enclosed empty region of the silhouette is altered glass or a
 * hole one sees the backdrop through, tested against its pixels' own noise
 * (issue 16; the hole rule of alpha.h).
 *
 * A pixel's difference D is the mean |C - B| over its m sample pairs
 * (backdrops x channels). Where the backdrop is seen unchanged, C - B is
 * noise: for Gaussian noise whose mean |C - B| is NL, the mean of m
 * independent samples has expectation NL and variance (pi/2 - 1) NL^2 / m
 * (E|X| = sigma sqrt(2/pi), Var|X| = (1 - 2/pi) sigma^2). A region's summed
 * excess sum (D - NL) against the standard deviation of that sum,
 * sqrt(sum (pi/2 - 1) NL^2 / m), is its z-score: glass if above the
 * threshold. Unlike the rule "mean D above k NL at every pixel", the
 * evidence of a region grows with its size: a 7-pixel hole in a wine
 * glass's stem at 3 NL per pixel is 30 standard deviations from a
 * see-through hole. NL is the noise level the other rules use (the sensor's
 * at least; raised where the background measures more), so the test is
 * conservative where NL overstates the noise; samples of unequal variance
 * make the true variance up to a few tens of percent larger than this,
 * which a threshold of 5 (a one-sided 3e-7 for the Gaussian) covers.
 */

#include <stddef.h>

#include "lib/image.h"

struct alpha_hole_sum {
	double excess;          /* sum of D - NL */
	double var;             /* sum of (pi/2 - 1) NL^2 / m */
};

/* Add a pixel: difference d (mean |C - B| over m samples), noise level nl.
 * A pixel with no samples (m = 0) or no finite noise level adds nothing. */
void alpha_hole_add(struct alpha_hole_sum *s, double d, double nl, size_t m);

/* The region's z-score excess / sqrt(var); INFINITY for an excess without
 * variance, 0 for an empty sum. */
double alpha_hole_z(const struct alpha_hole_sum *s);

/* The z-score of the region of n pixels px (indices into the W x H maps D
 * and NL), each pixel's m the sample pairs of obs[k], ref[k] (k < K, RGB)
 * that are both finite: the pairs its D is the mean of (alpha.c). */
double alpha_hole_region_z(const float *D, const float *NL, const struct vt_image *obs,
			   const struct vt_image *ref, size_t K, const size_t *px, size_t n);

#endif
