#include "tests/sim/truth.h"

#include <math.h>
#include <string.h>

#include "lib/parallel.h"
#include "lib/rng.h"
#include "tests/sim/trace.h"
#include "tests/sim/transport.h"

struct alpha_ctx {
	const struct rig_camera *cam;
	const struct trace_world *world;
	int depth;
	struct vt_image *alpha;
};

static bool inside(const struct alpha_ctx *c, double x, double y)
{
	struct vec3 o, d;

	rig_camera_ray(c->cam, x, y, &o, &d);
	return trace_hits_object(c->world, o, d);
}

/*
 * Coverage of the cell [x, x+s) x [y, y+s) given its corner values; the
 * centre decides agreement, so features thinner than a cell between samples
 * can be missed at the top level (the caller starts from a 4x4 grid).
 */
static double cover(const struct alpha_ctx *c, double x, double y, double s, bool c00, bool c10,
		    bool c01, bool c11, int level)
{
	bool m = inside(c, x + s / 2, y + s / 2);
	int n = c00 + c10 + c01 + c11 + m;

	if ((n == 0 || n == 5) && level >= 2)
		return n == 5 ? 1.0 : 0.0;
	if (level >= c->depth)
		return n / 5.0;
	double h = s / 2;
	bool t = inside(c, x + h, y), b = inside(c, x + h, y + s), l = inside(c, x, y + h),
	     r = inside(c, x + s, y + h);
	return 0.25 * (cover(c, x, y, h, c00, t, l, m, level + 1) +
		       cover(c, x + h, y, h, t, c10, m, r, level + 1) +
		       cover(c, x, y + h, h, l, m, c01, b, level + 1) +
		       cover(c, x + h, y + h, h, m, r, b, c11, level + 1));
}

static void alpha_rows(void *ctx, size_t begin, size_t end, int thread)
{
	const struct alpha_ctx *c = ctx;

	for (size_t y = begin; y < end; y++)
		for (size_t x = 0; x < c->cam->width; x++) {
			/* a 4x4 grid of sub-cells first, so thin stems are not skipped */
			bool g[5][5];
			double acc = 0;
			for (int j = 0; j <= 4; j++)
				for (int i = 0; i <= 4; i++)
					g[j][i] = inside(c, (double)x + i / 4.0, (double)y + j / 4.0);
			for (int j = 0; j < 4; j++)
				for (int i = 0; i < 4; i++)
					acc += cover(c, (double)x + i / 4.0, (double)y + j / 4.0, 0.25,
						     g[j][i], g[j][i + 1], g[j + 1][i], g[j + 1][i + 1], 2);
			c->alpha->data[y * c->cam->width + x] = (float)(acc / 16.0);
		}
}

int truth_alpha(const struct rig *rig, const struct scene *scene, int camera,
		double turntable_deg, const struct truth_alpha_opts *opts,
		struct vt_image *alpha, struct vt_err *err)
{
	struct trace_setup setup = { .scene = scene, .rig = rig, .turntable_deg = turntable_deg };
	struct trace_world *world = NULL;
	struct alpha_ctx c;
	int rc;

	if (camera < 0 || (size_t)camera >= rig->n_cameras)
		return vt_errf(err, -VT_ERANGE, "camera %d: the rig has %zu cameras", camera,
			       rig->n_cameras);
	if ((rc = trace_world_new(&setup, &world, err)))
		return rc;
	c.cam = &rig->cam[camera];
	c.world = world;
	c.depth = opts && opts->depth > 0 ? (opts->depth > 14 ? 14 : opts->depth) : 8;
	c.alpha = alpha;
	if ((rc = img_alloc(alpha, c.cam->width, c.cam->height, 1, err))) {
		trace_world_free(world);
		return rc;
	}
	par_for(c.cam->height, 1, opts ? opts->threads : 0, alpha_rows, &c);
	trace_world_free(world);
	return 0;
}

/* The 4 bilinear taps of direction d in the map: texel indices and weights. */
static void env_taps(const struct vt_image *env, struct vec3 d, size_t idx[4], double wgt[4])
{
	double u, v;

	trace_envmap_uv(d, &u, &v); /* fractions of the map */
	double fx = u * (double)env->width - 0.5, fy = v * (double)env->height - 0.5;
	long x0 = (long)floor(fx), y0 = (long)floor(fy);
	double ax = fx - (double)x0, ay = fy - (double)y0;
	long W = (long)env->width, H = (long)env->height;

	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			long x = ((x0 + i) % W + W) % W; /* longitude wraps */
			long y = y0 + j < 0 ? 0 : y0 + j >= H ? H - 1 : y0 + j;
			idx[2 * j + i] = (size_t)y * env->width + (size_t)x;
			wgt[2 * j + i] = (i ? ax : 1 - ax) * (j ? ay : 1 - ay);
		}
}

void truth_envmap_lookup(const struct vt_image *env, struct vec3 d, double rgb[3])
{
	size_t idx[4];
	double wgt[4];

	env_taps(env, d, idx, wgt);
	rgb[0] = rgb[1] = rgb[2] = 0;
	for (int k = 0; k < 4; k++) {
		const float *p = env->data + idx[k] * env->channels;
		for (int c = 0; c < 3; c++)
			rgb[c] += wgt[k] * p[c % env->channels];
	}
}

struct render_ctx {
	const struct rig_camera *cam;
	const struct trace_world *world;
	const struct vt_image *env;
	int spp;
	uint64_t seed;
	const uint8_t *label;   /* NULL: one part, truth_render() */
	int n_parts;
	struct vt_image *out, *alpha;
};

#define MAX_PARTS 16

struct env_acc {
	const struct vt_image *env;
	double rgb[3];
	const uint8_t *label;
	double part[MAX_PARTS][3];
};

static void env_sink(void *ctx, const struct trace_hit *h)
{
	struct env_acc *a = ctx;
	double e[3];

	if (h->kind != TRACE_ENV)
		return;
	truth_envmap_lookup(a->env, h->dir, e);
	for (int c = 0; c < 3; c++)
		a->rgb[c] += h->w[c] * e[c];
}

/* truth_render_parts: each tap of the hit to its texel's part */
static void parts_sink(void *ctx, const struct trace_hit *h)
{
	struct env_acc *a = ctx;
	size_t idx[4];
	double wgt[4];

	if (h->kind != TRACE_ENV)
		return;
	env_taps(a->env, h->dir, idx, wgt);
	for (int k = 0; k < 4; k++) {
		const float *p = a->env->data + idx[k] * a->env->channels;
		double *acc = a->part[a->label[idx[k]]];
		for (int c = 0; c < 3; c++)
			acc[c] += h->w[c] * wgt[k] * p[c % a->env->channels];
	}
}

static void render_rows(void *ctx, size_t begin, size_t end, int thread)
{
	const struct render_ctx *r = ctx;
	int side = (int)lrint(sqrt((double)r->spp));
	bool strat = side * side == r->spp;

	for (size_t y = begin; y < end; y++)
		for (size_t x = 0; x < r->cam->width; x++) {
			struct env_acc a = { .env = r->env, .label = r->label };
			struct rng rng;
			double w0[3] = { 1.0 / r->spp, 1.0 / r->spp, 1.0 / r->spp };
			int hits = 0;
			rng_seed(&rng, rng_hash(r->seed, (uint64_t)y * r->cam->width + x));
			for (int s = 0; s < r->spp; s++) {
				double jx = rng_uniform(&rng), jy = rng_uniform(&rng);
				double sx = strat ? ((s % side) + jx) / side : jx;
				double sy = strat ? ((s / side) + jy) / side : jy;
				struct vec3 o, d;
				rig_camera_ray(r->cam, (double)x + sx, (double)y + sy, &o, &d);
				hits += trace_hits_object(r->world, o, d);
				trace_ray(r->world, o, d, w0, &rng, r->label ? parts_sink : env_sink, &a);
			}
			float *px = img_px(r->out, x, y);
			if (r->label)
				for (int p = 0; p < r->n_parts; p++)
					for (int c = 0; c < 3; c++)
						px[3 * p + c] = (float)a.part[p][c];
			else
				for (int c = 0; c < 3; c++)
					px[c] = (float)a.rgb[c];
			if (r->alpha)
				r->alpha->data[y * r->cam->width + x] = (float)hits / (float)r->spp;
		}
}

static int render(const struct rig_camera *cam, const struct scene *scene, double turntable_deg,
		  const struct vt_image *envmap, const uint8_t *label, int n_parts,
		  const struct truth_render_opts *opts, struct vt_image *out, struct vt_image *alpha,
		  struct vt_err *err)
{
	struct trace_setup setup = { .scene = scene, .turntable_deg = turntable_deg,
				     .envmap = envmap, .min_weight = TR_MIN_WEIGHT,
				     .env_by_bsdf_only = opts && opts->cosine_only };
	struct trace_world *world = NULL;
	struct render_ctx r;
	int rc;

	if (!envmap || envmap->channels < 1 || envmap->width < 2 || envmap->height < 1)
		return vt_errf(err, -VT_ERANGE, "truth-render: the environment map is empty");
	if ((rc = trace_world_new(&setup, &world, err)))
		return rc;
	r.cam = cam;
	r.world = world;
	r.env = envmap;
	r.spp = opts && opts->spp > 0 ? opts->spp : 64;
	r.seed = opts && opts->seed ? opts->seed : 1;
	r.label = label;
	r.n_parts = n_parts;
	r.out = out;
	r.alpha = alpha;
	if ((rc = img_alloc(out, cam->width, cam->height, 3 * (size_t)n_parts, err)))
		goto out;
	if (alpha && (rc = img_alloc(alpha, cam->width, cam->height, 1, err))) {
		img_free(out);
		goto out;
	}
	par_for(cam->height, 1, opts ? opts->threads : 0, render_rows, &r);
out:
	trace_world_free(world);
	return rc;
}

int truth_render(const struct rig_camera *cam, const struct scene *scene, double turntable_deg,
		 const struct vt_image *envmap, const struct truth_render_opts *opts,
		 struct vt_image *out, struct vt_image *alpha, struct vt_err *err)
{
	return render(cam, scene, turntable_deg, envmap, NULL, 1, opts, out, alpha, err);
}

int truth_render_parts(const struct rig_camera *cam, const struct scene *scene,
		       double turntable_deg, const struct vt_image *envmap, const uint8_t *label,
		       int n_parts, const struct truth_render_opts *opts, struct vt_image *out,
		       struct vt_image *alpha, struct vt_err *err)
{
	if (!label || n_parts < 1 || n_parts > MAX_PARTS)
		return vt_errf(err, -VT_ERANGE, "truth-render: %d parts (1 to %d, with labels)",
			       n_parts, MAX_PARTS);
	if (envmap)
		for (size_t i = 0; i < envmap->width * envmap->height; i++)
			if (label[i] >= n_parts)
				return vt_errf(err, -VT_ERANGE, "truth-render: texel %zu has part %d of %d",
					       i, label[i], n_parts);
	return render(cam, scene, turntable_deg, envmap, label, n_parts, opts, out, alpha, err);
}

long truth_object_mask(const struct rig_camera *cam, const struct scene *scene,
		       double turntable_deg, const struct vt_image *envmap, const char *name,
		       uint8_t *mask, struct vt_err *err)
{
	int obj = -1;
	memset(mask, 0, cam->width * cam->height);
	for (size_t i = 0; i < scene->n_objects; i++)
		if (!strcmp(scene->obj[i].name, name))
			obj = (int)i;
	if (obj < 0)
		return 0;
	struct trace_setup ts = { .scene = scene, .turntable_deg = turntable_deg, .envmap = envmap };
	struct trace_world *w = NULL;
	int rc = trace_world_new(&ts, &w, err);
	if (rc)
		return rc;
	long n = 0;
	for (size_t y = 0; y < cam->height; y++)
		for (size_t x = 0; x < cam->width; x++) {
			struct vec3 o, d;
			struct trace_vertex tv[16];
			rig_camera_ray(cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
			int nv = trace_path(w, o, d, 0, tv, 16);
			for (int i = 0; i < nv; i++)
				if (tv[i].object == obj) {
					mask[y * cam->width + x] = 1;
					n++;
					break;
				}
		}
	trace_world_free(w);
	return n;
}
