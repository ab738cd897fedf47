/*
 * alpha — the alpha-matte stage (paper §5.1): multi-background triangulation
 * (Smith & Blinn 1996) in least squares, silhouette, hole filling, final matte.
 *
 * Per pixel, with backdrops k = 1..K (K >= 2; the plan uses 3 sinusoids of
 * different wavelengths) seen with the object (C_k) and without it (B_k, the
 * object-free reference), C_k = F + (1 - alpha) B_k in every channel, F the
 * premultiplied foreground. Least squares over the 3K equations in the 4
 * unknowns has the closed form
 *   beta = 1 - alpha = sum_kc dC_kc dB_kc / sum_kc dB_kc^2,  F_c = mean_k(C_kc - beta B_kc)
 * (d = deviation from the mean over k); beta is clamped to [0, 1] and F to
 * >= 0 with the clamped beta. Light refracted or reflected from elsewhere on
 * the backdrop decorrelates from B_k across wavelengths, so it lands in F and
 * not in 1 - alpha (the point of three wavelengths: less spill).
 * Where the references do not vary (sum dB^2 below 1e-8 per equation: no
 * monitor behind the pixel) alpha is 1 if the pixel differs from its reference
 * by more than `diff_thr` (mean |C - B|), else 0. A non-finite input sample
 * (saturated) makes the pixel opaque (alpha 1) with F from its finite samples.
 *
 * Silhouette S = alpha > alpha_t (default 0.05), or the backdrop behind does not
 * explain the pixel: the least-squares residual exceeds resid_thr (default 0.1)
 * of the pixel's variation across backdrops (refracted or reflected backdrop
 * light that happens to correlate with the backdrop behind, which with three
 * grey backdrops it often does by chance). Specks: 4-connected islands of
 * silhouette pixels with fewer than n_speck pixels (default 10) are dropped
 * first: alpha noise of a few hundredths (the capture's noise, or a reference
 * traced with other samples) puts single background pixels over alpha_t.
 * Holes: 4-connected regions of
 * empty pixels (S = 0) with fewer than n_e pixels (default 50) that do not touch
 * the image border are filled (thin glass that maps straight through). Final
 * matte: alpha = 1 inside (S = 1 and all 4 neighbours S = 1), the measured
 * alpha on the edge band (S = 1 with an empty 4-neighbour, at least alpha_t),
 * 0 outside. F is recomputed with the final alpha.
 *
 * Workload: 6 images per viewpoint, up to 1360x1036: a few ms per megapixel;
 * one flood fill, no recursion.
 */
#ifndef VT_ALPHA_H
#define VT_ALPHA_H

#include <stddef.h>

#include "lib/capture_set.h"
#include "lib/error.h"
#include "lib/image.h"

struct alpha_opts {
	double alpha_t;         /* silhouette threshold (default 0.05) */
	size_t n_e;             /* fill holes of fewer pixels (default 50; 0 = no filling) */
	double diff_thr;        /* no-monitor pixels: object if mean |C - B| > this (default 0.02) */
	double resid_thr;       /* object if the residual is above this fraction (default 0.1) */
	size_t n_speck;         /* drop silhouette islands of fewer pixels (default 10; 0 = keep) */
};

void alpha_opts_default(struct alpha_opts *o);

struct alpha_result {
	struct vt_image alpha;  /* W x H x 2: final alpha ("A"), silhouette 0/1 ("S") */
	struct vt_image fg;     /* W x H x 3: premultiplied foreground, >= 0 */
	struct vt_image raw;    /* W x H x 1: the measured alpha before the silhouette rules */
	size_t n_object;        /* silhouette pixels */
	size_t n_filled;        /* pixels filled as holes */
	size_t n_removed;       /* pixels dropped as specks */
};

/*
 * Fit K backdrop/reference pairs (obs[k], ref[k], all W x H x 3). Allocates the
 * images in res (free with alpha_result_free). Errors: K < 2, size mismatch.
 */
int alpha_fit(const struct vt_image *obs, const struct vt_image *ref, size_t K,
	      const struct alpha_opts *o, struct alpha_result *res, struct vt_err *err);

/* The stage over a capture set's "backdrop" images and their references. */
int alpha_run(const struct capture_set *cs, const struct alpha_opts *o,
	      struct alpha_result *res, struct vt_err *err);

void alpha_result_free(struct alpha_result *res);

/* IoU of the masks (channel ca of a) > thr and (channel cb of b) > thr; 1 if both empty. */
double alpha_iou(const struct vt_image *a, size_t ca, const struct vt_image *b, size_t cb,
		 double thr);

#endif
