/*
 * render/depth_refine — where along a pixel's ray, inside the hull, a
 * diffuse surface lies: the depth at which the viewpoints nearest the eye
 * agree on its Lambertian model.
 *
 * The visual hull stands outside the object wherever the silhouettes cannot
 * carve it: over a hollow (the beer's foam lies 13 mm below the hull's cap
 * at the glass's rim) and between turntable positions (a cylinder seen from
 * 4 positions is a square). A surface point on the hull projects into the
 * blended viewpoints at different points of the object, so a novel view
 * blends two offset images (double foam bands, the foam's edges mixed with
 * the glass: its light 0.75 - 0.91 of the truth at the quick judge's novel
 * views against 1.00 - 1.08 at captured ones). A diffuse point has the same
 * Lambertian vector in every view (relight_smoothness: b_c = (rho_c / pi) n,
 * measured in the lab frame with the object at the view's turntable angle,
 * so turned back into the object frame it is the point's own), whatever the
 * map; so along the ray the views' vectors agree at the surface and not
 * elsewhere. Per pixel whose hull point the views call half diffuse
 * (blended weight g >= RND_REFINE_MIN_G / 2: where the views see the foam
 * and the glass mixed), the ray is sampled inside the hull at every second
 * spacing to RND_REFINE_STEPS and then either side of the best, the k
 * nearest viewpoints of the hull point (ULR, render/ulr.h: the renderer's
 * weights) read at each depth, and the depth whose weighted spread of the
 * vectors, relative to their size, plus 1 - g is least is taken, when its g
 * is >= RND_REFINE_MIN_G and its spread below RND_REFINE_GAIN of the hull
 * point's. Measured (bench_render --judge --quick --scene beer, 20 maps):
 * with the gate at RND_REFINE_MIN_G itself the foam was within 10 % in 15
 * maps, with half of it in 19. Cost: demo scan, 512x512, CPU per frame
 * (bench_frame --threads 1) 0.19 -> 0.22 s.
 * Refracting and mirror pixels (g near 0) keep the hull's depth, and so does
 * a captured viewpoint (one view, weight 1: every depth agrees).
 */
#ifndef VT_RENDER_DEPTH_REFINE_H
#define VT_RENDER_DEPTH_REFINE_H

#include <stdint.h>

#include "lib/vecmath.h"
#include "render/model.h"

#define RND_REFINE_MIN_G 0.5
#define RND_REFINE_GAIN 0.5
#define RND_REFINE_STEPS 24 /* the deepest sample, in hull spacings (a 4-position hull of the beer stands 14 mm, 9 h, outside it) */

/*
 * The depth at which to shade the ray o + t d (object frame) whose first hull
 * hit is at t0 on hull point `point`, for an eye at `eye` (object frame), k
 * nearest viewpoints; t0 when the views' smooth images are absent, the point
 * is not diffuse or no depth agrees better.
 */
double rnd_refine_depth(const struct rnd_model *m, uint32_t point, struct vec3 o, struct vec3 d, double t0,
			struct vec3 eye, size_t k);

/*
 * What rnd_refine_depth reads of the views, gathered once per frame (the
 * same numbers): per hull view its view, camera centre and turn back to the
 * object frame, the hull views that have a smooth image, whether the eye
 * sits on a viewpoint.
 */
struct rnd_refine_view {
	long v;                 /* -1: missing */
	struct vec3 c;
	struct mat3 rot;
};

struct rnd_refine_frame {
	const struct rnd_model *m;
	struct vec3 eye;
	size_t k;
	bool off;               /* the eye on a viewpoint: every ray keeps the hull's depth */
	struct rnd_refine_view *hv; /* n_views of the hull */
	uint64_t *cand;         /* vis_words bits: the hull view has a view with a smooth image */
};

/* -ENOMEM, or 0 and f set up (rnd_refine_end frees it). */
int rnd_refine_begin(const struct rnd_model *m, struct vec3 eye, size_t k, struct rnd_refine_frame *f);
void rnd_refine_end(struct rnd_refine_frame *f);

/* rnd_refine_depth with the frame's eye and k. */
double rnd_refine_frame_depth(const struct rnd_refine_frame *f, uint32_t point, struct vec3 o, struct vec3 d,
			      double t0);

#endif
