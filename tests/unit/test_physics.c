/*
 * Physics of the simulator's ray tracer (tests/sim/trace) against formulas
 * written out here, independently of the tracer's own helpers: undeviated
 * central ray, Snell exit directions through a sphere, Fresnel, total
 * internal reflection, Beer–Lambert through a slab, the law of reflection,
 * Lambert's cos / r^2, nested media, energy per ray, determinism.
 */
#include "tests/unit/check.h"

#include <stdint.h>

#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/ply.h"
#include "tests/sim/scene.h"
#include "tests/sim/trace.h"
#include "tests/sim/truth.h"

#define DEGR (3.14159265358979323846 / 180.0)

/* ---- independent formulas ---- */

/* Fresnel in the trigonometric form (Born & Wolf): Rs = sin^2(i-t)/sin^2(i+t), Rp = tan^2/tan^2. */
static double fresnel_trig(double ti, double n1, double n2)
{
	if (ti < 1e-12) {
		double r = (n1 - n2) / (n1 + n2);
		return r * r;
	}
	double st = n1 / n2 * sin(ti);
	if (st >= 1)
		return 1;
	double tt = asin(st);
	double rs = sin(ti - tt) / sin(ti + tt), rp = tan(ti - tt) / tan(ti + tt);
	return 0.5 * (rs * rs + rp * rp);
}

/* ---- fixtures ---- */

struct hits {
	int n;
	struct trace_hit h[4096];
};

static void collect(void *ctx, const struct trace_hit *hit)
{
	struct hits *hs = ctx;
	if (hs->n < 4096)
		hs->h[hs->n++] = *hit;
}

/* The simulator rig's monitors (as etc/rig-sim.json), lights given by the caller. */
static void make_rig(struct rig *rig, int n_mon)
{
	memset(rig, 0, sizeof(*rig));
	rig->n_monitors = (size_t)n_mon;
	struct rig_monitor *b = &rig->mon[RIG_BACK], *m = &rig->mon[RIG_BOTTOM];
	strcpy(b->name, "back");
	b->width_px = 960;
	b->height_px = 540;
	b->pitch_mm = 1.0;
	b->origin = v3(-480, 320, 390);
	b->u_axis = v3(1, 0, 0);
	b->v_axis = v3(0, 0, -1);
	strcpy(m->name, "bottom");
	m->width_px = 640;
	m->height_px = 360;
	m->pitch_mm = 0.75;
	m->origin = v3(-240, 135, 0);
	m->u_axis = v3(1, 0, 0);
	m->v_axis = v3(0, -1, 0);
	m->on_turntable = true;
	rig->light_arc_z0_mm = 0;
}

static void add_light(struct rig *rig, double el_deg, double az_deg, double dist, double radius,
		      double radiance)
{
	struct rig_light *l = &rig->light[rig->n_lights++];
	l->elevation_deg = el_deg;
	l->azimuth_deg = az_deg;
	l->distance_mm = dist;
	l->radius_mm = radius;
	l->radiance[0] = l->radiance[1] = l->radiance[2] = radiance;
}

static struct scene *load(const char *path)
{
	struct scene *s = NULL;
	struct vt_err err = { "" };
	if (scene_load(path, &s, &err)) {
		printf("  %s\n", err.msg);
		return NULL;
	}
	return s;
}

static struct trace_world *world(const struct scene *s, const struct rig *rig, double tt,
				 const struct vt_image *env, double min_w, int depth)
{
	static const double arc0 = 0;
	struct trace_setup st = { s, rig, tt, &arc0, rig && rig->n_lights ? 1 : 0, env, depth,
				  min_w, 0, false, false };
	struct trace_world *w = NULL;
	struct vt_err err = { "" };
	if (trace_world_new(&st, &w, &err))
		printf("  trace_world_new: %s\n", err.msg);
	return w;
}

static void write_text(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	if (!f)
		exit(2);
	fputs(text, f);
	fclose(f);
}

/* A box mesh [x0,x1]x[y0,y1]x[z0,z1] as PLY plus a one-object scene using it. */
static struct scene *box_scene(double x0, double x1, double y0, double y1, double z0, double z1,
			       const char *material)
{
	const char *dir = check_tmpdir();
	double v[24];
	for (int i = 0; i < 8; i++) {
		v[3 * i] = (i & 1) ? x1 : x0;
		v[3 * i + 1] = (i & 2) ? y1 : y0;
		v[3 * i + 2] = (i & 4) ? z1 : z0;
	}
	/* outward counter-clockwise faces */
	uint32_t t[36] = { 0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4,
			   2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5 };
	struct ply_mesh m = { 8, 12, v, t };
	char path[512], json[2048];
	snprintf(path, sizeof(path), "%s/box.ply", dir);
	if (ply_save(path, &m, true, NULL))
		return NULL;
	snprintf(json, sizeof(json),
		 "{\"name\": \"box\", \"objects\": [{\"name\": \"box\", \"shape\": "
		 "{\"type\": \"mesh\", \"ply\": \"box.ply\"}, \"material\": %s}]}", material);
	snprintf(path, sizeof(path), "%s/box.json", dir);
	write_text(path, json);
	return load(path);
}

/* ---- tests ---- */

static void test_center_ray_undeviated(void)
{
	struct scene *s = load("tests/sim/scenes/glass-sphere.json");
	struct rig rig;
	make_rig(&rig, 2);
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 7);
	for (int k = 0; k < 2 && s; k++) {
		double tt = k ? 37.5 : 0; /* the sphere is centred on the axis: any angle */
		struct trace_world *w = world(s, &rig, tt, NULL, 1e-13, 64);
		struct hits *hs = calloc(1, sizeof(*hs));
		trace_ray(w, v3(0, -650, 45), v3(0, 1, 0), one, &rng, collect, hs);
		double sum = 0;
		int nb = 0;
		for (int i = 0; i < hs->n; i++) {
			CHECK(hs->h[i].kind == TRACE_BACK);
			/* the back monitor at y = 320: x = 0 -> u = 480, z = 45 -> v = 390 - 45 */
			CHECK_NEAR(hs->h[i].u, 480, 1e-9);
			CHECK_NEAR(hs->h[i].v, 345, 1e-9);
			sum += hs->h[i].w[0];
			nb++;
		}
		CHECK(nb >= 2);
		/* forward: T^2 (1 + R^2 + R^4 + ...) = (1 - R) / (1 + R), R = 0.04 */
		CHECK_NEAR(sum, 0.96 / 1.04, 1e-10);
		free(hs);
		trace_world_free(w);
	}
	scene_free(s);
}

/* Exit direction of a ray refracted twice by a sphere: deviation 2 (ti - tt) towards the centre. */
static struct vec3 snell_sphere_exit(struct vec3 o, struct vec3 d, struct vec3 c, double R, double n,
				     double *T_total)
{
	struct vec3 oc = v3_sub(c, o);
	struct vec3 e = v3_sub(oc, v3_scale(d, v3_dot(oc, d)));
	double b = v3_len(e);
	double ti = asin(b / R), tt = asin(sin(ti) / n), dev = 2 * (ti - tt);
	struct vec3 eh = v3_scale(e, 1 / b);
	double T = 1 - fresnel_trig(ti, 1, n);
	*T_total = T * T; /* the inner angle is tt both times: same T by reciprocity */
	return v3_add(v3_scale(d, cos(dev)), v3_scale(eh, sin(dev)));
}

static void test_snell_exit_directions(void)
{
	struct scene *s = load("tests/sim/scenes/glass-sphere.json");
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	const double bs[] = { 0.5, 5, 17.3, 30, 36, 39.5 };
	struct rng rng;
	rng_seed(&rng, 3);
	if (!s)
		return;
	for (int k = 0; k < 2; k++) {
		double tt = k ? -71 : 0;
		struct trace_world *w = world(s, NULL, tt, &env, 1e-13, 64);
		for (size_t i = 0; i < sizeof(bs) / sizeof(bs[0]); i++) {
			/* an oblique ray whose line passes bs[i] from the centre (0, 0, 45) */
			struct vec3 d = v3_norm(v3(0.3, 1, -0.2)), c = v3(0, 0, 45);
			struct vec3 side = v3_norm(v3_cross(d, v3(0.2, 0.1, 1)));
			struct vec3 o = v3_add(v3_madd(c, d, -500), v3_scale(side, bs[i]));
			double T2;
			struct vec3 ex = snell_sphere_exit(o, d, c, 40, 1.5, &T2);
			/* the unsplit refract-refract path */
			struct trace_vertex v[8];
			int nv = trace_path(w, o, d, 0, v, 8);
			CHECK(nv == 3);
			if (nv == 3) {
				CHECK(v[0].object == 0 && v[1].object == 0 && v[2].object == -1);
				CHECK_NEAR(v[1].dir.x, ex.x, 1e-9);
				CHECK_NEAR(v[1].dir.y, ex.y, 1e-9);
				CHECK_NEAR(v[1].dir.z, ex.z, 1e-9);
				CHECK_NEAR(v[1].w[0], T2, 1e-10); /* grazing: R is steep in the angle */
				/* both vertices on the sphere */
				CHECK_NEAR(v3_len(v3_sub(v[0].p, c)), 40, 1e-9);
				CHECK_NEAR(v3_len(v3_sub(v[1].p, c)), 40, 1e-9);
			}
			/* the full split trace reports the same direction with weight T^2 */
			struct hits *hs = calloc(1, sizeof(*hs));
			trace_ray(w, o, d, one, &rng, collect, hs);
			int found = 0;
			for (int j = 0; j < hs->n; j++)
				if (hs->h[j].kind == TRACE_ENV && fabs(hs->h[j].w[0] - T2) < 1e-10 &&
				    v3_len(v3_sub(hs->h[j].dir, ex)) < 1e-9)
					found++;
			CHECK(found == 1);
			free(hs);
		}
		trace_world_free(w);
	}
	scene_free(s);
}

static void test_fresnel(void)
{
	struct scene *s = load("tests/sim/scenes/glass-sphere.json");
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 5);
	if (!s)
		return;
	struct trace_world *w = world(s, NULL, 0, &env, 1e-14, 200);
	struct trace_vertex v[8];
	/* normal incidence: R = ((1.5 - 1) / (1.5 + 1))^2 = 0.04 */
	int nv = trace_path(w, v3(0, -650, 45), v3(0, 1, 0), 1u, v, 8);
	CHECK(nv >= 1);
	CHECK_NEAR(v[0].w[0], 0.04, 1e-15);
	CHECK_NEAR(v[0].dir.y, -1, 1e-15);
	for (int a = 0; a <= 89; a += 4) {
		double ti = a * DEGR, b = 40 * sin(ti);
		struct vec3 o = v3(b, -650, 45), d = v3(0, 1, 0);
		double Rt, Tt;
		CHECK(trace_path(w, o, d, 1u, v, 2) >= 1);
		Rt = v[0].w[0];
		CHECK(trace_path(w, o, d, 0u, v, 2) >= 1);
		Tt = v[0].w[0];
		CHECK_NEAR(Rt, fresnel_trig(ti, 1, 1.5), 1e-12);
		CHECK_NEAR(Rt + Tt, 1, 1e-15);
		/* the whole split tree of a clear sphere loses nothing: sum of escapes = 1 */
		struct hits *hs = calloc(1, sizeof(*hs));
		trace_ray(w, o, d, one, &rng, collect, hs);
		double sum = 0;
		for (int j = 0; j < hs->n; j++)
			sum += hs->h[j].w[1];
		CHECK_NEAR(sum, 1, 1e-9);
		free(hs);
	}
	trace_world_free(w);
	scene_free(s);
}

static void test_total_internal_reflection(void)
{
	struct scene *s = box_scene(-50, 50, -50, 50, 0, 100, "{\"type\": \"dielectric\", \"ior\": 1.5}");
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 9);
	if (!s)
		return;
	struct trace_world *w = world(s, NULL, 0, &env, 1e-14, 40);
	/* inside the glass cube: 54.7 deg from every face normal > critical 41.8 deg: trapped */
	struct vec3 o = v3(3, -7, 41), d = v3_norm(v3(1, 1, 1));
	struct trace_vertex v[64];
	int nv = trace_path(w, o, d, 0, v, 64);
	CHECK(nv == 41); /* 40 vertices, all TIR, then the depth limit */
	struct vec3 din = d;
	for (int i = 0; i + 1 < nv; i++) {
		CHECK(v[i].tir);
		CHECK_NEAR(v[i].w[0], 1, 0);
		/* a face of the cube: the component along its normal flips, the rest stay */
		struct vec3 dout = v[i].dir;
		int flipped = (fabs(dout.x + din.x) < 1e-12) + (fabs(dout.y + din.y) < 1e-12) +
			      (fabs(dout.z + din.z) < 1e-12);
		CHECK(flipped == 1);
		CHECK_NEAR(fabs(dout.x), fabs(din.x), 1e-12);
		CHECK_NEAR(fabs(dout.y), fabs(din.y), 1e-12);
		CHECK_NEAR(fabs(dout.z), fabs(din.z), 1e-12);
		din = dout;
	}
	struct hits *hs = calloc(1, sizeof(*hs));
	trace_ray(w, o, d, one, &rng, collect, hs);
	CHECK(hs->n == 0);
	/* 1 degree inside the critical angle onto the top face: it gets out, Snell holds */
	double tc = asin(1 / 1.5), ti = tc - 1 * DEGR;
	d = v3(sin(ti), 0, cos(ti));
	nv = trace_path(w, v3(0, 0, 50), d, 0, v, 8);
	CHECK(nv == 2 && !v[0].tir);
	CHECK_NEAR(v[0].dir.x, 1.5 * sin(ti), 1e-12);
	CHECK_NEAR(v[0].w[0], 1 - fresnel_trig(ti, 1.5, 1), 1e-12);
	/* and 1 degree past it, total reflection */
	ti = tc + 1 * DEGR;
	nv = trace_path(w, v3(0, 0, 50), v3(sin(ti), 0, cos(ti)), 0, v, 2);
	CHECK(nv >= 1 && v[0].tir);
	CHECK_NEAR(v[0].dir.z, -cos(ti), 1e-12);
	free(hs);
	trace_world_free(w);
	scene_free(s);
}

static void test_beer_lambert_slab(void)
{
	const double a[3] = { 0.01, 0.03, 0.1 }, thick = 10, n = 1.5;
	struct scene *s = box_scene(-200, 200, -200, 200, 20, 20 + thick,
				    "{\"type\": \"dielectric\", \"ior\": 1.5, "
				    "\"absorption\": [0.01, 0.03, 0.1]}");
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 11);
	if (!s)
		return;
	struct trace_world *w = world(s, NULL, 0, &env, 1e-15, 100);
	for (int deg = 0; deg <= 60; deg += 30) {
		double ti = deg * DEGR, tt = asin(sin(ti) / n), len = thick / cos(tt);
		double R = fresnel_trig(ti, 1, n), T = 1 - R;
		struct vec3 d = v3(sin(ti), 0, -cos(ti));
		struct hits *hs = calloc(1, sizeof(*hs));
		trace_ray(w, v3(-30 * sin(ti), 0, 100), d, one, &rng, collect, hs);
		double fw[3] = { 0, 0, 0 };
		for (int j = 0; j < hs->n; j++)
			if (v3_dot(hs->h[j].dir, d) > 1 - 1e-12)
				for (int c = 0; c < 3; c++)
					fw[c] += hs->h[j].w[c];
		for (int c = 0; c < 3; c++) {
			double e = exp(-a[c] * len);
			/* T e^-ad through, plus the inter-reflections T^2 R^2k e^-(2k+1)ad */
			double expect = T * T * e / (1 - R * R * e * e);
			CHECK_NEAR(fw[c], expect, 1e-10);
			if (c == 2)
				CHECK(fw[c] < 0.5 * fw[0]); /* the attenuation really differs per channel */
		}
		free(hs);
	}
	trace_world_free(w);
	scene_free(s);
}

static void test_mirror_reflection_law(void)
{
	struct scene *s = load("tests/sim/scenes/mirror-ball.json");
	struct rig rig;
	make_rig(&rig, 2);
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 13);
	if (!s)
		return;
	struct trace_world *w = world(s, &rig, 12, NULL, 0, 0);
	struct vec3 c = v3(0, 0, 45);
	for (int i = 0; i < 40; i++) {
		double b = 39.9 * i / 40.0, ph = i * 0.7;
		struct vec3 d = v3_norm(v3(0.1 * sin(i), 1, 0.05 * cos(i)));
		struct vec3 side = v3_norm(v3_cross(d, v3(cos(ph), 0, sin(ph))));
		struct vec3 o = v3_add(v3_madd(c, d, -600), v3_scale(side, b));
		struct trace_vertex v[4];
		int nv = trace_path(w, o, d, 0, v, 4);
		CHECK(nv == 2);
		if (nv != 2)
			continue;
		struct vec3 nrm = v3_scale(v3_sub(v[0].p, c), 1 / 40.0);
		CHECK_NEAR(v3_len(v3_sub(v[0].p, c)), 40, 1e-9);
		/* angle of incidence = angle of reflection, in the plane of incidence */
		CHECK_NEAR(v3_dot(v[0].dir, nrm), -v3_dot(d, nrm), 1e-12);
		CHECK_NEAR(v3_dot(v[0].dir, v3_cross(d, nrm)), 0, 1e-12);
		CHECK_NEAR(v[0].w[0], 0.9, 1e-15);
		CHECK_NEAR(v[0].w[2], 0.85, 1e-15);
		/* where the reflected ray meets the back monitor (y = 320), independently */
		if (v[0].dir.y > 0) {
			double t = (320 - v[0].p.y) / v[0].dir.y;
			struct vec3 q = v3_madd(v[0].p, v[0].dir, t);
			double u = q.x + 480, vv = 390 - q.z;
			if (u > 0 && u < 960 && vv > 0 && vv < 540) {
				struct hits *hs = calloc(1, sizeof(*hs));
				trace_ray(w, o, d, one, &rng, collect, hs);
				CHECK(hs->n == 1 && hs->h[0].kind == TRACE_BACK);
				if (hs->n == 1) {
					CHECK_NEAR(hs->h[0].u, u, 1e-7);
					CHECK_NEAR(hs->h[0].v, vv, 1e-7);
				}
				free(hs);
			}
		}
	}
	trace_world_free(w);
	/* a light sphere behind the camera, seen in the ball along the central ray */
	add_light(&rig, 0, -90, 800, 5, 500);
	rig.light_arc_z0_mm = 45;
	double arc = 0;
	struct trace_setup st = { s, &rig, 0, &arc, 1, NULL, 0, 0, 0, false, false };
	CHECK_OK(trace_world_new(&st, &w, NULL));
	struct hits *hs = calloc(1, sizeof(*hs));
	trace_ray(w, v3(0, -650, 45), v3(0, 1, 0), one, &rng, collect, hs);
	CHECK(hs->n == 1 && hs->h[0].kind == TRACE_LIGHT && hs->h[0].light_slot == 0);
	if (hs->n == 1) {
		CHECK_NEAR(hs->h[0].w[0], 0.9 * 500, 1e-9);
		CHECK_NEAR(hs->h[0].w[2], 0.85 * 500, 1e-9);
	}
	/* and directly, without the ball in the way */
	hs->n = 0;
	trace_ray(w, v3(0, -650, 45), v3(0, -1, 0), one, &rng, collect, hs);
	CHECK(hs->n == 1 && hs->h[0].kind == TRACE_LIGHT && fabs(hs->h[0].w[1] - 500) < 1e-9);
	free(hs);
	trace_world_free(w);
	scene_free(s);
}

static void test_lambert_cos_over_r2(void)
{
	struct scene *s = box_scene(-300, 300, -300, 300, -2, 0,
				    "{\"type\": \"diffuse\", \"albedo\": [0.5, 0.6, 0.7]}");
	const double cases[][2] = { { 0, 300 }, { 30, 300 }, { 60, 300 }, { 0, 600 }, { 45, 450 }, { 75, 250 } };
	const double L = 1000, rl = 1.0, alb[3] = { 0.5, 0.6, 0.7 };
	static const double one[3] = { 1, 1, 1 };
	double e0 = 0;
	if (!s)
		return;
	for (size_t k = 0; k < sizeof(cases) / sizeof(cases[0]); k++) {
		double th = cases[k][0], r = cases[k][1];
		struct rig rig;
		make_rig(&rig, 1);
		add_light(&rig, 90 - th, 0, r, rl, L);
		struct trace_setup st = { s, &rig, 0, (double[]){ 0 }, 1, NULL, 8, 0, 8, false, false };
		struct trace_world *w = NULL;
		CHECK_OK(trace_world_new(&st, &w, NULL));
		struct rng rng;
		rng_seed(&rng, 100 + k);
		double sum[3] = { 0, 0, 0 };
		int nrays = 400;
		for (int i = 0; i < nrays; i++) {
			struct hits *hs = calloc(1, sizeof(*hs));
			/* from the camera side to the plane's origin */
			trace_ray(w, v3(0, -300, 300), v3_norm(v3(0, 300, -300)), one, &rng, collect, hs);
			for (int j = 0; j < hs->n; j++)
				if (hs->h[j].kind == TRACE_LIGHT)
					for (int c = 0; c < 3; c++)
						sum[c] += hs->h[j].w[c] / nrays;
			free(hs);
		}
		/* radiance = albedo / pi * E, E = pi L (rl / r)^2 cos(theta) for a sphere above the horizon */
		for (int c = 0; c < 3; c++)
			CHECK_NEAR(sum[c], alb[c] * L * rl * rl / (r * r) * cos(th * DEGR),
				   2e-3 * sum[c] + 1e-12);
		if (k == 0)
			e0 = sum[0];
		else
			CHECK_NEAR(sum[0] / e0, cos(th * DEGR) * 300.0 * 300.0 / (r * r), 3e-3);
		trace_world_free(w);
	}
	scene_free(s);
}

static void test_nested_media_beer(void)
{
	struct scene *s = load("tests/sim/scenes/beer.json");
	struct vt_image env = { 4, 2, 3, NULL };
	if (!s)
		return;
	struct trace_world *w = world(s, NULL, 0, &env, 1e-14, 64);
	/* a horizontal ray through the axis at z = 50, well below the foam */
	struct trace_vertex v[16];
	int nv = trace_path(w, v3(-200, 0, 50), v3(1, 0, 0), 0, v, 16);
	/* air->glass, glass->beer (no air gap), beer->glass, glass->air, end */
	CHECK(nv == 5);
	if (nv != 5) {
		trace_world_free(w);
		scene_free(s);
		return;
	}
	/* on the walls: outer r = 31 + 4 z / 125, inner 2 mm less (the ray tilts a little in z) */
	CHECK_NEAR(v[0].p.x, -(31 + 4 * 50 / 125.0), 1e-9);
	CHECK_NEAR(v[1].p.x, -(29 + 4 * v[1].p.z / 125.0), 1e-9);
	CHECK_NEAR(v[2].p.x, 29 + 4 * v[2].p.z / 125.0, 1e-9);
	CHECK_NEAR(v[3].p.x, 31 + 4 * v[3].p.z / 125.0, 1e-9);
	for (int i = 0; i < 4; i++)
		CHECK_NEAR(v[i].p.y, 0, 1e-12);
	/* the tapered wall's outward normal at the left side: (-1, 0, -4/125) normalised */
	struct vec3 nl = v3_norm(v3(-1, 0, -4 / 125.0));
	double ti0 = acos(-v3_dot(v3(1, 0, 0), nl));
	/* glass -> beer: Snell with 1.5 / 1.33 in the plane of incidence */
	struct vec3 d1 = v[0].dir, d2 = v[1].dir;
	double s1 = v3_len(v3_cross(d1, nl)), s2 = v3_len(v3_cross(d2, nl));
	CHECK_NEAR(1.5 * s1, 1.33 * s2, 1e-12);
	CHECK_NEAR(1.0 * sin(ti0), 1.5 * s1, 1e-12);
	double t1 = 1 - fresnel_trig(ti0, 1, 1.5);
	double t2 = 1 - fresnel_trig(asin(s1), 1.5, 1.33);
	CHECK_NEAR(v[0].w[0], t1, 1e-12);
	CHECK_NEAR(v[1].w[0] / v[0].w[0], t2 * exp(-0.0004 * v3_len(v3_sub(v[1].p, v[0].p))), 1e-12);
	/* amber: across ~2 ri of beer, blue loses far more than red */
	double lb = v3_len(v3_sub(v[2].p, v[1].p));
	CHECK_NEAR(v[2].w[2] / v[1].w[2] / (v[2].w[0] / v[1].w[0]), exp(-(0.06 - 0.009) * lb), 1e-9);
	trace_world_free(w);
	scene_free(s);
}

/*
 * Thin walls without acne: rays through the wine glass's 1 mm bowl never hit
 * the surface they leave (consecutive vertices are at least a wall's width
 * apart, near-grazing aside) and, the glass being nearly clear, lose almost no
 * energy in the environment map: a self-hit would corrupt the media and drop
 * the branch.
 */
static void sum_sink(void *ctx, const struct trace_hit *hit)
{
	*(double *)ctx += hit->w[1];
}

static void test_thin_walls_no_acne(void)
{
	struct scene *s = load("tests/sim/scenes/wine-glass.json");
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 21);
	if (!s)
		return;
	struct trace_world *w = world(s, NULL, 0, &env, 1e-7, 64);
	double worst = 1, mean = 0, closest = 1e9;
	int n = 0, lossy = 0;
	for (int i = 0; i < 1500; i++) {
		double el = (-5 + 60 * rng_uniform(&rng)) * DEGR;
		struct vec3 o = v3(0, -650 * cos(el), 70 + 650 * sin(el));
		struct vec3 tgt = v3(-30 + 60 * rng_uniform(&rng), -20 + 40 * rng_uniform(&rng),
				     95 + 50 * rng_uniform(&rng));
		struct vec3 d = v3_norm(v3_sub(tgt, o));
		if (!trace_hits_object(w, o, d))
			continue;
		double sum = 0;
		trace_ray(w, o, d, one, &rng, sum_sink, &sum);
		worst = fmin(worst, sum);
		mean += sum;
		lossy += sum < 0.99;
		struct trace_vertex v[64];
		int nv = trace_path(w, o, d, 0, v, 64);
		for (int j = 0; j + 2 < nv; j++)
			closest = fmin(closest, v3_len(v3_sub(v[j + 1].p, v[j].p)));
		n++;
	}
	mean /= n > 0 ? n : 1;
	printf("  %d rays through the bowl: energy kept mean %.6f, least %.6f, %d below 0.99; "
	       "closest vertices %.3g mm\n", n, mean, worst, lossy, closest);
	CHECK(n > 500);
	CHECK(closest > 0.5); /* the walls are 1 mm */
	/*
	 * Losses: absorption 0.0004/mm, the cut-off, and light caught by total internal
	 * reflection in the wall (a light guide from the rim down to the stem) until the
	 * depth limit: a few rim rays only. Acne would lose energy on many rays.
	 */
	CHECK(mean > 0.995);
	CHECK(lossy <= n / 100);
	CHECK(worst <= 1 + 1e-9);
	trace_world_free(w);
	scene_free(s);
}

static const char *const all_scenes[] = { "glass-sphere", "mirror-ball", "wine-glass",
					  "beer", "mug", "frosted" };

/* Sums over every sink() call of one ray (no buffer to overflow). */
struct esum {
	double emit[3];         /* monitors and environment */
	bool bad;               /* a negative, NaN or out-of-monitor report */
	long lights;
};

static void esum_sink(void *ctx, const struct trace_hit *h)
{
	struct esum *e = ctx;
	for (int c = 0; c < 3; c++) {
		if (!(h->w[c] >= 0 && isfinite(h->w[c])))
			e->bad = true;
		if (h->kind != TRACE_LIGHT)
			e->emit[c] += h->w[c];
	}
	if (h->kind == TRACE_LIGHT)
		e->lights++;
	if (h->kind == TRACE_BACK && !(h->u >= 0 && h->u < 960 && h->v >= 0 && h->v < 540))
		e->bad = true;
	if (h->kind == TRACE_BOTTOM && !(h->u >= 0 && h->u < 640 && h->v >= 0 && h->v < 360))
		e->bad = true;
}

/* No ray of a non-emissive scene carries more than its own weight to the monitors. */
static void test_energy_per_ray(void)
{
	struct rig rig;
	make_rig(&rig, 2);
	add_light(&rig, 15, 150, 700, 15, 800);
	add_light(&rig, 55, 150, 700, 15, 800);
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	for (size_t k = 0; k < sizeof(all_scenes) / sizeof(all_scenes[0]); k++) {
		char path[256];
		snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", all_scenes[k]);
		struct scene *s = load(path);
		CHECK(s != NULL);
		if (!s)
			continue;
		struct trace_world *w = world(s, &rig, 20, NULL, 0, 0);
		struct trace_world *we = world(s, NULL, 20, &env, 0, 0);
		struct rng rng;
		rng_seed(&rng, 1000 + k);
		double worst = 0, worst_env = 0;
		long hit_any = 0, lights = 0, n_on = 0;
		bool bad = false;
		for (int i = 0; i < 1500; i++) {
			double el = (-10 + 70 * rng_uniform(&rng)) * DEGR;
			struct vec3 o = v3(0, -650 * cos(el), 70 + 650 * sin(el));
			struct vec3 tgt = v3(-50 + 100 * rng_uniform(&rng), -50 + 100 * rng_uniform(&rng),
					     160 * rng_uniform(&rng));
			struct vec3 d = v3_norm(v3_sub(tgt, o));
			bool on = trace_hits_object(w, o, d);
			n_on += on;
			for (int pass = 0; pass < 2; pass++) {
				struct esum e = { { 0, 0, 0 }, false, 0 };
				trace_ray(pass ? we : w, o, d, one, &rng, esum_sink, &e);
				double m = fmax(e.emit[0], fmax(e.emit[1], e.emit[2]));
				if (!on)
					continue; /* straight to a monitor: exactly 1 */
				if (pass)
					worst_env = fmax(worst_env, m);
				else
					worst = fmax(worst, m);
				hit_any += m > 0;
				bad |= e.bad;
				lights += e.lights;
			}
		}
		printf("  %s: %ld rays on the object: worst monitor weight per ray %.9f, envmap %.9f; "
		       "%ld light reports\n", all_scenes[k], n_on, worst, worst_env, lights);
		CHECK(worst <= 1 + 1e-9);
		CHECK(worst_env <= 1 + 1e-9);
		CHECK(!bad);
		CHECK(n_on > 300 && hit_any > 100);
		trace_world_free(w);
		trace_world_free(we);
		scene_free(s);
	}
}

static void test_determinism(void)
{
	struct rig rig;
	make_rig(&rig, 2);
	add_light(&rig, 35, 150, 700, 15, 800);
	static const double one[3] = { 1, 1, 1 };
	const char *names[] = { "frosted", "mug", "beer" };
	for (int k = 0; k < 3; k++) {
		char path[256];
		snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", names[k]);
		struct scene *s = load(path);
		if (!s)
			continue;
		struct trace_world *w = world(s, &rig, 5, NULL, 0, 0);
		struct hits *a = calloc(1, sizeof(*a)), *b = calloc(1, sizeof(*b)), *c = calloc(1, sizeof(*c));
		bool same = true, differs = false;
		for (int i = 0; i < 200; i++) {
			struct vec3 o = v3(0, -650, 70), d = v3_norm(v3(-30 + 0.3 * i, 650, -20 + 0.1 * i));
			struct rng r1, r2, r3;
			rng_seed(&r1, 77 + i);
			rng_seed(&r2, 77 + i);
			rng_seed(&r3, 5077 + i);
			a->n = b->n = c->n = 0;
			trace_ray(w, o, d, one, &r1, collect, a);
			trace_ray(w, o, d, one, &r2, collect, b);
			trace_ray(w, o, d, one, &r3, collect, c);
			if (a->n != b->n || memcmp(a->h, b->h, (size_t)a->n * sizeof(a->h[0])))
				same = false;
			if (a->n != c->n || memcmp(a->h, c->h, (size_t)a->n * sizeof(a->h[0])))
				differs = true;
		}
		CHECK(same);
		if (k < 2)
			CHECK(differs); /* rough and diffuse lobes are really sampled */
		free(a);
		free(b);
		free(c);
		trace_world_free(w);
		scene_free(s);
	}
}

static void test_hits_object(void)
{
	struct scene *s = load("tests/sim/scenes/glass-sphere.json");
	struct rig rig;
	make_rig(&rig, 2);
	if (!s)
		return;
	struct trace_world *w = world(s, &rig, 33, NULL, 0, 0);
	for (int i = 0; i <= 100; i++) {
		double b = 38 + 4 * i / 100.0;
		if (fabs(b - 40) < 1e-6)
			continue;
		CHECK(trace_hits_object(w, v3(b, -650, 45), v3(0, 1, 0)) == (b < 40));
		CHECK(trace_hits_object(w, v3(0, -650, 45 + b), v3(0, 1, 0)) == (b < 40));
	}
	CHECK(!trace_hits_object(w, v3(0, -650, 45), v3(0, -1, 0)));
	trace_world_free(w);
	/* an object-free world hits nothing */
	struct trace_setup st = { NULL, &rig, 0, NULL, 0, NULL, 0, 0, 0, false, false };
	CHECK_OK(trace_world_new(&st, &w, NULL));
	CHECK(!trace_hits_object(w, v3(0, -650, 45), v3(0, 1, 0)));
	struct hits *hs = calloc(1, sizeof(*hs));
	struct rng rng;
	rng_seed(&rng, 1);
	trace_ray(w, v3(0, -650, 45), v3(0, 1, 0), (double[]){ 1, 1, 1 }, &rng, collect, hs);
	CHECK(hs->n == 1 && hs->h[0].kind == TRACE_BACK && fabs(hs->h[0].w[0] - 1) < 1e-15);
	trace_world_free(w);
	/*
	 * The bottom monitor turns with the turntable: at 90 degrees the lab point
	 * (10, 20, 0) is the turntable point Rz(-90) (10, 20) = (20, -10), which at
	 * angle 0 is pixel ((20 + 240) / 0.75, (135 + 10) / 0.75).
	 */
	st.turntable_deg = 90;
	CHECK_OK(trace_world_new(&st, &w, NULL));
	hs->n = 0;
	trace_ray(w, v3(10, 20, 100), v3(0, 0, -1), (double[]){ 1, 1, 1 }, &rng, collect, hs);
	CHECK(hs->n == 1 && hs->h[0].kind == TRACE_BOTTOM);
	CHECK_NEAR(hs->h[0].u, 260 / 0.75, 1e-9);
	CHECK_NEAR(hs->h[0].v, 145 / 0.75, 1e-9);
	/* from below, the back of the panel is felt */
	hs->n = 0;
	trace_ray(w, v3(10, 20, -100), v3(0, 0, 1), (double[]){ 1, 1, 1 }, &rng, collect, hs);
	CHECK(hs->n == 0);
	free(hs);
	trace_world_free(w);
	scene_free(s);
}

/*
 * Rough glass (GGX alpha 0.25, the frosted scene) scatters a lobe around the
 * smooth refraction direction: wide (degrees to tens of degrees) but centred,
 * and never creates energy. It loses some: the single-scattering microfacet
 * model (Walter et al. 2007) drops light that would scatter more than once
 * on the microsurface, about 1 % entering and 7 % leaving glass at normal
 * incidence for alpha 0.25, so about 9 % through the sphere.
 */
static void test_rough_glass_lobe(void)
{
	struct scene *s = load("tests/sim/scenes/frosted.json");
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 31);
	if (!s)
		return;
	struct trace_world *w = world(s, NULL, 0, &env, 0, 64);
	/* through the centre: the smooth sphere would send it straight on */
	double energy = 0, mean_cos = 0, wsum = 0;
	int n = 4000;
	struct hits *hs = calloc(1, sizeof(*hs));
	for (int i = 0; i < n; i++) {
		hs->n = 0;
		trace_ray(w, v3(0, -650, 45), v3(0, 1, 0), one, &rng, collect, hs);
		for (int j = 0; j < hs->n; j++) {
			energy += hs->h[j].w[0] / n;
			if (hs->h[j].dir.y > 0) {
				mean_cos += hs->h[j].w[0] * hs->h[j].dir.y;
				wsum += hs->h[j].w[0];
			}
		}
	}
	mean_cos /= wsum;
	double spread = acos(mean_cos) / DEGR;
	printf("  frosted: energy %.4f, forward lobe mean angle %.1f deg\n", energy, spread);
	CHECK(energy > 0.87 && energy < 0.95);
	CHECK(spread > 5 && spread < 45);
	free(hs);
	trace_world_free(w);
	scene_free(s);
}

/* A glossy coat over a black base reflects exactly the dielectric Fresnel fraction. */
static void test_glossy_coat_fresnel(void)
{
	struct scene *s = box_scene(-300, 300, -300, 300, -2, 0,
				    "{\"type\": \"diffuse\", \"albedo\": [0, 0, 0], \"coat_ior\": 1.5, "
				    "\"coat_roughness\": 0.02}");
	struct vt_image env = { 4, 2, 3, NULL };
	static const double one[3] = { 1, 1, 1 };
	struct rng rng;
	rng_seed(&rng, 41);
	if (!s)
		return;
	struct trace_world *w = world(s, NULL, 0, &env, 0, 16);
	for (int deg = 0; deg <= 60; deg += 30) {
		double ti = deg * DEGR, e = 0;
		int n = 20000;
		struct hits *hs = calloc(1, sizeof(*hs));
		for (int i = 0; i < n; i++) {
			hs->n = 0;
			trace_ray(w, v3(0, -100 * sin(ti), 100 * cos(ti)), v3(0, sin(ti), -cos(ti)), one, &rng,
				  collect, hs);
			for (int j = 0; j < hs->n; j++)
				e += hs->h[j].w[0] / n;
		}
		/* nearly smooth coat: a Bernoulli(F) estimate, 4 sigma */
		double F = fresnel_trig(ti, 1, 1.5), sig = sqrt(F * (1 - F) / n);
		CHECK_NEAR(e, F, 4 * sig + 2e-3 * F);
		free(hs);
	}
	trace_world_free(w);
	scene_free(s);
}

/* Per ray: the light weight reaching the camera, and a hash of every other hit. */
struct lsum {
	double light;
	uint64_t other;
};

static void lsum_sink(void *ctx, const struct trace_hit *h)
{
	struct lsum *a = ctx;
	if (h->kind == TRACE_LIGHT) {
		a->light += h->w[0];
		return;
	}
	uint64_t b[5];
	memcpy(&b[0], &h->u, 8);
	memcpy(&b[1], &h->v, 8);
	memcpy(&b[2], &h->w[0], 8);
	memcpy(&b[3], &h->w[2], 8);
	b[4] = (uint64_t)h->kind;
	for (int i = 0; i < 5; i++)
		a->other = rng_hash(a->other, b[i]);
}

/* Mean and variance of the per-ray light weight, rays from cam through a disc around target. */
static void light_stats(const struct scene *s, const struct rig *rig, bool bsdf_only, struct vec3 cam,
			struct vec3 target, double radius, int n, double *mean, double *var,
			uint64_t *other)
{
	static const double one[3] = { 1, 1, 1 }, arc0 = 0;
	struct trace_setup st = { s, rig, 0, &arc0, 1, NULL, 0, 0, 0, bsdf_only, false };
	struct trace_world *w = NULL;
	struct vec3 t, b, ax = v3_norm(v3_sub(target, cam));
	struct lsum a = { 0, 0 };
	struct rng rng;
	double s1 = 0, s2 = 0;

	*mean = *var = 0;
	if (trace_world_new(&st, &w, NULL))
		return;
	v3_basis(ax, &t, &b);
	rng_seed(&rng, 77);
	for (int i = 0; i < n; i++) {
		double r = radius * sqrt(rng_uniform(&rng)), ph = 2 * VT_PI * rng_uniform(&rng);
		struct vec3 p = v3_add(target, v3_add(v3_scale(t, r * cos(ph)), v3_scale(b, r * sin(ph))));
		a.light = 0;
		trace_ray(w, cam, v3_norm(v3_sub(p, cam)), one, &rng, lsum_sink, &a);
		s1 += a.light;
		s2 += a.light * a.light;
	}
	*mean = s1 / n;
	*var = s2 / n - *mean * *mean;
	*other = a.other;
	trace_world_free(w);
}

/*
 * Light through and off frosted glass, and off a rough coat: the light
 * samples at rough vertices (combined with the GGX sampling by MIS) give the
 * same mean as GGX sampling alone, with far less variance; and the other hits
 * of every ray (monitors) stay bit-identical, since the light samples draw
 * from a stream of their own.
 */
static void test_rough_lights_mis(void)
{
	struct scene *frosted = load("tests/sim/scenes/frosted.json");
	struct scene *coat = box_scene(-300, 300, -300, 300, -2, 0,
				       "{\"type\": \"diffuse\", \"albedo\": [0, 0, 0], \"coat_ior\": 1.5, "
				       "\"coat_roughness\": 0.2}");
	struct rig rig, rig_mon;
	const int n = 50000;
	if (!frosted || !coat)
		return;
	make_rig(&rig, 0);
	add_light(&rig, 15, 150, 700, 15, 1);
	rig.light_arc_z0_mm = 45;
	struct vec3 c0 = v3(0, 0, 45), L = rig_light_position(&rig, 0, 0);
	struct vec3 u = v3_norm(v3_sub(L, c0));
	/* a view at 90 degrees to the light, aimed at the highlight (normal halfway) */
	struct vec3 vc = v3_norm(v3_cross(u, v3(0, 0, 1))), nh = v3_norm(v3_add(u, vc));
	struct {
		const char *name;
		const struct scene *s;
		struct vec3 cam, target;
		double radius;
	} cases[3] = {
		{ "frosted, light behind", frosted, v3_madd(c0, u, -650), c0, 40 },
		{ "frosted, highlight", frosted, v3_madd(c0, vc, 650), v3_madd(c0, nh, 40), 10 },
		{ "rough coat, mirror view", coat, v3(0, 0, 0), v3(0, 0, 0), 20 },
	};
	/* the coat plane z = 0: the camera at the light's mirror image */
	struct rig rig_c = rig;
	rig_c.light_arc_z0_mm = 0;
	struct vec3 Lc = rig_light_position(&rig_c, 0, 0);
	cases[2].cam = v3_scale(v3(-Lc.x, -Lc.y, Lc.z), 650.0 / v3_len(Lc));
	for (int k = 0; k < 3; k++) {
		const struct rig *rg = k == 2 ? &rig_c : &rig;
		double m1, v1, m2, v2;
		uint64_t o1, o2;
		light_stats(cases[k].s, rg, false, cases[k].cam, cases[k].target, cases[k].radius, n, &m1,
			    &v1, &o1);
		light_stats(cases[k].s, rg, true, cases[k].cam, cases[k].target, cases[k].radius, n, &m2,
			    &v2, &o2);
		double sig = sqrt(v1 / n + v2 / n);
		printf("  %s: light weight per ray %.4g (MIS) / %.4g (GGX only), %.1f sigma; "
		       "variance %.3g / %.3g (x%.0f)\n",
		       cases[k].name, m1, m2, fabs(m1 - m2) / sig, v1, v2, v2 / v1);
		CHECK(m2 > 0 && fabs(m1 - m2) < 4 * sig);
		CHECK(v1 > 0 && v2 / v1 > 10);
	}
	/* monitors too: their hits do not move when the light sampling changes */
	make_rig(&rig_mon, 2);
	add_light(&rig_mon, 15, 150, 700, 15, 1);
	rig_mon.light_arc_z0_mm = 45;
	double m1, v1, m2, v2;
	uint64_t o1, o2;
	light_stats(frosted, &rig_mon, false, v3(0, -650, 45), c0, 40, 2000, &m1, &v1, &o1);
	light_stats(frosted, &rig_mon, true, v3(0, -650, 45), c0, 40, 2000, &m2, &v2, &o2);
	CHECK(o1 == o2 && o1 != 0);
	CHECK(m1 != m2);
	scene_free(frosted);
	scene_free(coat);
}

/*
 * A diffuse surface lit through a thin smooth wall (trace.c: the beer's foam
 * behind the tumbler's 2 mm glass): the light samples through the wall give
 * the light the cosine-sampled rays find on their own (same mean within 4
 * sigma), with far less variance; and where the light is seen through the
 * wall by the camera's own refracted rays only (the liquid, no diffuse
 * vertex) nothing changes.
 */
static void test_thin_wall_lights(void)
{
	struct scene *beer = load("tests/sim/scenes/beer.json");
	struct rig rig;
	if (!beer)
		return;
	/* a large lamp, so the cosine rays alone converge: 20, 50 and 75 deg off the foam's
	 * normal (facing the camera, -y); at 75 deg the wall (2 mm) is crossed along 6 mm of a
	 * curved shell, no thin wall: the cosine rays alone, unbiased (a straight shadow ray
	 * there gave twice the light) */
	static const double az[3] = { 250, 210, 195 };
	static const int rays[3] = { 10000, 20000, 40000 }; /* the last: to see a 2x bias */
	for (int k = 0; k < 3; k++) {
		int n = rays[k];
		make_rig(&rig, 0);
		add_light(&rig, 20, az[k], 700, 50, 1);
		rig.light_arc_z0_mm = 100;
		/* the foam's side (z 95 .. 110, r 32) seen through the wall, from the front (-y) */
		double m1, v1, m2, v2;
		uint64_t o1, o2;
		light_stats(beer, &rig, false, v3(0, -650, 103), v3(0, -32, 103), 8, n, &m1, &v1, &o1);
		light_stats(beer, &rig, true, v3(0, -650, 103), v3(0, -32, 103), 8, n, &m2, &v2, &o2);
		double sig = sqrt(v1 / n + v2 / n);
		printf("  foam through the wall, light at azimuth %.0f deg: light weight per ray %.4g "
		       "(thin-wall samples) / %.4g (cosine rays only), %.1f sigma; variance %.3g / %.3g "
		       "(x%.0f)\n",
		       az[k], m1, m2, fabs(m1 - m2) / sig, v1, v2, v1 > 0 ? v2 / v1 : 0);
		CHECK(m2 > 0 && fabs(m1 - m2) < 4 * sig);
		if (k == 0)
			CHECK(v1 > 0 && v2 / v1 > 100);
	}
	scene_free(beer);
}

/* The lat-long convention of trace.h: u = (atan2(y, x) + pi) / 2 pi, v = acos(z) / pi. */
/* The radiance the truth sums for one ray (truth.c): each map hit's weight x the map there. */
struct env_sum {
	const struct vt_image *env;
	double y;
};

static void env_sink(void *ctx, const struct trace_hit *h)
{
	struct env_sum *e = ctx;
	double rgb[3];
	if (h->kind != TRACE_ENV)
		return;
	truth_envmap_lookup(e->env, h->dir, rgb);
	e->y += h->w[1] * rgb[1];
}

static double env_radiance(const struct scene *s, const struct vt_image *env, bool bsdf_only, struct vec3 at,
			   struct vec3 from, int n)
{
	struct trace_setup st = { .scene = s, .envmap = env, .env_by_bsdf_only = bsdf_only };
	struct trace_world *w = NULL;
	struct vt_err err = { "" };
	static const double one[3] = { 1, 1, 1 };
	struct env_sum e = { env, 0 };
	struct rng rng;
	if (trace_world_new(&st, &w, &err)) {
		printf("  trace_world_new: %s\n", err.msg);
		return NAN;
	}
	rng_seed(&rng, 11);
	for (int i = 0; i < n; i++)
		trace_ray(w, v3_madd(at, from, 500), v3_neg(from), one, &rng, env_sink, &e);
	trace_world_free(w);
	return e.y / n;
}

/*
 * The map's light samples at diffuse vertices (trace.c nee_env): a white
 * diffuse sphere (albedo 0.8) under a sun 3 deg in radius holding irradiance 10
 * looks, where it faces the sun, rho E / pi from 1024 rays (64 cosine rays
 * alone find the sun about once in 400 rays: far off); in a uniform map of 1
 * it is 0.8 either way (the two estimators' weights sum to one).
 */
static void test_env_light_samples(void)
{
	struct scene *s = load("tests/sim/scenes/glass-sphere.json");
	struct vt_image env = { 0 };
	if (!s)
		return;
	s->obj[0].mat.kind = SCENE_DIFFUSE;
	for (int c = 0; c < 3; c++)
		s->obj[0].mat.albedo[c] = 0.8;
	CHECK_OK(img_alloc(&env, 256, 128, 3, NULL));
	struct vec3 sun = v3(cos(40 * VT_PI / 180) * cos(0.5), cos(40 * VT_PI / 180) * sin(0.5), sin(40 * VT_PI / 180));
	double om = 0;
	for (int pass = 0; pass < 2; pass++)
		for (size_t y = 0; y < 128; y++)
			for (size_t x = 0; x < 256; x++) {
				double po = ((double)y + 0.5) / 128 * VT_PI, az = ((double)x + 0.5) / 256 * 2 * VT_PI - VT_PI;
				struct vec3 d = v3(sin(po) * cos(az), sin(po) * sin(az), cos(po));
				if (v3_dot(d, sun) < cos(3 * VT_PI / 180))
					continue;
				if (!pass)
					om += (2 * VT_PI / 256) * (VT_PI / 128) * sin(po);
				else
					for (int c = 0; c < 3; c++)
						img_px(&env, x, y)[c] = (float)(10 / om);
			}
	struct vec3 top = v3_madd(v3(0, 0, 45), sun, 40);
	double want = 0.8 * 10 / VT_PI;
	double nee = env_radiance(s, &env, false, top, sun, 1024), bsdf = env_radiance(s, &env, true, top, sun, 64);
	printf("  sun: rho E / pi %.4f, with the map's light samples %.4f, cosine rays alone %.4f\n", want, nee, bsdf);
	CHECK_NEAR(nee / want, 1, 0.05);
	CHECK(fabs(bsdf / want - 1) > 0.5);
	for (size_t i = 0; i < 256 * 128 * 3; i++)
		env.data[i] = 1;
	struct vec3 side = v3_norm(v3(1, -2, 0.5));
	double u_nee = env_radiance(s, &env, false, v3_madd(v3(0, 0, 45), side, 40), side, 64);
	double u_bsdf = env_radiance(s, &env, true, v3_madd(v3(0, 0, 45), side, 40), side, 64);
	CHECK_NEAR(u_bsdf, 0.8, 1e-3);
	CHECK_NEAR(u_nee, 0.8, 0.8 * 0.02);
	img_free(&env);
	scene_free(s);
}

static void test_envmap_convention(void)
{
	double u, v;
	trace_envmap_uv(v3(1, 0, 0), &u, &v);
	CHECK_NEAR(u, 0.5, 1e-15);
	CHECK_NEAR(v, 0.5, 1e-15);
	trace_envmap_uv(v3(0, -1, 0), &u, &v);
	CHECK_NEAR(u, 0.25, 1e-15);
	trace_envmap_uv(v3(0, 0, 1), &u, &v);
	CHECK_NEAR(v, 0, 1e-15);
	trace_envmap_uv(v3(0, 0, -2), &u, &v); /* not unit: normalised */
	CHECK_NEAR(v, 1, 1e-15);
	trace_envmap_uv(v3(1, 1, sqrt(2.0)), &u, &v);
	CHECK_NEAR(u, 0.625, 1e-15);
	CHECK_NEAR(v, 0.25, 1e-15);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_center_ray_undeviated);
	RUN(test_snell_exit_directions);
	RUN(test_fresnel);
	RUN(test_total_internal_reflection);
	RUN(test_beer_lambert_slab);
	RUN(test_mirror_reflection_law);
	RUN(test_lambert_cos_over_r2);
	RUN(test_nested_media_beer);
	RUN(test_thin_walls_no_acne);
	RUN(test_rough_glass_lobe);
	RUN(test_glossy_coat_fresnel);
	RUN(test_rough_lights_mis);
	RUN(test_thin_wall_lights);
	RUN(test_energy_per_ray);
	RUN(test_determinism);
	RUN(test_hits_object);
	RUN(test_envmap_convention);
	RUN(test_env_light_samples);
	return check_done();
}
