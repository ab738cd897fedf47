/*
 * render/lobe_reproject — an environment-matte lobe as seen from a surface
 * point: a lobe on a monitor's plane (or its precomputed table entry)
 * reprojected into directions from the point, reflective lobes carried to
 * the eye's mirror ray (paper §6.4), and a matte pixel's lobes sorted into
 * one reflective and one transmissive class. Used by the renderer's shading
 * (render.c) and by the diagnostics rnd_lobe_direction / rnd_lobe_carried.
 */
#ifndef VT_RENDER_LOBE_REPROJECT_H
#define VT_RENDER_LOBE_REPROJECT_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/vecmath.h"
#include "render/render.h"

/* A lobe reprojected into directions from the surface point (object frame). */
struct rlobe {
	double a[3];
	struct vec3 c, major;
	double s_major, s_minor;
};

/* Slots of a classified pixel: 0 reflective, 1 transmissive, 2 + c the weaker lobe of class c. */
#define RND_CLASS_SLOTS 4

/*
 * The lobes of pixel (x, y) of the view's matte on `monitor` classified
 * against n: out[0] reflective (carried to the eye's mirror ray), out[1]
 * transmissive, out[2 + c] the weaker when both lobes fall in class c;
 * have[s] says whether slot s holds a lobe. vj, ve: the unit
 * rays from the view's camera and from the eye to p (one pair for all the
 * pixels of a view classified at p).
 */
void rnd_lobe_classify(const struct rnd_view *v, int monitor, size_t x, size_t y, struct vec3 p,
		       struct vec3 n, struct vec3 vj, struct vec3 ve, struct rlobe out[RND_CLASS_SLOTS],
		       bool have[RND_CLASS_SLOTS]);

/* The rotation taking the lobe frame's axes to (c, major). */
struct quat rnd_lobe_frame_quat(struct vec3 c, struct vec3 mj);

#endif
