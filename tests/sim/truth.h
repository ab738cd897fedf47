/*
 * truth — exact answers the fitting stages and the renderer are judged by.
 *
 * truth_alpha(): true α of every camera pixel = the fraction of the pixel's
 * area whose camera ray meets the object (area coverage, not transparency),
 * by adaptive quad subdivision: a cell whose corners and centre agree is
 * taken as uniform, a disagreeing one is split, down to 2^-depth of a pixel
 * (default depth 8: coverage error well below 1e-3 on smooth silhouettes).
 *
 * truth_render(): the object alone in a lat-long environment map from any
 * camera, supersampled; rays that miss the object see the map directly.
 */
#ifndef VT_TRUTH_H
#define VT_TRUTH_H

#include <stdbool.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "tests/sim/scene.h"

struct truth_alpha_opts {
	int depth;              /* subdivision levels below the pixel; default 8 */
	int threads;            /* 0: par_threads() */
};

/* alpha (allocated here): camera width x height x 1 coverage in [0, 1]. */
int truth_alpha(const struct rig *rig, const struct scene *scene, int camera,
		double turntable_deg, const struct truth_alpha_opts *opts,
		struct vt_image *alpha, struct vt_err *err);

struct truth_render_opts {
	int spp;                /* rays per pixel (square numbers stratify); default 64 */
	uint64_t seed;
	int threads;
	bool cosine_only;       /* the map reached by the cosine rays of diffuse vertices alone,
				 * without its light samples (trace.h env_by_bsdf_only): A/B */
};

/*
 * Render `scene` at turntable_deg seen by camera `cam` (any pose, any size)
 * inside envmap (lat-long RGB, trace_envmap_uv convention). out and, if not
 * NULL, alpha (coverage estimated from the same rays) are allocated here.
 */
int truth_render(const struct rig_camera *cam, const struct scene *scene, double turntable_deg,
		 const struct vt_image *envmap, const struct truth_render_opts *opts,
		 struct vt_image *out, struct vt_image *alpha, struct vt_err *err);

/*
 * truth_render() split by parts of the map: label (envmap->width x height
 * bytes, values < n_parts) names each texel's part, and out (allocated here)
 * is W x H x 3 n_parts, channels 3p..3p+2 the light that reached the pixel
 * from texels of part p. The same paths as truth_render() with the same
 * options (each environment hit's bilinear taps go to their texels' parts),
 * so out is exactly truth_render() in the map masked to part p, and the parts
 * sum to truth_render() up to float rounding. n_parts in [1, 16].
 */
int truth_render_parts(const struct rig_camera *cam, const struct scene *scene,
		       double turntable_deg, const struct vt_image *envmap, const uint8_t *label,
		       int n_parts, const struct truth_render_opts *opts, struct vt_image *out,
		       struct vt_image *alpha, struct vt_err *err);

/*
 * The pixels of cam whose centre ray, refracted at every smooth interface
 * (trace_path), meets the scene object named `name` at turntable_deg: mask
 * (cam->width x height bytes, the caller's) gets 1 there and 0 elsewhere.
 * Returns the count of such pixels, 0 when the scene has no such object (the
 * mask is then all 0), or a negative code (err says why).
 */
long truth_object_mask(const struct rig_camera *cam, const struct scene *scene,
		       double turntable_deg, const struct vt_image *envmap, const char *name,
		       uint8_t *mask, struct vt_err *err);

/* Bilinear lookup of a lat-long map in direction d (lab frame). */
void truth_envmap_lookup(const struct vt_image *envmap, struct vec3 d, double rgb[3]);

#endif
