/*
 * calib_noise — the sensor's noise by the photon-transfer method of EMVA
 * 1288 (issue 15): system gain K (linear DN per electron), read noise,
 * saturation capacity and dark level of one camera, from pairs of flat-field
 * frames at several exposure times under one irradiance.
 *
 * Frames are linear DN (calresp_linearize: through the inverse response, on
 * the 0 .. 2^bits - 1 scale). Per pair, over the mask: mean
 * mu = mean((a + b) / 2) and temporal variance s2 = mean((a - b)^2) / 2 -
 * (mean(a) - mean(b))^2 / 2 (the difference cancels fixed patterns and
 * uneven illumination). Then
 *   mu = dark + R t                       (fit over the unsaturated pairs),
 *   s2 = K^2 sigma_d^2 + K (mu - dark)    (fit over the pairs below 70 % of
 *                                          the clip, where s2 is linear),
 * so K is the slope, read noise sigma_d = sqrt(intercept) / K electrons.
 * The dark level is the intercept of the first line, not a dark frame: the
 * sensor may clip its dark noise at 0 DN (the simulator's does), which
 * biases a dark frame's mean upwards. Saturation capacity: the clip level
 * (the value saturated pixels take in the most exposed pair) minus the dark
 * level, over K; if no pair reaches it, saturation_e is 0 and
 * saturation_seen false.
 *
 * A pair is saturated when more than 0.1 % of its mask pixels sit at the
 * clip; it is left out of both fits and counted. Fewer than 3 usable pairs
 * (all saturated, say) is -VT_ERANGE naming how many were saturated.
 * Uncertainties: the fits' standard errors.
 */
#ifndef VT_CALIB_NOISE_H
#define VT_CALIB_NOISE_H

#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"

#define CALNOISE_MAX_PAIRS 64

struct calnoise_pair {
	double exposure_ms;
	const struct vt_image *a, *b; /* linear DN, same size; every channel is a sample */
};

struct calnoise_result {
	double gain_dn_per_e, sigma_gain;
	double read_noise_e, sigma_read_noise;
	double dark_dn, sigma_dark;
	double saturation_e, sigma_saturation;
	bool saturation_seen;
	double clip_dn;             /* linear DN of a saturated pixel */
	size_t n_mask;              /* samples per pair */
	size_t n_pairs, n_saturated, n_ptc; /* pairs given, saturated, in the variance fit */
	double mu[CALNOISE_MAX_PAIRS], s2[CALNOISE_MAX_PAIRS], sat_frac[CALNOISE_MAX_PAIRS];
};

/*
 * mask: W x H, nonzero = use the pixel (NULL: the pixels the flat field
 * lights, above half the 99th percentile of the summed frames).
 */
int calnoise_solve(const struct calnoise_pair *pairs, size_t n, int bits,
		   const unsigned char *mask, struct calnoise_result *r, struct vt_err *err);

/*
 * The camera's "noise" block of the rig file (lib/rig.h, struct rig_noise:
 * K_dn_per_e, read_noise_e, dark_dn, saturation_dn, source "emva1288"), and
 * the same estimates with their uncertainties and the per-pair figures for
 * the "calibration" section. saturation_dn: the clip level measured, or
 * 2^bits - 1 when no pair reached it. NULL on out of memory.
 */
json_t *calnoise_rig_block(const struct calnoise_result *r, int bits);
json_t *calnoise_result_json(const struct calnoise_result *r);

#endif
