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
#include "render/lobe_table.h"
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
 * The least rotation that takes the view's mirror ray a to the eye's b
 * (lobe_reproject.c carry_reflected), set up once for the lobes classified at a point.
 */
struct rnd_carry {
	struct vec3 a, b, w;    /* w = a x b */
	double cab;             /* a . b */
	bool same;              /* the eye is on the view's ray: lobes stay as measured */
	struct vec3 nm;         /* the monitor's normal */
};

/*
 * What the pixels of one view's matte on one monitor classified at p share
 * (rnd_classify_begin): the monitor's frame, the lobe table, the carry (set
 * up with the first reflective lobe).
 */
struct rnd_classify_ctx {
	const struct rnd_view *v;
	int monitor;
	struct mon_frame fr;
	const struct rnd_lobe_table *t; /* NULL: the matte is unpacked pixel by pixel */
	struct vec3 p, n, vj, ve;
	struct rnd_carry k;
	bool k_set;
};

/* vj, ve: the unit rays from the view's camera and from the eye to p. */
void rnd_classify_begin(const struct rnd_view *v, int monitor, struct vec3 p, struct vec3 n, struct vec3 vj,
			struct vec3 ve, struct rnd_classify_ctx *c);

/*
 * The lobes of pixel (x, y) of c's matte classified against n: out[0]
 * reflective (carried to the eye's mirror ray), out[1] transmissive,
 * out[2 + c] the weaker when both lobes fall in class c; have[s] says
 * whether slot s holds a lobe. !full: the slots and amplitudes alone (the
 * same as full's), not the directions and widths (a missing matte's
 * imputation reads only the amplitudes of some views).
 */
void rnd_lobe_classify(struct rnd_classify_ctx *c, size_t x, size_t y, bool full,
		       struct rlobe out[RND_CLASS_SLOTS], bool have[RND_CLASS_SLOTS]);

/* x turned by the least rotation that takes unit a to unit b (x itself when they are opposite). */
struct vec3 rnd_turn(struct vec3 a, struct vec3 b, struct vec3 x);

/* The rotation taking the lobe frame's axes to (c, major). */
struct quat rnd_lobe_frame_quat(struct vec3 c, struct vec3 mj);

#endif
