/*
 * trace — the simulator's ray tracer: the object on the turntable inside the rig.
 *
 * A trace world is the scene (tests/sim/scene.h, object frame) rotated by the
 * turntable angle, plus the rig's emitters: the back and bottom monitors (the
 * bottom one turning with the object), the light spheres at the traced arc
 * angles, and black felt everywhere else. Alternatively (envmap != NULL) the
 * object alone inside a lat-long environment map: no monitors, no lights, no
 * felt — the renderer's ground truth.
 *
 * trace_ray() follows one camera ray: exact dielectric Fresnel with splitting
 * into reflected and refracted branches on smooth interfaces, total internal
 * reflection, Beer–Lambert absorption in media (nested media by priority),
 * Monte Carlo sampling of rough (GGX) and diffuse lobes, next-event estimation
 * of the lights at diffuse vertices and, combined with the GGX sampling by
 * multiple importance sampling, at rough dielectric and glossy-coat vertices
 * (light samples drawn from a stream of their own, so that a ray's monitor
 * and environment hits do not depend on the lights), bounded depth and a throughput
 * cut-off. In an environment map, diffuse vertices in air also sample the
 * map itself (by its luminance, shadow rays as the lights', combined with
 * the cosine rays by the power heuristic; env_by_bsdf_only: not), so a small
 * bright sun on a diffuse surface is not a rare speck.
 * For every emitter the path reaches it calls sink() once with the
 * RGB throughput: monitor hits with the hit point in monitor pixels, light
 * hits with the light slot (arc index * n_lights + light) and the radiance
 * reaching the camera for that light at full power, environment hits with the
 * direction. The sum over all sink() calls of weight * emitted radiance is the
 * radiance along the ray. Deterministic for a given rng state; thread-safe
 * (a world is read-only once built).
 */
#ifndef VT_TRACE_H
#define VT_TRACE_H

#include <stdbool.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "lib/vecmath.h"
#include "tests/sim/scene.h"

struct trace_setup {
	const struct scene *scene;      /* NULL: object-free (reference images) */
	const struct rig *rig;          /* required unless envmap is set */
	double turntable_deg;           /* object (and bottom monitor) rotation about z */
	const double *arc_deg;          /* light arc angles traced (may be NULL) */
	int n_arc;
	const struct vt_image *envmap;  /* lat-long RGB; non-NULL: object alone in it */
	int max_depth;                  /* path vertices; 0: default 16 */
	double min_weight;              /* throughput cut-off; 0: default 1e-5 */
	int light_samples;              /* NEE samples per light per diffuse vertex; 0: 1 */
	bool lights_by_bsdf_only;       /* rough and coat vertices reach lights by their own
					   sampling alone (the estimator before MIS): tests */
	bool env_by_bsdf_only;          /* diffuse vertices reach the map by their cosine rays alone
					   (no light samples of the map, trace.c nee_env): tests */
};

enum trace_kind { TRACE_BACK = 0, TRACE_BOTTOM = 1, TRACE_LIGHT = 2, TRACE_ENV = 3 };

struct trace_hit {
	enum trace_kind kind;
	int light_slot;                 /* TRACE_LIGHT */
	double u, v;                    /* TRACE_BACK/BOTTOM: monitor pixel coordinates */
	struct vec3 dir;                /* TRACE_ENV: unit direction, lab frame */
	double w[3];                    /* RGB throughput (>= 0) */
};

typedef void (*trace_sink_fn)(void *ctx, const struct trace_hit *hit);

struct trace_world;

int trace_world_new(const struct trace_setup *setup, struct trace_world **out,
		    struct vt_err *err);
void trace_world_free(struct trace_world *w);

/* Follow one ray from org along unit dir (lab frame) with initial RGB weight w0. */
void trace_ray(const struct trace_world *w, struct vec3 org, struct vec3 dir, const double w0[3],
	       struct rng *rng, trace_sink_fn sink, void *ctx);

/* True if the ray meets any object surface (for true alpha = area coverage). */
bool trace_hits_object(const struct trace_world *w, struct vec3 org, struct vec3 dir);

/*
 * Lat-long convention for environment maps: direction (x, y, z) lab frame,
 * z up; column u = (atan2(y, x) + pi) / (2 pi) * W, row v = acos(z) / pi * H.
 * trace_envmap_uv() returns the fractions u / W and v / H, both in [0, 1]
 * (it does not know the map's size): multiply by W and H for pixels.
 */
void trace_envmap_uv(struct vec3 dir, double *u, double *v);

/*
 * Test and debug hook: follow one path without splitting and record its
 * vertices. At the i-th smooth dielectric vertex the path reflects if bit i
 * of reflect_mask is set (or on total internal reflection) and refracts
 * otherwise; mirrors reflect; a diffuse or rough vertex ends the path. The
 * last vertex recorded is the path's end (object = -1): a monitor's front
 * (end = TRACE_BACK / TRACE_BOTTOM, with u, v), or -1 (escaped, felt, depth).
 * Returns the number of vertices written (<= max_v).
 */
struct trace_vertex {
	struct vec3 p;                  /* lab frame, mm */
	struct vec3 dir;                /* unit direction leaving p, lab frame */
	int object;                     /* scene object index; -1 at the end */
	int end;                        /* at the end: TRACE_BACK, TRACE_BOTTOM or -1 */
	bool tir;                       /* total internal reflection here */
	double u, v;                    /* monitor pixel coordinates at the end */
	double w[3];                    /* throughput after this vertex */
};

int trace_path(const struct trace_world *w, struct vec3 org, struct vec3 dir,
	       unsigned reflect_mask, struct trace_vertex *v, int max_v);

#endif
