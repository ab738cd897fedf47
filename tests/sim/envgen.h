/*
 * envgen — lat-long environment maps built from formulas, to judge renders in
 * light that no probe happens to have (issue 14): the bench (bench_render) and
 * `scansim envmap` make them; they are written as EXR like the CC0 probes.
 *
 *   ENVGEN_SUN_SKY  a clear sky (blue at the zenith, pale at the horizon, a
 *                   glow around the sun), a small bright sun (disc of 1.5°
 *                   radius, about 70 % of the map's light on a horizontal
 *                   plane) at azimuth 60°, elevation 35°, and a dim ground below
 *                   the horizon;
 *   ENVGEN_BANDS    saturated colour bands 5° high from 35° below to 35° above
 *                   the horizon, their hues also turning with azimuth (a full
 *                   turn round the horizon), on a dark grey: refraction displaces and
 *                   flips them plainly, and any light taken from the wrong
 *                   direction shows as the wrong colour.
 *
 * Convention: render/envmap.h and tests/sim/trace.h trace_envmap_uv (lab
 * frame, z up; column u = (atan2(y, x) + pi) / (2 pi) W, row v = acos(z) / pi H,
 * texel centres at half-integers). Each texel is its formula at the texel
 * centre (the sun disc supersampled 4 x 4 so its area is right on any grid).
 * Workload: O(W H); a 512 x 256 map takes a few milliseconds.
 */
#ifndef VT_ENVGEN_H
#define VT_ENVGEN_H

#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"

enum envgen_kind { ENVGEN_SUN_SKY = 0, ENVGEN_BANDS = 1, ENVGEN_N_KINDS };

/* "sun-sky", "bands" (the names the bench prints and `scansim envmap --kind` takes). */
extern const char *const envgen_name[ENVGEN_N_KINDS];

/* The kind named `name`, or -1. */
int envgen_kind_of(const char *name);

/*
 * Fill `out` (allocated here, W x H x 3, linear RGB; caller frees with
 * img_free) with the map of `kind`. W >= 8, H >= 4, W, H <= 16384; -VT_EUSAGE
 * otherwise or for an unknown kind.
 */
int envgen_make(enum envgen_kind kind, size_t width, size_t height, struct vt_image *out,
		struct vt_err *err);

#endif
