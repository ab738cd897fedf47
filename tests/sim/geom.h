/*
 * geom — the shapes of simulated objects and their ray intersection.
 *
 * Three kinds, all closed surfaces with outward normals, in the object frame
 * (mm): analytic spheres; surfaces of revolution about z from a profile
 * polyline (r, z) that starts and ends on the axis, each segment an exact cone
 * frustum, cylinder or annulus (solved as a quadratic), with the shading normal
 * interpolated along the profile between vertex normals — smooth in profile
 * where neighbouring segments meet at less than the smoothing angle, exact
 * around the axis; and triangle meshes (from PLY) with a bounding-volume
 * hierarchy, flat-shaded.
 *
 * Workload: the innermost loop of the tracer (millions of calls per second),
 * so intersection allocates nothing and shapes are read-only once built
 * (safe to share between threads).
 */
#ifndef VT_GEOM_H
#define VT_GEOM_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/vecmath.h"

enum geom_kind { GEOM_SPHERE, GEOM_REVOLVE, GEOM_MESH };

/* One profile segment of a surface of revolution (mm; unit tangent ur, uz). */
struct geom_seg {
	double r0, z0, len;     /* start vertex, length */
	double ur, uz;          /* unit tangent from vertex 0 to vertex 1 */
	double c;               /* line r * uz - z * ur = c */
	double zlo, zhi, rlo, rhi; /* bounds, for culling */
	double gnr, gnz;        /* outward geometric normal in (r, z) */
	double n0r, n0z, n1r, n1z; /* outward shading normals at both ends */
};

/* A node of the profile's segment tree: contiguous segments [first, first + count). */
struct geom_rnode {
	double zlo, zhi, rlo, rhi; /* bounds of the segments below, mm */
	uint32_t first, count;  /* leaf: segments; inner: count = 0, children first, first + 1 */
};

struct geom_tri {
	struct vec3 v0, e1, e2; /* v1 = v0 + e1, v2 = v0 + e2 */
	struct vec3 n;          /* unit geometric normal (e1 x e2: counter-clockwise outward) */
};

struct geom_node {
	double lo[3], hi[3];
	uint32_t first;         /* leaf: first triangle; inner: left child (right = first + 1) */
	uint32_t count;         /* triangles in a leaf; 0 for an inner node */
};

struct geom_shape {
	enum geom_kind kind;
	struct vec3 lo, hi;     /* bounds, mm */
	/* GEOM_SPHERE */
	struct vec3 center;
	double radius;
	/* GEOM_REVOLVE (owned) */
	size_t n_seg, n_rnode;
	struct geom_seg *seg;
	struct geom_rnode *rnode;
	/* GEOM_MESH (owned) */
	size_t n_tri, n_node;
	struct geom_tri *tri;
	struct geom_node *node;
};

struct geom_hit {
	double t;               /* ray parameter, mm */
	struct vec3 ng;         /* unit outward geometric normal */
	struct vec3 ns;         /* unit outward shading normal */
};

void geom_sphere(struct geom_shape *s, struct vec3 center, double radius);
/*
 * Surface of revolution from n profile points (r[i], z[i]); the first and the
 * last lie on the axis (r = 0), all r >= 0. Neighbouring segments whose
 * normals differ by less than smooth_deg share a vertex normal. Errors
 * (-VT_ECONFIG) name `where`. Free with geom_free().
 */
int geom_revolve(struct geom_shape *s, const double *r, const double *z, size_t n,
		 double smooth_deg, const char *where, struct vt_err *err);
/* Triangle mesh from 3 * n_vert coordinates and 3 * n_tri indices (copied). */
int geom_mesh(struct geom_shape *s, const double *v, size_t n_vert, const uint32_t *tri,
	      size_t n_tri, const char *where, struct vt_err *err);
void geom_free(struct geom_shape *s);

/*
 * Nearest intersection of o + t d (unit d) with t in (tmin, tmax); fills hit.
 * With any = true returns at the first intersection found (occlusion tests).
 */
bool geom_intersect(const struct geom_shape *s, struct vec3 o, struct vec3 d, double tmin,
		    double tmax, bool any, struct geom_hit *hit);

/* Slab test of the ray against the box [lo, hi] over (tmin, tmax). */
static inline bool geom_box_hit(struct vec3 lo, struct vec3 hi, struct vec3 o, struct vec3 inv,
				double tmin, double tmax)
{
	double t0 = (lo.x - o.x) * inv.x, t1 = (hi.x - o.x) * inv.x;
	if (t0 > t1) { double t = t0; t0 = t1; t1 = t; }
	if (t0 > tmin) tmin = t0;
	if (t1 < tmax) tmax = t1;
	t0 = (lo.y - o.y) * inv.y; t1 = (hi.y - o.y) * inv.y;
	if (t0 > t1) { double t = t0; t0 = t1; t1 = t; }
	if (t0 > tmin) tmin = t0;
	if (t1 < tmax) tmax = t1;
	t0 = (lo.z - o.z) * inv.z; t1 = (hi.z - o.z) * inv.z;
	if (t0 > t1) { double t = t0; t0 = t1; t1 = t; }
	if (t0 > tmin) tmin = t0;
	if (t1 < tmax) tmax = t1;
	return tmin <= tmax;
}

#endif
