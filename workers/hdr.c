#include "workers/hdr.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/*
 * The inverse response at sample dn: from lut (the curve at every whole DN,
 * which is what a camera delivers) when dn is whole, else computed. The same
 * value either way, so the table changes the speed only.
 */
static inline double inverse_at(const struct rig_curve *c, const double *lut, size_t n_lut,
				double dn, double z)
{
	if (dn >= 0 && dn < (double)n_lut && dn == floor(dn))
		return lut[(size_t)dn];
	return rig_curve_inverse(c, z);
}

int hdr_merge(const struct rig_camera *cam, const struct hdr_exposure *ex, size_t n,
	      const struct hdr_opts *opts, struct vt_image *radiance, struct vt_image *flags,
	      struct vt_err *err)
{
	double zlo = opts && opts->z_hi > 0 ? opts->z_lo : 0.02;
	double zhi = opts && opts->z_hi > 0 ? opts->z_hi : 0.98;
	double maxdn = (double)((1u << cam->bits) - 1), inv[HDR_MAX_EXPOSURES];
	size_t shortest = 0, longest = 0, w, h;
	int rc;

	if (n < 1 || n > HDR_MAX_EXPOSURES)
		return vt_errf(err, -VT_ERANGE, "hdr: %zu exposures (1..%d)", n, HDR_MAX_EXPOSURES);
	w = ex[0].dn->width;
	h = ex[0].dn->height;
	for (size_t i = 0; i < n; i++) {
		double g = ex[i].gain > 0 ? ex[i].gain : 1;
		if (ex[i].dn->width != w || ex[i].dn->height != h || ex[i].dn->channels != 3)
			return vt_errf(err, -VT_ERANGE, "hdr: exposure %zu is %zux%zux%zu, expected %zux%zux3",
				       i, ex[i].dn->width, ex[i].dn->height, ex[i].dn->channels, w, h);
		if (!(ex[i].exposure_ms > 0))
			return vt_errf(err, -VT_ERANGE, "hdr: exposure %zu has time %g ms", i,
				       ex[i].exposure_ms);
		/* radiance per unit of normalised irradiance x for this exposure */
		inv[i] = cam->full_well_e / (g * cam->e_per_radiance_ms * ex[i].exposure_ms);
		/* the shortest exposure has the most radiance per unit of x */
		if (inv[i] > inv[shortest])
			shortest = i;
		if (inv[i] < inv[longest])
			longest = i;
	}
	struct rig_curve resp;
	rig_curve_prepare(&cam->response, &resp);
	/* worth its maxdn + 1 evaluations when the image has more samples than that */
	size_t n_lut = 0;
	double *lut = NULL;
	if (cam->bits <= 16 && w * h * 3 * n > 4 * ((size_t)maxdn + 1) &&
	    (lut = malloc(((size_t)maxdn + 1) * sizeof(*lut)))) {
		n_lut = (size_t)maxdn + 1;
		for (size_t i = 0; i < n_lut; i++)
			lut[i] = rig_curve_inverse(&resp, (double)i / maxdn);
	}
	if ((rc = img_alloc(radiance, w, h, 3, err))) {
		free(lut);
		return rc;
	}
	if (flags && (rc = img_alloc(flags, w, h, 1, err))) {
		img_free(radiance);
		free(lut);
		return rc;
	}
	for (size_t p = 0; p < w * h; p++) {
		int f = HDR_OK;
		for (int c = 0; c < 3; c++) {
			double num = 0, den = 0;
			bool all_sat = true, all_dark = true;
			for (size_t i = 0; i < n; i++) {
				double dn = ex[i].dn->data[p * 3 + c];
				double z = isfinite(dn) ? dn / maxdn : 0;
				if (z < zhi)
					all_sat = false;
				if (z > zlo)
					all_dark = false;
				double wt = fmin(z - zlo, zhi - z);
				if (wt <= 0)
					continue;
				num += wt * inverse_at(&resp, lut, n_lut, dn, z) * inv[i];
				den += wt;
			}
			double L;
			if (den > 0) {
				L = num / den;
			} else if (all_sat) {
				L = inv[shortest];
				f |= HDR_SATURATED;
			} else {
				/* dark everywhere (or between limits nowhere): the longest exposure */
				double dn = ex[longest].dn->data[p * 3 + c], z = dn / maxdn;
				L = inverse_at(&resp, lut, n_lut, dn, isfinite(z) ? z : 0) * inv[longest];
				if (all_dark)
					f |= HDR_DARK;
			}
			radiance->data[p * 3 + c] = (float)(isfinite(L) ? L : 0);
		}
		if (flags)
			flags->data[p] = (float)f;
	}
	free(lut);
	return 0;
}
