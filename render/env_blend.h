/*
 * env_blend — C'' of one monitor at a surface point, blended over views
 * (paper §6.3 eq. 7; env_blend.c says how). render.c's shading calls it.
 */
#ifndef VT_RENDER_ENV_BLEND_H
#define VT_RENDER_ENV_BLEND_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/vecmath.h"
#include "render/envmap.h"
#include "render/lobe_reproject.h"
#include "render/model.h"
#include "render/ulr.h"

/* What the blend needs of a frame: the model, the map, turntable to lab, the eye (object frame). */
struct rnd_blend_frame {
	const struct rnd_model *m;
	const struct env_map *env;
	struct mat3 to_lab;
	struct vec3 eye;
	bool carry_transmissive; /* rnd_opts.carry_transmissive */
	struct mon_frame mon[2]; /* the monitors in the object frame at the eye's turntable angle
				  * (w_px 0: none), where a carried lobe must stay (env_blend.c) */
};

/*
 * C'' from blended reflective and transmissive lobes (eq. 7). Each viewpoint
 * contributes the lobes of the 4 pixels around P's projection with bilinear
 * weights (times its ULR weight), so the matte is interpolated across pixels
 * as well as across viewpoints; at a pixel centre that is the pixel alone.
 */
/*
 * One view's taps for rnd_blend_term at a point: the lobes of the 4 matte pixels
 * around P's projection, classified (they do not depend on the blend's
 * weights, so the measured blend and a missing matte's imputation share
 * them), with each pixel's bilinear weight and diffuse weight g.
 */
struct rnd_tap_set {
	size_t view;
	int nt;
	bool full;                      /* the lobes' directions and widths too, not only their
					 * slots and amplitudes (what rnd_blend_class_amp reads) */
	bool quats;                     /* q holds the frames of the lobes (the first blend sets it) */
	struct rlobe lob[4][RND_CLASS_SLOTS];
	bool have[4][RND_CLASS_SLOTS];
	struct quat q[4][RND_CLASS_SLOTS]; /* rnd_lobe_frame_quat of each lobe held */
	double bw[4], gd[4];
};

struct rnd_tap_cache {
	int n;
	struct rnd_tap_set set[2 * ULR_MAX_K];
};

/*
 * The blended lobes' C'' of `monitor` over views vi with weights w at their
 * image points pxy: the sum over both classes into rgb; with cls_rgb, cls_amp
 * (may be NULL) each class's C'' and amplitudes apart (0 reflective, 1
 * transmissive). tc caches each view's taps of this monitor at p. Each slot
 * blended as rnd_blend_joint blends it on one monitor (with
 * f->carry_transmissive the transmissive ones with linear precision and
 * turned, as the eye's blend does).
 */
void rnd_blend_term(const struct rnd_blend_frame *f, int monitor, struct vec3 p, struct vec3 n,
		    const size_t *vi, const double *w, size_t nv, const double (*pxy)[2],
		    struct rnd_tap_cache *tc, double rgb[3], double cls_rgb[2][3], double cls_amp[2][3]);

/* The amplitudes per lobe class and channel of `monitor`'s lobes over views vi, unscaled by g (env_blend.c). */
void rnd_blend_class_amp(const struct rnd_blend_frame *f, int monitor, struct vec3 p, struct vec3 n,
			 const size_t *vi, const double *w, size_t nv, const double (*pxy)[2],
			 struct rnd_tap_cache *tc, double amp[2][3]);

/*
 * C'' of both monitors at p over views vi (weights w, image points pxy), as
 * the renderer adds it (render.h): each monitor's lobes in rnd_blend_term's
 * slots (reflective, transmissive; a pixel's stronger and weaker of each),
 * but a transmissive slot that the views hold on different monitors (some
 * views on the back one, others on the bottom one, few on both:
 * env_blend.c one_bundle) is one bundle and one lobe between them, its light
 * shared between e[RIG_BACK] and e[RIG_BOTTOM] by the amplitudes each
 * brought; transmissive directions are blended with linear precision over
 * the views that hold the lobe (env_blend.c direction_weights), then, with
 * f->carry_transmissive, turned on to the eye's ray where it is seen through
 * a window (env_blend.c window_turn), by the bundle's gain along the turn
 * (turn_gain), and cut to its monitors where the eye is. per_monitor:
 * rnd_blend_term's blend per monitor (before/after comparisons). Only
 * monitors in mons. tc: both monitors' tap caches.
 */
void rnd_blend_joint(const struct rnd_blend_frame *f, unsigned mons, struct vec3 p, struct vec3 n,
		     const size_t *vi, const double *w, size_t nv, const double (*pxy)[2],
		     struct rnd_tap_cache tc[2], bool per_monitor, double e[2][3]);

/* View v's lobe amplitude on `monitor` at image point (px, py), both classes, per channel. */
void rnd_blend_lobe_amp(const struct rnd_view *v, int monitor, double px, double py, double amp[3]);

#endif
