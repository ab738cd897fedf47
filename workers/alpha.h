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
 * (d = deviation from the mean over k). F >= 0 is a constraint, not a clamp: a
 * channel whose F would be negative gets F = 0 and there beta fits C = beta B
 * (light cannot be taken away: a dark rim refracting a darker part of the
 * backdrop has alpha > 0); beta is then clamped to [0, 1]. Light refracted or
 * reflected from elsewhere on the backdrop decorrelates from B_k across
 * wavelengths, so it lands in F and not in 1 - alpha (the point of three
 * wavelengths: less spill).
 * Where the references do not vary (sum dB^2 below 1e-8 per equation: no
 * monitor behind the pixel) alpha is 1 if the pixel differs from its reference
 * by more than `diff_thr` (mean |C - B|), else 0. Saturated samples are left
 * out of the fit: non-finite ones (alpha_fit; a file never yields one, EXR
 * reads refuse them, lib/exrio.h), and (alpha_run) those the HDR merge flagged
 * HDR_SATURATED in the capture's "flags" channel (lib/capture_set.h; its
 * radiance is only a lower bound); HDR_DARK samples are measurements (the dark
 * half of every sinusoid) and stay. A pixel left without two samples in any
 * channel is opaque (alpha 1) if a sample was saturated, with F from its
 * finite samples.
 *
 * Noise: the median of mean |C - B| over the preliminary background (alpha
 * <= alpha_t): the capture's and the reference's noise, sigma = sqrt(pi)/2 x
 * that for Gaussian noise. The noise varies over a view (a monitor seen at a
 * grazing angle, the seam between monitors), so with local_noise a first
 * silhouette at that noise gives the background (the empty region reaching
 * the border: no glass interior), and a noise map, per tile of max(8, W/20)
 * pixels the median over its background (at least a quarter of the tile;
 * other tiles from their neighbours), never below the image's, sets every
 * threshold below pixel by pixel. Misregistration (grad_noise): where the
 * backdrop is steep across a pixel, any sub-pixel shift between capture and
 * reference (rig vibration; in scansim, the reference traced with other
 * sub-pixel rays, the dominant "noise" at 160x120, and worst on a monitor
 * seen at a grazing angle, where one pixel spans a stripe) shows as a
 * difference proportional to the backdrops' local gradient G (RMS of the
 * references' one-sided differences to the 4-neighbours). The noise becomes
 * max(local, c G), c fitted over the preliminary background from its steepest
 * against its flattest quarter (c = 0 unless the steep quarter differs by
 * more than 1.5x: white noise leaves everything as it was).
 * Silhouette S: alpha > alpha_t where alpha is significant, alpha > alpha_z
 * standard errors, se = sigma sqrt((1 + beta^2) / sum dB^2) (where the three
 * backdrops happen to be nearly equal, the least-squares alpha is noise);
 * with the sensor's variance (alpha_fit_var) alpha > alpha_t - se: a
 * significant alpha the noise does not show to be below alpha_t counts (an
 * edge pixel left out composites as the backdrop straight through, one
 * taken in is fitted and finds its straight-through light), or
 * the backdrop behind does not explain the pixel: the least-squares residual
 * exceeds resid_thr (default 0.1) of the pixel's variation across backdrops.
 * Where the backdrops are too flat to resolve alpha at all (alpha_z se >= 0.5:
 * no monitor behind, or all three near the same level) the difference decides:
 * S if mean |C - B| > glass_thr (below).
 * Specks: 4-connected islands of silhouette pixels with fewer than n_speck
 * pixels are dropped first (default: 10 per 640x480 of image area, at least
 * 10). Holes: 4-connected empty regions (S = 0) that do not touch the image
 * border are filled if they have fewer than n_e pixels (default 50 per
 * 640x480 of area: the size rule alone would fill a mug's handle at small
 * sizes) or if the backdrop seen through them is altered: their mean
 * |C - B| exceeds glass_thr = max(diff_min, diff_k x the median difference)
 * (thin glass refracts and reflects even where alpha ~ 0; through a real hole
 * the backdrop is seen unchanged, at the noise), or (opt-in, hole_z > 0; 5
 * is the tested value), with the sensor's variance (alpha_fit_var), if their
 * summed excess of mean |C - B| over the local noise is more than hole_z
 * standard deviations of the noise's own sum (workers/alpha_hole.h: a
 * region's evidence grows with its size). Off by default: it fills the
 * 7-pixel hole in the 160x120 wine glass's stem (3.1 NL a pixel, z 31) but
 * the composite does not gain (-0.004 dB at 16 spp, -0.006 at 256), and on
 * the demo scan's noisy 96x72 spool it changes 11 of 72 views, 10 of them
 * for the worse against the true alpha (IoU -0.002 to -0.049, camera 0):
 * there it fills regions enclosed by the false object pixels where camera 0
 * sees the bottom monitor at a grazing angle, whose sampling noise the
 * local noise does not reach and the per-pixel rule's margin of diff_k
 * covers. Or if no backdrop is behind
 * any of their pixels (alpha unresolvable, as above: an upper camera looking
 * past both monitors' edges into a glass's bowl) and they have fewer than
 * n_e pixels at the 640x480 scale — nothing is seen through such a hole, and
 * the area scaling exists only to keep holes one sees through open. n_e = 0
 * fills nothing.
 * Evidence regions: 4-connected regions of empty pixels each differing from
 * its reference by more than join_thr = max(diff_min, join_k x the median
 * difference) join the silhouette if they touch it and not the image border
 * (a glass rim refracting a dark, low-contrast stretch of the backdrop, where
 * alpha is not significant but the pixel is plainly not background; a row
 * of noise along a monitor seam reaches the border and stays out). With
 * join_cov, a pixel must also differ by more than alpha_t x the most that full
 * coverage could alter it (C = (1 - a) B + a X, 0 <= X <= the brightest level
 * M of its backdrops: |C - B| <= a max(B, M - B)): a rim covered 2 % by
 * frosted glass scatters plainly significant light yet lies outside the
 * silhouette.
 * Rim pixels (opt-in, rim_z > 0; 5 is the tested value): an empty pixel with
 * at least two 4-neighbours in the silhouette (a notch in the outline) joins
 * it if a single backdrop shows it altered, its mean |C - B| above rim_z x
 * max(local noise, c G_k), G_k that backdrop's gradient, and above alpha_t x
 * the backdrop's brightest level (what more than alpha_t of coverage can at
 * least do): a glass or mirror rim that maps almost straight through
 * (grazing reflection, C ~ B) alters mostly the backdrop whose stripes run
 * across the small displacement, and the mean hides it. Off by default: in
 * scansim at 160x120 it gains on the bench view (camera 0 at 0 degrees) but
 * loses on a held-out one (0 at 45) to the sampling noise of pixels that see
 * the bottom monitor at a grazing angle, which no gradient shows.
 * Spurs: then silhouette pixels with at most one 4-neighbour in the
 * silhouette whose measured alpha is below spur_alpha (0.5) and under spur_z
 * (15) standard errors are dropped (a smooth outline has none: they are
 * stray alphas stuck to its edge; an opaque wire's tip has alpha 1 and
 * stays). Both rules are one pass over the silhouette as it stands.
 * Final matte: alpha = 1 inside (S = 1 and all 4 neighbours S = 1), the
 * measured alpha on the edge band (S = 1 with an empty 4-neighbour, at least
 * alpha_t), 0 outside. F is recomputed with the final alpha.
 *
 * Workload: 6 images per viewpoint, up to 1360x1036: a few ms per megapixel;
 * flood fills with explicit stacks, no recursion.
 */
#ifndef VT_ALPHA_H
#define VT_ALPHA_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/capture_set.h"
#include "lib/error.h"
#include "lib/image.h"

/* n_e / n_speck: scale the per-640x480 default with the image area */
#define ALPHA_AUTO ((size_t)-1)
#define ALPHA_REF_AREA (640.0 * 480.0)
#define ALPHA_N_E_REF 50        /* holes filled by size, per 640x480 */
#define ALPHA_N_SPECK_REF 10    /* specks dropped, per 640x480 (and at least this) */
#define ALPHA_T_DEFAULT 0.05    /* silhouette threshold: S = A > this, for a matte without S too */

struct alpha_opts {
	double alpha_t;         /* silhouette threshold (default ALPHA_T_DEFAULT) */
	size_t n_e;             /* fill holes of fewer pixels (ALPHA_AUTO default; 0 = no filling) */
	double diff_thr;        /* no-monitor pixels: object if mean |C - B| > this (default 0.02) */
	double resid_thr;       /* object if the residual is above this fraction (default 0.1) */
	size_t n_speck;         /* drop silhouette islands of fewer pixels (ALPHA_AUTO; 0 = keep) */
	double diff_k;          /* object if mean |C - B| > diff_k x the noise (default 4) */
	double diff_min;        /* ... and > this, radiance (default 0.005) */
	double alpha_z;         /* alpha counts if > alpha_z standard errors (default 3) */
	double join_k;          /* evidence pixels: |C - B| > join_k x noise (default 10; 0 = off) */
	bool join_cov;          /* ... and > alpha_t x what full coverage could alter (default true) */
	bool local_noise;       /* thresholds from the local noise map (default true) */
	bool grad_noise;        /* noise raised where the backdrops are steep (default true) */
	double rim_z;           /* rim pixels: one backdrop's |C - B| > rim_z x its noise (default 0 = off; 5) */
	double spur_alpha;      /* drop spurs with measured alpha below this (default 0.5; 0 = keep) */
	double spur_z;          /* ... and below this many standard errors (default 15; 0 = any) */
	double hole_z;          /* with the variance, holes whose excess |C - B| is above this many
				 * standard deviations of their noise are glass (default 0 = off; 5) */
	bool use_variance;      /* alpha_run: thresholds from the captures' variance (default true) */
};

void alpha_opts_default(struct alpha_opts *o);
/* The hole and speck sizes used for a W x H image. */
size_t alpha_n_e(const struct alpha_opts *o, size_t W, size_t H);
size_t alpha_n_speck(const struct alpha_opts *o, size_t W, size_t H);

struct alpha_result {
	struct vt_image alpha;  /* W x H x 2: final alpha ("A"), silhouette 0/1 ("S") */
	struct vt_image fg;     /* W x H x 3: premultiplied foreground, >= 0 */
	struct vt_image raw;    /* W x H x 1: the measured alpha before the silhouette rules */
	size_t n_object;        /* silhouette pixels */
	size_t n_filled;        /* pixels filled as holes */
	size_t n_removed;       /* pixels dropped as specks */
	size_t n_insignificant; /* alpha > alpha_t dropped: not significant */
	size_t n_flat;          /* pixels whose backdrops cannot resolve alpha: decided by |C - B| */
	size_t n_glass;         /* of n_filled: in holes filled for their evidence */
	size_t n_blind;         /* of n_filled: in holes with no backdrop behind any pixel */
	size_t n_joined;        /* empty pixels with evidence joined to the silhouette */
	size_t n_rim;           /* empty rim pixels joined (one backdrop altered) */
	size_t n_spurs;         /* silhouette pixels dropped as spurs */
	size_t n_flagged;       /* alpha_run: samples flagged HDR_SATURATED, left out */
	size_t n_e, n_speck;    /* the hole and speck sizes used */
	double noise;           /* median mean |C - B| over the preliminary background */
	double glass_thr;       /* holes with a mean |C - B| above this are glass: max(diff_min, diff_k noise) */
	double join_thr;        /* evidence pixels: |C - B| above max(diff_min, join_k noise) */
	double grad_c;          /* grad_noise: noise per unit backdrop gradient (0: none found) */
	bool from_variance;     /* the thresholds had the sensor's noise (alpha_fit_var) */
};

/*
 * Fit K backdrop/reference pairs (obs[k], ref[k], all W x H x 3). Allocates the
 * images in res (free with alpha_result_free). Errors: K < 2, size mismatch.
 */
int alpha_fit(const struct vt_image *obs, const struct vt_image *ref, size_t K,
	      const struct alpha_opts *o, struct alpha_result *res, struct vt_err *err);

/*
 * The same with each image's variance (the HDR merge's "variance" channels,
 * lib/capture_set.h; obs_var[k], ref_var[k] W x H x 3, or both NULL: alpha_fit).
 * Thresholds from the noise: the sensor's noise per pixel in the units of the
 * difference, Ns = mean over the samples of sqrt(2 / pi) sqrt(var C + var B)
 * (E|C - B| for Gaussian noise), is a floor under the local noise NL
 * everywhere, and takes the place of the absolute radiance floors tuned on
 * the simulator: diff_min is 0 (every max(diff_min, k NL) is k NL) and a pixel
 * with no monitor behind is opaque if mean |C - B| > diff_k Ns, not diff_thr.
 * The noise measured over the background (sampling, misregistration) still
 * raises them where it is larger.
 */
int alpha_fit_var(const struct vt_image *obs, const struct vt_image *ref,
		  const struct vt_image *obs_var, const struct vt_image *ref_var, size_t K,
		  const struct alpha_opts *o, struct alpha_result *res, struct vt_err *err);

/*
 * The same with the sensor's noise Ns (n = W x H floats, as alpha_fit_var
 * computes it; NULL: alpha_fit). Ns is built backdrop by backdrop, so that a
 * caller need not keep every variance image: alpha_noise_add adds one pair's
 * samples, sqrt(var C + var B) over the channels where C and B are finite
 * (vobs, vref: the variances, so and sr floats per pixel, the first three its
 * R, G, B), into the sums s and counts m (n each, zeroed first);
 * alpha_noise_finish gives Ns = sqrt(2 / pi) s / m, the mean E|C - B| for
 * Gaussian noise, averaged like the difference D.
 */
int alpha_fit_noise(const struct vt_image *obs, const struct vt_image *ref, size_t K,
		    const float *Ns, const struct alpha_opts *o, struct alpha_result *res,
		    struct vt_err *err);
void alpha_noise_add(const struct vt_image *obs, const struct vt_image *ref, const float *vobs,
		     size_t so, const float *vref, size_t sr, double *s, uint32_t *m);
void alpha_noise_finish(const double *s, const uint32_t *m, size_t n, float *Ns);

/* alpha_run, the stage over a capture set: workers/alpha_run.h */

void alpha_result_free(struct alpha_result *res);

/* IoU of the masks (channel ca of a) > thr and (channel cb of b) > thr; 1 if both empty. */
double alpha_iou(const struct vt_image *a, size_t ca, const struct vt_image *b, size_t cb,
		 double thr);

#endif
