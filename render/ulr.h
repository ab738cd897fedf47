/*
 * ulr — unstructured lumigraph weights (Buehler et al. 2001; paper §6.3).
 *
 * For a surface point p seen from a new eye, each candidate viewpoint i (a
 * viewpoint that sees p) gets the angle penalty
 *   pen_i = angle between (C_i - p) and (eye - p),
 * the k with the smallest penalties are kept, and the k-th penalty t is the
 * threshold: w_i = (1 - pen_i / t) / pen_i, normalised to sum 1, so a view's
 * weight falls to 0 smoothly as it leaves the k nearest (continuity) and a
 * viewpoint the eye sits on gets all the weight (epipole consistency:
 * rendering from a captured viewpoint reproduces it). With fewer than k
 * candidates the threshold is twice the largest penalty, so all of them
 * count. Ties at the threshold (all weights 0) fall back to equal weights.
 *
 * Workload: once per visible surface point per frame; n candidates up to a
 * few hundred, k = 4: one square root per candidate (selection by cosine),
 * an atan2 for the k selected only.
 */
#ifndef VT_ULR_H
#define VT_ULR_H

#include <stddef.h>

#include "lib/vecmath.h"

#define ULR_MAX_K 8

/*
 * Candidates: centre[i] (camera centres, same frame as p and eye) for i in
 * [0, n). Writes up to k (<= ULR_MAX_K) indices into idx and weights into w,
 * by decreasing weight; returns how many (0 if n == 0).
 */
size_t ulr_weights(struct vec3 p, struct vec3 eye, const struct vec3 *centre, size_t n, size_t k,
		   size_t *idx, double *w);

#endif
