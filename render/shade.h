/*
 * render/shade — the shading of one surface point, shared by the frame's
 * passes (render.c) and the point's terms (shade_point.c): the frame's
 * context (the model, map, camera, options, the centre rays' hits, the
 * lazily relit C' images, the view-selection table), and rnd_shade_point,
 * a point's blended alpha, C' and C'' over the viewpoints nearest the eye.
 * Internal to the renderer (render.h is its interface).
 */
#ifndef VT_RENDER_SHADE_H
#define VT_RENDER_SHADE_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "render/coverage.h"
#include "render/depth_refine.h"
#include "render/env_blend.h"
#include "render/raycast.h"
#include "render/relight.h"
#include "render/render.h"

/*
 * C' of a viewpoint is relit when a frame first needs it (lazy_relit), not
 * for every viewpoint when the map changes: an orbit frame reads the relit
 * images of the few viewpoints nearest its eye (beer, 72 viewpoints: a
 * dozen), and relighting all of them was a fifth of a frame's time when the
 * map changed. The same images, computed by the same call.
 * The light cells (relight.h) depend on the view's turntable angle and the
 * map's size, not on the map, so the model keeps one set per angle across
 * frames (rnd_model.relit_cells; one cache for the frame remade them 5 - 10
 * times a frame as the views of 3 - 4 positions alternated, 8 % of a frame's
 * instructions), and the map's tables once per map.
 */
struct rnd_relit_lazy {
	struct rnd_model *m;
	const struct env_map *env;
	double tt_deg;
	unsigned flags;
	_Atomic unsigned char *ready;  /* n_views: 1 the view's relit image is current, 0 not yet, 2
					* being relit (shade_point.c lazy_relit) */
	pthread_mutex_t mu;            /* held while m->relit_cells is read or changed */
	pthread_cond_t done;           /* a view relit (those waiting for it go on) */
	_Atomic int rc;
	char msg[256];                 /* the first failure's message */
};

/* A pixel's centre ray against the hull: depth, nearest disk, blended normal. */
struct pix_hit {
	float t;                /* < 0: the ray missed */
	bool kept;              /* depth_refine kept the hull's depth (or did not run) */
	uint32_t point;
	float n[3];
};

struct shade_res;

struct shade_ctx {
	struct rnd_model *m;
	const struct env_map *env;
	const struct rig_camera *cam;
	double tt_deg;
	struct mat3 to_obj, to_lab;
	struct vec3 eye;        /* object frame */
	struct rnd_opts o;
	struct vt_image *out, *alpha;
	struct pix_hit *hits;   /* W x H: the centre ray's first hull hit */
	uint8_t *cast_mask;     /* W x H: 0 where the centre ray cannot meet the hull
				 * (ray_pinhole_mask), or NULL: cast every pixel */
	size_t *obj_rows, *unseen_rows;
	long only_view;         /* rnd_composite_view: that view alone, pixel-exact */
	uint64_t *eye_on;       /* vis_words bits by hull view: the eye sits on its camera
				 * (within 1 um) */
	struct sel_view *sv;    /* per hull view: what the view selection reads (sel_table) */
	struct rnd_relit_lazy *relit; /* C' (NULL: the term is left out) */
	struct rnd_blend_frame bf; /* the C'' blend's view of the above (env_blend.h) */
	struct rnd_refine_frame rf; /* depth_refine's (rf.hv NULL: the hull's depth) */
	struct shade_res *res;  /* the box bx0 .. bx1 x by0 .. by1 of pixels whose centre ray meets the hull */
	size_t bx0, by0, bw, bh;
	uint32_t *miss;         /* (bw + 1) x (bh + 1): the box's misses above and left of each
				 * corner (a summed-area table; with a fill) */
	double tol;             /* shade_fill's tolerance (0: every pixel shaded) */
	size_t step;            /* shade_fill's level: the spacing of its grid (render.c) */
	double fill_floor;      /* rnd_fill_agree's floor for the frame (render.c fill_floor) */
	_Atomic size_t filled;  /* pixels shade_fill gave their anchors' mean */
	int cast_phase;         /* cast_rows: 0 the anchors, 1 the other pixels */
	const struct cov *mirror_cov; /* Omega_l at the frame's angle for the mirror term (NULL: off) */
	const struct env_map *mirror_map; /* the map masked to Omega_l (relight_mirror.h rmirror_map) */
};

/*
 * The views shade_point blends, each list the k nearest (ULR) of its kind:
 * every view (alpha, C'), the views with a matte (C''), and the views with
 * the back, the bottom monitor's matte (a missing matte's imputation).
 */
enum { SEL_ALL, SEL_EM, SEL_BACK, SEL_BOTTOM, SEL_LISTS };

/*
 * A hull view as shade_point's selection reads it, gathered once per frame
 * into one array: the per-pixel loop over all views touched a camera centre
 * in each (large) rnd_view; the same values.
 */
struct sel_view {
	struct vec3 c;          /* its camera centre, object frame */
	long v;                 /* its view (-1: missing) */
	unsigned want;          /* bit li: sel_wants(view, mons, li) */
};

/* Per-thread candidate lists of shade_point (n_views each). */
struct shade_scratch {
	struct vec3 *cen;       /* SEL_LISTS x ULR_MAX_K: each list's camera centres */
	double *key;            /* the views that see the point, by cosine to the eye */
	size_t *order;
};

/*
 * The terms of the surface point `hit` seen through pixel (x, y): the blended
 * alpha, alpha C' and, when `lobes`, alpha C'' per monitor (e[RIG_BACK],
 * e[RIG_BOTTOM]; 0 for a monitor the options leave out). *unseen: no
 * viewpoint's visibility bit holds the point (the fallback was used).
 */
void rnd_shade_point(const struct shade_ctx *s, struct shade_scratch *sc, size_t x, size_t y,
		     const struct ray_hit *hit, bool lobes, double *al_out, double c1[3], double e[2][3],
		     bool *unseen);

/* The frame's eye_on bits and selection table (shade_ctx.sv). */
void rnd_shade_sel_table(struct shade_ctx *s);

#endif
