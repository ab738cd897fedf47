/*
 * calib_noise — the sensor's noise by the photon-transfer method of EMVA
 * 1288 (issue 15): system gain K (linear DN per electron), read noise,
 * saturation capacity and dark level of one camera, from pairs of flat-field
 * frames at several exposure times t under one irradiance.
 *
 * The camera is not linear, so EMVA's linear-camera formulas are applied in
 * the linear domain L = dark + R t without differentiating the fitted
 * response (whose knot-to-knot slope is too noisy: through it, K came out
 * 4-11 % high and the read noise at 0). Per pair, over the mask, in raw DN:
 * the mean m and the temporal variance v = mean((a - b)^2) / 2 -
 * (mean(a) - mean(b))^2 / 2 - 1/12 (pair differences cancel fixed patterns
 * and uneven light; 1/12: quantisation). The slope dm/dt comes from the
 * pairs themselves (a local quadratic of ln m against ln t over the 5
 * nearest pairs), so with dL/dm = R / (dm/dt):
 *   v / (dm/dt)^2 = kappa^2 sigma_d^2 + kappa t,    kappa = K / R,
 * a line over the pairs below 70 % of the clip. R (linear DN per ms) and the
 * dark level come from the means through the response where it is best
 * determined (pairs between 20 % and 90 % of the raw range): L = dark + R t.
 * Then K = kappa R, read noise sigma_d = sqrt(intercept) / kappa electrons,
 * the flat field's electrons per ms R / K = 1 / kappa (the sensitivity: over
 * the radiance the flat field shows, the rig's e_per_radiance_ms),
 * saturation capacity (L at the clip - dark) / K, L at the clip being
 * 2^bits - 1 (the response is normalised to 1 there, rig.h).
 *
 * A pair is saturated when more than 0.1 % of its mask pixels sit at the
 * clip; it is left out and counted. Fewer than 3 usable pairs (all
 * saturated, say) is -VT_ERANGE naming how many were saturated.
 * Uncertainties: the line fits' standard errors.
 */
#ifndef VT_CALIB_NOISE_H
#define VT_CALIB_NOISE_H

#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

#define CALNOISE_MAX_PAIRS 64

struct calnoise_pair {
	double exposure_ms;
	const struct vt_image *a, *b; /* raw DN, same size; every channel is a sample */
};

struct calnoise_result {
	double gain_dn_per_e, sigma_gain;
	double read_noise_e, sigma_read_noise;
	double dark_dn, sigma_dark;
	double saturation_e, sigma_saturation;
	double e_per_ms, sigma_e_per_ms; /* electrons per ms under the flat field: R / K = 1 / kappa
					  * (the rig's e_per_radiance_ms times its radiance) */
	bool saturation_seen;
	double clip_dn;             /* raw DN of a saturated pixel */
	size_t n_mask;              /* samples per pair */
	size_t n_pairs, n_saturated, n_ptc; /* pairs given, saturated, in the variance fit */
	double mu[CALNOISE_MAX_PAIRS], s2[CALNOISE_MAX_PAIRS]; /* raw mean, variance */
	double lin[CALNOISE_MAX_PAIRS], sat_frac[CALNOISE_MAX_PAIRS]; /* linear mean */
};

/*
 * mask: W x H, nonzero = use the pixel (NULL: the pixels the flat field
 * lights, above half the 99th percentile of the summed frames). dn_step: the
 * DN between two codes of the frames as delivered (1; 16 for a 12-bit sensor
 * read through an 8-bit pixel format): the quantisation taken off the
 * variance is dn_step^2 / 12.
 */
int calnoise_solve(const struct calnoise_pair *pairs, size_t n, int bits, double dn_step,
		   const struct rig_response *resp, const unsigned char *mask,
		   struct calnoise_result *r, struct vt_err *err);

/*
 * The camera's "noise" block of the rig file (lib/rig.h, struct rig_noise:
 * K_dn_per_e, read_noise_e, dark_dn, saturation_dn, source "emva1288"), and
 * the same estimates with their uncertainties and the per-pair figures for
 * the "calibration" section. saturation_dn: the raw clip level measured, or
 * 2^bits - 1 when no pair reached it. NULL on out of memory.
 */
json_t *calnoise_rig_block(const struct calnoise_result *r, int bits);
/*
 * The same into the camera's struct rig_noise (lib/rig.h). The dark level
 * measured here is the intercept of the linear mean against exposure; rig.h
 * takes dark_dn as a raw offset, the same thing for a sensor whose response
 * starts at its black level (the simulator's: 0); a slightly negative
 * estimate is stored as 0.
 */
void calnoise_to_rig_noise(const struct calnoise_result *r, int bits, struct rig_noise *out);
json_t *calnoise_result_json(const struct calnoise_result *r);

#endif
