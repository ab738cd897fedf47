#include "tests/sim/geom.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

void geom_sphere(struct geom_shape *s, struct vec3 center, double radius)
{
	memset(s, 0, sizeof(*s));
	s->kind = GEOM_SPHERE;
	s->center = center;
	s->radius = radius;
	s->lo = v3_sub(center, v3(radius, radius, radius));
	s->hi = v3_add(center, v3(radius, radius, radius));
}

static double dmin(double a, double b) { return a < b ? a : b; }
static double dmax(double a, double b) { return a > b ? a : b; }

static void build_rnode(struct geom_shape *s, size_t ni, size_t first, size_t count)
{
	struct geom_rnode *nd = &s->rnode[ni];
	nd->zlo = nd->rlo = DBL_MAX;
	nd->zhi = nd->rhi = -DBL_MAX;
	for (size_t i = first; i < first + count; i++) {
		nd->zlo = dmin(nd->zlo, s->seg[i].zlo);
		nd->zhi = dmax(nd->zhi, s->seg[i].zhi);
		nd->rlo = dmin(nd->rlo, s->seg[i].rlo);
		nd->rhi = dmax(nd->rhi, s->seg[i].rhi);
	}
	if (count <= 3) {
		nd->first = (uint32_t)first;
		nd->count = (uint32_t)count;
		return;
	}
	size_t left = s->n_rnode;
	s->n_rnode += 2;
	nd->first = (uint32_t)left;
	nd->count = 0;
	build_rnode(s, left, first, count / 2);
	build_rnode(s, left + 1, first + count / 2, count - count / 2);
}

int geom_revolve(struct geom_shape *s, const double *r, const double *z, size_t n,
		 double smooth_deg, const char *where, struct vt_err *err)
{
	double area = 0, rmax = 0, zmin = DBL_MAX, zmax = -DBL_MAX;
	size_t m = 0;

	memset(s, 0, sizeof(*s));
	if (n < 3)
		return vt_errf(err, -VT_ECONFIG, "%s: a profile needs at least 3 points", where);
	for (size_t i = 0; i < n; i++) {
		if (!isfinite(r[i]) || !isfinite(z[i]) || r[i] < 0)
			return vt_errf(err, -VT_ECONFIG, "%s[%zu]: r must be >= 0 and finite", where, i);
		rmax = fmax(rmax, r[i]);
		zmin = fmin(zmin, z[i]);
		zmax = fmax(zmax, z[i]);
	}
	if (r[0] != 0 || r[n - 1] != 0)
		return vt_errf(err, -VT_ECONFIG,
			       "%s: the profile must start and end on the axis (r = 0)", where);
	/* Shoelace over the polygon closed along the axis: > 0 is counter-clockwise in (r, z). */
	for (size_t i = 0; i < n; i++) {
		size_t j = (i + 1) % n;
		area += r[i] * z[j] - r[j] * z[i];
	}
	if (fabs(area) < 1e-9)
		return vt_errf(err, -VT_ECONFIG, "%s: the profile encloses no area", where);
	double orient = area > 0 ? 1.0 : -1.0;
	s->seg = calloc(n, sizeof(*s->seg));
	if (!s->seg)
		return vt_errf(err, -ENOMEM, "%s: out of memory", where);
	for (size_t i = 0; i + 1 < n; i++) {
		double dr = r[i + 1] - r[i], dz = z[i + 1] - z[i], len = hypot(dr, dz);
		if (len < 1e-9)
			continue; /* repeated point */
		struct geom_seg *g = &s->seg[m++];
		g->r0 = r[i];
		g->z0 = z[i];
		g->len = len;
		g->ur = dr / len;
		g->uz = dz / len;
		if (fabs(g->uz) < 1e-12) /* exactly horizontal: an annulus, solved as a plane */
			g->uz = 0;
		g->c = g->r0 * g->uz - g->z0 * g->ur;
		g->zlo = fmin(z[i], z[i + 1]);
		g->zhi = fmax(z[i], z[i + 1]);
		g->rlo = fmin(r[i], r[i + 1]);
		g->rhi = fmax(r[i], r[i + 1]);
		g->gnr = orient * g->uz;
		g->gnz = -orient * g->ur;
		g->n0r = g->n1r = g->gnr;
		g->n0z = g->n1z = g->gnz;
	}
	if (m < 2) {
		free(s->seg);
		s->seg = NULL;
		return vt_errf(err, -VT_ECONFIG, "%s: the profile has fewer than 2 segments", where);
	}
	double cos_smooth = cos(smooth_deg * VT_PI / 180.0);
	for (size_t i = 0; i + 1 < m; i++) {
		struct geom_seg *a = &s->seg[i], *b = &s->seg[i + 1];
		double c = a->gnr * b->gnr + a->gnz * b->gnz;
		if (c >= cos_smooth && c > -1 + 1e-9) {
			double nr = a->gnr + b->gnr, nz = a->gnz + b->gnz, l = hypot(nr, nz);
			a->n1r = b->n0r = nr / l;
			a->n1z = b->n0z = nz / l;
		}
	}
	s->rnode = calloc(2 * m, sizeof(*s->rnode));
	if (!s->rnode) {
		free(s->seg);
		s->seg = NULL;
		return vt_errf(err, -ENOMEM, "%s: out of memory", where);
	}
	s->n_seg = m;
	s->n_rnode = 1;
	build_rnode(s, 0, 0, m);
	s->kind = GEOM_REVOLVE;
	s->lo = v3(-rmax, -rmax, zmin);
	s->hi = v3(rmax, rmax, zmax);
	return 0;
}

/* ---- meshes ---- */

static void tri_bounds(const struct geom_tri *t, double lo[3], double hi[3])
{
	struct vec3 p[3] = { t->v0, v3_add(t->v0, t->e1), v3_add(t->v0, t->e2) };
	for (int k = 0; k < 3; k++) {
		double a = k == 0 ? p[0].x : k == 1 ? p[0].y : p[0].z;
		lo[k] = hi[k] = a;
		for (int j = 1; j < 3; j++) {
			double b = k == 0 ? p[j].x : k == 1 ? p[j].y : p[j].z;
			lo[k] = fmin(lo[k], b);
			hi[k] = fmax(hi[k], b);
		}
	}
}

static double tri_centroid(const struct geom_tri *t, int axis)
{
	struct vec3 c = v3_add(t->v0, v3_scale(v3_add(t->e1, t->e2), 1.0 / 3.0));
	return axis == 0 ? c.x : axis == 1 ? c.y : c.z;
}

struct build {
	struct geom_tri *tri;
	struct geom_node *node;
	size_t n_node;
};

static int cmp_tri(const void *a, const void *b, void *axis)
{
	double ca = tri_centroid(a, *(int *)axis), cb = tri_centroid(b, *(int *)axis);
	return ca < cb ? -1 : ca > cb;
}

/* Median split on the widest centroid axis; leaves of <= 4 triangles. Single-threaded build. */
static void build_node(struct build *b, size_t ni, size_t first, size_t count)
{
	struct geom_node *nd = &b->node[ni];
	double clo[3] = { DBL_MAX, DBL_MAX, DBL_MAX }, chi[3] = { -DBL_MAX, -DBL_MAX, -DBL_MAX };

	for (int k = 0; k < 3; k++) {
		nd->lo[k] = DBL_MAX;
		nd->hi[k] = -DBL_MAX;
	}
	for (size_t i = first; i < first + count; i++) {
		double lo[3], hi[3];
		tri_bounds(&b->tri[i], lo, hi);
		for (int k = 0; k < 3; k++) {
			nd->lo[k] = fmin(nd->lo[k], lo[k]);
			nd->hi[k] = fmax(nd->hi[k], hi[k]);
			double c = tri_centroid(&b->tri[i], k);
			clo[k] = fmin(clo[k], c);
			chi[k] = fmax(chi[k], c);
		}
	}
	if (count <= 4) {
		nd->first = (uint32_t)first;
		nd->count = (uint32_t)count;
		return;
	}
	int axis = 0;
	for (int k = 1; k < 3; k++)
		if (chi[k] - clo[k] > chi[axis] - clo[axis])
			axis = k;
	qsort_r(b->tri + first, count, sizeof(*b->tri), cmp_tri, &axis);
	size_t left = b->n_node;
	b->n_node += 2;
	nd->first = (uint32_t)left;
	nd->count = 0;
	build_node(b, left, first, count / 2);
	build_node(b, left + 1, first + count / 2, count - count / 2);
}

int geom_mesh(struct geom_shape *s, const double *v, size_t n_vert, const uint32_t *tri,
	      size_t n_tri, const char *where, struct vt_err *err)
{
	struct build b = { NULL, NULL, 1 };
	size_t kept = 0;

	memset(s, 0, sizeof(*s));
	if (n_tri == 0 || n_tri > UINT32_MAX / 4)
		return vt_errf(err, -VT_ECONFIG, "%s: %zu triangles", where, n_tri);
	b.tri = malloc(n_tri * sizeof(*b.tri));
	b.node = malloc(2 * n_tri * sizeof(*b.node));
	if (!b.tri || !b.node) {
		free(b.tri);
		free(b.node);
		return vt_errf(err, -ENOMEM, "%s: out of memory", where);
	}
	for (size_t i = 0; i < n_tri; i++) {
		const uint32_t *t = tri + 3 * i;
		if (t[0] >= n_vert || t[1] >= n_vert || t[2] >= n_vert) {
			free(b.tri);
			free(b.node);
			return vt_errf(err, -VT_ECONFIG, "%s: triangle %zu: index out of range", where, i);
		}
		struct vec3 p0 = v3(v[3 * t[0]], v[3 * t[0] + 1], v[3 * t[0] + 2]);
		struct vec3 p1 = v3(v[3 * t[1]], v[3 * t[1] + 1], v[3 * t[1] + 2]);
		struct vec3 p2 = v3(v[3 * t[2]], v[3 * t[2] + 1], v[3 * t[2] + 2]);
		struct geom_tri *g = &b.tri[kept];
		g->v0 = p0;
		g->e1 = v3_sub(p1, p0);
		g->e2 = v3_sub(p2, p0);
		struct vec3 n = v3_cross(g->e1, g->e2);
		if (v3_len(n) < 1e-14)
			continue; /* degenerate: no area, never hit */
		g->n = v3_norm(n);
		kept++;
	}
	if (kept == 0) {
		free(b.tri);
		free(b.node);
		return vt_errf(err, -VT_ECONFIG, "%s: every triangle is degenerate", where);
	}
	build_node(&b, 0, 0, kept);
	s->kind = GEOM_MESH;
	s->tri = b.tri;
	s->n_tri = kept;
	s->node = b.node;
	s->n_node = b.n_node;
	s->lo = v3(b.node[0].lo[0], b.node[0].lo[1], b.node[0].lo[2]);
	s->hi = v3(b.node[0].hi[0], b.node[0].hi[1], b.node[0].hi[2]);
	return 0;
}

void geom_free(struct geom_shape *s)
{
	if (!s)
		return;
	free(s->seg);
	free(s->rnode);
	free(s->tri);
	free(s->node);
	memset(s, 0, sizeof(*s));
}

/* ---- intersection ---- */

static bool sphere_hit(const struct geom_shape *s, struct vec3 o, struct vec3 d, double tmin,
		       double tmax, struct geom_hit *hit)
{
	struct vec3 oc = v3_sub(o, s->center);
	double b = v3_dot(oc, d);
	/* disc from the perpendicular offset: no cancellation far from the sphere (RTG ch. 7) */
	struct vec3 perp = v3_sub(oc, v3_scale(d, b));
	double r2 = s->radius * s->radius, disc = r2 - v3_dot(perp, perp);
	if (disc < 0)
		return false;
	double c = v3_dot(oc, oc) - r2;
	double q = -b - copysign(sqrt(disc), b);
	double t0 = q != 0 ? c / q : 0, t1 = q;
	if (t0 > t1) {
		double t = t0;
		t0 = t1;
		t1 = t;
	}
	double t = t0 > tmin ? t0 : t1;
	if (!(t > tmin && t < tmax))
		return false;
	hit->t = t;
	hit->ng = v3_scale(v3_sub(v3_madd(o, d, t), s->center), 1.0 / s->radius);
	hit->ns = hit->ng;
	return true;
}

/* Per-ray constants of the profile tests: rho^2(t) = a2 t^2 + 2 b2 t + c2. */
struct rray {
	struct vec3 o, d;
	double a2, b2, c2;
	double iz;              /* 1 / d.z (0 if d.z == 0) */
	double t_star;          /* t of the closest approach to the axis */
};

/*
 * Could the ray meet the annular slab zlo <= z <= zhi, rlo <= rho <= rhi for t in
 * (tmin, tmax)? Conservative (a tolerance of 1e-9 mm), cheap: no division, no root.
 */
static inline bool annulus_maybe(double zlo, double zhi, double rlo, double rhi,
				 const struct rray *q, double tmin, double tmax)
{
	double t_lo = tmin, t_hi = tmax;
	if (q->d.z != 0) {
		double ta = (zlo - q->o.z) * q->iz, tb = (zhi - q->o.z) * q->iz;
		if (ta > tb) {
			double t = ta;
			ta = tb;
			tb = t;
		}
		ta -= 1e-9;
		tb += 1e-9;
		if (ta > t_lo)
			t_lo = ta;
		if (tb < t_hi)
			t_hi = tb;
		if (t_lo > t_hi)
			return false;
	} else if (q->o.z < zlo - 1e-9 || q->o.z > zhi + 1e-9) {
		return false;
	}
	double rh = rhi + 1e-9;
	if (q->a2 > 0) {
		double ts = q->t_star;
		ts = ts < t_lo ? t_lo : ts > t_hi ? t_hi : ts;
		double rmin2 = (q->a2 * ts + 2 * q->b2) * ts + q->c2;
		if (rmin2 > rh * rh)
			return false;
		if (rlo > 1e-9 && t_hi < INFINITY) {
			double r_lo2 = (q->a2 * t_lo + 2 * q->b2) * t_lo + q->c2;
			double r_hi2 = (q->a2 * t_hi + 2 * q->b2) * t_hi + q->c2;
			double rl = rlo - 1e-9, rmax2 = r_lo2 > r_hi2 ? r_lo2 : r_hi2;
			if (rmax2 < rl * rl)
				return false;
		}
	} else if (q->c2 > rh * rh || (rlo > 1e-9 && q->c2 < (rlo - 1e-9) * (rlo - 1e-9))) {
		return false;
	}
	return true;
}

static bool seg_hit(const struct geom_seg *g, const struct rray *rq, double tmin, double *tbest,
		    double *sbest)
{
	if (!annulus_maybe(g->zlo, g->zhi, g->rlo, g->rhi, rq, tmin, *tbest))
		return false;
	struct vec3 o = rq->o, d = rq->d;
	double a2 = rq->a2, b2 = rq->b2, c2 = rq->c2;
	bool found = false;
	double ts_[2];
	int nt = 0;
	if (g->uz == 0) {
		if (d.z == 0)
			return false;
		ts_[nt++] = (g->z0 - o.z) / d.z;
	} else {
		double uz2 = g->uz * g->uz, L0 = g->c + o.z * g->ur, M = d.z * g->ur;
		double qa = a2 * uz2 - M * M, hb = b2 * uz2 - L0 * M, qc = c2 * uz2 - L0 * L0;
		if (fabs(qa) < 1e-14 * (a2 * uz2 + M * M)) {
			if (hb == 0)
				return false;
			ts_[nt++] = -qc / (2 * hb);
		} else {
			double disc = hb * hb - qa * qc;
			if (disc < 0)
				return false;
			double q = -(hb + copysign(sqrt(disc), hb));
			ts_[nt++] = q / qa;
			if (q != 0)
				ts_[nt++] = qc / q;
		}
	}
	for (int i = 0; i < nt; i++) {
		double t = ts_[i];
		if (!(t > tmin && t < *tbest))
			continue;
		double x = o.x + t * d.x, y = o.y + t * d.y, z = o.z + t * d.z;
		double rho = sqrt(x * x + y * y);
		if (g->uz != 0 && fabs(rho * g->uz - z * g->ur - g->c) > 1e-7 * (1 + rho + fabs(z)))
			continue; /* the mirrored nappe of the cone */
		double s = ((rho - g->r0) * g->ur + (z - g->z0) * g->uz) / g->len;
		if (s < -1e-12 || s > 1 + 1e-12)
			continue;
		*tbest = t;
		*sbest = s < 0 ? 0 : s > 1 ? 1 : s;
		found = true;
	}
	return found;
}

static bool revolve_hit(const struct geom_shape *s, struct vec3 o, struct vec3 d, double tmin,
			double tmax, bool any, struct geom_hit *hit)
{
	struct rray q;
	q.o = o;
	q.d = d;
	q.a2 = d.x * d.x + d.y * d.y;
	q.b2 = o.x * d.x + o.y * d.y;
	q.c2 = o.x * o.x + o.y * o.y;
	q.iz = d.z != 0 ? 1.0 / d.z : 0;
	q.t_star = q.a2 > 0 ? -q.b2 / q.a2 : 0;
	double tbest = tmax, sbest = 0;
	const struct geom_seg *best = NULL;

	uint32_t stack[64];
	int sp = 0;

	stack[sp++] = 0;
	while (sp > 0) {
		const struct geom_rnode *nd = &s->rnode[stack[--sp]];
		if (!annulus_maybe(nd->zlo, nd->zhi, nd->rlo, nd->rhi, &q, tmin, tbest))
			continue;
		if (nd->count == 0) {
			if (sp + 2 <= 64) {
				stack[sp++] = nd->first + 1;
				stack[sp++] = nd->first;
			}
			continue;
		}
		for (uint32_t i = nd->first; i < nd->first + nd->count; i++) {
			if (seg_hit(&s->seg[i], &q, tmin, &tbest, &sbest)) {
				best = &s->seg[i];
				if (any)
					goto found;
			}
		}
	}
found:
	if (!best)
		return false;
	struct vec3 p = v3_madd(o, d, tbest);
	double rho = sqrt(p.x * p.x + p.y * p.y), cx = 0, cy = 0;
	if (rho > 1e-12) {
		cx = p.x / rho;
		cy = p.y / rho;
	}
	double nr = (1 - sbest) * best->n0r + sbest * best->n1r;
	double nz = (1 - sbest) * best->n0z + sbest * best->n1z, l = sqrt(nr * nr + nz * nz);
	hit->t = tbest;
	hit->ng = v3_norm(v3(best->gnr * cx, best->gnr * cy, best->gnz));
	hit->ns = v3_norm(v3(nr / l * cx, nr / l * cy, nz / l));
	if (rho <= 1e-12) { /* on the axis: only the axial component is meaningful */
		hit->ng = v3(0, 0, copysign(1.0, best->gnz));
		hit->ns = hit->ng;
	}
	return true;
}

static bool mesh_hit(const struct geom_shape *s, struct vec3 o, struct vec3 d, double tmin,
		     double tmax, bool any, struct geom_hit *hit)
{
	struct vec3 inv = v3(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
	uint32_t stack[64];
	int sp = 0;
	const struct geom_tri *best = NULL;
	double tbest = tmax;

	stack[sp++] = 0;
	while (sp > 0) {
		const struct geom_node *nd = &s->node[stack[--sp]];
		if (!geom_box_hit(v3(nd->lo[0], nd->lo[1], nd->lo[2]), v3(nd->hi[0], nd->hi[1], nd->hi[2]),
				  o, inv, tmin, tbest))
			continue;
		if (nd->count == 0) {
			if (sp + 2 > 64)
				continue; /* cannot happen for a median-split tree of < 2^32 triangles */
			stack[sp++] = nd->first + 1;
			stack[sp++] = nd->first;
			continue;
		}
		for (uint32_t i = nd->first; i < nd->first + nd->count; i++) {
			const struct geom_tri *t = &s->tri[i];
			/* Möller–Trumbore */
			struct vec3 pv = v3_cross(d, t->e2);
			double det = v3_dot(t->e1, pv);
			if (det == 0)
				continue;
			double idet = 1.0 / det;
			struct vec3 tv = v3_sub(o, t->v0);
			double u = v3_dot(tv, pv) * idet;
			if (u < 0 || u > 1)
				continue;
			struct vec3 qv = v3_cross(tv, t->e1);
			double v = v3_dot(d, qv) * idet;
			if (v < 0 || u + v > 1)
				continue;
			double tt = v3_dot(t->e2, qv) * idet;
			if (tt > tmin && tt < tbest) {
				tbest = tt;
				best = t;
				if (any)
					goto done;
			}
		}
	}
done:
	if (!best)
		return false;
	hit->t = tbest;
	hit->ng = best->n;
	hit->ns = best->n;
	return true;
}

bool geom_intersect(const struct geom_shape *s, struct vec3 o, struct vec3 d, double tmin,
		    double tmax, bool any, struct geom_hit *hit)
{
	switch (s->kind) {
	case GEOM_SPHERE: return sphere_hit(s, o, d, tmin, tmax, hit);
	case GEOM_REVOLVE: return revolve_hit(s, o, d, tmin, tmax, any, hit);
	case GEOM_MESH: return mesh_hit(s, o, d, tmin, tmax, any, hit);
	}
	return false;
}
