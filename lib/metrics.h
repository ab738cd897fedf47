/*
 * metrics — the error measures of DESIGN §9, one implementation for every bench.
 *
 * PSNR over an evaluation mask M (all three channels):
 *   10 log10( max_M(truth)^2 / mean_M((result - truth)^2) )
 * SSIM on luminance (Rec. 709 weights), 8x8 windows with stride 4, the usual
 * constants scaled to the truth's peak in M. mask may be NULL (every pixel) or
 * a W x H x 1 image whose pixels > 0.5 are in M. Images must match in size.
 */
#ifndef VT_METRICS_H
#define VT_METRICS_H

#include "lib/image.h"

struct metrics {
	double psnr_db;     /* +inf if identical */
	double rmse;        /* over mask pixels and channels */
	double max_abs;     /* largest |result - truth| */
	double peak;        /* max of truth over the mask */
	double ssim;        /* luminance SSIM over windows touching the mask */
	size_t n;           /* mask pixels */
};

/* 0, or -VT_ERANGE if sizes differ or the mask is empty. */
int metrics_compare(const struct vt_image *result, const struct vt_image *truth,
		    const struct vt_image *mask, struct metrics *m);

#endif
