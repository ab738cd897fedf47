/*
 * calib_response — the camera response from exposure stacks (issue 15):
 * our own Debevec–Malik solve at the camera's bit depth, and the inverse
 * response applied to raw frames (every other calibration step works on
 * linear values).
 *
 * Model: a pixel of irradiance E exposed for t gives DN z = f(E t), and
 * g(z) = ln f^-1(z) = ln E + ln t. g is piecewise linear on knots every
 * `knot_dn` DN (default 2^(bits - 10): 4 DN at 12 bits, so each of the 4096
 * values enters the data term at its own position, with no binning); least
 * squares over the data rows w(z) (g(z) - ln E_i - ln t_j) and the
 * smoothness rows lambda w(k) (g_{k-1} - 2 g_k + g_{k+1}) on the knots,
 * with w the hat weight that is zero at both ends of the DN range (0 and
 * 2^bits - 1, or the lowest and highest codes of frames read at a coarser
 * DN step: a clipped or black value says nothing about f). The ln E_i
 * are eliminated (Schur complement), the knot system solved by Cholesky
 * (LAPACK). Gauge: g(z_max) = 0, reached through the smooth extrapolation
 * of the last knots, so f^-1 is normalised to 1 at saturation, as the rig
 * file's response table is (rig.h: normalised irradiance x in [0, 1]).
 * Below 5 % of the range, where the smoothness term would extrapolate a
 * straight ln f^-1 (3x the true f^-1 near black), each knot is instead the
 * mean of E_i t_j of the observations on it (E_i from the sample's exposures
 * above 5 %), and f^-1 is linear to 0 at DN 0 below the lowest knot with
 * enough of them.
 *
 * The data: a smooth ramp on a monitor, seen by the camera at several
 * exposures; the caller picks the sample pixels (calresp_pick_samples picks
 * them over the ramp's range) and passes their DN per exposure.
 */
#ifndef VT_CALIB_RESPONSE_H
#define VT_CALIB_RESPONSE_H

#include <jansson.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

struct calresp_opts {
	double lambda;          /* smoothness weight; default 20, scaled by the data rows per knot */
	int knot_dn;            /* default 2^(bits - 10), at least 1 */
	double dn_step;         /* DN between the frames' codes (1; 16: 12 bits read as 8; 0 = 1):
				 * the hat weight is zero at the lowest and the highest code */
};

struct calresp_result {
	struct rig_response response; /* kind "table", RIG_RESPONSE_SAMPLES samples */
	double rms_residual;    /* of the data rows, ln units */
	double sigma_rel;       /* RMS over 5-95 % of the range of each knot's own relative
				 * uncertainty (neighbours' errors correlate: the curve's is lower) */
	size_t n_samples, n_exposures, n_used;
};

/*
 * dn[i * n_exp + j]: the DN of sample pixel i at exposure j (exposure_ms[j]),
 * for a camera of `bits` bits. -VT_ERANGE when the samples do not cover the
 * range (fewer than 2 unclipped exposures per sample, or DN 5-95 % not seen).
 */
int calresp_solve(const double *dn, size_t n_samples, const double *exposure_ms, size_t n_exp,
		  int bits, const struct calresp_opts *o, struct calresp_result *r,
		  struct vt_err *err);

/*
 * Pick up to n sample pixels from a stack of frames (n_exp frames, camera
 * size, channel 0 or the mean): pixels whose DN at the middle exposure spread
 * evenly over the values seen, away from each other. idx gets pixel indices
 * (y * W + x); returns the number picked.
 */
size_t calresp_pick_samples(const struct vt_image *frames, size_t n_exp, size_t n, size_t *idx);

/* Linear values: lin = f^-1(dn / maxdn) * maxdn, channel by channel (lin allocated
 * here; free with img_free). */
int calresp_linearize(const struct rig_response *resp, int bits, const struct vt_image *dn,
		      struct vt_image *lin, struct vt_err *err);

/* The solve's figures as JSON (the table itself goes into the camera's "response"). */
json_t *calresp_result_json(const struct calresp_result *r);

/* Inverse-response error against a reference over DN lo..hi (fractions of the range):
 * RMS and max of |f^-1_fit / f^-1_ref - 1|. */
void calresp_compare(const struct rig_response *fit, const struct rig_response *ref, int bits,
		     double lo, double hi, double *rms, double *max);

#endif
