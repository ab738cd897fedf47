/*
 * hdr — merge an exposure bracket into linear radiance (Debevec–Malik).
 *
 * The one HDR merge of vitrine: scannerd's spool writer and scansim's
 * capture-set both call it. Each exposure's digital numbers go back through
 * the camera's inverse response (lib/rig.h) to electrons, then to radiance
 * per ms; exposures are averaged with the Debevec–Malik hat weight on the
 * normalised value z in [0, 1], w(z) = min(z - z_lo, z_hi - z), which is zero
 * for near-black (z <= z_lo) and saturated (z >= z_hi) samples.
 *
 * A pixel (channel) saturated in every exposure is flagged HDR_SATURATED and
 * set to the smallest radiance that saturates the shortest exposure (a lower
 * bound, not a guess); one dark in every exposure is flagged HDR_DARK and
 * estimated from the longest exposure alone. Never NaN.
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

struct hdr_opts {
	double z_lo, z_hi;         /* hat limits on the normalised value; default 0.02, 0.98 */
};

/*
 * radiance (allocated here): W x H x 3. flags (allocated here if not NULL):
 * W x H x 1, per pixel the OR over channels of HDR_SATURATED / HDR_DARK.
 */
int hdr_merge(const struct rig_camera *cam, const struct hdr_exposure *ex, size_t n,
	      const struct hdr_opts *opts, struct vt_image *radiance, struct vt_image *flags,
	      struct vt_err *err);

#endif
