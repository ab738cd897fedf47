/*
 * calib_graycode — dense camera <-> monitor-pixel correspondences from
 * structured light (issue 15, monitor planes): Gray codes with their
 * inverses for the coarse position and phase shifts for the fine one.
 *
 * The sequence for one monitor of W x H pixels, period P (a power of two)
 * and N phase steps, frame by frame:
 *   0 white, 1 black, then for axis u (dir 1,0) and then v (dir 0,1):
 *   Gray bits b = log2(P) - 1 .. ceil(log2(size)) - 1, each as the bit plane
 *   and its inverse, then N sinusoids of period P, phase 2 pi n / N.
 * Decoding (per camera pixel, on linear images, i.e. through the inverse
 * response): bit = frame > its inverse; the Gray bits give the half-period
 * index k (position in [k P/2, (k+1) P/2)); the phase theta of the N steps
 * gives the position modulo P; the unwrapped position is the one of
 * theta * P / (2 pi) + m P nearest the half-period's centre, so a Gray bit
 * that flips at a stripe edge (the pixel straddles it) moves k by one and
 * still unwraps right. Positions are monitor coordinates (DESIGN §3: pixel
 * centres at half-integers), of the camera pixel's footprint centre.
 *
 * A pixel is decoded when the monitor lights it (white - black above
 * min_contrast of the image's 90th-percentile contrast), the sinusoid's
 * modulation is at least min_modulation of (white - black) / 2 on both axes,
 * and the unwrapping is unambiguous (phase within 0.45 P of the Gray
 * centre); otherwise u and v are NaN.
 */
#ifndef VT_CALIB_GRAYCODE_H
#define VT_CALIB_GRAYCODE_H

#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/pattern.h"

struct graycode_seq {
	size_t mon_w, mon_h;    /* monitor pixels */
	int period_px;          /* phase period, power of two, 4..1024 */
	int steps;              /* phase steps, 3..32 */
	int lo_bit;             /* lowest Gray bit shown: log2(period) - 1 */
	int hi_bit[2];          /* highest Gray bit per axis (+1 = bits needed) */
	size_t n_frames;
};

struct graycode_opts {
	double min_contrast;    /* default 0.2 */
	double min_modulation;  /* default 0.25 */
};

/* The decoded map of one camera: u, v per camera pixel (NaN: not decoded). */
struct graycode_map {
	size_t width, height;
	float *u, *v;           /* monitor pixels */
	float *mod;             /* min over both axes of modulation / ((white - black) / 2) */
	size_t n_decoded;
};

int graycode_plan(size_t mon_w, size_t mon_h, int period_px, int steps, struct graycode_seq *s,
		  struct vt_err *err);
/* What frame i shows (the other monitor stays black). */
int graycode_pattern(const struct graycode_seq *s, size_t i, struct pattern *p,
		     struct vt_err *err);
/*
 * Decode s->n_frames linear camera images (any channel count: their mean is
 * used), all the same size. map is allocated here; free with graycode_map_free.
 */
int graycode_decode(const struct graycode_seq *s, const struct vt_image *frames,
		    const struct graycode_opts *o, struct graycode_map *map, struct vt_err *err);
void graycode_map_free(struct graycode_map *map);

#endif
