/*
 * envmap — lat-long HDR environment maps and their prefiltered pyramid, so
 * that convolving a Gaussian lobe of any width with the map costs O(1)
 * (paper eq. 7).
 *
 * Convention (tests/sim/trace.h trace_envmap_uv): direction (x, y, z) in the
 * lab frame, z up; column u = (atan2(y, x) + pi) / (2 pi) * W, row
 * v = acos(z) / pi * H; pixel centres at half-integers; longitude wraps,
 * latitude clamps. Level 0 looked up bilinearly is the simulator's
 * truth_envmap_lookup but for the angles, taken within 4.1e-8 rad (a
 * polynomial atan2, faster than libm's atan2 and acos; envmap.c).
 *
 * Pyramid: level l+1 is level l blurred by the separable binomial [1 3 3 1] / 8
 * and halved (wrapping in u, clamped in v) down to 1 x 1 (a side already 1
 * stays 1), so level l approximates the map convolved with a Gaussian of
 * about 2^l / 2 texels of level 0. A lobe of angular standard deviation s
 * (radians) is read at the fractional level log2(2 s / texel), texel = pi / H,
 * trilinearly; an anisotropic lobe takes up to ENV_MAX_TAPS taps along its major
 * axis at the level of its minor axis. The lat-long stretch towards the poles
 * is not compensated (lobes there come out a little wider in longitude).
 *
 * Any size from 1 x 1 up is accepted; non-finite or negative texels are
 * clamped to 0 when loading, so an odd map gives an odd picture, never NaN.
 */
#ifndef VT_ENVMAP_H
#define VT_ENVMAP_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/vecmath.h"

#define ENV_MAX_LEVELS 24
#define ENV_MAX_TAPS 7

struct env_map {
	unsigned long long id;  /* unique per env_init in this process (caches key on it) */
	size_t n_levels;
	struct vt_image level[ENV_MAX_LEVELS]; /* RGB; owned */
};

/* An oriented Gaussian lobe on the sphere. */
struct env_lobe {
	struct vec3 centre;     /* unit direction, lab frame */
	struct vec3 major;      /* unit, perpendicular to centre */
	double sigma_major;     /* radians, >= sigma_minor */
	double sigma_minor;     /* radians, >= 0 (0: a single direction) */
};

/* Build the pyramid from an image (1 or >= 3 channels; the first 3 are RGB). */
int env_init(struct env_map *m, const struct vt_image *img, struct vt_err *err);
/* Load a lat-long EXR (any channels named R, G, B) and build the pyramid. */
int env_load(const char *path, struct env_map *m, struct vt_err *err);
void env_free(struct env_map *m);

/* Direction d (any length) as fractions u / W, v / H of the map (within 4.1e-8 rad / 2 pi, / pi); false if d is 0 or not finite. */
bool env_dir_uv(struct vec3 d, double *fu, double *fv);
/* Bilinear lookup at level 0 (the map itself) in direction d. */
void env_lookup(const struct env_map *m, struct vec3 d, double rgb[3]);
/*
 * env_lookup of n directions dir[0..n) along a line of pixels (a row of a
 * camera's frame, directions varying smoothly), into out[i * stride + 0..2]:
 * the uv of every ENV_RUN_SPAN-th direction computed, and those between
 * taken on the line between them wherever the span's midpoint lies within
 * tol texels of level 0 of it (else the span is halved, down to every
 * direction its own). Why: the map past the object is most of a frame's
 * pixels, and their uv (two atan2 and a sqrt each) was 5 % of a frame
 * (issue 14). A pixel's uv is then off by about the midpoint's miss at most
 * (the line's error is largest at the middle for a smooth curve): within
 * tol texels. tol <= 0: every direction its own (env_lookup exactly).
 */
#define ENV_RUN_SPAN 16
void env_lookup_run(const struct env_map *m, const struct vec3 *dir, size_t n, double tol, float *out,
		    size_t stride);
/* Trilinear lookup at fractional level (clamped to the pyramid). */
void env_lookup_level(const struct env_map *m, struct vec3 d, double level, double rgb[3]);
/* The lobe convolved with the map, normalised (a unit-integral lobe): O(1). */
void env_gauss(const struct env_map *m, const struct env_lobe *g, double rgb[3]);

#endif
