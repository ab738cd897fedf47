/*
 * Renderer: ULR weights, the environment pyramid, and renders of an analytic
 * sphere model (true coverage mattes, synthetic environment mattes and PCA
 * light images on the simulated rig) at captured and novel viewpoints.
 */
#include <errno.h>
#include <stdio.h>
#include <sys/stat.h>

#include "check.h"
#include "lib/atomic_file.h"
#include "lib/exrio.h"
#include "lib/pngio.h"
#include "lib/rig.h"
#include "render/depth_refine.h"
#include "render/envmap.h"
#include "render/hullio.h"
#include "render/env_blend.h"
#include "render/lobe_reproject.h"
#include "render/lobe_table.h"
#include "render/raycast.h"
#include "render/relight.h"
#include "render/relight_lobe.h"
#include "render/render.h"
#include "render/ulr.h"
#include "tests/sim/geom.h"
#include "workers/envmatte.h"
#include "workers/pca.h"

#define NPOS 8
#define W 96
#define H 72
#define DEG (VT_PI / 180)

static const struct vec3 C0 = { 0, 0, 45 };
static const double R0 = 40;

static struct rnd_model model;
static struct env_map env;

/* Does the ray o + t d (unit d), t > 0, meet the sphere (c, r)? (the simulator's geometry) */
static bool hits_sphere(struct vec3 o, struct vec3 d, struct vec3 c, double r)
{
	struct geom_shape s;
	struct geom_hit h;
	geom_sphere(&s, c, r);
	return geom_intersect(&s, o, d, 0, INFINITY, true, &h);
}

/* True coverage of every pixel (6x6 samples). */
static void coverage(const struct rig_camera *cam, struct vec3 c, double r, struct vt_image *a)
{
	img_alloc(a, cam->width, cam->height, 1, NULL);
	for (size_t y = 0; y < cam->height; y++)
		for (size_t x = 0; x < cam->width; x++) {
			int hits = 0;
			for (int k = 0; k < 36; k++) {
				struct vec3 o, d;
				rig_camera_ray(cam, (double)x + (k % 6 + 0.5) / 6, (double)y + (k / 6 + 0.5) / 6,
					       &o, &d);
				hits += hits_sphere(o, d, c, r);
			}
			img_px(a, x, y)[0] = (float)hits / 36.0f;
		}
}

/* A smooth, colourful lat-long map: every direction distinguishable. */
static void make_env(size_t w, size_t h, struct vt_image *img)
{
	img_alloc(img, w, h, 3, NULL);
	for (size_t y = 0; y < h; y++)
		for (size_t x = 0; x < w; x++) {
			double u = ((double)x + 0.5) / (double)w, v = ((double)y + 0.5) / (double)h;
			float *p = img_px(img, x, y);
			p[0] = (float)(0.5 + 0.4 * sin(2 * VT_PI * u));
			p[1] = (float)(0.2 + 0.7 * v);
			p[2] = (float)(0.5 + 0.3 * cos(6 * VT_PI * u) * sin(VT_PI * v));
		}
}

/* Where the straight-through ray of pixel (x, y) meets the back monitor, in monitor pixels. */
static bool monitor_hit(const struct rnd_view *v, size_t x, size_t y, double *u, double *w)
{
	struct vec3 o, d;
	rig_camera_ray(&v->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
	struct vec3 n = v3_cross(v->mon_u, v->mon_v);
	double den = v3_dot(d, n);
	if (fabs(den) < 1e-9)
		return false;
	double t = v3_dot(v3_sub(v->mon_origin, o), n) / den;
	if (t <= 0)
		return false;
	struct vec3 q = v3_sub(v3_madd(o, d, t), v->mon_origin);
	*u = v3_dot(q, v->mon_u) / v->mon_pitch_mm;
	*w = v3_dot(q, v->mon_v) / v->mon_pitch_mm;
	return true;
}

static int setup(void)
{
	struct vt_err err = { "" };
	if (rig_load("etc/rig-sim.json", &model.rig, &err))
		return -1;
	model.view = calloc(NPOS * model.rig.n_cameras, sizeof(struct rnd_view));
	for (int p = 0; p < NPOS; p++)
		for (size_t c = 0; c < model.rig.n_cameras; c++) {
			struct rnd_view *v = &model.view[model.n_views++];
			struct rig_camera cam = model.rig.cam[c];
			struct vt_image cov;
			rig_camera_resize(&cam, W, H, NULL);
			v->pos = p;
			v->camera = (int)c;
			v->turntable_deg = 45.0 * p;
			hull_camera_to_object(&cam, v->turntable_deg, &v->cam);
			struct vec3 o, u, w;
			struct mat3 to_obj = m3_rot_z(-v->turntable_deg * DEG);
			rig_monitor_frame(&model.rig.mon[RIG_BACK], v->turntable_deg, &o, &u, &w);
			v->mon_origin = m3_apply(&to_obj, o);
			v->mon_u = m3_apply(&to_obj, u);
			v->mon_v = m3_apply(&to_obj, w);
			v->mon_pitch_mm = model.rig.mon[RIG_BACK].pitch_mm;
			v->mon_w_px = (double)model.rig.mon[RIG_BACK].width_px;
			v->mon_h_px = (double)model.rig.mon[RIG_BACK].height_px;
			coverage(&v->cam, C0, R0, &cov);
			img_alloc(&v->alpha, W, H, 2, NULL);
			for (size_t i = 0; i < W * H; i++) {
				v->alpha.data[2 * i] = cov.data[i];
				v->alpha.data[2 * i + 1] = cov.data[i] > 0.05f;
			}
			/* environment mattes on the rig's envmatte cameras: a lobe straight through */
			if (model.rig.cam[c].envmatte) {
				img_alloc(&v->em, W, H, EM_CHANNELS, NULL);
				for (size_t y = 0; y < H; y++)
					for (size_t x = 0; x < W; x++) {
						struct em_fit f = { 0 };
						double mu, mv;
						double a = img_px(&cov, x, y)[0];
						if (a > 0.05 && monitor_hit(v, x, y, &mu, &mv)) {
							f.count = 1;
							f.lobe[0] = (struct em_lobe){ { 0.8 * a, 0.7 * a, 0.5 * a },
										      mu, mv, 6, 3, 0.3 };
						}
						em_pack(&f, img_px(&v->em, x, y));
					}
			}
			/* 4 light images: the coverage times a colour per light */
			struct vt_image li[4];
			int light[4] = { 0, 1, 2, 3 };
			double rot[4] = { 0, 0, 0, 0 };
			for (int j = 0; j < 4; j++) {
				img_alloc(&li[j], W, H, 3, NULL);
				for (size_t i = 0; i < W * H; i++)
					for (int ch = 0; ch < 3; ch++)
						li[j].data[3 * i + ch] =
							cov.data[i] * (float)(0.01 * (j + 1) * (ch + 1));
			}
			struct pca_opts po;
			pca_opts_default(&po);
			if (pca_fit(li, 4, light, rot, NULL, &po, &v->pca, &err) == 0)
				v->has_pca = true;
			for (int j = 0; j < 4; j++)
				img_free(&li[j]);
			img_free(&cov);
		}
	model.relit_tt_deg = NAN;
	struct hull_opts ho;
	hull_opts_default(&ho);
	ho.resolution = 96;
	if (rnd_model_build_hull(&model, &ho, &err)) {
		printf("  setup: %s\n", err.msg);
		return -1;
	}
	struct vt_image e;
	make_env(128, 64, &e);
	int rc = env_init(&env, &e, &err);
	img_free(&e);
	return rc;
}

static void test_ulr(void)
{
	struct vec3 c[6] = { { 100, 0, 0 }, { 0, 100, 0 }, { -100, 0, 0 },
			     { 0, -100, 0 }, { 70, 70, 0 }, { 0, 0, 100 } };
	size_t idx[ULR_MAX_K];
	double w[ULR_MAX_K];
	/* on a viewpoint: all the weight there */
	size_t n = ulr_weights(v3(0, 0, 0), v3(200, 0, 0), c, 6, 4, idx, w);
	CHECK(n == 1 && idx[0] == 0 && w[0] == 1);
	/* in between: the k-th is the threshold, weights sum to 1, nearer is heavier */
	n = ulr_weights(v3(0, 0, 0), v3(100, 30, 0), c, 6, 4, idx, w);
	double sum = 0;
	for (size_t j = 0; j < n; j++)
		sum += w[j];
	CHECK(n == 3);
	CHECK_NEAR(sum, 1, 1e-12);
	CHECK(idx[0] == 0 && w[0] > w[1]);
	/* fewer candidates than k: all of them count */
	n = ulr_weights(v3(0, 0, 0), v3(100, 30, 0), c, 2, 4, idx, w);
	CHECK(n == 2 && w[0] > 0 && w[1] > 0);
	CHECK(ulr_weights(v3(0, 0, 0), v3(1, 0, 0), c, 0, 4, idx, w) == 0);
	/* continuity: moving the eye a little changes the weights a little */
	double w2[ULR_MAX_K];
	size_t idx2[ULR_MAX_K];
	size_t n2 = ulr_weights(v3(0, 0, 0), v3(100, 30.01, 0), c, 6, 4, idx2, w2);
	n = ulr_weights(v3(0, 0, 0), v3(100, 30, 0), c, 6, 4, idx, w);
	CHECK(n == n2 && fabs(w[0] - w2[0]) < 1e-3);
}

static void test_envmap_sizes(void)
{
	static const size_t sz[][2] = { { 1, 1 }, { 1, 7 }, { 7, 1 }, { 3, 2 }, { 513, 255 } };
	for (size_t i = 0; i < sizeof(sz) / sizeof(sz[0]); i++) {
		struct vt_image img;
		struct env_map m;
		make_env(sz[i][0], sz[i][1], &img);
		CHECK_OK(env_init(&m, &img, NULL));
		CHECK(m.n_levels >= 1);
		CHECK(m.level[m.n_levels - 1].width == 1 && m.level[m.n_levels - 1].height == 1);
		double rgb[3];
		struct env_lobe g = { v3(0.3, -0.5, 0.8), v3(0, 0, 0), 0.3, 0.1 };
		g.major = v3_norm(v3_cross(g.centre, v3(0, 0, 1)));
		env_gauss(&m, &g, rgb);
		CHECK(isfinite(rgb[0]) && isfinite(rgb[1]) && isfinite(rgb[2]));
		env_lookup(&m, v3(0, 0, -1), rgb);
		CHECK(isfinite(rgb[0]) && rgb[1] >= 0);
		env_free(&m);
		img_free(&img);
	}
	struct vt_image empty = { 0 };
	struct env_map m;
	CHECK(env_init(&m, &empty, NULL) == -VT_ERANGE);
	/* non-finite texels are clamped, not propagated */
	struct vt_image bad;
	make_env(8, 4, &bad);
	bad.data[5] = NAN;
	bad.data[7] = -INFINITY;
	CHECK_OK(env_init(&m, &bad, NULL));
	double rgb[3];
	struct env_lobe g = { v3(0, 0, 1), v3(1, 0, 0), 2.0, 1.0 };
	env_gauss(&m, &g, rgb);
	CHECK(isfinite(rgb[0] + rgb[1] + rgb[2]));
	env_free(&m);
	img_free(&bad);
}

static void test_envmap_values(void)
{
	/* level 0: a texel centre's direction reads that texel */
	struct vt_image img;
	struct env_map m;
	img_alloc(&img, 16, 8, 3, NULL);
	for (size_t i = 0; i < 16 * 8; i++)
		img.data[3 * i] = (float)i;
	CHECK_OK(env_init(&m, &img, NULL));
	double u = (5 + 0.5) / 16, v = (3 + 0.5) / 8, az = u * 2 * VT_PI - VT_PI, pol = v * VT_PI;
	double rgb[3];
	env_lookup(&m, v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol)), rgb);
	CHECK_NEAR(rgb[0], 3 * 16 + 5, 1e-6);
	env_free(&m);
	img_free(&img);
	/* a constant map convolves to the constant at any lobe width: unit integral */
	img_alloc(&img, 64, 32, 3, NULL);
	for (size_t i = 0; i < img_count(&img); i++)
		img.data[i] = 2.5f;
	CHECK_OK(env_init(&m, &img, NULL));
	double widths[] = { 0, 1e-4, 0.01, 0.1, 0.5, 3 };
	for (size_t i = 0; i < 6; i++) {
		struct env_lobe g = { v3(0.6, 0, 0.8), v3(0.8, 0, -0.6), 3 * widths[i], widths[i] };
		env_gauss(&m, &g, rgb);
		CHECK_NEAR(rgb[1], 2.5, 1e-4);
	}
	env_free(&m);
	img_free(&img);
	/* wider lobes blur: a single bright texel spreads with the width, energy kept */
	img_alloc(&img, 128, 64, 3, NULL);
	img_px(&img, 64, 32)[0] = 1000;
	CHECK_OK(env_init(&m, &img, NULL));
	double pol0 = (32 + 0.5) / 64 * VT_PI, az0 = (64 + 0.5) / 128 * 2 * VT_PI - VT_PI;
	struct vec3 c = v3(sin(pol0) * cos(az0), sin(pol0) * sin(az0), cos(pol0));
	struct env_lobe g1 = { c, v3(0, 0, 1), 0.0, 0.0 }, g2 = { c, v3(0, 0, 1), 0.1, 0.1 };
	double a1[3], a2[3];
	env_gauss(&m, &g1, a1);
	env_gauss(&m, &g2, a2);
	CHECK_NEAR(a1[0], 1000, 1e-3);
	CHECK(a2[0] < 0.3 * a1[0] && a2[0] > 0);
	env_free(&m);
	img_free(&img);
}

static void test_relight(void)
{
	/* 4 lights x 3 arc rotations, as the demo plan */
	struct pca_model pm = { 0 };
	int32_t light[12];
	float rot[12];
	for (int j = 0; j < 12; j++) {
		light[j] = j % 4;
		rot[j] = (float)(24 * (j / 4));
	}
	pm.n_images = 12;
	pm.light = light;
	pm.rotation_deg = rot;
	double w[36];
	struct vt_image img;
	struct env_map m;
	struct vt_err err = { "" };
	/* a constant map: every cell gets its solid angle, all of them inside the sphere */
	img_alloc(&img, 64, 32, 3, NULL);
	for (size_t i = 0; i < img_count(&img); i++)
		img.data[i] = 1;
	CHECK_OK(env_init(&m, &img, NULL));
	CHECK_OK(relight_weights(&model.rig, &pm, 0, &m, 0, 0, w, &err));
	double total = 0, wmin = 1e30;
	for (int j = 0; j < 12; j++) {
		const struct rig_light *lt = &model.rig.light[light[j]];
		double s = lt->radius_mm / lt->distance_mm, om = 2 * VT_PI * (1 - sqrt(1 - s * s));
		total += w[3 * j + 1] * lt->radiance[1] * om;
		wmin = fmin(wmin, w[3 * j + 1]);
	}
	CHECK(wmin > 0);
	CHECK(total > 0.1 && total < 4 * VT_PI);
	env_free(&m);
	/* a map lit only around light 2 at rotation 24: that image takes the weight */
	memset(img.data, 0, img_count(&img) * sizeof(float));
	struct vec3 d = v3_norm(v3_sub(rig_light_position(&model.rig, 2, 24),
				       v3(0, 0, model.rig.light_arc_z0_mm)));
	for (size_t y = 0; y < 32; y++)
		for (size_t x = 0; x < 64; x++) {
			double pol = (y + 0.5) / 32 * VT_PI, az = (x + 0.5) / 64 * 2 * VT_PI - VT_PI;
			struct vec3 t = v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
			if (v3_dot(t, d) > cos(8 * DEG))
				img_px(&img, x, y)[0] = img_px(&img, x, y)[1] = img_px(&img, x, y)[2] = 5;
		}
	CHECK_OK(env_init(&m, &img, NULL));
	CHECK_OK(relight_weights(&model.rig, &pm, 0, &m, 0, 0, w, &err));
	int best = 0;
	for (int j = 0; j < 12; j++)
		if (w[3 * j] > w[3 * best])
			best = j;
	CHECK(best == 4 + 2);
	/* the object turned by 24 deg more for the render than for the capture: the next rotation */
	CHECK_OK(relight_weights(&model.rig, &pm, 24, &m, 0, 0, w, &err));
	best = 0;
	for (int j = 0; j < 12; j++)
		if (w[3 * j] > w[3 * best])
			best = j;
	CHECK(best == 8 + 2);
	/* the cells cache: the same weights as without it, and a new key recomputes them */
	{
		struct relight_cells cc = { 0 };
		double wc[36], wu[36];
		for (int pass = 0; pass < 3; pass++) {
			double vt = pass == 1 ? 24 : 0;
			CHECK_OK(relight_weights_cached(&model.rig, &pm, vt, &m, 0, 0, &cc, wc, &err));
			CHECK_OK(relight_weights(&model.rig, &pm, vt, &m, 0, 0, wu, &err));
			double dmax = 0;
			for (int j = 0; j < 36; j++)
				dmax = fmax(dmax, fabs(wc[j] - wu[j]));
			CHECK(dmax == 0);
		}
		relight_cells_free(&cc);
	}
	/* a map lit only towards the back monitor: no cell keeps it with RELIGHT_SKIP_BACK */
	env_free(&m);
	memset(img.data, 0, img_count(&img) * sizeof(float));
	const struct rig_monitor *bm = &model.rig.mon[RIG_BACK];
	struct vec3 mc = v3_add(bm->origin,
				v3_add(v3_scale(bm->u_axis, 0.5 * bm->pitch_mm * (double)bm->width_px),
				       v3_scale(bm->v_axis, 0.5 * bm->pitch_mm * (double)bm->height_px)));
	struct vec3 md = v3_norm(v3_sub(mc, v3(0, 0, model.rig.light_arc_z0_mm)));
	for (size_t y = 0; y < 32; y++)
		for (size_t x = 0; x < 64; x++) {
			double pol = (y + 0.5) / 32 * VT_PI, az = (x + 0.5) / 64 * 2 * VT_PI - VT_PI;
			struct vec3 t = v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
			if (v3_dot(t, md) > cos(25 * DEG))
				img_px(&img, x, y)[0] = img_px(&img, x, y)[1] = img_px(&img, x, y)[2] = 5;
		}
	CHECK_OK(env_init(&m, &img, NULL));
	for (int j = 0; j < 12; j++)
		rot[j] = (float)(24 * (j / 4) + 288); /* the arc towards the back: 288, 312, 336 deg */
	double wsum0 = 0, wsum1 = 0;
	CHECK_OK(relight_weights(&model.rig, &pm, 0, &m, 0, 0, w, &err));
	for (int j = 0; j < 36; j++)
		wsum0 += w[j];
	CHECK_OK(relight_weights(&model.rig, &pm, 0, &m, 0, RELIGHT_SKIP_BACK, w, &err));
	for (int j = 0; j < 36; j++)
		wsum1 += w[j];
	CHECK(wsum0 > 0);
	CHECK(wsum1 < 0.05 * wsum0);
	printf("  map towards the back monitor: weights %.3g, %.3g without its directions\n", wsum0,
	       wsum1);
	for (int j = 0; j < 12; j++)
		rot[j] = (float)(24 * (j / 4));
	/* a light index the rig does not have */
	light[3] = 17;
	CHECK(relight_weights(&model.rig, &pm, 0, &m, 0, 0, w, &err) == -VT_ERANGE);
	env_free(&m);
	img_free(&img);
}

/*
 * Light accounting of C' (eq. 6) on a diffuse plate (issue 14): one 8 x 8
 * block of a Lambertian plate of albedo 0.8 at the arc's centre, its light
 * images exact (R_j = rho/pi max(0, n.l_j) L_j Omega_j), relit in maps and
 * compared with the truth, the plate's integral rho/pi max(0, n.w) E(w) dw
 * over the same map. (1) A map lit only inside the light cells (Omega_l),
 * brighter towards the zenith: eq. 6 alone (no smoothness image) is the
 * truth to within the cells' piecewise-constant sampling of the cosine
 * (measured +6 % facing up, -0.5 % towards the arc, -11 % towards the back;
 * bound 12 %); with the fitted Lambertian term (relight_smoothness 1 on a
 * plate) within 3 % (measured 0.0 %, the table's nodes: 15 degrees). (2) The
 * whole sphere lit but the monitors' directions (the matte term's): eq. 6
 * alone misses the part no cell holds (27 % of the truth towards the back),
 * the Lambertian term has it (within 3 %). Normals: up, and horizontal both towards the arc and
 * towards the back (the least-sampled side). This is the foam's model; the
 * beer's foam itself is judged by bench_render --judge (its foam table).
 */
static void test_relight_diffuse_plate(void)
{
	enum { NJ = 44 };
	const struct rig *rig = &model.rig;
	int32_t light[NJ];
	float rot[NJ];
	for (int j = 0; j < NJ; j++) {
		light[j] = j % 4;
		rot[j] = (float)(24 * (j / 4));
	}
	struct vec3 centre = v3(0, 0, rig->light_arc_z0_mm), ldir[NJ];
	double lpow[NJ];
	for (int j = 0; j < NJ; j++) {
		const struct rig_light *lt = &rig->light[light[j]];
		double sr = lt->radius_mm / lt->distance_mm;
		ldir[j] = v3_norm(v3_sub(rig_light_position(rig, (size_t)light[j], rot[j]), centre));
		lpow[j] = lt->radiance[1] * 2 * VT_PI * (1 - sqrt(1 - sr * sr));
	}
	/* the arc's middle azimuth (the lights' mean direction, flattened) and its opposite */
	struct vec3 mid = v3(0, 0, 0);
	for (int j = 0; j < NJ; j++)
		mid = v3_add(mid, ldir[j]);
	mid.z = 0;
	mid = v3_norm(mid);
	const struct vec3 normals[4] = { v3(0, 0, 1), mid, v3_scale(mid, -1),
					 v3_norm(v3(cos(1.1), sin(1.1), 0.75)) };
	const char *nname[4] = { "up", "towards the arc", "towards the back", "37 deg up, azimuth 63 deg" };
	const double rho = 0.8;
	unsigned flags = RELIGHT_SKIP_BACK | RELIGHT_SKIP_BOTTOM;
	struct vt_err err = { "" };
	/* the cells of a 64 x 32 map (one level of at most RELIGHT_MAP_ROWS rows: the same texels) */
	struct vt_image img = { 0 };
	struct env_map m;
	struct relight_cells cc = { 0 };
	CHECK_OK(img_alloc(&img, 64, 32, 3, NULL));
	for (size_t i = 0; i < img_count(&img); i++)
		img.data[i] = 1;
	CHECK_OK(env_init(&m, &img, NULL));
	double wtmp[3 * NJ];
	struct pca_model pm = { 0 };
	pm.n_images = NJ;
	pm.light = light;
	pm.rotation_deg = rot;
	CHECK_OK(relight_weights_cached(rig, &pm, 0, &m, 0, flags, &cc, wtmp, &err));
	env_free(&m);
	CHECK(cc.w == 64 && cc.h == 32);
	for (int nn = 0; nn < 4; nn++) {
		struct vec3 n = normals[nn];
		/* the block: mean 0, one component of ones, coefficient R_j */
		float mean[PCA_DIM], pc[PCA_DIM], coef[NJ];
		for (int i = 0; i < PCA_DIM; i++)
			mean[i] = 0, pc[i] = 1;
		for (int j = 0; j < NJ; j++)
			coef[j] = (float)(rho / VT_PI * fmax(0, v3_dot(n, ldir[j])) * lpow[j]);
		struct pca_block blk = { .bx = 0, .by = 0, .k = 1, .mean = mean, .pc = pc, .coef = coef };
		pm.width = pm.height = PCA_BLOCK;
		pm.n_blocks = 1;
		pm.block = &blk;
		struct vt_image sm = { 0 };
		CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
		CHECK(sm.data && sm.data[0] > 0.99f);
		for (int mapk = 0; mapk < 2; mapk++) {
			double truth = 0, truth_cells = 0;
			for (size_t y = 0; y < 32; y++)
				for (size_t x = 0; x < 64; x++) {
					double pol = (y + 0.5) / 32 * VT_PI, az = (x + 0.5) / 64 * 2 * VT_PI - VT_PI;
					struct vec3 d = v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
					int32_t c = cc.cell[y * 64 + x], co = cc.cell_out[y * 64 + x];
					/* map 0: the cells only, 1 + z; map 1: all but the monitors, 1 + z / 2 */
					double e = mapk == 0 ? (c >= 0 ? 1 + d.z : 0) : (c >= 0 || co >= 0 ? 1 + 0.5 * d.z : 0);
					for (int k = 0; k < 3; k++)
						img_px(&img, x, y)[k] = (float)e;
					double dom = (2 * VT_PI / 64) * (VT_PI / 32) * sin(pol);
					double t = rho / VT_PI * fmax(0, v3_dot(n, d)) * e * dom;
					truth += t;
					if (c >= 0)
						truth_cells += t;
				}
			CHECK_OK(env_init(&m, &img, NULL));
			struct vt_image with = { 0 }, without = { 0 };
			CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, &sm, &with, &err));
			CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, NULL, &without, &err));
			double cw = with.data[1], cn = without.data[1];
			printf("  diffuse plate, normal %s, map %s: truth %.4g (cells %.4g), C' %.4g, without the "
			       "extrapolation %.4g\n", nname[nn], mapk ? "all but the monitors" : "cells only",
			       truth, truth_cells, cw, cn);
			CHECK(isfinite(cw) && isfinite(cn));
			CHECK(truth > 0.05);
			CHECK(fabs(cw / truth - 1) < 0.03);
			if (mapk == 0) {
				CHECK(fabs(cn / truth - 1) < 0.12);
			} else {
				CHECK(fabs(cn / truth_cells - 1) < 0.12);
				CHECK(truth - truth_cells > 0.05 * truth); /* a part no cell holds */
			}
			img_free(&with);
			img_free(&without);
			env_free(&m);
		}
		img_free(&sm);
		/* a highlight (one lamp): no extrapolation */
		for (int j = 0; j < NJ; j++)
			coef[j] = j == 9 ? 1.0f : 0.0f;
		CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
		CHECK(sm.data[0] == 0);
		img_free(&sm);
		if (nn)
			continue;
		/* every lamp alike (a clear glass pixel seeing light the rig scatters): no cosine
		 * makes it, g 0; also with a variation within the noise bound. The plate with
		 * that bound keeps g 1. */
		double pmax = 0;
		for (int j = 0; j < NJ; j++)
			pmax = fmax(pmax, lpow[j]);
		for (int noisy = 0; noisy < 2; noisy++) {
			for (int j = 0; j < NJ; j++)
				coef[j] = (float)(0.05 * lpow[j] * (1 + (noisy ? 1e-3 * (j % 2 ? 1 : -1) : 0)));
			pm.rms_bound = noisy ? 2 * 0.05 * 1e-3 * pmax : 0;
			CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
			printf("  every lamp alike%s: g %.3g\n", noisy ? ", within the noise" : "", sm.data[0]);
			CHECK(sm.data[0] == 0);
			img_free(&sm);
		}
		for (int j = 0; j < NJ; j++)
			coef[j] = (float)(rho / VT_PI * fmax(0, v3_dot(n, ldir[j])) * lpow[j]);
		CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
		printf("  diffuse plate with that noise bound: g %.3g\n", sm.data[0]);
		CHECK(sm.data[0] > 0.99f);
		img_free(&sm);
		pm.rms_bound = 0;
	}
	relight_cells_free(&cc);
	img_free(&img);
}


/*
 * Eq. 6's quadrature order (render/relight.h, the tent): a reflectance smooth
 * in direction, R(d) = 1 + 0.5 d.x + 0.7 d.y^2 + 0.4 d.z, sampled by lamps on
 * a grid of elevation h (2, 3, 5 lights from 15 to 50 deg) x rotation 0.8 h
 * (28, 14, 7 deg over 112 deg), and a map of one texel (E dOmega) at each
 * texel inside the grid in turn: eq. 6 gives dOmega sum_j w_j R(l_j), the
 * truth is dOmega R(d). The largest relative error over the texels falls as
 * h^2 with the tent (order > 1.5 at both steps) and as h with the box cells
 * (RELIGHT_BOX, order < 1.3), and the tent's is below the box's at every h
 * (measured 7.1 / 2.1 / 0.58 % against 24 / 15 / 8.9 %: orders 1.72, 1.88 against
 * 0.69, 0.76). Lamps that form no rows (two lights at one elevation) keep
 * the box's weights.
 */
static double smooth_r(struct vec3 d)
{
	return 1 + 0.5 * d.x + 0.7 * d.y * d.y + 0.4 * d.z;
}

/*
 * The map's Lambertian table (relight.h relight_none_table) on 1, 2 and 3
 * threads, node by node, is bit for bit the one loop over the texels it was
 * (the reference below: every texel adds to every node facing it, row by
 * row), on a map with a bright spot, zero texels and a dark half; and
 * relight_map_tables keeps that table for the map (a map of 64 rows is its
 * own reduction) until the map changes.
 */
static void test_relight_none_table(void)
{
	enum { TW = 24, TH = 13 };
	struct vt_image img;
	make_env(128, 64, &img);
	for (size_t y = 0; y < 64; y++)
		for (size_t x = 0; x < 128; x++) {
			float *p = img_px(&img, x, y);
			if (x >= 64 && y > 40)
				p[0] = p[1] = p[2] = 0;
			if (x == 20 && y == 10)
				p[0] = 5000, p[1] = 3000, p[2] = 100;
		}
	static double ref[3 * TW * TH], g[3][3 * TW * TH];
	double du = 2 * VT_PI / 128, dv = VT_PI / 64;
	for (size_t y = 0; y < 64; y++) {
		double polar = ((double)y + 0.5) * dv, dom = du * dv * sin(polar);
		for (size_t x = 0; x < 128; x++) {
			double az = ((double)x + 0.5) * du - VT_PI;
			struct vec3 d = v3(sin(polar) * cos(az), sin(polar) * sin(az), cos(polar));
			const float *p = img_px(&img, x, y);
			for (size_t t = 0; t < TW * TH; t++) {
				double pol = (double)(t / TW) * VT_PI / (TH - 1), a = (double)(t % TW) * 2 * VT_PI / TW;
				double cs = v3_dot(v3(sin(pol) * cos(a), sin(pol) * sin(a), cos(pol)), d);
				if (cs > 0)
					for (int k = 0; k < 3; k++)
						ref[3 * t + (size_t)k] += cs * p[k] * dom;
			}
		}
	}
	size_t same[3] = { 0, 0, 0 };
	for (int th = 0; th < 3; th++) {
		CHECK_OK(relight_none_table(&img, th + 1, g[th]));
		for (size_t i = 0; i < 3 * TW * TH; i++)
			same[th] += memcmp(&g[th][i], &ref[i], sizeof(double)) == 0;
	}
	printf("  %d values: alike on 1, 2, 3 threads %zu, %zu, %zu; node up %.6g (ref %.6g)\n", 3 * TW * TH, same[0],
	       same[1], same[2], g[1][0], ref[0]);
	CHECK(same[0] == 3 * TW * TH && same[1] == 3 * TW * TH && same[2] == 3 * TW * TH);
	CHECK(ref[0] > 0 && ref[3 * TW * TH - 1] > 0);
	struct env_map e;
	struct relight_cells c = { 0 };
	CHECK_OK(env_init(&e, &img, NULL));
	CHECK_OK(relight_map_tables(&e, &c, 2));
	CHECK(c.none_g && c.none_env == e.id && memcmp(c.none_g, ref, sizeof(ref)) == 0);
	double *kept = c.none_g;
	CHECK_OK(relight_map_tables(&e, &c, 2));
	CHECK(c.none_g == kept);
	relight_cells_free(&c);
	env_free(&e);
	img_free(&img);
}

static void test_relight_tent_order(void)
{
	struct vt_err err = { "" };
	double e_max[2][3];
	for (int lv = 0; lv < 3; lv++) {
		struct rig rig = model.rig;
		size_t nl = lv == 0 ? 2 : lv == 1 ? 3 : 5, nrot = lv == 0 ? 5 : lv == 1 ? 9 : 17;
		double h = 35.0 / (double)(nl - 1), hr = 112.0 / (double)(nrot - 1);
		rig.n_lights = nl;
		for (size_t i = 0; i < nl; i++) {
			rig.light[i] = model.rig.light[0];
			rig.light[i].elevation_deg = 15 + h * (double)i;
			rig.light[i].azimuth_deg = 150;
		}
		size_t n = nl * nrot;
		int32_t *light = malloc(n * sizeof(int32_t));
		float *rot = malloc(n * sizeof(float));
		double *w = malloc(3 * n * sizeof(double)), *rj = malloc(n * sizeof(double));
		CHECK(light && rot && w && rj);
		struct vec3 centre = v3(0, 0, rig.light_arc_z0_mm);
		for (size_t j = 0; j < n; j++) {
			light[j] = (int32_t)(j % nl);
			rot[j] = (float)(hr * (double)(j / nl));
			rj[j] = smooth_r(v3_norm(v3_sub(rig_light_position(&rig, (size_t)light[j], rot[j]), centre)));
		}
		struct pca_model pm = { .n_images = (uint32_t)n, .light = light, .rotation_deg = rot };
		for (int box = 0; box < 2; box++) {
			struct relight_cells cc = { 0 };
			struct vt_image img = { 0 };
			struct env_map m;
			CHECK_OK(img_alloc(&img, 64, 32, 3, NULL));
			e_max[box][lv] = 0;
			size_t used = 0;
			for (size_t t = 0; t < 64 * 32; t++) {
				double pol = ((double)(t / 64) + 0.5) / 32 * VT_PI, az = ((double)(t % 64) + 0.5) / 64 * 2 * VT_PI - VT_PI;
				struct vec3 d = v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
				double el = 90 - pol / DEG, a = fmod(atan2(d.y, d.x) / DEG - 150 + 720, 360);
				if (el < 18 || el > 47 || a < 4 || a > 108) /* inside the grid, a texel from its edge */
					continue;
				for (size_t k = 0; k < 3; k++)
					img.data[3 * t + k] = 1;
				CHECK_OK(env_init(&m, &img, NULL));
				CHECK_OK(relight_weights_cached(&rig, &pm, 0, &m, 0, box ? RELIGHT_BOX : 0, &cc, w, &err));
				env_free(&m);
				for (size_t k = 0; k < 3; k++)
					img.data[3 * t + k] = 0;
				double dom = (2 * VT_PI / 64) * (VT_PI / 32) * sin(pol), c = 0;
				for (size_t j = 0; j < n; j++)
					c += w[3 * j + 1] * rig.light[light[j]].radiance[1] * cc.omega[j] * rj[j];
				e_max[box][lv] = fmax(e_max[box][lv], fabs(c / (dom * smooth_r(d)) - 1));
				used++;
			}
			CHECK(used >= 20);
			CHECK(box ? cc.tent_j == NULL : cc.tent_j != NULL);
			relight_cells_free(&cc);
			img_free(&img);
		}
		printf("  smooth R, lamps %.3g deg x %.3g deg apart: largest error tent %.3g %%, box %.3g %%\n", h, hr,
		       100 * e_max[0][lv], 100 * e_max[1][lv]);
		CHECK(e_max[0][lv] < e_max[1][lv]);
		free(light);
		free(rot);
		free(w);
		free(rj);
	}
	/* lamps that form no rows (two lights at one elevation): the box, the same weights */
	{
		struct rig rig = model.rig;
		rig.n_lights = 2;
		rig.light[1] = rig.light[0];
		rig.light[1].azimuth_deg += 12;
		int32_t light[8];
		float rot[8];
		for (int j = 0; j < 8; j++)
			light[j] = j % 2, rot[j] = (float)(24 * (j / 2));
		struct pca_model pm = { .n_images = 8, .light = light, .rotation_deg = rot };
		struct vt_image img = { 0 };
		struct env_map m;
		struct relight_cells cc = { 0 };
		double wt[24], wb[24];
		CHECK_OK(img_alloc(&img, 64, 32, 3, NULL));
		for (size_t i = 0; i < img_count(&img); i++)
			img.data[i] = (float)(1 + i % 7);
		CHECK_OK(env_init(&m, &img, NULL));
		CHECK_OK(relight_weights_cached(&rig, &pm, 0, &m, 0, 0, &cc, wt, &err));
		CHECK(cc.tent_j == NULL);
		CHECK_OK(relight_weights(&rig, &pm, 0, &m, 0, RELIGHT_BOX, wb, &err));
		for (int j = 0; j < 24; j++)
			CHECK(wt[j] == wb[j]);
		relight_cells_free(&cc);
		env_free(&m);
		img_free(&img);
	}
	/* a map finer than the cells' level (256 x 128) holding one bright texel (a sun) at
	 * elevation 80 deg or beside a lamp: the lamps get its light E dOmega, and only the
	 * tent's lamps around it (the map reduced by solid angle, not the pyramid's blurred
	 * level, which spreads it over the neighbouring texels' lamps) */
	for (int e = 0; e < 2; e++) {
		int32_t light[44];
		float rot[44];
		for (int j = 0; j < 44; j++)
			light[j] = j % 4, rot[j] = (float)(24 * (j / 4));
		struct pca_model pm = { .n_images = 44, .light = light, .rotation_deg = rot };
		struct vt_image img = { 0 };
		struct env_map m;
		double w[3 * 44];
		CHECK_OK(img_alloc(&img, 256, 128, 3, NULL));
		/* polar (y + 0.5) / 128 x 180 deg: elevation 79.5 deg (above the top row), or 34.5 deg
		 * at azimuth -162.4 deg, 0.5 deg from light 1 at rotation 48 */
		size_t sy = e ? 7 : 39, sx = e ? 100 : 12;
		for (int k = 0; k < 3; k++)
			img_px(&img, sx, sy)[k] = 1000;
		double pol = ((double)sy + 0.5) / 128 * VT_PI, sun = 1000 * (2 * VT_PI / 256) * (VT_PI / 128) * sin(pol);
		CHECK_OK(env_init(&m, &img, NULL));
		CHECK_OK(relight_weights(&model.rig, &pm, 0, &m, 0, 0, w, &err));
		double got = 0, lj[44];
		for (int j = 0; j < 44; j++) {
			const struct rig_light *lt = &model.rig.light[light[j]];
			double sr = lt->radius_mm / lt->distance_mm;
			lj[j] = w[3 * j + 1] * lt->radiance[1] * 2 * VT_PI * (1 - sqrt(1 - sr * sr));
			got += lj[j];
		}
		int lit = 0;
		for (int j = 0; j < 44; j++)
			lit += lj[j] > 1e-3 * sun;
		printf("  a sun at elevation %.1f deg on a 256 x 128 map: the lamps' light %.5g, the sun's %.5g, on %d "
		       "lamps\n", 90 - pol / DEG, got, sun, lit);
		CHECK(fabs(got / sun - 1) < 1e-3);
		CHECK(lit >= 1 && lit <= 4); /* the tent's lamps around one texel */
		env_free(&m);
		img_free(&img);
	}
	for (int lv = 1; lv < 3; lv++) {
		double ot = log2(e_max[0][lv - 1] / e_max[0][lv]), ob = log2(e_max[1][lv - 1] / e_max[1][lv]);
		printf("  order of the step to level %d: tent %.2f, box %.2f\n", lv, ot, ob);
		CHECK(ot > 1.5);
		CHECK(ob < 1.3);
	}
}

/*
 * render/relight_lobe.h: a refracting pixel whose transport from the arc's
 * directions is a Gaussian lobe (8 degrees) centred between four lamps, in a
 * map with a bright patch inside one light's cell. Eq. 6 hands the patch's
 * light to that cell's lamp and multiplies it by the lamp's response (a
 * quarter of the lobe's peak); the lobe convolved with the map sees it where
 * the lobe is. Also: two highlights far apart and the diffuse plate keep
 * eq. 6 (no lobe).
 */
/*
 * rlobe_fit on a lobe whose peak no lamp saw: a 2-degree lobe with five lamps
 * 5 to 11 degrees from it (the strongest sees 1 % of the peak). Its height is
 * the log-quadratic's extrapolation, and near a sun such a lobe gave a pixel
 * a million times the truth (beer, bridge, 160x120, 12 positions, p2 c1): left
 * to eq. 6 (weight 0). The same lobe with the lamps at 0.4 of those distances
 * is kept, its integral right.
 */
static void test_relight_lobe_unseen_peak(void)
{
	static const double off[5][2] = { { 7, 0 }, { -5, 3 }, { 2, -8 }, { -3, -6 }, { 9, 6 } };
	double r_lamp = 0.5 * VT_PI / 180, s = 2 * VT_PI / 180, cap = 20 * VT_PI / 180;
	double se2 = s * s + r_lamp * r_lamp / 2, P = 0.8;
	for (int near = 0; near < 2; near++) {
		double scale = (near ? 0.4 : 1) * VT_PI / 180, top = 0;
		struct vec3 dir[5];
		float l[15];
		double sd[5];
		for (int j = 0; j < 5; j++) {
			double x = off[j][0] * scale, y = off[j][1] * scale, th = hypot(x, y);
			dir[j] = v3(sin(th) * x / th, sin(th) * y / th, cos(th));
			for (int k = 0; k < 3; k++)
				l[3 * j + k] = (float)(P * exp(-th * th / (2 * se2)));
			top = fmax(top, l[3 * j] / P);
			sd[j] = 1e-7;
		}
		float out[RLOBE_CHANNELS];
		rlobe_fit(5, dir, l, sd, r_lamp, cap, out);
		printf("  a 2-degree lobe, the nearest of five lamps %.1f deg away (%.3g of the peak): weight %g, "
		       "integral %.4g (true %.4g)\n", 5.83 * (near ? 0.4 : 1), top, out[0], out[6],
		       2 * VT_PI * P * se2);
		if (near) {
			CHECK(out[0] == 1);
			CHECK(fabs(out[6] / (2 * VT_PI * P * se2) - 1) < 0.05);
		} else {
			CHECK(top < exp(-2.0)); /* the case: every lamp over 2 s away */
			CHECK(out[0] == 0);
		}
	}
}

/*
 * rlobe_eval of a lobe 1 - 2 texels of the map wide reads the map near its
 * centre (level 0), not the map's mean: a map dark but for a bright patch
 * of 5 x 5 texels, a lobe of 1.5 texels at its middle sees most of the
 * patch's light (relight_lobe.c lobe_convolve; it read the top level before).
 */
static void test_relight_lobe_narrow(void)
{
	struct vt_image img;
	struct env_map em;
	enum { MW = 256, MH = 128 };
	CHECK_OK(img_alloc(&img, MW, MH, 3, NULL));
	for (int y = 62; y < 67; y++)
		for (int x = 126; x < 131; x++)
			for (int c = 0; c < 3; c++)
				img_px(&img, (size_t)x, (size_t)y)[c] = 10;
	CHECK_OK(env_init(&em, &img, NULL));
	img_free(&img);
	double texel = VT_PI / MH, pol = 64.5 * texel, az = 128.5 * 2 * VT_PI / MW - VT_PI, rgb[3];
	struct mat3 id = m3_rot_z(0);
	for (double w = 0.6; w < 2.01; w += 0.7) {
		float lobe[RLOBE_CHANNELS] = { 1, (float)(sin(pol) * cos(az)), (float)(sin(pol) * sin(az)), (float)cos(pol),
					       (float)(w * texel), 1, 1, 1 };
		rlobe_eval(lobe, &em, &id, rgb);
		printf("  a lobe %.1f texels wide on a 5 x 5 patch of 10: %.3f (the map's mean %.4f)\n", w, rgb[1],
		       10.0 * 25 / (MW * MH));
		CHECK(rgb[1] > 5);
	}
	env_free(&em);
}

static void test_relight_lobe(void)
{
	enum { NJ = 44 };
	const struct rig *rig = &model.rig;
	int32_t light[NJ];
	float rot[NJ];
	struct vec3 centre = v3(0, 0, rig->light_arc_z0_mm), ldir[NJ];
	double lpow[NJ];
	for (int j = 0; j < NJ; j++) {
		light[j] = j % 4;
		rot[j] = (float)(24 * (j / 4));
		const struct rig_light *lt = &rig->light[light[j]];
		double sr = lt->radius_mm / lt->distance_mm;
		ldir[j] = v3_norm(v3_sub(rig_light_position(rig, (size_t)light[j], rot[j]), centre));
		lpow[j] = lt->radiance[1] * 2 * VT_PI * (1 - sqrt(1 - sr * sr));
	}
	const struct rig_light *lt0 = &rig->light[0];
	double r_lamp = asin(lt0->radius_mm / lt0->distance_mm), s_eff = 8 * VT_PI / 180;
	double s_lobe = sqrt(s_eff * s_eff - r_lamp * r_lamp / 2), amp = 0.5; /* T's peak, per sr */
	/* between lamps 1 and 2 of rotations 4 and 5 (elevations 35 and 55, the arc's middle) */
	struct vec3 c = v3_norm(v3_add(v3_add(ldir[17], ldir[18]), v3_add(ldir[21], ldir[22])));
	float mean[PCA_DIM], pc[PCA_DIM], coef[NJ];
	for (int i = 0; i < PCA_DIM; i++)
		mean[i] = 0, pc[i] = 1;
	for (int j = 0; j < NJ; j++) {
		/* the response per unit power: the lobe seen through the lamp's disc */
		double th = acos(fmin(1, v3_dot(c, ldir[j])));
		coef[j] = (float)(amp * s_lobe * s_lobe / (s_eff * s_eff) * exp(-th * th / (2 * s_eff * s_eff)) * lpow[j]);
	}
	struct pca_block blk = { .bx = 0, .by = 0, .k = 1, .mean = mean, .pc = pc, .coef = coef };
	struct pca_model pm = { 0 };
	pm.n_images = NJ;
	pm.light = light;
	pm.rotation_deg = rot;
	pm.width = pm.height = PCA_BLOCK;
	pm.n_blocks = 1;
	pm.block = &blk;
	pm.rms_bound = pm.rms_error = 1e-3 * amp * lpow[0]; /* the noise: 1/500 of the peak response */
	struct vt_err err = { "" };
	struct vt_image sm = { 0 };
	CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
	const float *lobe = sm.data + RELIGHT_LOBE_CHANNEL;
	struct vec3 fc = v3(lobe[1], lobe[2], lobe[3]);
	printf("  lobe between four lamps: weight %.3g, centre off by %.2f deg, sigma %.2f deg (true %.2f), "
	       "g %.3g\n", lobe[0], acos(fmin(1, v3_dot(fc, c))) * 180 / VT_PI, lobe[4] * 180 / VT_PI,
	       s_lobe * 180 / VT_PI, sm.data[0]);
	CHECK(lobe[0] == 1);
	CHECK(sm.data[0] < 0.1f); /* hardly a cosine */
	CHECK(acos(fmin(1, v3_dot(fc, c))) < 0.5 * VT_PI / 180);
	CHECK(fabs(lobe[4] / s_lobe - 1) < 0.05);
	/* the map: 0.2 everywhere, 40 in a disc of 4 deg 6 deg from the lobe's centre */
	size_t MW = 512, MH = 256;
	struct vt_image img = { 0 };
	CHECK_OK(img_alloc(&img, MW, MH, 3, NULL));
	struct vec3 t = v3_norm(v3_cross(c, v3(0, 0, 1)));
	struct vec3 pc6 = v3_norm(v3_add(v3_scale(c, cos(6 * VT_PI / 180)), v3_scale(t, sin(6 * VT_PI / 180))));
	double truth = 0;
	for (size_t y = 0; y < MH; y++)
		for (size_t x = 0; x < MW; x++) {
			double pol = (y + 0.5) / (double)MH * VT_PI, az = (x + 0.5) / (double)MW * 2 * VT_PI - VT_PI;
			struct vec3 d = v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
			double e = v3_dot(d, pc6) > cos(4 * VT_PI / 180) ? 40 : 0.2;
			for (int k = 0; k < 3; k++)
				img_px(&img, x, y)[k] = (float)e;
			double th = acos(fmax(-1, fmin(1, v3_dot(d, c))));
			truth += amp * exp(-th * th / (2 * s_lobe * s_lobe)) * e * (2 * VT_PI / MW) * (VT_PI / MH) * sin(pol);
		}
	struct env_map m;
	CHECK_OK(env_init(&m, &img, NULL));
	unsigned flags = RELIGHT_SKIP_BACK | RELIGHT_SKIP_BOTTOM;
	struct vt_image with = { 0 }, eq6 = { 0 };
	CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, &sm, &with, &err));
	CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, NULL, &eq6, &err));
	printf("  lobe between four lamps, a bright patch in one cell: truth %.4g, C' with the lobe %.4g, "
	       "eq. 6 %.4g\n", truth, with.data[1], eq6.data[1]);
	CHECK(isfinite(with.data[1]));
	CHECK(fabs(with.data[1] / truth - 1) < 0.15);
	CHECK(fabs(eq6.data[1] / truth - 1) > 0.3); /* what the lobe is for */
	img_free(&with);
	img_free(&eq6);
	img_free(&sm);
	/* a highlight: one lamp responds (a 3-degree lobe at lamp 17), a patch 18 degrees away
	 * in its cell (beyond 3 sigma of the widest lobe the silent lamps allow): eq. 6 gives
	 * the pixel the patch's light, the lobe less (measured 0.0084 against 0.0118, truth
	 * 0.0017). The widest lobe is an upper bound: with the patch 14 degrees away it took
	 * 13x the truth's light, eq. 6 8x */
	{
		double s3 = 3 * VT_PI / 180, s3e = sqrt(s3 * s3 + r_lamp * r_lamp / 2);
		for (int j = 0; j < NJ; j++) {
			double th = acos(fmin(1, v3_dot(ldir[17], ldir[j])));
			double r = amp * s3 * s3 / (s3e * s3e) * exp(-th * th / (2 * s3e * s3e));
			coef[j] = r * lpow[j] > 3 * pm.rms_bound ? (float)(r * lpow[j]) : 0.0f;
		}
		struct vec3 u = ldir[17], tu = v3_norm(v3_cross(u, v3(0, 0, 1)));
		struct vec3 pp = v3_norm(v3_add(v3_scale(u, cos(18 * VT_PI / 180)), v3_scale(tu, sin(18 * VT_PI / 180))));
		double tr = 0;
		for (size_t y = 0; y < MH; y++)
			for (size_t x = 0; x < MW; x++) {
				double pol = (y + 0.5) / (double)MH * VT_PI, az = (x + 0.5) / (double)MW * 2 * VT_PI - VT_PI;
				struct vec3 d = v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
				double e = v3_dot(d, pp) > cos(4 * VT_PI / 180) ? 40 : 0.2;
				for (int k = 0; k < 3; k++)
					img_px(&img, x, y)[k] = (float)e;
				double th = acos(fmax(-1, fmin(1, v3_dot(d, u))));
				tr += amp * exp(-th * th / (2 * s3 * s3)) * e * (2 * VT_PI / MW) * (VT_PI / MH) * sin(pol);
			}
		env_free(&m);
		CHECK_OK(env_init(&m, &img, NULL));
		CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
		CHECK(sm.data[RELIGHT_LOBE_CHANNEL] == 1);
		CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, &sm, &with, &err));
		CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, NULL, &eq6, &err));
		printf("  a highlight at one lamp, a patch 18 deg away in its cell: truth %.4g, C' with the lobe "
		       "(sigma %.2f deg) %.4g, eq. 6 %.4g\n", tr, sm.data[RELIGHT_LOBE_CHANNEL + 4] * 180 / VT_PI,
		       with.data[1], eq6.data[1]);
		CHECK(isfinite(with.data[1]));
		CHECK(with.data[1] >= tr);
		CHECK(with.data[1] - tr < eq6.data[1] - tr);
		img_free(&with);
		img_free(&eq6);
		img_free(&sm);
	}
	/* two highlights 60 degrees apart: not one lobe, eq. 6 */
	for (int j = 0; j < NJ; j++)
		coef[j] = j == 5 || j == 29 ? (float)(0.3 * lpow[j]) : 0.0f;
	CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
	CHECK(sm.data[RELIGHT_LOBE_CHANNEL] == 0);
	img_free(&sm);
	/* a diffuse plate (every lamp it faces responds): no lobe */
	for (int j = 0; j < NJ; j++)
		coef[j] = (float)(0.8 / VT_PI * fmax(0, ldir[j].z) * lpow[j]);
	CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
	CHECK(sm.data[RELIGHT_LOBE_CHANNEL] == 0);
	img_free(&sm);
	env_free(&m);
	img_free(&img);
}

/*
 * A highlight over a smooth response (render/relight_lobe.h rlobe_spike): a
 * 2-degree lobe seen by lamp 17 alone, over a base every lamp sees (1 % of the
 * highlight's peak, rising with the lamp's elevation, alike at every
 * rotation: light scattered by a liquid behind a glass wall). Neither lobe
 * model of rlobe_fit holds it, and eq. 6 gave the highlight the whole cell's
 * light (beer, 160x120, night, p0 c0: 10x the truth above the foam). The map:
 * 0.2, and 40 in a disc of 4 degrees 18 degrees from lamp 17, in its cell.
 * The highlight's part of C' (C' less that of the base alone) against its
 * truth: the lobe is an upper bound (the widest lobe the silent lamps allow,
 * so the patch's light reaches it) but nearer than eq. 6; and a base without
 * the highlight has none.
 */
static void test_relight_spike_over_base(void)
{
	enum { NJ = 44 };
	const struct rig *rig = &model.rig;
	int32_t light[NJ];
	float rot[NJ];
	struct vec3 centre = v3(0, 0, rig->light_arc_z0_mm), ldir[NJ];
	double lpow[NJ];
	for (int j = 0; j < NJ; j++) {
		light[j] = j % 4;
		rot[j] = (float)(24 * (j / 4));
		const struct rig_light *lt = &rig->light[light[j]];
		double sr = lt->radius_mm / lt->distance_mm;
		ldir[j] = v3_norm(v3_sub(rig_light_position(rig, (size_t)light[j], rot[j]), centre));
		lpow[j] = lt->radiance[1] * 2 * VT_PI * (1 - sqrt(1 - sr * sr));
	}
	const struct rig_light *lt0 = &rig->light[0];
	double r_lamp = asin(lt0->radius_mm / lt0->distance_mm), amp = 0.5;
	double s2d = 2 * VT_PI / 180, s2e = sqrt(s2d * s2d + r_lamp * r_lamp / 2);
	float mean[PCA_DIM], pc[PCA_DIM], coef[2][NJ];
	for (int i = 0; i < PCA_DIM; i++)
		mean[i] = 0, pc[i] = 1;
	for (int j = 0; j < NJ; j++) {
		double base = 0.01 * amp * (0.2 + fmax(0, ldir[j].z)) * lpow[j];
		coef[0][j] = (float)base;
		coef[1][j] = (float)(base + (j == 17 ? amp * s2d * s2d / (s2e * s2e) * lpow[j] : 0));
	}
	struct vec3 u = ldir[17], tu = v3_norm(v3_cross(u, v3(0, 0, 1)));
	struct vec3 pp = v3_norm(v3_add(v3_scale(u, cos(18 * VT_PI / 180)), v3_scale(tu, sin(18 * VT_PI / 180))));
	size_t MW = 512, MH = 256;
	struct vt_image img = { 0 };
	CHECK_OK(img_alloc(&img, MW, MH, 3, NULL));
	double tr = 0;
	for (size_t y = 0; y < MH; y++)
		for (size_t x = 0; x < MW; x++) {
			double pol = (y + 0.5) / (double)MH * VT_PI, az = (x + 0.5) / (double)MW * 2 * VT_PI - VT_PI;
			struct vec3 d = v3(sin(pol) * cos(az), sin(pol) * sin(az), cos(pol));
			double e = v3_dot(d, pp) > cos(4 * VT_PI / 180) ? 40 : 0.2;
			for (int k = 0; k < 3; k++)
				img_px(&img, x, y)[k] = (float)e;
			double th = acos(fmax(-1, fmin(1, v3_dot(d, u))));
			tr += amp * exp(-th * th / (2 * s2d * s2d)) * e * (2 * VT_PI / MW) * (VT_PI / MH) * sin(pol);
		}
	struct env_map m;
	CHECK_OK(env_init(&m, &img, NULL));
	unsigned flags = RELIGHT_SKIP_BACK | RELIGHT_SKIP_BOTTOM;
	double c1[2][2]; /* [base, base + highlight][eq. 6 alone, with the models] */
	float spike_ch[2];
	struct vt_err err = { "" };
	for (int h = 0; h < 2; h++) {
		struct pca_block blk = { .bx = 0, .by = 0, .k = 1, .mean = mean, .pc = pc, .coef = coef[h] };
		struct pca_model pm = { 0 };
		pm.n_images = NJ;
		pm.light = light;
		pm.rotation_deg = rot;
		pm.width = pm.height = PCA_BLOCK;
		pm.n_blocks = 1;
		pm.block = &blk;
		pm.rms_bound = pm.rms_error = 1e-3 * amp * lpow[0];
		struct vt_image sm = { 0 }, with = { 0 }, eq6 = { 0 };
		CHECK_OK(relight_smoothness(rig, &pm, &sm, &err));
		spike_ch[h] = sm.data[RELIGHT_SPIKE_CHANNEL];
		CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, &sm, &with, &err));
		CHECK_OK(relight_view(rig, &pm, 0, &m, 0, flags, NULL, NULL, &eq6, &err));
		c1[h][0] = eq6.data[1];
		c1[h][1] = with.data[1];
		img_free(&sm);
		img_free(&with);
		img_free(&eq6);
	}
	double hl = c1[1][1] - c1[0][1], he = c1[1][0] - c1[0][0];
	printf("  a highlight over a base: the highlight's C' %.4g (eq. 6 %.4g), truth %.4g; image %g\n", hl, he,
	       tr, spike_ch[1] - 1);
	CHECK(spike_ch[0] == 0);
	CHECK(spike_ch[1] == 18); /* 1 + image 17 */
	CHECK(isfinite(hl));
	CHECK(hl >= 0.9 * tr);
	CHECK(hl - tr < 0.8 * (he - tr)); /* measured 0.0081 against 0.0107, truth 0.00077 */
	env_free(&m);
	img_free(&img);
}

/* Lab camera of view v with the object at its turntable angle. */
static struct rig_camera lab_cam(size_t v)
{
	struct rig_camera c;
	hull_camera_to_object(&model.view[v].cam, -model.view[v].turntable_deg, &c);
	return c;
}

static void test_captured_reproduces(void)
{
	/* (position, camera): with an environment matte, and without (camera 2) */
	static const int cases[][2] = { { 0, 0 }, { 1, 4 }, { 2, 2 }, { 3, 5 } };
	for (size_t k = 0; k < 4; k++) {
		size_t v = (size_t)cases[k][0] * model.rig.n_cameras + (size_t)cases[k][1];
		bool em = model.view[v].em.data != NULL;
		int terms = em ? RND_TERM_ALL : RND_TERM_REFLECT;
		struct vt_image out = { 0 }, al = { 0 }, ref = { 0 }, ral = { 0 };
		struct rnd_opts o;
		struct rnd_stats st;
		struct vt_err err = { "" };
		struct rig_camera cam = lab_cam(v);
		rnd_opts_default(&o);
		o.terms = terms;
		CHECK_OK(rnd_render(&model, &env, &cam, model.view[v].turntable_deg, &o, &out, &al, &st,
				    &err));
		CHECK_OK(rnd_composite_view(&model, &env, v, model.view[v].turntable_deg, terms, &ref,
					    &ral, &err));
		if (!out.data || !ref.data)
			continue;
		double max_a = 0, max_c = 0, max_am = 0;
		size_t n_obj = 0;
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++) {
				double a = img_px(&al, x, y)[0], ra = img_px(&ral, x, y)[0];
				max_a = fmax(max_a, fabs(a - ra));
				if (a > 0) {
					n_obj++;
					/* and the matte itself where the ray meets the hull */
					max_am = fmax(max_am, fabs(a - img_px(&model.view[v].alpha, x, y)[0]));
				}
				for (int c = 0; c < 3; c++) {
					double r = img_px(&ref, x, y)[c];
					max_c = fmax(max_c, fabs(img_px(&out, x, y)[c] - r) / fmax(1e-3, fabs(r)));
				}
			}
		/* tolerance: float rounding of the back-projection, 1e-4 alpha, 1e-3 relative colour */
		CHECK(max_a < 1e-4);
		CHECK(max_am < 1e-4);
		CHECK(max_c < 1e-3);
		CHECK(n_obj > 100 && st.object_pixels >= n_obj);
		printf("  view p%d c%d (%s): %zu object px, max |alpha diff| %.2g, max rel colour diff %.2g\n",
		       cases[k][0], cases[k][1], em ? "all terms" : "reflectance", n_obj, max_a, max_c);
		img_free(&out);
		img_free(&al);
		img_free(&ref);
		img_free(&ral);
	}
}

/*
 * The fill (render.c shade_fill): a novel view rendered with the default
 * fill_tol against every pixel shaded (fill_tol 0). Some pixels take their
 * shaded neighbours' interpolation, some are shaded; the same pixels are
 * the object, and the picture moves little: PSNR over the object's pixels
 * (peak: the exact frame's largest value) measured 48.6 dB, 1131 of 2703
 * object pixels filled (48.1 dB, 1028 with the one-level fill at 0.1); at
 * least 40 dB.
 */
/* A novel view, w x h: between cameras 0 and 1 in elevation, 22.5 deg from their position, at the object. */
static struct rig_camera novel_cam(size_t w, size_t h)
{
	struct rig_camera cam = model.rig.cam[0];
	rig_camera_resize(&cam, w, h, NULL);
	struct vec3 mid = v3_scale(v3_add(model.rig.cam[0].center, model.rig.cam[1].center), 0.5);
	struct mat3 rz = m3_rot_z(22.5 * DEG);
	mid = m3_apply(&rz, mid);
	struct vec3 f = v3_norm(v3_sub(v3(0, 0, 70), mid)), r = v3_norm(v3_cross(f, v3(0, 0, 1))),
		    dn = v3_cross(f, r);
	cam.center = mid;
	cam.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	return cam;
}

/*
 * The relit images' light cells kept in the model across frames (one set per
 * turntable angle) and the map's tables per map (render/shade.h): a frame
 * relit again after a frame in another map is the same frame, pixel for pixel,
 * and so is that other map's frame rendered again after the model dropped its
 * cells (nothing of the first map left in it); the two maps' frames differ.
 */
static void test_relit_cells_kept(void)
{
	struct rig_camera cam = novel_cam(96, 72);
	struct vt_image out[6] = { { 0 } }, img;
	struct env_map e[2];
	struct rnd_opts o;
	struct rnd_stats st;
	struct vt_err err = { "" };
	rnd_opts_default(&o);
	make_env(256, 128, &img); /* above RELIGHT_MAP_ROWS: the cells read the map reduced */
	CHECK_OK(env_init(&e[0], &img, NULL));
	for (size_t i = 0; i < img_count(&img); i += 3) {
		float t = img.data[i];
		img.data[i] = img.data[i + 2];
		img.data[i + 2] = 2 * t;
	}
	CHECK_OK(env_init(&e[1], &img, NULL));
	img_free(&img);
	int map[3] = { 0, 1, 0 };
	for (int k = 0; k < 3; k++)
		CHECK_OK(rnd_render(&model, &e[map[k]], &cam, 0, &o, &out[k], NULL, &st, &err));
	CHECK(model.relit_cells != NULL && model.n_relit_cells == model.n_views + 1 && model.relit_cells[0].cell);
	for (size_t i = 0; model.relit_cells && i < model.n_relit_cells; i++)
		relight_cells_free(&model.relit_cells[i]);
	model.relit_env = 0;
	CHECK_OK(rnd_render(&model, &e[1], &cam, 0, &o, &out[3], NULL, &st, &err));
	size_t n = img_count(&out[0]), same2 = 0, same3 = 0, same1 = 0;
	for (size_t i = 0; out[1].data && out[2].data && out[3].data && i < n; i++) {
		same1 += out[1].data[i] == out[0].data[i];
		same2 += out[2].data[i] == out[0].data[i];
		same3 += out[3].data[i] == out[1].data[i];
	}
	CHECK(n > 0 && same2 == n && same3 == n && same1 < n);
	/*
	 * The relit images made by several threads at once (shade_point.c
	 * lazy_relit: the cache's part under the lock, the rest outside it) are
	 * those of one thread: each map new to the render, so relit afresh.
	 */
	size_t par0 = 0, par1 = 0;
	o.threads = 4;
	for (int k = 0; k < 2; k++) {
		CHECK_OK(rnd_render(&model, &e[k], &cam, 0, &o, &out[4 + k], NULL, &st, &err));
		for (size_t i = 0; out[4 + k].data && out[k].data && i < n; i++)
			*(k ? &par1 : &par0) += out[4 + k].data[i] == out[k].data[i];
	}
	printf("  %zu values: 4 threads against 1 alike, map 0 %zu, map 1 %zu\n", n, par0, par1);
	CHECK(par0 == n && par1 == n);
	for (int k = 0; k < 6; k++)
		img_free(&out[k]);
	env_free(&e[0]);
	env_free(&e[1]);
}

static void test_fill(void)
{
	struct rig_camera cam = novel_cam(256, 192);
	struct vt_image out = { 0 }, al = { 0 }, ex = { 0 }, exa = { 0 };
	struct rnd_opts o;
	struct rnd_stats st, ste;
	struct vt_err err = { "" };
	rnd_opts_default(&o);
	CHECK(o.fill_tol > 0);
	CHECK_OK(rnd_render(&model, &env, &cam, 0, &o, &out, &al, &st, &err));
	o.fill_tol = 0;
	CHECK_OK(rnd_render(&model, &env, &cam, 0, &o, &ex, &exa, &ste, &err));
	if (!out.data || !ex.data)
		return;
	double peak = 0, se = 0, da = 0;
	size_t n = 0;
	for (size_t i = 0; i < img_count(&ex); i++)
		peak = fmax(peak, ex.data[i]);
	for (size_t i = 0; i < img_count(&exa); i++) {
		da = fmax(da, fabs(al.data[i] - exa.data[i]));
		if (!(exa.data[i] > 0))
			continue;
		for (int c = 0; c < 3; c++) {
			double d = out.data[3 * i + c] - ex.data[3 * i + c];
			se += d * d;
		}
		n += 3;
	}
	double psnr = n && se > 0 ? 10 * log10(peak * peak / (se / (double)n)) : INFINITY;
	printf("  fill: %zu of %zu object px filled, PSNR %.1f dB against every pixel shaded, max |alpha diff| %.3g\n",
	       st.filled, st.object_pixels, psnr, da);
	CHECK(ste.filled == 0);
	CHECK(st.filled > 0 && st.filled < st.object_pixels);
	CHECK(st.object_pixels == ste.object_pixels);
	CHECK(psnr > 40);
	img_free(&out);
	img_free(&al);
	img_free(&ex);
	img_free(&exa);
}

/*
 * The fill's test (render.h rnd_fill_agree): alpha within tol; each channel
 * within tol of the brightest channel, or of the floor where that is
 * larger: two dark pixels 50 % apart agree under a floor 100 times
 * brighter, not without it; bright pixels 20 % apart never do.
 */
static void test_fill_agree(void)
{
	const double dark[2][4] = { { 1, 0.001, 0.001, 0.001 }, { 1, 0.0015, 0.001, 0.001 } };
	const double bright[2][4] = { { 1, 1.0, 1.0, 1.0 }, { 1, 1.2, 1.0, 1.0 } };
	const double edge[2][4] = { { 1, 0.5, 0.5, 0.5 }, { 0.8, 0.5, 0.5, 0.5 } };
	CHECK(!rnd_fill_agree(dark, 2, 0.07, 0));
	CHECK(rnd_fill_agree(dark, 2, 0.07, 0.1));
	CHECK(!rnd_fill_agree(bright, 2, 0.07, 0.1));
	CHECK(rnd_fill_agree(bright, 2, 0.25, 0.1));
	CHECK(!rnd_fill_agree(edge, 2, 0.07, 10));
	CHECK(!rnd_fill_agree(dark, 2, 0, 0.1));
	CHECK(!rnd_fill_agree(dark, 0, 0.07, 0.1));
	CHECK(!rnd_fill_agree(dark, 2, 0.07, NAN) && rnd_fill_agree(dark, 1, 0.07, NAN));
}

/*
 * The fill's levels (render.c shade_fill): under a uniform map the sphere's
 * terms vary little inside its outline. At fill_tol 1 (the 4-pixel level at
 * 1/4 of it) most cells of the 4-pixel grid agree and more than 80 % of the
 * object pixels are filled (measured 89.7 %), which a fill between the
 * pixels of the 2-pixel grid alone cannot reach: it shades all of them, a
 * quarter. At the default tolerance the frame stays within 40 dB of every
 * pixel shaded over the object.
 */
static void test_fill_levels(void)
{
	struct rig_camera cam = model.rig.cam[0];
	rig_camera_resize(&cam, 512, 384, NULL);
	struct vt_image flat = { 0 }, out = { 0 }, ex = { 0 }, exa = { 0 }, loose = { 0 };
	struct env_map uni;
	struct rnd_opts o;
	struct rnd_stats st, ste, stl;
	struct vt_err err = { "" };
	CHECK_OK(img_alloc(&flat, 8, 4, 3, &err));
	for (size_t i = 0; i < img_count(&flat); i++)
		flat.data[i] = 0.5f;
	CHECK_OK(env_init(&uni, &flat, &err));
	/* a novel view half-way between turntable positions 0 and 1, zoomed in 3 times: the sphere fills most of the frame */
	struct mat3 rz = m3_rot_z(22.5 * DEG);
	struct vec3 mid = m3_apply(&rz, model.rig.cam[0].center);
	struct vec3 f = v3_norm(v3_sub(C0, mid)), r = v3_norm(v3_cross(f, v3(0, 0, 1))), dn = v3_cross(f, r);
	cam.center = mid;
	cam.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	cam.fx *= 3;
	cam.fy *= 3;
	rnd_opts_default(&o);
	CHECK_OK(rnd_render(&model, &uni, &cam, 0, &o, &out, NULL, &st, &err));
	o.fill_tol = 1;
	CHECK_OK(rnd_render(&model, &uni, &cam, 0, &o, &loose, NULL, &stl, &err));
	o.fill_tol = 0;
	CHECK_OK(rnd_render(&model, &uni, &cam, 0, &o, &ex, &exa, &ste, &err));
	double peak = 0, se = 0;
	size_t n = 0;
	for (size_t i = 0; out.data && ex.data && exa.data && i < img_count(&exa); i++) {
		if (!(exa.data[i] > 0))
			continue;
		for (int c = 0; c < 3; c++) {
			double d = out.data[3 * i + c] - ex.data[3 * i + c];
			peak = fmax(peak, ex.data[3 * i + c]);
			se += d * d;
			n++;
		}
	}
	double psnr = n && se > 0 ? 10 * log10(peak * peak / (se / (double)n)) : INFINITY;
	printf("  fill levels, uniform map: %zu of %zu object px filled at fill_tol 1, %zu at the default (%.1f dB to every pixel shaded)\n",
	       stl.filled, stl.object_pixels, st.filled, psnr);
	CHECK(stl.object_pixels > 10000 && stl.object_pixels == ste.object_pixels);
	CHECK(5 * stl.filled > 4 * stl.object_pixels);
	CHECK(st.filled > 0 && psnr > 40);
	img_free(&flat);
	img_free(&out);
	img_free(&loose);
	img_free(&ex);
	img_free(&exa);
	env_free(&uni);
}

static void test_novel_alpha(void)
{
	/* half-way between cameras 0 and 1 and between turntable positions 0 and 1 */
	struct rig_camera cam = model.rig.cam[0];
	rig_camera_resize(&cam, 128, 96, NULL);
	struct vec3 mid = v3_scale(v3_add(model.rig.cam[0].center, model.rig.cam[1].center), 0.5);
	struct vec3 target = v3(0, 0, 70);
	struct mat3 rz = m3_rot_z(22.5 * DEG);
	mid = m3_apply(&rz, mid);
	struct vec3 f = v3_norm(v3_sub(target, mid)), r = v3_norm(v3_cross(f, v3(0, 0, 1))),
		    dn = v3_cross(f, r);
	cam.center = mid;
	cam.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	struct vt_image out = { 0 }, al = { 0 }, truth = { 0 };
	struct rnd_opts o;
	struct rnd_stats st;
	struct vt_err err = { "" };
	rnd_opts_default(&o);
	CHECK_OK(rnd_render(&model, &env, &cam, 0, &o, &out, &al, &st, &err));
	coverage(&cam, C0, R0, &truth);
	double sum = 0, inter = 0, uni = 0, sum_a = 0, sum_t = 0;
	size_t n = 0;
	for (size_t i = 0; i < 128 * 96; i++) {
		double a = al.data[i], t = truth.data[i];
		sum_a += a;
		sum_t += t;
		if (a <= 0 && t <= 0)
			continue;
		sum += fabs(a - t);
		n++;
		inter += a > 0.5 && t > 0.5;
		uni += a > 0.5 || t > 0.5;
	}
	double mae = n ? sum / (double)n : 1, iou = uni ? inter / uni : 0;
	if (getenv("VT_RENDER_DEBUG")) {
		pngio_write_preview("/tmp/novel_alpha.png", &al, 0, NULL);
		pngio_write_preview("/tmp/novel_truth.png", &truth, 0, NULL);
	}
	printf("  novel view: alpha vs true coverage over %zu px: mean |diff| %.3f, IoU %.3f, "
	       "area ratio %.3f\n", n, mae, iou, sum_a / sum_t);
	/*
	 * Tolerance: the covered area within 3 % of the true coverage (measured
	 * 0.987; before rim pixels were shaded it was 0.918). Per pixel the rim
	 * is about a pixel off: the hull of 8 positions 45 degrees apart stands
	 * up to R (1 / cos 22.5 deg - 1) = 3.3 mm (~1 px) outside the sphere, and
	 * the nearest views see such hull points near their own soft rims; hence
	 * IoU > 0.8 and mean |diff| < 0.2 over pixels either side covers (with 24
	 * positions 15 degrees apart: IoU 0.96, mean |diff| 0.06, area 0.977).
	 */
	CHECK(iou > 0.8);
	CHECK(mae < 0.2);
	CHECK(fabs(sum_a / sum_t - 1) < 0.03);
	for (size_t i = 0; i < img_count(&out); i++)
		CHECK(isfinite(out.data[i]));
	/*
	 * Speckle (issue 14): pixels more than 50 % (and 1 % of the peak) off the
	 * median luminance of their 3x3 neighbourhood. The model is smooth (one
	 * lobe straight through, light images proportional to coverage). Measured
	 * 24 of 728 object pixels (3.3 %), all rim pixels (centre ray off the
	 * hull, alpha up to 0.99 from the mattes) that got alpha and C' but no
	 * C'' (render.h); with their neighbour's C'' per unit alpha (render.c
	 * rim_lobes) 0 of 728. Bound: 1 % of the object pixels (7 of 728).
	 */
	size_t outl = 0, obj = 0;
	double peak = 0;
	for (size_t i = 0; i < 128 * 96; i++)
		peak = fmax(peak, 0.2126 * out.data[3 * i] + 0.7152 * out.data[3 * i + 1] +
					  0.0722 * out.data[3 * i + 2]);
	for (size_t y = 1; y + 1 < 96; y++)
		for (size_t x = 1; x + 1 < 128; x++) {
			double v[9], l = 0;
			int k = 0;
			if (al.data[y * 128 + x] <= 0)
				continue;
			obj++;
			for (int j = -1; j <= 1; j++)
				for (int i = -1; i <= 1; i++) {
					const float *q = img_px(&out, x + (size_t)i, y + (size_t)j);
					v[k] = 0.2126 * q[0] + 0.7152 * q[1] + 0.0722 * q[2];
					if (i == 0 && j == 0)
						l = v[k];
					k++;
				}
			for (int a = 1; a < 9; a++)
				for (int b = a; b > 0 && v[b - 1] > v[b]; b--) {
					double t = v[b];
					v[b] = v[b - 1];
					v[b - 1] = t;
				}
			if (fabs(l - v[4]) > 0.5 * v[4] && fabs(l - v[4]) > 0.01 * peak) {
				outl++;
				if (getenv("VT_RENDER_DEBUG"))
					printf("  outlier (%zu, %zu): lum %.4g, median %.4g, alpha %.3f\n", x, y, l, v[4],
					       al.data[y * 128 + x]);
			}
		}
	printf("  novel view: %zu of %zu object pixels off their 3x3 median by > 50 %%\n", outl, obj);
	CHECK(obj > 100);
	CHECK(outl <= obj / 100);
	img_free(&out);
	img_free(&al);
	img_free(&truth);
}

static void test_clear_results(void)
{
	struct vt_image out = { 0 }, al = { 0 };
	struct rnd_opts o;
	struct rnd_stats st;
	struct vt_err err = { "" };
	rnd_opts_default(&o);
	/* a camera inside the hull */
	struct rig_camera cam = lab_cam(0);
	cam.center = C0;
	CHECK(rnd_render(&model, &env, &cam, 0, &o, &out, &al, &st, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "inside the object's hull") != NULL);
	CHECK(out.data == NULL);
	/* looking away: the map alone, alpha 0, zero object pixels */
	cam = lab_cam(0);
	struct mat3 flip = m3_rot_z(VT_PI);
	cam.R = m3_mul(&cam.R, &flip);
	for (int exact = 0; exact < 2; exact++) {
		/* the default (its uv on lines along rows: within 0.01 texel, a few 1e-5 here), and exact */
		o.bg_tol = exact ? 0 : RND_BG_TOL;
		CHECK_OK(rnd_render(&model, &env, &cam, 0, &o, &out, &al, &st, &err));
		CHECK(st.object_pixels == 0);
		if (out.data) {
			struct vec3 org, d;
			double bg[3];
			rig_camera_ray(&cam, 10.5, 20.5, &org, &d);
			env_lookup(&env, d, bg);
			CHECK_NEAR(img_px(&out, 10, 20)[1], bg[1], exact ? 1e-6 : 1e-4);
			double amax = 0;
			for (size_t i = 0; i < img_count(&al); i++)
				amax = fmax(amax, al.data[i]);
			CHECK(amax == 0);
		}
		img_free(&out);
		img_free(&al);
	}
	o.bg_tol = RND_BG_TOL;
	/* any map size, including 1x1 */
	struct vt_image one;
	struct env_map m1;
	make_env(1, 1, &one);
	CHECK_OK(env_init(&m1, &one, NULL));
	cam = lab_cam(0);
	CHECK_OK(rnd_render(&model, &m1, &cam, 0, &o, &out, &al, &st, &err));
	bool finite = out.data != NULL;
	for (size_t i = 0; out.data && i < img_count(&out); i++)
		finite = finite && isfinite(out.data[i]);
	CHECK(finite && st.object_pixels > 100);
	img_free(&out);
	img_free(&al);
	env_free(&m1);
	img_free(&one);
	/* a bad camera */
	cam.width = 0;
	CHECK(rnd_render(&model, &env, &cam, 0, &o, &out, &al, &st, &err) == -VT_ERANGE);
}

static void test_missing_viewpoints(void)
{
	/* drop half of the viewpoints' fit results: the hull keeps its bits, the renderer the rest */
	struct rnd_model m2 = model;
	struct hull h2;
	struct vt_err err = { "" };
	size_t keep = 0;
	long *map = NULL;
	m2.view = calloc(model.n_views, sizeof(struct rnd_view));
	for (size_t v = 0; v < model.n_views; v++)
		if (v % 2 == 0) {
			m2.view[keep] = model.view[v]; /* shallow: borrowed images */
			memset(&m2.view[keep++].relit, 0, sizeof(struct vt_image));
		}
	m2.n_views = keep;
	m2.hull_to_view = NULL;
	m2.grid = NULL;
	memset(&m2.hull, 0, sizeof(m2.hull));
	m2.relit_env = 0;
	/* a copy of the hull through hull.bin */
	char path[300];
	snprintf(path, sizeof(path), "%s/hull.bin", check_tmpdir());
	CHECK_OK(hullio_write(path, &model.hull, &err));
	CHECK_OK(hullio_read(path, &h2, &err));
	CHECK_OK(rnd_model_set_hull(&m2, &h2, &err));
	CHECK(m2.n_missing == model.n_views - keep);
	struct rig_camera cam = lab_cam(0);
	struct vt_image out = { 0 }, al = { 0 };
	struct rnd_stats st;
	struct rnd_opts o;
	rnd_opts_default(&o);
	o.terms = RND_TERM_ENVMATTE; /* the borrowed views' relit images stay the model's */
	CHECK_OK(rnd_render(&m2, &env, &cam, 0, &o, &out, &al, &st, &err));
	CHECK(st.object_pixels > 100);
	double diff = 0;
	for (size_t i = 0; al.data && i < W * H; i++)
		diff += fabs(al.data[i] - model.view[0].alpha.data[2 * i]);
	CHECK(al.data && diff / (W * H) < 0.02); /* view 0 kept: still reproduced */
	img_free(&out);
	img_free(&al);
	/* every viewpoint missing: a clear error */
	struct hull h3;
	CHECK_OK(hullio_read(path, &h3, &err));
	struct rnd_model m3 = m2;
	m3.n_views = 1;
	m3.view = calloc(1, sizeof(struct rnd_view));
	m3.view[0] = model.view[1];
	m3.view[0].pos = 99;
	m3.hull_to_view = NULL;
	m3.grid = NULL;
	memset(&m3.hull, 0, sizeof(m3.hull));
	CHECK(rnd_model_set_hull(&m3, &h3, &err) == -VT_EMISSING);
	CHECK(strstr(err.msg, "none of the hull") != NULL);
	(void)map;
	/* free only what m2/m3 own: hull, index, grid, view arrays */
	hull_free(&m2.hull);
	free(m2.hull_to_view);
	hull_free(&m3.hull);
	free(m3.hull_to_view);
	free(m3.view);
	free(m2.view);
	/* the grids are private; release through a model holding nothing else */
	struct rnd_model g2 = { 0 };
	g2.grid = m2.grid;
	rnd_model_free(&g2);
	struct rnd_model g3 = { 0 };
	g3.grid = m3.grid;
	rnd_model_free(&g3);
}

static void test_spool_errors(void)
{
	/* a spool on disk: rig, plan, one viewpoint's alpha; then a missing and a corrupt hull */
	char dir[300], path[400], cmd[1000];
	struct vt_err err = { "" };
	struct rnd_model m;
	snprintf(dir, sizeof(dir), "%s", check_tmpdir());
	CHECK(rnd_model_load(dir, &m, &err) != 0); /* no rig.json */
	snprintf(cmd, sizeof(cmd), "cp etc/rig-sim.json %s/rig.json && cp etc/plans/demo.json %s/plan.json",
		 dir, dir);
	CHECK(system(cmd) == 0);
	CHECK(rnd_model_load_views(dir, &m, &err) == -VT_EMISSING);
	CHECK(strstr(err.msg, "no viewpoint has fit results") != NULL);
	snprintf(path, sizeof(path), "%s/fit/p000/c0", dir);
	CHECK_OK(af_mkdirs(path, &err));
	snprintf(path, sizeof(path), "%s/fit/p000/c0/alpha.exr", dir);
	static const char *const as[] = { "A", "S" };
	CHECK_OK(exrio_write(path, &model.view[0].alpha, as, NULL, &err));
	CHECK(rnd_model_load(dir, &m, &err) == -VT_EMISSING);
	CHECK(strstr(err.msg, "scanrender hull") != NULL);
	snprintf(path, sizeof(path), "%s/model", dir);
	CHECK_OK(af_mkdirs(path, &err));
	rnd_hull_path(dir, path, sizeof(path));
	CHECK_OK(hullio_write(path, &model.hull, &err));
	CHECK_OK(rnd_model_load(dir, &m, &err));
	CHECK(m.n_views == 1 && m.n_missing == model.n_views - 1);
	rnd_model_free(&m);
	FILE *f = fopen(path, "r+b");
	CHECK(f != NULL);
	if (f) {
		fseek(f, 1000, SEEK_SET);
		int byte = fgetc(f);
		fseek(f, 1000, SEEK_SET);
		fputc(0x42 ^ byte, f);
		fclose(f);
	}
	int rc = rnd_model_load(dir, &m, &err);
	CHECK(rc == -VT_ECORRUPT);
	CHECK(strstr(err.msg, "hull.bin") != NULL && strstr(err.msg, "CRC") != NULL);
	printf("  corrupt hull: %s\n", err.msg);
}

/* A view with the frames of the model's view v and an em of w x h whose pixel (x, y) holds fn's lobes. */
static void needle_view(size_t v, size_t w, size_t h, struct rnd_view *out)
{
	*out = model.view[v];
	out->em = (struct vt_image){ 0 };
	out->em_bottom = (struct vt_image){ 0 };
	out->em_footprint[0] = out->em_footprint[1] = false;
	memset(out->lobes, 0, sizeof(out->lobes)); /* the model's view keeps its own tables */
	img_alloc(&out->em, w, h, EM_CHANNELS, NULL);
}

static struct em_lobe lobe_at(const struct rnd_view *v, size_t x, size_t y)
{
	struct em_fit f;
	em_unpack(img_px(&v->em, x, y), &f);
	return f.lobe[0];
}

/*
 * The footprint floor (render.h): needles whose centres move 12 monitor px per
 * image column (and none per row) widen to sigma 12 / sqrt(12) along u and
 * stay as they were along v; a lobe already wider than its footprint is
 * untouched; a second pass changes nothing.
 */
static void test_footprint_floor(void)
{
	struct rnd_view v;
	struct rnd_model m = { 0 };
	needle_view(0, 8, 4, &v);
	for (size_t y = 0; y < 4; y++)
		for (size_t x = 0; x < 8; x++) {
			struct em_fit f = { 0 };
			f.count = 1;
			if (y >= 2) /* resolved: 20 x 10 px, rotated, over a 12 px footprint */
				f.lobe[0] = (struct em_lobe){ { 0.5, 0.5, 0.5 }, 300 + 12.0 * x, 100, 20, 10, 0.4 };
			else
				f.lobe[0] = (struct em_lobe){ { 0.5, 0.5, 0.5 }, 300 + 12.0 * x, 100, 0.05, 0.05, 1.2 };
			em_pack(&f, img_px(&v.em, x, y));
		}
	m.view = &v;
	m.n_views = 1;
	rnd_model_floor_lobes(&m, 1);
	CHECK(v.em_footprint[RIG_BACK]);
	for (size_t x = 0; x < 8; x++) {
		struct em_lobe l = lobe_at(&v, x, 0), r = lobe_at(&v, x, 3);
		CHECK_NEAR(l.sigma_major, 12 / sqrt(12.0), 1e-3);
		CHECK_NEAR(l.sigma_minor, 0.05, 1e-4);
		CHECK_NEAR(sin(l.theta), 0, 1e-4); /* along u */
		CHECK_NEAR(l.u, 300 + 12.0 * x, 1e-3);
		CHECK_NEAR(l.a[0], 0.5, 1e-6);
		CHECK_NEAR(r.sigma_major, 20, 1e-4);
		CHECK_NEAR(r.sigma_minor, 10, 1e-4);
		CHECK_NEAR(r.theta, 0.4, 1e-5);
	}
	struct em_lobe before = lobe_at(&v, 4, 0);
	v.em_footprint[RIG_BACK] = false;
	rnd_model_floor_lobes(&m, 1);
	struct em_lobe after = lobe_at(&v, 4, 0);
	CHECK_NEAR(after.sigma_major, before.sigma_major, 1e-5);
	CHECK_NEAR(after.theta, before.theta, 1e-5);
	/* the lobe table follows the floored matte */
	CHECK(v.lobes[RIG_BACK].src == v.em.data && v.lobes[RIG_BACK].first);
	CHECK(v.lobes[RIG_BACK].first[8 * 4] == 8 * 4);
	img_free(&v.em);
	free(v.lobes[RIG_BACK].first);
	free(v.lobes[RIG_BACK].lobe);
}

/*
 * A diffuse patch the fit could not resolve (foam): needles of 0.05 px at
 * scattered monitor points, neighbour to neighbour. Rendered from its own
 * viewpoint in a map of fine stripes, the needles without the floor sample
 * single texels (sparkles: the pixels' relative spread is 0.69); with it each
 * pixel averages over the footprint the scatter implies, as the real pixel
 * does (measured 0.15: where the neighbours' scatter happens to be nearly
 * parallel the floored lobe stays thin across it), below 0.3.
 */
static void test_footprint_render(void)
{
	size_t v = 0;
	struct rnd_view *vw = &model.view[v];
	struct vt_image keep = vw->em, stripes = { 0 }, out = { 0 }, al = { 0 };
	struct env_map sm;
	struct vt_err err = { "" };
	bool kept_flag = vw->em_footprint[RIG_BACK];
	img_alloc(&stripes, 256, 128, 3, NULL);
	for (size_t y = 0; y < 128; y++)
		for (size_t x = 0; x < 256; x++)
			for (int c = 0; c < 3; c++)
				img_px(&stripes, x, y)[c] = (x / 2 + y / 2) % 2 ? 2.0f : 0.0f;
	CHECK_OK(env_init(&sm, &stripes, &err));
	vw->em = (struct vt_image){ 0 };
	img_alloc(&vw->em, W, H, EM_CHANNELS, NULL);
	uint32_t hsh = 12345;
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++) {
			struct em_fit f = { 0 };
			double a = img_px(&vw->alpha, x, y)[0];
			hsh = hsh * 1664525u + 1013904223u;
			double ru = (double)(hsh >> 8) / 16777216.0;
			hsh = hsh * 1664525u + 1013904223u;
			double rv = (double)(hsh >> 8) / 16777216.0;
			if (a > 0.05) {
				f.count = 1;
				f.lobe[0] = (struct em_lobe){ { 0.5 * a, 0.5 * a, 0.5 * a },
							      vw->mon_w_px * (0.2 + 0.6 * ru),
							      vw->mon_h_px * (0.2 + 0.6 * rv), 0.05, 0.05, 0 };
			}
			em_pack(&f, img_px(&vw->em, x, y));
		}
	vw->em_footprint[RIG_BACK] = false;
	CHECK_OK(rnd_composite_view(&model, &sm, v, vw->turntable_deg, RND_TERM_ENVMATTE, &out, &al,
				    &err));
	double s = 0, s2 = 0;
	size_t n = 0;
	for (size_t y = 0; out.data && y < H; y++)
		for (size_t x = 0; x < W; x++)
			if (img_px(&al, x, y)[0] >= 0.999f) {
				double l = img_px(&out, x, y)[1];
				s += l;
				s2 += l * l;
				n++;
			}
	double mean = n ? s / (double)n : 0, sd = n ? sqrt(fmax(0, s2 / (double)n - mean * mean)) : 0;
	printf("  foam-like needles: %zu px, mean %.3f, relative spread %.3f\n", n, mean,
	       mean > 0 ? sd / mean : -1);
	CHECK(n > 100);
	CHECK(mean > 0.2 && mean < 0.8); /* about 0.5 x the map's mean 1 */
	CHECK(sd < 0.3 * mean);
	img_free(&out);
	img_free(&al);
	img_free(&vw->em);
	vw->em = keep;
	vw->em_footprint[RIG_BACK] = kept_flag;
	env_free(&sm);
	img_free(&stripes);
}

/*
 * Reflective lobes follow the mirror ray (render.h): P a mirror with its
 * normal, a lobe on the viewpoint's mirror ray; from the viewpoint itself the
 * lobe is where it was measured, from an eye turned 6 deg about P it lies on
 * the eye's mirror ray (as the fixed direction would not: 6 deg off), and an
 * eye whose mirror ray leaves the monitor drops it. A transmissive lobe is not
 * moved.
 */
static void test_reflective_carried(void)
{
	const struct rnd_view *v = &model.view[0]; /* p0 c0 */
	struct vec3 p = v3(5, 10, 60), dir, eye;
	bool refl;
	struct em_lobe l = { { 0.5, 0.5, 0.5 }, 0.2 * v->mon_w_px, 0.4 * v->mon_h_px, 4, 2, 0 };
	struct vec3 m0 = v3_add(v->mon_origin, v3_add(v3_scale(v->mon_u, l.u * v->mon_pitch_mm),
						      v3_scale(v->mon_v, l.v * v->mon_pitch_mm)));
	struct vec3 d = v3_norm(v3_sub(m0, p)), vj = v3_norm(v3_sub(p, v->cam.center));
	struct vec3 n = v3_norm(v3_sub(d, vj)); /* reflects vj into d */
	CHECK(v3_len(v3_sub(v3_reflect(vj, n), d)) < 1e-12);
	CHECK_OK(rnd_lobe_carried(v, RIG_BACK, &l, p, n, v->cam.center, &dir, &refl));
	CHECK(refl);
	CHECK(v3_len(v3_sub(dir, d)) < 1e-9);
	/* the eye turned about the vertical through p */
	struct mat3 rz = m3_rot_z(6 * DEG);
	eye = v3_add(p, m3_apply(&rz, v3_sub(v->cam.center, p)));
	struct vec3 want = v3_reflect(v3_norm(v3_sub(p, eye)), n);
	CHECK_OK(rnd_lobe_carried(v, RIG_BACK, &l, p, n, eye, &dir, &refl));
	double off = acos(fmin(1, v3_dot(dir, want))) / DEG, fixed = acos(fmin(1, v3_dot(d, want))) / DEG;
	printf("  mirror lobe from an eye 6 deg away: %.2g deg off the mirror ray (as measured: %.1f deg)\n",
	       off, fixed);
	CHECK(off < 1e-6);
	CHECK(fixed > 3);
	/* an eye whose mirror ray points away from the monitor */
	struct mat3 rz2 = m3_rot_z(120 * DEG);
	eye = v3_add(p, m3_apply(&rz2, v3_sub(v->cam.center, p)));
	CHECK(rnd_lobe_carried(v, RIG_BACK, &l, p, n, eye, &dir, &refl) == -VT_ERANGE);
	/* transmissive: as measured, whatever the eye */
	CHECK_OK(rnd_lobe_carried(v, RIG_BACK, &l, p, v3_neg(n), eye, &dir, &refl));
	CHECK(!refl);
	CHECK(v3_len(v3_sub(dir, d)) < 1e-9);
}

/*
 * rnd_opts.term_out (light accounting): the terms sum to the rendered pixel,
 * a term left out by `terms` is 0, and with the reflectance term alone the
 * C' channel is the render less the background term.
 */
static void test_term_out(void)
{
	struct rig_camera cam;
	rnd_orbit_camera(-70, 25, 600, W, H, 30, &cam);
	for (int pass = 0; pass < 2; pass++) {
		struct vt_image out = { 0 }, terms = { 0 };
		struct rnd_opts o;
		struct vt_err err = { "" };
		rnd_opts_default(&o);
		o.terms = pass ? RND_TERM_REFLECT : RND_TERM_ALL;
		o.term_out = &terms;
		CHECK_OK(rnd_render(&model, &env, &cam, 20, &o, &out, NULL, NULL, &err));
		if (!out.data || !terms.data)
			continue;
		CHECK(terms.width == W && terms.height == H && terms.channels == 3 * RND_N_OUT);
		double max_rel = 0, em_sum = 0, refl_sum = 0;
		for (size_t i = 0; i < W * H; i++)
			for (int c = 0; c < 3; c++) {
				double s = 0;
				for (int t = 0; t < RND_N_OUT; t++)
					s += terms.data[i * 3 * RND_N_OUT + 3 * (size_t)t + (size_t)c];
				double r = out.data[3 * i + (size_t)c];
				max_rel = fmax(max_rel, fabs(s - r) / fmax(1e-3, fabs(r)));
				em_sum += terms.data[i * 3 * RND_N_OUT + 3 * RND_OUT_EM_BACK + (size_t)c] +
					  terms.data[i * 3 * RND_N_OUT + 3 * RND_OUT_EM_BOTTOM + (size_t)c];
				refl_sum += terms.data[i * 3 * RND_N_OUT + 3 * RND_OUT_REFLECT + (size_t)c];
			}
		CHECK(max_rel < 1e-5);
		CHECK(refl_sum > 0);
		if (pass)
			CHECK(em_sum == 0);
		else
			CHECK(em_sum > 0);
		printf("  %s: terms sum to the render within %.2g (relative); C'' %.3g, C' %.3g\n",
		       pass ? "reflectance only" : "both terms", max_rel, em_sum, refl_sum);
		img_free(&out);
		img_free(&terms);
	}
}

/*
 * A render of one term (rnd_opts.terms) is that part of the full render plus
 * the map past the object: C'' + C' - alpha's image = both, pixel for pixel
 * without the fill, the C'' alone rendered first on a model whose views'
 * smooth images are not made yet: C'' reads them (a diffuse pixel's share of
 * a monitor without its matte, and the depth of a diffuse point), so its
 * render makes them.
 */
static void test_terms_sum(void)
{
	struct rig_camera cam;
	rnd_orbit_camera(-70, 25, 600, W, H, 30, &cam);
	for (size_t v = 0; v < model.n_views; v++)
		img_free(&model.view[v].smooth);
	static const int order[4] = { RND_TERM_ENVMATTE, RND_TERM_REFLECT, 0, RND_TERM_ALL };
	struct vt_image img[4] = { { 0 } };
	for (int i = 0; i < 4; i++) {
		struct rnd_opts o;
		struct vt_err err = { "" };
		rnd_opts_default(&o);
		o.terms = order[i];
		o.fill_tol = 0;
		CHECK_OK(rnd_render(&model, &env, &cam, 20, &o, &img[i], NULL, NULL, &err));
		if (i == 0) {
			/* what C'' reads of the views is there after a render of C'' alone */
			size_t missing = 0;
			for (size_t v = 0; v < model.n_views; v++)
				missing += model.view[v].has_pca && !model.view[v].smooth.data;
			CHECK(missing == 0);
		}
	}
	double worst = 0, em = 0;
	for (size_t i = 0; img[3].data && i < (size_t)W * H * 3; i++) {
		double d = (double)img[0].data[i] + img[1].data[i] - img[2].data[i] - img[3].data[i];
		worst = fmax(worst, fabs(d) / fmax(1e-2, fabs(img[3].data[i])));
		em += fabs((double)img[0].data[i] - img[2].data[i]);
	}
	printf("  C'' + C' - alpha's image against both terms: largest relative difference %.2g (C'' %.3g)\n",
	       worst, em);
	CHECK(em > 0);
	CHECK(worst < 1e-4);
	for (int i = 0; i < 4; i++)
		img_free(&img[i]);
}

/* Mass and moments of lobe l on [0, mw] x [0, mh] by a midpoint sum over cells of `step` px near it. */
static void lobe_mass_brute(const struct em_lobe *l, double mw, double mh, double step, double mom[6])
{
	double ct = cos(l->theta), st = sin(l->theta);
	double a = l->sigma_major * l->sigma_major, b = l->sigma_minor * l->sigma_minor;
	double suu = a * ct * ct + b * st * st, svv = a * st * st + b * ct * ct, suv = (a - b) * ct * st;
	double det = suu * svv - suv * suv, r = 7 * l->sigma_major;
	memset(mom, 0, 6 * sizeof(double));
	for (double u = fmax(0, l->u - r) + step / 2; u < fmin(mw, l->u + r); u += step)
		for (double v = fmax(0, l->v - r) + step / 2; v < fmin(mh, l->v + r); v += step) {
			double du = u - l->u, dv = v - l->v;
			double q = (svv * du * du - 2 * suv * du * dv + suu * dv * dv) / det;
			double p = exp(-0.5 * q) / (2 * VT_PI * sqrt(det)) * step * step;
			mom[0] += p, mom[1] += p * u, mom[2] += p * v;
			mom[3] += p * u * u, mom[4] += p * v * v, mom[5] += p * u * v;
		}
	for (int k = 1; k < 6; k++)
		mom[k] /= mom[0];
	mom[3] -= mom[1] * mom[1], mom[4] -= mom[2] * mom[2], mom[5] -= mom[1] * mom[2];
}

/*
 * The part of a lobe on its monitor (lobe_table.h rnd_lobe_on_monitor): an
 * interior lobe is untouched; one centred on the left edge keeps half its
 * amplitude, its centre moves in by sigma sqrt(2 / pi) and its variance
 * across the edge falls to sigma^2 (1 - 2 / pi) (the half-normal); a wide
 * lobe (sigma 818 px on a 960 x 540 monitor, the beer's) keeps the product of
 * the two erf differences; an oblique one at a corner agrees with a
 * brute-force sum; one almost wholly off the monitor is dropped.
 */
static void test_lobe_on_monitor(void)
{
	struct mon_frame fr = { .pitch = 0.3, .w_px = 960, .h_px = 540 };
	struct em_lobe in = { { 0.4, 0.5, 0.6 }, 480, 270, 30, 10, 0.7 }, l = in;
	CHECK(rnd_lobe_on_monitor(&fr, &l));
	CHECK(memcmp(&l, &in, sizeof(l)) == 0);

	double s = 20;
	l = (struct em_lobe){ { 0.4, 0.5, 0.6 }, 0, 270, s, s / 2, 0 };
	CHECK(rnd_lobe_on_monitor(&fr, &l));
	CHECK_NEAR(l.a[0], 0.2, 1e-4);
	CHECK_NEAR(l.a[2], 0.3, 1e-4);
	CHECK_NEAR(l.u, s * sqrt(2 / VT_PI), 1e-3 * s);
	CHECK_NEAR(l.v, 270, 1e-6);
	CHECK_NEAR(l.sigma_major, s * sqrt(1 - 2 / VT_PI), 1e-3 * s);
	CHECK_NEAR(l.sigma_minor, s / 2, 1e-3 * s);
	CHECK_NEAR(sin(l.theta), 0, 1e-4);

	l = (struct em_lobe){ { 1, 1, 1 }, 480, 270, 818, 818, 0 };
	CHECK(rnd_lobe_on_monitor(&fr, &l));
	double fu = erf(480 / (818 * sqrt(2.0))), fv = erf(270 / (818 * sqrt(2.0)));
	CHECK_NEAR(l.a[1], fu * fv, 1e-4);
	CHECK_NEAR(l.u, 480, 1e-6);
	CHECK_NEAR(l.v, 270, 1e-6);
	CHECK(l.sigma_major < 960 / sqrt(12.0) && l.sigma_minor < 540 / sqrt(12.0) * 1.01);

	in = (struct em_lobe){ { 1, 1, 1 }, 5, 530, 40, 8, 0.6 };
	l = in;
	CHECK(rnd_lobe_on_monitor(&fr, &l));
	double mom[6];
	lobe_mass_brute(&in, fr.w_px, fr.h_px, 0.25, mom);
	CHECK_NEAR(l.a[0], mom[0], 2e-3 * mom[0]);
	CHECK_NEAR(l.u, mom[1], 0.05);
	CHECK_NEAR(l.v, mom[2], 0.05);
	double ct = cos(l.theta), st = sin(l.theta);
	double a = l.sigma_major * l.sigma_major, b = l.sigma_minor * l.sigma_minor;
	CHECK_NEAR(a * ct * ct + b * st * st, mom[3], 0.01 * mom[3]);
	CHECK_NEAR(a * st * st + b * ct * ct, mom[4], 0.01 * mom[4]);
	CHECK_NEAR((a - b) * ct * st, mom[5], 0.01 * fabs(mom[5]) + 0.01);

	l = (struct em_lobe){ { 1, 1, 1 }, -60, 270, 12, 12, 0 };
	CHECK(!rnd_lobe_on_monitor(&fr, &l));
}

/*
 * A round lobe's mass on the monitor in closed form (lobe_table.h
 * rnd_lobe_mass_round) against rnd_lobe_on_monitor's Simpson sum: inside,
 * on an edge, at a corner, wider than the monitor, past the 7-sigma range,
 * all but off (below 1e-4), on a monitor that is not square.
 */
static void test_lobe_mass_round(void)
{
	struct mon_frame fr = { .pitch = 0.3, .w_px = 960, .h_px = 540 };
	const double c[][3] = { { 480, 270, 30 }, { 0, 270, 20 },    { 955, 3, 12 },   { 480, 270, 818 },
				{ 10, 530, 80 }, { -60, 270, 12 },   { 1000, 270, 6 }, { 480, -40, 11 },
				{ 480, 560, 9 }, { 2, 2, 0.5 } };
	for (size_t i = 0; i < sizeof(c) / sizeof(c[0]); i++) {
		struct em_lobe l = { { 1, 1, 1 }, c[i][0], c[i][1], c[i][2], c[i][2], 0 };
		double m = rnd_lobe_on_monitor(&fr, &l) ? l.a[0] : 0;
		CHECK_NEAR(rnd_lobe_mass_round(&fr, c[i][0], c[i][1], c[i][2]), m, 1e-6);
	}
	CHECK_NEAR(rnd_lobe_mass_round(&fr, 0, 0, 20), 0.25, 1e-9);
	CHECK_NEAR(rnd_lobe_mass_round(&fr, 960, 270, 20), 0.5, 1e-9);
	CHECK(rnd_lobe_mass_round(&fr, -60, 270, 12) == 0);
	CHECK(rnd_lobe_mass_round(&fr, 480, 270, 30) == 1);
}

/* Where pixel (x, y) of v looks straight through onto its back monitor, px. */
static void straight_point(const struct rnd_view *v, size_t x, size_t y, double *du, double *dv)
{
	struct vec3 o, d, nm = v3_cross(v->mon_u, v->mon_v);
	rig_camera_ray(&v->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
	double t = v3_dot(v3_sub(v->mon_origin, o), nm) / v3_dot(d, nm);
	struct vec3 q = v3_sub(v3_madd(o, d, t), v->mon_origin);
	*du = v3_dot(q, v->mon_u) / v->mon_pitch_mm;
	*dv = v3_dot(q, v->mon_v) / v->mon_pitch_mm;
}

/*
 * The edge band's straight-through light (lobe_table.c): the renderer adds
 * (1 - alpha) map itself, so the lobe at the pixel's straight-through point
 * gives up 1 - alpha. Camera 0 sees the back monitor past the object: a
 * covered pixel's lobe there is kept; an edge pixel's (alpha 0.6, amplitude
 * 0.7) keeps 0.3; one far from the point is kept while the lobe at it
 * (0.3 <= 1 - alpha) is dropped; alpha 0.3 drops 0.5 to nothing.
 */
static void test_straight_through(void)
{
	struct rnd_view v;
	struct rnd_model m = { 0 };
	needle_view(0, W, H, &v);
	v.alpha = (struct vt_image){ 0 };
	CHECK_OK(img_alloc(&v.alpha, W, H, 2, NULL));
	const double al[4] = { 1, 0.6, 0.6, 0.3 }, amp[4] = { 0.5, 0.7, 0.7, 0.5 };
	size_t y = H / 2, x0 = W / 2 - 2;
	for (int k = 0; k < 4; k++) {
		double du, dv;
		straight_point(&v, x0 + (size_t)k, y, &du, &dv);
		CHECK(du > 100 && du < v.mon_w_px - 100 && dv > 100 && dv < v.mon_h_px - 100);
		struct em_fit f = { 0 };
		f.count = 1;
		f.lobe[0] = (struct em_lobe){ { amp[k], amp[k], amp[k] }, du + (k == 2 ? 50 : 0), dv, 2, 2, 0 };
		if (k == 2) {
			f.count = 2;
			f.lobe[1] = (struct em_lobe){ { 0.3, 0.3, 0.3 }, du, dv, 2, 2, 0 };
		}
		em_pack(&f, img_px(&v.em, x0 + (size_t)k, y));
		img_px(&v.alpha, x0 + (size_t)k, y)[0] = (float)al[k];
	}
	m.view = &v;
	m.n_views = 1;
	v.em_footprint[RIG_BACK] = true; /* the lobes as given */
	rnd_model_floor_lobes(&m, 1);
	const struct rnd_lobe_table *t = &v.lobes[RIG_BACK];
	CHECK(t->first && t->src == v.em.data);
	const double want[4] = { 0.5, 0.3, 0.7, 0 };
	for (int k = 0; k < 4; k++) {
		size_t i = y * W + x0 + (size_t)k;
		uint32_t n = t->first[i + 1] - t->first[i];
		CHECK(n == (k == 3 ? 0u : 1u));
		if (n == 1)
			CHECK_NEAR(t->lobe[t->first[i]].a[1], want[k], 1e-6);
	}
	img_free(&v.em);
	img_free(&v.alpha);
	free(v.lobes[RIG_BACK].first);
	free(v.lobes[RIG_BACK].lobe);
}

/*
 * Two lobes of one class are both kept (lobe_reproject.h): a pixel of two
 * transmissive lobes (0.5 and 0.3) classifies into slot 1 (the stronger)
 * and slot 3, its light summed 0.8 by rnd_blend_lobe_amp as by the slots.
 */
static void test_two_lobes_one_class(void)
{
	struct rnd_view v;
	struct rnd_model m = { 0 };
	needle_view(0, 4, 4, &v);
	struct em_fit f = { 0 };
	f.count = 2;
	f.lobe[0] = (struct em_lobe){ { 0.3, 0.3, 0.3 }, 400, 300, 3, 2, 0.2 };
	f.lobe[1] = (struct em_lobe){ { 0.5, 0.5, 0.5 }, 520, 260, 5, 4, -0.3 };
	em_pack(&f, img_px(&v.em, 1, 1));
	m.view = &v;
	m.n_views = 1;
	v.em_footprint[RIG_BACK] = true;
	rnd_model_floor_lobes(&m, 1);
	struct rlobe out[RND_CLASS_SLOTS];
	bool have[RND_CLASS_SLOTS];
	struct vec3 p = v3(0, 0, 60), n = v3_norm(v3_sub(v.cam.center, p)); /* facing the camera */
	struct vec3 vj = v3_norm(v3_sub(p, v.cam.center));
	struct rnd_classify_ctx cx;
	rnd_classify_begin(&v, RIG_BACK, p, n, vj, vj, &cx);
	rnd_lobe_classify(&cx, 1, 1, true, out, have);
	CHECK(!have[0] && have[1] && !have[2] && have[3]);
	CHECK_NEAR(out[1].a[0], 0.5, 1e-6);
	CHECK_NEAR(out[3].a[0], 0.3, 1e-6);
	/* the amplitudes alone (a missing matte's imputation): the same slots and amplitudes */
	struct rlobe amp[RND_CLASS_SLOTS];
	bool have_a[RND_CLASS_SLOTS];
	rnd_lobe_classify(&cx, 1, 1, false, amp, have_a);
	for (int k = 0; k < RND_CLASS_SLOTS; k++) {
		CHECK(have_a[k] == have[k]);
		for (int c = 0; have[k] && c < 3; c++)
			CHECK(amp[k].a[c] == out[k].a[c]);
	}
	/* reflective (the normal towards the monitor), the eye turned 3, 60 and 90 deg about z:
	 * the carry keeps both lobes, one, none (the others leave the monitor); the same slots
	 * and amplitudes with the amplitudes alone */
	struct vec3 nr = v3_neg(n);
	static const double turn_deg[3] = { 3, 60, 90 };
	int kept[3] = { 0, 0, 0 };
	for (int e = 0; e < 3; e++) {
		double a = turn_deg[e] * VT_PI / 180;
		struct vec3 ve = v3(cos(a) * vj.x - sin(a) * vj.y, sin(a) * vj.x + cos(a) * vj.y, vj.z);
		rnd_classify_begin(&v, RIG_BACK, p, nr, vj, ve, &cx);
		rnd_lobe_classify(&cx, 1, 1, true, out, have);
		rnd_classify_begin(&v, RIG_BACK, p, nr, vj, ve, &cx);
		rnd_lobe_classify(&cx, 1, 1, false, amp, have_a);
		for (int k = 0; k < RND_CLASS_SLOTS; k++) {
			CHECK(have_a[k] == have[k]);
			kept[e] += have[k];
			CHECK(!have[k] || k == 0 || k == 2);
			for (int c = 0; have[k] && c < 3; c++)
				CHECK(amp[k].a[c] == out[k].a[c]);
		}
	}
	CHECK(kept[0] == 2 && kept[1] == 1 && kept[2] == 0);
	double a[3];
	rnd_blend_lobe_amp(&v, RIG_BACK, 1.5, 1.5, a);
	CHECK_NEAR(a[2], 0.8, 1e-6);
	img_free(&v.em);
	free(v.lobes[RIG_BACK].first);
	free(v.lobes[RIG_BACK].lobe);
}

/*
 * A diffuse sphere of radius RD inside the hull's sphere (R0, the same
 * centre), as the views' Lambertian models see it (relight_smoothness's
 * layout: g, then b_c = (rho_c / pi) n per channel, in the lab frame with the
 * object at the view's turntable angle), rho varying over the surface; the
 * pixels that miss it are not diffuse (g 0). A novel eye between two
 * positions: along rays to the diffuse sphere the refined depth is the inner
 * sphere's, 15 mm behind the hull's (rnd_refine_depth returning the hull's
 * depth fails); from a captured viewpoint and on pixels that are not
 * diffuse the hull's depth stays.
 */
#define RD 25.0
static double rho_at(struct vec3 q, int c)
{
	return 0.4 + 0.3 * sin(q.x / 4 + c) * cos(q.z / 5);
}

static void test_depth_refine_diffuse(void)
{
	struct vt_image saved[NPOS * 8];
	size_t nv = model.n_views < NPOS * 8 ? model.n_views : NPOS * 8;
	for (size_t v = 0; v < nv; v++) {
		struct rnd_view *vw = &model.view[v];
		struct mat3 to_lab = m3_rot_z(vw->turntable_deg * DEG);
		saved[v] = vw->smooth;
		memset(&vw->smooth, 0, sizeof(vw->smooth));
		img_alloc(&vw->smooth, W, H, RELIGHT_SMOOTH_CHANNELS, NULL);
		for (size_t y = 0; y < H; y++)
			for (size_t x = 0; x < W; x++) {
				struct vec3 o, d;
				struct geom_shape sh;
				struct geom_hit gh;
				rig_camera_ray(&vw->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
				geom_sphere(&sh, C0, RD);
				if (!geom_intersect(&sh, o, d, 0, INFINITY, true, &gh))
					continue;
				struct vec3 q = v3_madd(o, d, gh.t), n = v3_norm(v3_sub(q, C0));
				float *px = img_px(&vw->smooth, x, y);
				px[0] = 1;
				for (int c = 0; c < 3; c++) {
					struct vec3 b = m3_apply(&to_lab, v3_scale(n, rho_at(q, c) / VT_PI));
					px[1 + 3 * c] = (float)b.x;
					px[2 + 3 * c] = (float)b.y;
					px[3 + 3 * c] = (float)b.z;
				}
			}
	}
	/* the eye: camera 1 of position 0 turned half a position (22.5 deg) about the table's axis */
	struct mat3 half = m3_rot_z(22.5 * DEG);
	struct vec3 eye = m3_apply(&half, model.view[1].cam.center);
	size_t n = 0, near = 0, moved_far = 0;
	double worst = 0;
	for (int i = -3; i <= 3; i++)
		for (int j = -3; j <= 3; j++) {
			/* rays from the eye to points of the inner sphere facing it */
			struct vec3 f = v3_norm(v3_sub(eye, C0));
			struct vec3 r = v3_norm(v3_cross(f, v3(0, 0, 1))), u = v3_cross(r, f);
			struct vec3 q = v3_add(C0, v3_scale(v3_norm(v3_add(f, v3_add(v3_scale(r, 0.12 * i),
										    v3_scale(u, 0.12 * j)))), RD));
			struct vec3 d = v3_norm(v3_sub(q, eye));
			struct ray_hit hit;
			struct geom_shape sh;
			struct geom_hit gh;
			geom_sphere(&sh, C0, RD);
			if (!ray_cast(&model.hull, model.grid, eye, d, &hit) ||
			    !geom_intersect(&sh, eye, d, 0, INFINITY, true, &gh))
				continue;
			double t = rnd_refine_depth(&model, (uint32_t)hit.point, eye, d, hit.t, eye, 4);
			double e = fabs(t - gh.t);
			n++;
			near += e <= 1.5 * model.hull.spacing;
			moved_far += fabs(hit.t - gh.t) > 10;
			worst = fmax(worst, e);
		}
	printf("  %zu rays to the diffuse sphere: %zu refined within 1.5 h (h %.2f mm) of it, the hull's "
	       "depth 10 mm or more off on %zu, worst %.2f mm\n", n, near, model.hull.spacing, moved_far, worst);
	CHECK(n >= 30);
	CHECK(moved_far == n);
	CHECK(near >= n * 9 / 10);
	/* from a captured viewpoint (its own camera centre) the hull's depth stays */
	{
		struct vec3 c0 = model.view[1].cam.center, d = v3_norm(v3_sub(C0, c0));
		struct ray_hit hit;
		CHECK(ray_cast(&model.hull, model.grid, c0, d, &hit));
		CHECK(rnd_refine_depth(&model, (uint32_t)hit.point, c0, d, hit.t, c0, 4) == hit.t);
	}
	/* nothing diffuse (g 0 everywhere): the hull's depth */
	for (size_t v = 0; v < nv; v++)
		for (size_t i = 0; i < (size_t)W * H; i++)
			model.view[v].smooth.data[i * RELIGHT_SMOOTH_CHANNELS] = 0;
	{
		struct vec3 d = v3_norm(v3_sub(C0, eye));
		struct ray_hit hit;
		CHECK(ray_cast(&model.hull, model.grid, eye, d, &hit));
		CHECK(rnd_refine_depth(&model, (uint32_t)hit.point, eye, d, hit.t, eye, 4) == hit.t);
	}
	for (size_t v = 0; v < nv; v++) {
		img_free(&model.view[v].smooth);
		model.view[v].smooth = saved[v];
	}
}

/*
 * ray_cast's walk of the grid (raycast.c: empty cells crossed a cube at a
 * time) against every disk tested: rays from all around the hull, aimed at
 * its disks and at points of its box, must meet the nearest front-facing disk along them (or
 * none when no disk is met).
 */
static void test_ray_cast_nearest(void)
{
	const struct hull *h = &model.hull;
	double c[3], r = 0;
	for (int k = 0; k < 3; k++) {
		c[k] = 0.5 * (h->bmin[k] + h->bmax[k]);
		r = fmax(r, h->bmax[k] - h->bmin[k]);
	}
	uint32_t seed = 12345;
	size_t n = 0, met = 0, bad = 0;
	for (int i = 0; i < 400; i++) {
		double u[6];
		for (int k = 0; k < 6; k++) {
			seed = seed * 1664525u + 1013904223u;
			u[k] = (double)(seed >> 8) / (double)(1u << 24);
		}
		double z = 2 * u[0] - 1, a = 2 * VT_PI * u[1], s = sqrt(fmax(0, 1 - z * z));
		struct vec3 o = v3(c[0] + 2 * r * s * cos(a), c[1] + 2 * r * s * sin(a), c[2] + 2 * r * z);
		/* half the rays at a disk's centre (most meet the hull), half at any point of its box */
		const struct hull_point *tp = &h->pt[(size_t)(u[3] * (double)h->n_points) % h->n_points];
		struct vec3 q = i % 2 ? v3(tp->p[0], tp->p[1], tp->p[2])
				      : v3(h->bmin[0] + u[3] * (h->bmax[0] - h->bmin[0]),
					   h->bmin[1] + u[4] * (h->bmax[1] - h->bmin[1]),
					   h->bmin[2] + u[5] * (h->bmax[2] - h->bmin[2]));
		struct vec3 d = v3_norm(v3_sub(q, o));
		double best = INFINITY;
		size_t bi = 0;
		for (size_t j = 0; j < h->n_points; j++) {
			const struct hull_point *pt = &h->pt[j];
			struct vec3 pp = v3(pt->p[0], pt->p[1], pt->p[2]), nn = v3(pt->n[0], pt->n[1], pt->n[2]);
			double den = v3_dot(d, nn);
			if (den > -1e-3)
				continue;
			double t = v3_dot(v3_sub(pp, o), nn) / den;
			struct vec3 e = v3_sub(v3_madd(o, d, t), pp);
			if (t > 0 && v3_dot(e, e) <= (double)pt->radius * pt->radius && t < best)
				best = t, bi = j;
		}
		struct ray_hit hit;
		bool got = ray_cast(h, model.grid, o, d, &hit);
		n++;
		met += got;
		bad += got != isfinite(best) || (got && (hit.t != best || hit.point != bi));
	}
	printf("  %zu rays at the hull's box: %zu met a disk, %zu not the nearest disk along them\n", n, met, bad);
	CHECK(met >= n / 2);
	CHECK(bad == 0);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	if (setup()) {
		printf("FAIL test_render/setup\n");
		return 1;
	}
	RUN(test_ulr);
	RUN(test_envmap_sizes);
	RUN(test_envmap_values);
	RUN(test_relight);
	RUN(test_relight_diffuse_plate);
	RUN(test_relight_tent_order);
	RUN(test_relight_none_table);
	RUN(test_relight_lobe_narrow);
	RUN(test_relight_lobe);
	RUN(test_relight_lobe_unseen_peak);
	RUN(test_relight_spike_over_base);
	RUN(test_captured_reproduces);
	RUN(test_novel_alpha);
	RUN(test_fill);
	RUN(test_relit_cells_kept);
	RUN(test_fill_agree);
	RUN(test_fill_levels);
	RUN(test_clear_results);
	RUN(test_missing_viewpoints);
	RUN(test_spool_errors);
	RUN(test_footprint_floor);
	RUN(test_lobe_on_monitor);
	RUN(test_lobe_mass_round);
	RUN(test_straight_through);
	RUN(test_two_lobes_one_class);
	RUN(test_footprint_render);
	RUN(test_reflective_carried);
	RUN(test_term_out);
	RUN(test_terms_sum);
	RUN(test_depth_refine_diffuse);
	RUN(test_ray_cast_nearest);
	rnd_model_free(&model);
	env_free(&env);
	return check_done();
}
