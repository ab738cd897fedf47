/*
 * hdr — merge an exposure bracket into linear radiance, with its variance.
 *
 * The one HDR merge of vitrine: scannerd's spool writer and scansim's
 * capture-set both call it. Each exposure's digital numbers go back through
 * the camera's noise model and inverse response (lib/rig.h, struct
 * rig_noise) to electrons, then to radiance; the samples are averaged
 *  - by default (HDR_WEIGHT_VARIANCE) with inverse-variance weights
 *    (Granados et al., CVPR 2010; Hasinoff et al., CVPR 2010): a sample of
 *    exposure i at radiance L has, in electrons, the shot noise L a_i
 *    (a_i = e_per_radiance_ms * t_i), the read noise and the DN step's
 *    quantisation (through the response's slope), divided by a_i^2 in
 *    radiance. The weights are evaluated at the merged estimate, not at each
 *    sample (weights from the sample itself bias dim pixels low): start from
 *    the shortest usable exposure, then two rounds. Every sample below
 *    saturation (normalised value z < z_hi) is used: above the dark level as
 *    it reads; at or below it (the sensor clips at its floor) as censored,
 *    standing for the mean of the noise model truncated at the floor, at the
 *    estimate, with that reading's smaller variance (hdr.c reading_weight:
 *    a black pixel stays unbiased, where dropping or flooring such samples
 *    put it ~0.4 sd high, and may come out a little below 0);
 *  - with HDR_WEIGHT_HAT, the Debevec–Malik hat on the normalised value z in
 *    [0, 1], w(z) = min(z - z_lo, z_hi - z), zero for near-black (z <= z_lo)
 *    and saturated (z >= z_hi) samples (the merge before noise-awareness,
 *    kept for comparison).
 * The variance (hdr_merge_var) is that of the weighted mean under the model,
 * sum w_i^2 v_i / (sum w_i)^2, which for inverse-variance weights is
 * 1 / sum(1 / v_i); it is honest when the rig's noise block is
 * (tests/bench/bench_hdr prints the z-scores against the simulator's truth).
 *
 * A pixel (channel) saturated in every exposure is flagged HDR_SATURATED and
 * set to the smallest radiance that saturates the shortest exposure (a lower
 * bound, not a guess), with variance L^2; one dark in every exposure
 * (z <= z_lo) is flagged HDR_DARK and estimated from what it has (the
 * variance weights use every sample, censored ones as above; the hat takes
 * the longest exposure's value where nothing is inside its limits). Never NaN.
 */
#ifndef VT_HDR_H
#define VT_HDR_H

#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

#define HDR_MAX_EXPOSURES 16

enum { HDR_OK = 0, HDR_SATURATED = 1, HDR_DARK = 2 };

struct hdr_exposure {
	const struct vt_image *dn; /* W x H x 3 digital numbers (demosaiced) */
	double exposure_ms;
	double gain;               /* linear; 0 means 1 */
};

enum hdr_weighting { HDR_WEIGHT_VARIANCE = 0, HDR_WEIGHT_HAT = 1 };

struct hdr_opts {
	double z_lo, z_hi;         /* hat limits on the normalised value; default 0.02, 0.98
				    * (z_hi is the saturation limit of either weighting,
				    * z_lo the HDR_DARK limit) */
	enum hdr_weighting weighting; /* default inverse variance */
};

/*
 * radiance (allocated here): W x H x 3. flags (allocated here if not NULL):
 * W x H x 1, per pixel the OR over channels of HDR_SATURATED / HDR_DARK.
 */
int hdr_merge(const struct rig_camera *cam, const struct hdr_exposure *ex, size_t n,
	      const struct hdr_opts *opts, struct vt_image *radiance, struct vt_image *flags,
	      struct vt_err *err);
/* The same, and (if variance is not NULL, allocated here) W x H x 3: each
 * channel's radiance variance under the noise model. */
int hdr_merge_var(const struct rig_camera *cam, const struct hdr_exposure *ex, size_t n,
		  const struct hdr_opts *opts, struct vt_image *radiance,
		  struct vt_image *variance, struct vt_image *flags, struct vt_err *err);
/* The variance of one sample of raw value dn at true radiance `radiance` (the
 * model the merge weights by; the exposure chooser plans with it). */
double hdr_sample_variance(const struct rig_camera *cam, double exposure_ms, double gain,
			   double dn, double radiance);

#endif
