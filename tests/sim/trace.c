/*
 * The simulator's ray tracer (contract in trace.h).
 *
 * Everything is traced in the object frame: the camera ray is rotated by
 * -turntable_deg about z, and the monitors and lights are rotated into the
 * object frame once, when the world is built. Physics notes:
 *
 * - Smooth dielectric interfaces split the path into a reflected and a
 *   refracted branch weighted by the exact unpolarised Fresnel R and T = 1 - R
 *   (no randomness); branches are followed depth-first from a fixed-size
 *   stack. Total internal reflection keeps the whole weight.
 * - Nested media (Schmidt & Budge 2002): every path carries the set of
 *   dielectric objects it is inside; the medium is the one of highest
 *   priority (the latest entered on ties). Crossing the surface of an object
 *   that does not win there is a false intersection: the set changes, the ray
 *   goes straight on. So liquid that overlaps the glass wall gives a
 *   glass -> liquid interface with n 1.5 / 1.33 and no air gap.
 * - Beer–Lambert: exp(-a t) per channel over every segment inside a medium.
 * - The radiance factor (n2 / n1)^2 of refraction is left out: every emitter
 *   and the camera are in air, so it cancels on every complete path.
 * - Rough dielectrics and glossy coats: GGX with visible-normal sampling and
 *   the separable Smith term; the branch (reflect / refract, or coat /
 *   diffuse underneath) is chosen with probability F at the sampled
 *   microfacet, so the weight is G1(wi) <= 1. The coat is a rough dielectric
 *   interface over a Lambertian base; light is reflected by the coat with
 *   probability F, else scattered by the base (albedo), inter-reflection
 *   inside the coat ignored. Single scattering on the microsurface: light
 *   that would scatter between microfacets is lost (about 7 % leaving glass
 *   at normal incidence for alpha 0.25), never created.
 * - Diffuse vertices use next-event estimation to every light sphere
 *   (uniform cone sampling of the sphere, shadow rays blocked by the monitors
 *   and by any object surface except thin smooth walls, below) and continue
 *   with a cosine-sampled ray that may reach a monitor but does not count
 *   lights (the lights were counted by NEE). A light reached from a diffuse
 *   vertex through a smooth dielectric is counted where that ray finds it
 *   (light -> glass -> diffuse), except through a thin wall: where a shadow
 *   ray from a diffuse point in air enters a smooth dielectric and, going
 *   on straight, leaves it again into air no further than THIN_WALL_MM along
 *   the entry face's inward normal, through a face whose normal is within
 *   THIN_WALL_DEG of the entry face's, it goes on, times both faces' Fresnel
 *   transmittance (the exit's along the refracted direction) and the
 *   absorption; and the cosine-sampled ray that enters such a wall (the
 *   same test on its entry point and direction) and refracts out again does
 *   not count lights behind it (NEE did). The test is made at the entry
 *   alone, so both
 *   estimators class every path alike. A plane-parallel wall only shifts
 *   the ray sideways (by under a wall thickness), so its light is counted
 *   exactly; a curved or tilted wall also bends it, by at most about
 *   (n - 1) THIN_WALL_DEG, which moves a small light's image on a diffuse
 *   surface but hardly its cosine. Why: the beer's foam behind the tumbler's
 *   2 mm wall was lit by the lights only when a cosine-sampled ray happened
 *   to hit one (about 1 in 2000 rays): at 16 rays per pixel its light images
 *   were sparse specks up to 36 x the mean, which the simulated sensor
 *   clipped (2/3 of the foam's light lost, the rest speckle).
 * - Rough dielectric and coat vertices also sample every light sphere
 *   (reflection if the light is on the incoming side and that side is air,
 *   transmission if the far side is air); the light samples and the GGX
 *   sample that happens to reach a light share the work by the power
 *   heuristic (Veach 1995), so a small light seen through frosted glass is no
 *   longer a rare speck. The light samples use c->nee_rng, derived from the
 *   path's stream without drawing from it: monitor and environment hits are
 *   bit-identical with and without lights.
 * - In an environment map (the truth), diffuse vertices in air sample the map
 *   as they sample the lights (nee_env: texels by their luminance, shadow
 *   rays through thin walls only), and a cosine ray that escapes to the map
 *   straight or through thin walls is weighted against those samples by the
 *   power heuristic; light reaching a diffuse point through thicker glass
 *   still comes by the cosine rays alone.
 * - Light spheres do not occlude: a ray reports every light sphere it passes
 *   (at the arc angles traced) and goes on, since the lights at other arc
 *   angles are not physically there when one slot is lit.
 * - Monitors: only the front (the side v x u faces, where the viewer of
 *   rig.h's u right / v down stands) emits; the back is felt.
 * - Robustness: a new ray starts at the hit point nudged along the geometric
 *   normal to the side it leaves by, and ignores hits closer than T_MIN;
 *   a branch whose direction (from the interpolated shading normal) lies on
 *   the wrong side of the geometric surface is dropped.
 */
#include "tests/sim/trace.h"

#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tests/sim/bsdf.h"

#define MAX_NEST 8
#define MAX_BRANCH 64
#define MAX_FALSE 64
#define T_MIN 1e-6      /* mm: nearer hits are the surface the ray leaves */
#define THIN_WALL_MM 4.0 /* mm: a smooth wall no thicker than this is thin (header) */
#define THIN_WALL_DEG 6.0 /* deg: with its faces' geometric normals within this */
#define MON_T_MIN -1e-6 /* mm: a monitor touching the object still catches its rays */
#define DEG (VT_PI / 180.0)

struct tw_monitor {
	struct vec3 o, u, v, n; /* object frame; n = emitting side */
	double pitch, w_px, h_px;
	enum trace_kind kind;
};

struct tw_light {
	struct vec3 c;          /* object frame */
	double r, r2;
	double radiance[3];
	int slot;
};

struct trace_world {
	const struct scene *scene;
	struct mat3 to_obj, to_lab;
	int n_mon;
	struct tw_monitor mon[RIG_MAX_MONITORS];
	int n_light;
	struct tw_light *light;
	struct vec3 light_c0;   /* the arc centre: no light is inside light_r_in of it */
	double light_r_in;
	bool envmap;
	int max_depth;
	double min_weight;
	int light_samples;
	bool rough_nee;         /* light samples at rough and coat vertices */
	/* the map's light samples at diffuse vertices (env_sample): rows' and texels' CDFs */
	bool env_nee;
	size_t env_w, env_h;
	double *env_row;        /* env_h + 1: cumulative weight of the rows, 0 .. env_total */
	double *env_col;        /* env_h x (env_w + 1): cumulative weight within each row, 0 .. 1 */
	double *env_p;          /* env_w x env_h: each texel's probability */
	double env_total;
};

struct media {
	int n;
	signed char id[MAX_NEST];
};

struct pstate {
	struct vec3 o, d;
	double w[3];
	int depth, falses;
	bool after_diffuse;
	int wall_obj;           /* >= 0: after a diffuse vertex, refracted from air into this
				 * smooth dielectric where it is a thin wall (header) */
	double nee_pdf;         /* > 0: the last vertex was rough with NEE; pdf of d there */
	double diff_pdf;        /* after_diffuse with the map's light samples: the cosine pdf of d */
	struct media m;
};

/* Recording mode of trace_path(). */
struct recorder {
	unsigned mask;
	int n_smooth;
	struct trace_vertex *v;
	int n, max;
};

/*
 * The map's light samples (header of trace.c): texel (x, y) is drawn with
 * probability proportional to (the largest luminance of it and its 8
 * neighbours + 1e-3 of the mean) x sin(polar),
 * so every texel can be drawn (the lookup is bilinear: a black texel next to
 * a bright one is lit), then a point uniform in (azimuth, polar) inside it:
 * pdf per steradian = P(texel) / (d_az d_polar sin(polar)).
 */
static int env_cdf(struct trace_world *w, const struct vt_image *env)
{
	size_t W = env->width, H = env->height;
	w->env_row = calloc(H + 1, sizeof(double));
	w->env_col = calloc(H * (W + 1), sizeof(double));
	w->env_p = calloc(W * H, sizeof(double));
	if (!W || !H || !w->env_row || !w->env_col || !w->env_p)
		return -1;
	double mean = 0;
	for (size_t i = 0; i < W * H; i++) {
		const float *p = env->data + i * env->channels;
		double y = env->channels >= 3 ? 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2] : p[0];
		w->env_p[i] = isfinite(y) && y > 0 ? y : 0;
		mean += w->env_p[i] / (double)(W * H);
	}
	double floor_y = 1e-3 * mean + 1e-30;
	/* the bilinear lookup reaches the neighbours: each texel drawn by its 3 x 3 maximum,
	 * so the pdf bounds the light there (a texel beside the sun is not a rare spike) */
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			double m = 0;
			for (int dy = -1; dy <= 1; dy++)
				for (int dx = -1; dx <= 1; dx++) {
					long yy = (long)y + dy, xx = ((long)x + dx + (long)W) % (long)W;
					if (yy >= 0 && yy < (long)H)
						m = fmax(m, w->env_p[(size_t)yy * W + (size_t)xx]);
				}
			w->env_col[y * (W + 1) + x + 1] = m; /* the CDF's slot x + 1, read before it is written */
		}
	for (size_t y = 0; y < H; y++) {
		double st = sin(((double)y + 0.5) / (double)H * VT_PI), row = 0;
		double *col = w->env_col + y * (W + 1);
		for (size_t x = 0; x < W; x++) {
			w->env_p[y * W + x] = (col[x + 1] + floor_y) * st;
			row += w->env_p[y * W + x];
			col[x + 1] = row;
		}
		for (size_t x = 1; x <= W; x++)
			col[x] = row > 0 ? col[x] / row : (double)x / (double)W;
		w->env_row[y + 1] = w->env_row[y] + row;
	}
	w->env_total = w->env_row[H];
	if (!(w->env_total > 0) || !isfinite(w->env_total))
		return -1;
	for (size_t i = 0; i < W * H; i++)
		w->env_p[i] /= w->env_total;
	w->env_w = W;
	w->env_h = H;
	w->env_nee = true;
	return 0;
}

/* The map's light-sample pdf per steradian of lab-frame unit direction d. */
static double env_pdf(const struct trace_world *w, struct vec3 d)
{
	double u, v;
	trace_envmap_uv(d, &u, &v);
	size_t x = (size_t)fmin((double)w->env_w - 1, fmax(0, floor(u * (double)w->env_w)));
	size_t y = (size_t)fmin((double)w->env_h - 1, fmax(0, floor(v * (double)w->env_h)));
	double st = sqrt(fmax(0, 1 - d.z * d.z));
	double dom = (2 * VT_PI / (double)w->env_w) * (VT_PI / (double)w->env_h) * st;
	return dom > 1e-300 ? w->env_p[y * w->env_w + x] / dom : 0;
}

/* First index i in [0, n) with c[i + 1] > t (c ascending, c[0] <= t). */
static size_t cdf_find(const double *c, size_t n, double t)
{
	size_t lo = 0, hi = n - 1;
	while (lo < hi) {
		size_t mid = (lo + hi) / 2;
		if (c[mid + 1] > t)
			hi = mid;
		else
			lo = mid + 1;
	}
	return lo;
}

/* A lab-frame direction drawn from the map's light samples, *pdf per steradian. */
static struct vec3 env_sample(const struct trace_world *w, struct rng *r, double *pdf)
{
	size_t W = w->env_w, H = w->env_h;
	size_t y = cdf_find(w->env_row, H, rng_uniform(r) * w->env_total);
	size_t x = cdf_find(w->env_col + y * (W + 1), W, rng_uniform(r));
	double az = ((double)x + rng_uniform(r)) / (double)W * 2 * VT_PI - VT_PI;
	double po = ((double)y + rng_uniform(r)) / (double)H * VT_PI;
	struct vec3 d = v3(sin(po) * cos(az), sin(po) * sin(az), cos(po));
	double dom = (2 * VT_PI / (double)W) * (VT_PI / (double)H) * sin(po);
	*pdf = dom > 1e-300 ? w->env_p[y * W + x] / dom : 0;
	return d;
}

int trace_world_new(const struct trace_setup *setup, struct trace_world **out,
		    struct vt_err *err)
{
	struct trace_world *w;

	*out = NULL;
	if (!setup)
		return vt_errf(err, -EINVAL, "trace: no setup");
	if (!setup->envmap && !setup->rig)
		return vt_errf(err, -EINVAL, "trace: a rig is required without an envmap");
	if (!isfinite(setup->turntable_deg))
		return vt_errf(err, -VT_ERANGE, "trace: turntable angle is not finite");
	if (setup->max_depth < 0 || setup->max_depth > 1000 || setup->light_samples < 0 ||
	    setup->light_samples > 4096 || !(setup->min_weight >= 0 && setup->min_weight < 1) ||
	    setup->n_arc < 0 || (setup->n_arc > 0 && !setup->arc_deg))
		return vt_errf(err, -VT_ERANGE,
			       "trace: bad setup (max_depth %d, light_samples %d, min_weight %g, n_arc %d)",
			       setup->max_depth, setup->light_samples, setup->min_weight, setup->n_arc);
	if (setup->scene && setup->scene->n_objects > 127)
		return vt_errf(err, -VT_ERANGE, "trace: too many objects");
	w = calloc(1, sizeof(*w));
	if (!w)
		return vt_errf(err, -ENOMEM, "trace: out of memory");
	w->scene = setup->scene;
	w->to_obj = m3_rot_z(-setup->turntable_deg * DEG);
	w->to_lab = m3_rot_z(setup->turntable_deg * DEG);
	w->envmap = setup->envmap != NULL;
	w->max_depth = setup->max_depth ? setup->max_depth : 16;
	w->min_weight = setup->min_weight > 0 ? setup->min_weight : 1e-5;
	w->light_samples = setup->light_samples ? setup->light_samples : 1;
	w->rough_nee = !setup->lights_by_bsdf_only;
	bool diffuse = false; /* the map's light samples serve diffuse vertices only */
	for (size_t i = 0; setup->scene && i < setup->scene->n_objects; i++)
		diffuse |= setup->scene->obj[i].mat.kind == SCENE_DIFFUSE;
	if (w->envmap && diffuse && setup->envmap->data && !setup->env_by_bsdf_only &&
	    env_cdf(w, setup->envmap)) {
		trace_world_free(w);
		return vt_errf(err, -ENOMEM, "trace: out of memory");
	}
	if (!w->envmap) {
		const struct rig *rig = setup->rig;
		for (size_t i = 0; i < rig->n_monitors && i < RIG_MAX_MONITORS; i++) {
			const struct rig_monitor *m = &rig->mon[i];
			struct tw_monitor *t = &w->mon[w->n_mon++];
			struct vec3 o, u, v;
			rig_monitor_frame(m, setup->turntable_deg, &o, &u, &v);
			t->o = m3_apply(&w->to_obj, o);
			t->u = m3_apply(&w->to_obj, u);
			t->v = m3_apply(&w->to_obj, v);
			t->n = v3_norm(v3_cross(t->v, t->u));
			t->pitch = m->pitch_mm;
			t->w_px = (double)m->width_px;
			t->h_px = (double)m->height_px;
			t->kind = i == RIG_BOTTOM ? TRACE_BOTTOM : TRACE_BACK;
		}
		size_t nl = rig->n_lights < RIG_MAX_LIGHTS ? rig->n_lights : RIG_MAX_LIGHTS;
		if (setup->n_arc > 0 && nl > 0) {
			w->light = calloc((size_t)setup->n_arc * nl, sizeof(*w->light));
			if (!w->light) {
				free(w);
				return vt_errf(err, -ENOMEM, "trace: out of memory");
			}
		}
		w->light_c0 = v3(0, 0, rig->light_arc_z0_mm);
		w->light_r_in = DBL_MAX;
		for (int a = 0; a < setup->n_arc && nl > 0; a++) {
			for (size_t i = 0; i < nl; i++) {
				struct tw_light *l = &w->light[w->n_light++];
				l->c = m3_apply(&w->to_obj, rig_light_position(rig, i, setup->arc_deg[a]));
				l->r = rig->light[i].radius_mm;
				l->r2 = l->r * l->r;
				memcpy(l->radiance, rig->light[i].radiance, sizeof(l->radiance));
				l->slot = a * (int)nl + (int)i;
				w->light_r_in = fmin(w->light_r_in, v3_len(v3_sub(l->c, w->light_c0)) - l->r);
			}
		}
	}
	*out = w;
	return 0;
}

void trace_world_free(struct trace_world *w)
{
	if (!w)
		return;
	free(w->light);
	free(w->env_row);
	free(w->env_col);
	free(w->env_p);
	free(w);
}

void trace_envmap_uv(struct vec3 dir, double *u, double *v)
{
	struct vec3 d = v3_norm(dir);
	*u = (atan2(d.y, d.x) + VT_PI) / (2 * VT_PI);
	*v = acos(fmax(-1.0, fmin(1.0, d.z))) / VT_PI;
}

/* ---- geometry queries ---- */

static inline struct vec3 safe_inv(struct vec3 d)
{
	return v3(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
}

/* Nearest object hit in (T_MIN, tmax): object index or -1. */
static int scene_hit(const struct scene *s, struct vec3 o, struct vec3 d, double tmax,
		     struct geom_hit *hit)
{
	struct vec3 inv = safe_inv(d);
	int best = -1;

	if (!s)
		return -1;
	for (size_t i = 0; i < s->n_objects; i++) {
		const struct geom_shape *g = &s->obj[i].shape;
		if (!geom_box_hit(g->lo, g->hi, o, inv, T_MIN, tmax))
			continue;
		if (geom_intersect(g, o, d, T_MIN, tmax, false, hit)) {
			tmax = hit->t;
			best = (int)i;
		}
	}
	return best;
}

static bool scene_occluded(const struct scene *s, struct vec3 o, struct vec3 d, double tmax)
{
	struct vec3 inv = safe_inv(d);
	struct geom_hit h;

	if (!s)
		return false;
	for (size_t i = 0; i < s->n_objects; i++) {
		const struct geom_shape *g = &s->obj[i].shape;
		if (geom_box_hit(g->lo, g->hi, o, inv, T_MIN, tmax) &&
		    geom_intersect(g, o, d, T_MIN, tmax, true, &h))
			return true;
	}
	return false;
}

/* Nearest monitor (either face) before tmax: index or -1. */
static int monitor_hit(const struct trace_world *w, struct vec3 o, struct vec3 d, double tmax,
		       double *t_out, double *u_out, double *v_out, bool *front)
{
	int best = -1;

	for (int i = 0; i < w->n_mon; i++) {
		const struct tw_monitor *m = &w->mon[i];
		double dn = v3_dot(d, m->n);
		if (dn == 0)
			continue;
		double t = v3_dot(v3_sub(m->o, o), m->n) / dn;
		if (t >= tmax || t <= (dn < 0 ? MON_T_MIN : T_MIN))
			continue;
		struct vec3 q = v3_sub(v3_madd(o, d, t), m->o);
		double u = v3_dot(q, m->u) / m->pitch, v = v3_dot(q, m->v) / m->pitch;
		if (!(u >= 0 && u < m->w_px && v >= 0 && v < m->h_px))
			continue;
		best = i;
		tmax = t;
		*t_out = t;
		*u_out = u;
		*v_out = v;
		*front = dn < 0;
	}
	return best;
}

static bool light_sphere_hit(const struct tw_light *l, struct vec3 o, struct vec3 d, double tmax)
{
	struct vec3 oc = v3_sub(o, l->c);
	double b = v3_dot(oc, d);
	struct vec3 perp = v3_sub(oc, v3_scale(d, b));
	double disc = l->r2 - v3_dot(perp, perp);
	if (disc < 0)
		return false;
	double s = sqrt(disc), t0 = -b - s, t1 = -b + s;
	double t = t0 > T_MIN ? t0 : t1;
	return t > T_MIN && t < tmax;
}

/* Could a segment o + t d, t < tmax, reach any light sphere? (cheap ball test) */
static bool lights_reachable(const struct trace_world *w, struct vec3 o, struct vec3 d,
			     double tmax)
{
	if (w->n_light == 0)
		return false;
	if (!(w->light_r_in > 0) || tmax == INFINITY)
		return true;
	struct vec3 oc = v3_sub(o, w->light_c0);
	double c = v3_dot(oc, oc) - w->light_r_in * w->light_r_in;
	if (c >= 0)
		return true;
	double b = v3_dot(oc, d), t_exit = -b + sqrt(b * b - c);
	return t_exit < tmax;
}

bool trace_hits_object(const struct trace_world *w, struct vec3 org, struct vec3 dir)
{
	struct vec3 o = m3_apply(&w->to_obj, org), d = m3_apply(&w->to_obj, v3_norm(dir));
	struct vec3 inv = safe_inv(d);
	struct geom_hit h;
	const struct scene *s = w->scene;

	if (!s)
		return false;
	for (size_t i = 0; i < s->n_objects; i++) {
		const struct geom_shape *g = &s->obj[i].shape;
		if (geom_box_hit(g->lo, g->hi, o, inv, 0, INFINITY) &&
		    geom_intersect(g, o, d, 0, INFINITY, true, &h))
			return true;
	}
	return false;
}

/* ---- media ---- */

static int media_top(const struct scene *s, const struct media *m)
{
	int best = -1, bp = INT_MIN;
	for (int i = 0; i < m->n; i++) {
		int p = s->obj[m->id[i]].priority;
		if (p >= bp) {
			bp = p;
			best = m->id[i];
		}
	}
	return best;
}

static bool media_has(const struct media *m, int k)
{
	for (int i = 0; i < m->n; i++)
		if (m->id[i] == k)
			return true;
	return false;
}

static bool media_push(struct media *m, int k)
{
	if (m->n >= MAX_NEST)
		return false;
	m->id[m->n++] = (signed char)k;
	return true;
}

static void media_remove(struct media *m, int k)
{
	for (int i = m->n - 1; i >= 0; i--) {
		if (m->id[i] == k) {
			memmove(&m->id[i], &m->id[i + 1], (size_t)(m->n - i - 1));
			m->n--;
			return;
		}
	}
}

static double media_ior(const struct scene *s, int k)
{
	return k < 0 ? 1.0 : s->obj[k].mat.ior;
}

/* ---- the tracer ---- */

static inline double wmax(const double w[3])
{
	double m = w[0] > w[1] ? w[0] : w[1];
	return m > w[2] ? m : w[2];
}

/* The point a new ray leaving p by side `sign` of ng (+1 outside) starts at. */
static inline struct vec3 spawn(struct vec3 p, struct vec3 ng, double sign)
{
	double ax = fabs(p.x), ay = fabs(p.y), az = fabs(p.z);
	double m = ax > ay ? ax : ay;
	double s = 1e-12 * (1.0 + (m > az ? m : az));
	return v3_madd(p, ng, sign * s);
}

struct ctx {
	const struct trace_world *w;
	struct rng *rng;
	struct rng nee_rng;     /* rough-vertex NEE: its own stream, so c->rng's draws stay put */
	trace_sink_fn sink;
	void *sink_ctx;
	double cut;             /* absolute throughput cut-off */
	struct pstate stack[MAX_BRANCH];
	int sp;
	struct recorder *rec;
};

static void push_branch(struct ctx *c, const struct pstate *p)
{
	if (c->sp < MAX_BRANCH && wmax(p->w) >= c->cut)
		c->stack[c->sp++] = *p;
}

static void record(struct ctx *c, struct vec3 p, struct vec3 dir, int obj, int end, bool tir,
		   double u, double v, const double w[3])
{
	struct recorder *r = c->rec;
	if (!r || r->n >= r->max)
		return;
	struct trace_vertex *x = &r->v[r->n++];
	x->p = m3_apply(&c->w->to_lab, p);
	x->dir = m3_apply(&c->w->to_lab, dir);
	x->object = obj;
	x->end = end;
	x->tir = tir;
	x->u = u;
	x->v = v;
	memcpy(x->w, w, sizeof(x->w));
}

static void emit(struct ctx *c, enum trace_kind kind, int slot, double u, double v,
		 struct vec3 dir, const double w[3], const double *scale)
{
	struct trace_hit h;
	if (c->rec)
		return;
	h.kind = kind;
	h.light_slot = slot;
	h.u = u;
	h.v = v;
	h.dir = kind == TRACE_ENV ? m3_apply(&c->w->to_lab, dir) : v3(0, 0, 0);
	for (int k = 0; k < 3; k++)
		h.w[k] = w[k] * (scale ? scale[k] : 1.0);
	if (h.w[0] > 0 || h.w[1] > 0 || h.w[2] > 0)
		c->sink(c->sink_ctx, &h);
}

/*
 * The cone of directions from o that meet light sphere l (uniform sampling).
 * t, b: the frame cone_sample() needs, set by cone_frame() once a caller
 * knows it will sample (most lights are skipped before that).
 */
struct cone {
	struct vec3 pc, axis, t, b;
	double d2, sin2, one_m, omega;
};

static bool light_cone(const struct tw_light *l, struct vec3 o, struct cone *k)
{
	k->pc = v3_sub(l->c, o);
	k->d2 = v3_dot(k->pc, k->pc);
	if (k->d2 <= l->r2)
		return false;
	double dist = sqrt(k->d2), cos_max;
	k->sin2 = l->r2 / k->d2;
	cos_max = sqrt(1.0 - k->sin2);
	k->axis = v3_scale(k->pc, 1.0 / dist);
	/* 1 - cos_max without cancellation for tiny cones */
	k->one_m = k->sin2 / (1.0 + cos_max);
	k->omega = 2.0 * VT_PI * k->one_m;
	return true;
}

static inline void cone_frame(struct cone *k)
{
	v3_basis(k->axis, &k->t, &k->b);
}

/* A direction in the cone; *tl: where the ray meets the near side of the sphere. */
static struct vec3 cone_sample(const struct cone *k, const struct tw_light *l, struct rng *rng,
			       double *tl)
{
	double u1 = rng_uniform(rng), u2 = rng_uniform(rng);
	double ct = 1.0 - u1 * k->one_m, st = sqrt(fmax(0.0, 1.0 - ct * ct));
	double ph = 2.0 * VT_PI * u2;
	struct vec3 dir = v3_add(v3_add(v3_scale(k->t, st * cos(ph)), v3_scale(k->b, st * sin(ph))),
				 v3_scale(k->axis, ct));
	double tb = v3_dot(k->pc, dir);
	*tl = tb - sqrt(fmax(0.0, l->r2 - (k->d2 - tb * tb)));
	return dir;
}

/* Is the shadow ray o + t dir, t < tl, blocked (any object surface, either monitor face)? */
static bool shadowed(const struct trace_world *W, struct vec3 o, struct vec3 dir, double tl)
{
	double tm, um, vm;
	bool fr;
	return scene_occluded(W->scene, o, dir, tl) ||
	       monitor_hit(W, o, dir, tl, &tm, &um, &vm, &fr) >= 0;
}

/*
 * Whether a ray arriving along dir at x on object k (outward geometric
 * normal ng) crosses a thin wall (header): going on straight it next meets
 * k again, leaving it, no further than THIN_WALL_MM along -ng, through a face
 * whose normal is within THIN_WALL_DEG of ng's. A function of the entry
 * alone, so the light samples and the cosine rays class a path alike. *out:
 * that exit (may be NULL).
 */
static bool thin_wall_at(const struct scene *S, int k, struct vec3 x, struct vec3 ng, struct vec3 dir,
			 struct geom_hit *out)
{
	struct geom_hit h;
	double depth = -v3_dot(dir, ng); /* > 0: entering */
	if (!(depth > 0) || scene_hit(S, spawn(x, ng, -1), dir, THIN_WALL_MM / depth, &h) != k ||
	    v3_dot(dir, h.ng) <= 0 || -v3_dot(h.ng, ng) < cos(THIN_WALL_DEG * VT_PI / 180))
		return false;
	if (out)
		*out = h;
	return true;
}

/*
 * A diffuse point's shadow ray o + t dir, t < tl (o in air): false if blocked
 * (a monitor, any surface but a thin smooth wall: header), else T gets the
 * RGB transmittance of the thin walls it crosses (1 without any).
 */
static bool shadow_transmit(const struct trace_world *W, struct vec3 o, struct vec3 dir, double tl,
			    double T[3])
{
	double tm, um, vm;
	bool fr;
	const struct scene *S = W->scene;

	T[0] = T[1] = T[2] = 1;
	if (monitor_hit(W, o, dir, tl, &tm, &um, &vm, &fr) >= 0)
		return false;
	if (!W->rough_nee)
		return !scene_occluded(S, o, dir, tl);
	for (int walls = 0; S && walls < 8; walls++) {
		struct geom_hit h1, h2;
		int k = scene_hit(S, o, dir, tl, &h1);
		if (k < 0)
			return true;
		const struct scene_material *mat = &S->obj[k].mat;
		if (mat->kind != SCENE_DIELECTRIC || mat->roughness > 0 || v3_dot(dir, h1.ng) >= 0)
			return false;
		struct vec3 x1 = v3_madd(o, dir, h1.t);
		if (!thin_wall_at(S, k, x1, h1.ng, dir, &h2) || h1.t + h2.t >= tl)
			return false;
		/* Fresnel in (air -> n) at the entry's shading normal, out (n -> air) along the
		 * refracted direction, absorption along the refracted path */
		struct vec3 n1 = v3_dot(dir, h1.ns) < 0 ? h1.ns : h1.ng;
		double ci = -v3_dot(dir, n1), ct, eta = 1.0 / mat->ior;
		double R1 = bsdf_fresnel(ci, eta, &ct);
		struct vec3 td = v3_norm(bsdf_refract(dir, n1, eta, ci, ct));
		struct vec3 n2 = v3_dot(td, h2.ns) > 0 ? v3_neg(h2.ns) : v3_neg(h2.ng);
		double ci2 = -v3_dot(td, n2), ct2;
		double R2 = ci2 > 0 ? bsdf_fresnel(ci2, mat->ior, &ct2) : 1;
		if (R2 >= 1)
			return false;
		double len = h2.t * -v3_dot(dir, h1.ng) / fmax(1e-6, -v3_dot(td, h1.ng));
		for (int q = 0; q < 3; q++)
			T[q] *= (1 - R1) * (1 - R2) * exp(-mat->absorption[q] * len);
		struct vec3 x2 = v3_madd(x1, dir, h2.t);
		o = spawn(x2, h2.ng, 1);
		tl -= h1.t + h2.t;
	}
	return false;
}

/* Next-event estimation at a diffuse point p (facing normal n, geometric ng_f). */
static void nee(struct ctx *c, struct vec3 p, struct vec3 n, struct vec3 ng_f, const double w[3],
		const double albedo[3])
{
	const struct trace_world *W = c->w;
	struct vec3 o = spawn(p, ng_f, 1);
	int ns = W->light_samples;

	for (int i = 0; i < W->n_light; i++) {
		const struct tw_light *l = &W->light[i];
		struct cone k0;
		if (!light_cone(l, o, &k0))
			continue;
		/* the whole cap below the horizon: nothing to sample */
		if (v3_dot(k0.axis, n) < -sqrt(k0.sin2))
			continue;
		cone_frame(&k0);
		double sum[3] = { 0, 0, 0 };
		for (int k = 0; k < ns; k++) {
			double tl, T[3];
			struct vec3 dir = cone_sample(&k0, l, c->rng, &tl);
			double cn = v3_dot(dir, n);
			if (cn <= 0 || v3_dot(dir, ng_f) <= 0)
				continue;
			if (!shadow_transmit(W, o, dir, tl, T))
				continue;
			for (int q = 0; q < 3; q++)
				sum[q] += cn * T[q];
		}
		if (sum[0] <= 0 && sum[1] <= 0 && sum[2] <= 0)
			continue;
		double ww[3];
		for (int k = 0; k < 3; k++)
			ww[k] = w[k] * albedo[k] * sum[k] * k0.omega / (VT_PI * ns);
		emit(c, TRACE_LIGHT, l->slot, 0, 0, v3(0, 0, 0), ww, l->radiance);
	}
}

/*
 * The map's light samples at a diffuse point p in air (facing normal n,
 * geometric ng_f): light_samples directions from env_sample, each through
 * shadow_transmit (blocked by any surface but thin smooth walls, as the
 * lights' samples are), weighted against the cosine-sampled ray that escapes
 * to the map straight or through thin walls (run_path) by the power
 * heuristic. Why: a small bright sun lights a diffuse surface in directions
 * the cosine sampling finds about once in 1e4 rays, so at 16 - 64 rays a
 * pixel the beer's foam under the "sky" probe came out at half its light
 * (bench_lightcells --spp: 16 rays 0.24, 1024 rays 0.46 a pixel).
 */
static inline double mis_power(double n_a, double a, double b);

static void nee_env(struct ctx *c, struct vec3 p, struct vec3 n, struct vec3 ng_f, const double w[3],
		    const double albedo[3])
{
	const struct trace_world *W = c->w;
	struct vec3 o = spawn(p, ng_f, 1);
	int ns = W->light_samples;
	for (int k = 0; k < ns; k++) {
		double pl, T[3];
		struct vec3 dl = env_sample(W, &c->nee_rng, &pl);
		struct vec3 dir = m3_apply(&W->to_obj, dl);
		double cn = v3_dot(dir, n);
		if (!(pl > 0) || cn <= 0 || v3_dot(dir, ng_f) <= 0)
			continue;
		if (!shadow_transmit(W, o, dir, INFINITY, T))
			continue;
		double pb = cn / VT_PI, m = mis_power(ns, pl, pb), ww[3];
		for (int q = 0; q < 3; q++)
			ww[q] = w[q] * albedo[q] * pb * T[q] / (pl * ns) * m;
		emit(c, TRACE_ENV, 0, 0, 0, dir, ww, NULL);
	}
}

/*
 * The solid-angle pdf with which ggx_vertex() picks wi (local, unit) from wo:
 * the visible-normal pdf G1(wo) (wo.h) D(h) / wo.z of the half vector times
 * the branch probability (F to reflect, 1 - F to refract) times the Jacobian
 * dh / dwi (1 / (4 wo.h) for reflection, |wi.h| / (eta wo.h + wi.h)^2 for
 * refraction, eta = n1 / n2 with wo on the n1 side). *g1i gets G1(wi): the
 * sampler's weight, so f cos = G1(wi) pdf. 0 where the sampler cannot go.
 */
static double ggx_pdf(struct vec3 wo, struct vec3 wi, double alpha, double eta, double *g1i)
{
	struct vec3 h;
	bool refl = wi.z > 0;

	*g1i = 0;
	if (wo.z <= 1e-12 || wi.z == 0)
		return 0;
	h = refl ? v3_add(wo, wi) : v3_add(v3_scale(wo, eta), wi);
	double hl = v3_len(h);
	if (!(hl > 1e-12))
		return 0;
	h = v3_scale(h, (h.z < 0 ? -1.0 : 1.0) / hl);
	double coh = v3_dot(wo, h), cih = v3_dot(wi, h), ct;
	if (coh <= 0 || (refl ? cih <= 0 : cih >= 0))
		return 0;
	double F = bsdf_fresnel(coh, eta, &ct), D = bsdf_ggx_d(h, alpha);
	double vndf = bsdf_ggx_g1(wo, h, alpha) * coh * D / wo.z, pdf;
	if (refl) {
		pdf = vndf * F / (4.0 * coh);
	} else {
		double den = eta * coh + cih;
		if (F >= 1.0 || !(fabs(den) > 1e-12))
			return 0;
		pdf = vndf * (1.0 - F) * -cih / (den * den);
	}
	*g1i = bsdf_ggx_g1(wi, h, alpha);
	return pdf > 0 && isfinite(pdf) ? pdf : 0;
}

/* ggx_pdf() of arriving direction d leaving as nd at facing normal n (world frame). */
static double ggx_pdf_world(struct vec3 d, struct vec3 nd, struct vec3 n, double alpha, double eta)
{
	struct vec3 t, b;
	double g1i;

	v3_basis(n, &t, &b);
	return ggx_pdf(bsdf_to_local(v3_neg(d), t, b, n), bsdf_to_local(nd, t, b, n), alpha, eta, &g1i);
}

/* Power heuristic for one strategy of n_a samples at pdf a against one sample at pdf b. */
static inline double mis_power(double n_a, double a, double b)
{
	double x = n_a * a;
	return x * x / (x * x + b * b);
}

/*
 * Next-event estimation at a rough (GGX) vertex x: facing normal n_f,
 * geometric ng_f, d the arriving direction, eta = n1 / n2 across the
 * interface. Reflection toward the lights is estimated if `refl` (the
 * incoming side is air), transmission if `refr` (the far side is air). Light
 * samples are weighted against ggx_vertex()'s own sampling by the power
 * heuristic; emit_light_hit() applies the other weight to BSDF-sampled paths
 * that reach a light, so together they count each light once.
 */
static void nee_ggx(struct ctx *c, struct vec3 x, struct vec3 n_f, struct vec3 ng_f, struct vec3 d,
		    double alpha, double eta, bool refl, bool refr, const double w[3])
{
	const struct trace_world *W = c->w;
	int ns = W->light_samples;
	struct vec3 t, b;

	v3_basis(n_f, &t, &b);
	struct vec3 wo = bsdf_to_local(v3_neg(d), t, b, n_f);
	if (wo.z <= 1e-12)
		return;
	for (int i = 0; i < W->n_light; i++) {
		const struct tw_light *l = &W->light[i];
		struct cone k0;
		if (!light_cone(l, x, &k0))
			continue;
		/* no part of the cone on a side this vertex estimates: nothing to sample */
		double ca = v3_dot(k0.axis, ng_f), sa = sqrt(k0.sin2);
		if ((!refl || ca < -sa) && (!refr || ca > sa))
			continue;
		cone_frame(&k0);
		double pl = 1.0 / k0.omega, sum = 0;
		for (int k = 0; k < ns; k++) {
			double tl, g1i;
			struct vec3 dir = cone_sample(&k0, l, &c->nee_rng, &tl);
			double side = v3_dot(dir, ng_f);
			struct vec3 wi = bsdf_to_local(dir, t, b, n_f);
			if (side > 0 ? !refl || wi.z <= 0 : !refr || side == 0 || wi.z >= 0)
				continue;
			double pb = ggx_pdf(wo, wi, alpha, eta, &g1i);
			if (!(pb > 0 && g1i > 0))
				continue;
			if (shadowed(W, spawn(x, ng_f, side > 0 ? 1 : -1), dir, tl))
				continue;
			sum += g1i * pb / pl * mis_power(ns, pl, pb);
		}
		if (!(sum > 0))
			continue;
		double ww[3];
		for (int q = 0; q < 3; q++)
			ww[q] = w[q] * sum / ns;
		emit(c, TRACE_LIGHT, l->slot, 0, 0, v3(0, 0, 0), ww, l->radiance);
	}
}

/* A path segment from p->o reaches light l: full weight, or the BSDF side of the MIS. */
static void emit_light_hit(struct ctx *c, const struct tw_light *l, const struct pstate *p)
{
	double w[3];
	struct cone k0;

	memcpy(w, p->w, sizeof(w));
	if (p->nee_pdf > 0 && light_cone(l, p->o, &k0)) {
		double m = mis_power(1, p->nee_pdf, c->w->light_samples / k0.omega);
		for (int q = 0; q < 3; q++)
			w[q] *= m;
	}
	emit(c, TRACE_LIGHT, l->slot, 0, 0, p->d, w, l->radiance);
}

/*
 * A GGX microfacet vertex: sample h around the facing normal n, then reflect
 * (probability F) or, if allow_refract, refract; else return 0 for "the
 * coat let it through" (the diffuse base). Returns 1 reflect, 2 refract,
 * -1 killed. *out gets the new direction, *g the weight G1(wi).
 */
static int ggx_vertex(struct ctx *c, struct vec3 d, struct vec3 n, double alpha, double eta,
		      bool allow_refract, struct vec3 *out, double *g)
{
	struct vec3 t, b;
	v3_basis(n, &t, &b);
	struct vec3 wo = bsdf_to_local(v3_neg(d), t, b, n);
	if (wo.z <= 1e-12)
		return -1;
	struct vec3 h = alpha > 0 ? bsdf_ggx_sample_vndf(wo, alpha, rng_uniform(c->rng),
							  rng_uniform(c->rng))
				  : v3(0, 0, 1);
	double coh = v3_dot(wo, h);
	if (coh <= 0)
		return -1;
	double ct, F = bsdf_fresnel(coh, eta, &ct);
	double u = rng_uniform(c->rng);
	struct vec3 wi;
	int kind;
	if (u < F) {
		wi = v3_sub(v3_scale(h, 2 * coh), wo);
		if (wi.z <= 0)
			return -1;
		kind = 1;
	} else if (allow_refract) {
		wi = bsdf_refract(v3_neg(wo), h, eta, coh, ct);
		if (wi.z >= 0)
			return -1;
		kind = 2;
	} else {
		return 0;
	}
	*g = alpha > 0 ? bsdf_ggx_g1(wi, h, alpha) : 1.0;
	*out = v3_norm(bsdf_to_world(wi, t, b, n));
	return kind;
}

static void run_path(struct ctx *c, struct pstate p)
{
	const struct trace_world *W = c->w;
	const struct scene *S = W->scene;

	for (;;) {
		if (p.depth >= W->max_depth || wmax(p.w) < c->cut) {
			record(c, p.o, p.d, -1, -1, false, 0, 0, p.w);
			return;
		}
		struct geom_hit h;
		int k = scene_hit(S, p.o, p.d, INFINITY, &h);
		double tend = k >= 0 ? h.t : INFINITY;
		int med = S ? media_top(S, &p.m) : -1;
		double tm = INFINITY, um = 0, vm = 0;
		bool front = false;
		int mi = -1;

		if (med >= 0) {
			const double *a = S->obj[med].mat.absorption;
			if (tend == INFINITY) { /* escaped from inside a medium: only by a numerical slip */
				record(c, p.o, p.d, -1, -1, false, 0, 0, p.w);
				return;
			}
			for (int q = 0; q < 3; q++)
				if (a[q] > 0)
					p.w[q] *= exp(-a[q] * tend);
		} else {
			mi = monitor_hit(W, p.o, p.d, tend, &tm, &um, &vm, &front);
			if (mi >= 0)
				tend = tm;
			if (!p.after_diffuse && !c->rec && lights_reachable(W, p.o, p.d, tend)) {
				for (int i = 0; i < W->n_light; i++)
					if (light_sphere_hit(&W->light[i], p.o, p.d, tend))
						emit_light_hit(c, &W->light[i], &p);
			}
			if (mi >= 0) {
				if (front) {
					emit(c, W->mon[mi].kind, 0, um, vm, p.d, p.w, NULL);
					record(c, v3_madd(p.o, p.d, tm), p.d, -1, (int)W->mon[mi].kind,
					       false, um, vm, p.w);
				} else {
					record(c, v3_madd(p.o, p.d, tm), p.d, -1, -1, false, 0, 0, p.w);
				}
				return;
			}
			if (k < 0) {
				if (W->envmap && p.after_diffuse && p.diff_pdf > 0) {
					/* the map's light samples met this direction too (nee_env) */
					double pl = env_pdf(W, m3_apply(&W->to_lab, p.d)), ww[3];
					double m = mis_power(1, p.diff_pdf, W->light_samples * pl);
					for (int q = 0; q < 3; q++)
						ww[q] = p.w[q] * m;
					emit(c, TRACE_ENV, 0, 0, 0, p.d, ww, NULL);
				} else if (W->envmap) {
					emit(c, TRACE_ENV, 0, 0, 0, p.d, p.w, NULL);
				}
				record(c, p.o, p.d, -1, -1, false, 0, 0, p.w);
				return;
			}
		}

		const struct scene_material *mat = &S->obj[k].mat;
		struct vec3 x = v3_madd(p.o, p.d, h.t);
		p.nee_pdf = 0; /* a new vertex: lights are reached from here on at full weight */
		int wall = p.wall_obj; /* only a smooth refraction out of it keeps its meaning */
		p.wall_obj = -1;
		bool entering = v3_dot(p.d, h.ng) < 0;
		struct vec3 ng_f = entering ? h.ng : v3_neg(h.ng); /* facing the incoming side */
		struct vec3 n_f = entering ? h.ns : v3_neg(h.ns);
		if (v3_dot(p.d, n_f) >= 0)
			n_f = ng_f; /* interpolated normal turned away: fall back to the true one */

		if (mat->kind == SCENE_DIELECTRIC) {
			struct media after = p.m;
			double n1, n2;
			bool real = true;
			if (entering) {
				int cur = med;
				if (cur >= 0 && S->obj[cur].priority > S->obj[k].priority)
					real = false;
				n1 = media_ior(S, cur);
				n2 = mat->ior;
				if (!media_push(&after, k))
					return;
			} else {
				if (media_has(&p.m, k)) {
					if (med != k)
						real = false;
					media_remove(&after, k);
				}
				n1 = mat->ior;
				n2 = media_ior(S, media_top(S, &after));
			}
			if (!real || n1 == n2) {
				if (++p.falses > MAX_FALSE)
					return;
				p.m = after;
				p.o = spawn(x, ng_f, -1);
				continue;
			}
			double eta = n1 / n2;
			p.depth++;
			if (mat->roughness > 0) {
				if (c->rec) {
					record(c, x, p.d, k, -1, false, 0, 0, p.w);
					return;
				}
				struct vec3 nd;
				double g;
				bool nee_r = W->rough_nee && W->n_light > 0 && med < 0;
				bool nee_t = W->rough_nee && W->n_light > 0 && media_top(S, &after) < 0;
				if (nee_r || nee_t)
					nee_ggx(c, x, n_f, ng_f, p.d, mat->roughness, eta, nee_r, nee_t, p.w);
				int r = ggx_vertex(c, p.d, n_f, mat->roughness, eta, true, &nd, &g);
				if (r < 0)
					return;
				bool refl = r == 1;
				if (v3_dot(nd, ng_f) * (refl ? 1 : -1) <= 0)
					return;
				if (refl ? nee_r : nee_t)
					p.nee_pdf = ggx_pdf_world(p.d, nd, n_f, mat->roughness, eta);
				for (int q = 0; q < 3; q++)
					p.w[q] *= g;
				if (!refl)
					p.m = after;
				p.o = spawn(x, ng_f, refl ? 1 : -1);
				p.d = nd;
				p.after_diffuse = false;
				continue;
			}
			double ci = -v3_dot(p.d, n_f), ct;
			double R = bsdf_fresnel(ci, eta, &ct);
			struct vec3 rd = v3_norm(v3_madd(p.d, n_f, 2 * ci));
			bool refl_ok = v3_dot(rd, ng_f) > 0;
			struct pstate pr = p;
			pr.o = spawn(x, ng_f, 1);
			pr.d = rd;
			pr.after_diffuse = false;
			if (R >= 1.0) { /* total internal reflection */
				if (!refl_ok)
					return;
				if (c->rec)
					c->rec->n_smooth++;
				record(c, x, rd, k, -1, true, 0, 0, p.w);
				p = pr;
				continue;
			}
			struct vec3 td = v3_norm(bsdf_refract(p.d, n_f, eta, ci, ct));
			bool refr_ok = v3_dot(td, ng_f) < 0;
			if (c->rec) {
				unsigned bit = c->rec->n_smooth < 32 ? (c->rec->mask >> c->rec->n_smooth) & 1u : 0;
				c->rec->n_smooth++;
				double f = bit ? R : 1.0 - R;
				for (int q = 0; q < 3; q++)
					p.w[q] *= f;
				if (bit) {
					if (!refl_ok)
						return;
					for (int q = 0; q < 3; q++)
						pr.w[q] = p.w[q];
					record(c, x, rd, k, -1, false, 0, 0, p.w);
					p = pr;
				} else {
					if (!refr_ok)
						return;
					record(c, x, td, k, -1, false, 0, 0, p.w);
					p.m = after;
					p.o = spawn(x, ng_f, -1);
					p.d = td;
					p.after_diffuse = false;
				}
				continue;
			}
			if (refl_ok) {
				for (int q = 0; q < 3; q++)
					pr.w[q] = p.w[q] * R;
				push_branch(c, &pr);
			}
			if (!refr_ok)
				return;
			for (int q = 0; q < 3; q++)
				p.w[q] *= 1.0 - R;
			/* a thin wall after a diffuse vertex: its lights were counted by NEE (header) */
			bool wall_out = W->rough_nee && !entering && wall == k && media_top(S, &after) < 0;
			bool wall_in = W->rough_nee && entering && p.after_diffuse && med < 0 &&
				       thin_wall_at(S, k, x, h.ng, p.d, NULL);
			p.after_diffuse = wall_out;
			p.wall_obj = wall_in ? k : -1;
			p.m = after;
			p.o = spawn(x, ng_f, -1);
			p.d = td;
			continue;
		}

		p.depth++;
		if (mat->kind == SCENE_MIRROR) {
			struct vec3 rd = v3_norm(v3_madd(p.d, n_f, -2 * v3_dot(p.d, n_f)));
			if (v3_dot(rd, ng_f) <= 0)
				return;
			for (int q = 0; q < 3; q++)
				p.w[q] *= mat->reflectance[q];
			record(c, x, rd, k, -1, false, 0, 0, p.w);
			p.o = spawn(x, ng_f, 1);
			p.d = rd;
			p.after_diffuse = false;
			continue;
		}

		/* diffuse, under an optional glossy coat */
		if (c->rec) {
			record(c, x, p.d, k, -1, false, 0, 0, p.w);
			return;
		}
		if (mat->coat_ior > 0) {
			struct vec3 nd;
			double g, eta_c = media_ior(S, med) / mat->coat_ior;
			/* a smooth coat is a delta lobe: lights only by the reflected ray */
			bool nee_c = W->rough_nee && W->n_light > 0 && med < 0 && mat->coat_roughness > 0;
			if (nee_c)
				nee_ggx(c, x, n_f, ng_f, p.d, mat->coat_roughness, eta_c, true, false, p.w);
			int r = ggx_vertex(c, p.d, n_f, mat->coat_roughness, eta_c, false, &nd, &g);
			if (r < 0)
				return;
			if (r == 1) {
				if (v3_dot(nd, ng_f) <= 0)
					return;
				if (nee_c)
					p.nee_pdf = ggx_pdf_world(p.d, nd, n_f, mat->coat_roughness, eta_c);
				for (int q = 0; q < 3; q++)
					p.w[q] *= g;
				p.o = spawn(x, ng_f, 1);
				p.d = nd;
				p.after_diffuse = false;
				continue;
			}
		}
		if (med < 0 && W->n_light > 0)
			nee(c, x, n_f, ng_f, p.w, mat->albedo);
		if (med < 0 && W->env_nee)
			nee_env(c, x, n_f, ng_f, p.w, mat->albedo);
		for (int q = 0; q < 3; q++)
			p.w[q] *= mat->albedo[q];
		struct vec3 t, b;
		v3_basis(n_f, &t, &b);
		struct vec3 nd = bsdf_to_world(bsdf_cosine_sample(rng_uniform(c->rng), rng_uniform(c->rng)),
					       t, b, n_f);
		if (v3_dot(nd, ng_f) <= 0)
			return;
		p.o = spawn(x, ng_f, 1);
		p.d = v3_norm(nd);
		p.after_diffuse = true;
		p.diff_pdf = med < 0 && W->env_nee ? fmax(0, v3_dot(p.d, n_f)) / VT_PI : 0;
	}
}

static void trace_start(struct ctx *c, struct vec3 org, struct vec3 dir, const double w0[3])
{
	struct pstate p;

	memset(&p, 0, sizeof(p));
	p.wall_obj = -1;
	p.o = m3_apply(&c->w->to_obj, org);
	p.d = m3_apply(&c->w->to_obj, v3_norm(dir));
	for (int k = 0; k < 3; k++)
		p.w[k] = w0[k];
	c->cut = c->w->min_weight * wmax(w0);
	c->sp = 0;
	/* derived from the path's stream without drawing from it */
	rng_seed(&c->nee_rng, rng_hash(rng_hash(rng_hash(c->rng->s[0], c->rng->s[1]), c->rng->s[2]),
				       c->rng->s[3] ^ 0x6e6565ull));
	run_path(c, p);
	while (c->sp > 0) {
		c->sp--;
		run_path(c, c->stack[c->sp]);
	}
}

void trace_ray(const struct trace_world *w, struct vec3 org, struct vec3 dir, const double w0[3],
	       struct rng *rng, trace_sink_fn sink, void *ctx)
{
	struct ctx c;

	c.w = w;
	c.rng = rng;
	c.sink = sink;
	c.sink_ctx = ctx;
	c.rec = NULL;
	trace_start(&c, org, dir, w0);
}

int trace_path(const struct trace_world *w, struct vec3 org, struct vec3 dir,
	       unsigned reflect_mask, struct trace_vertex *v, int max_v)
{
	static const double one[3] = { 1, 1, 1 };
	struct recorder rec = { reflect_mask, 0, v, 0, max_v > 0 ? max_v : 0 };
	struct rng rng;
	struct ctx *c = malloc(sizeof(*c));

	if (!c)
		return -ENOMEM;
	rng_seed(&rng, 1);
	c->w = w;
	c->rng = &rng;
	c->sink = NULL;
	c->sink_ctx = NULL;
	c->rec = &rec;
	trace_start(c, org, dir, one);
	free(c);
	return rec.n;
}
