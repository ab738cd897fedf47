/*
 * Renderer and the bottom monitor's environment mattes: the reprojection of a
 * bottom-monitor lobe into a direction (the monitor turns with the table),
 * the C'' term of a model whose only mattes are bottom-monitor ones (an
 * analytic sphere on the simulated rig), and the reflectance term leaving the
 * bottom monitor's directions to C'' (RELIGHT_SKIP_BOTTOM), and the exit
 * points of lobes through a solid sphere (render/lobe_exit).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "lib/rig.h"
#include "render/envmap.h"
#include "render/lobe_exit.h"
#include "render/lobe_table.h"
#include "render/raycast.h"
#include "render/relight.h"
#include "render/render.h"
#include "tests/sim/geom.h"
#include "workers/envmatte.h"
#include "workers/pca.h"

#define NPOS 4
#define W 64
#define H 48
#define DEG (VT_PI / 180)

static const struct vec3 C0 = { 0, 0, 45 };
static const double R0 = 40;

/* Does the ray o + t d (unit d), t > 0, meet the sphere (c, r)? (the simulator's geometry) */
static bool hits_sphere(struct vec3 o, struct vec3 d, struct vec3 c, double r)
{
	struct geom_shape s;
	struct geom_hit h;
	geom_sphere(&s, c, r);
	return geom_intersect(&s, o, d, 0, INFINITY, true, &h);
}

/* rig-sim's bottom monitor: 640 x 360 px of 0.75 mm, pixel (320, 180) under the table's centre */
static void bottom_px(double x_mm, double y_mm, double *u, double *v)
{
	*u = (x_mm + 240.0) / 0.75;
	*v = (135.0 - y_mm) / 0.75;
}

/* A known lobe on either monitor gives the direction to where that monitor pixel stood. */
static void test_reproject_geometry(void)
{
	struct rig rig;
	struct vt_err err = { "" };
	struct rnd_view v;
	struct vec3 d;
	double smaj, smin;
	CHECK_OK(rig_load("etc/rig-sim.json", &rig, &err));
	for (int k = 0; k < 3; k++) {
		double tt = k * 90.0 + (k == 2 ? 47.0 : 0.0);
		memset(&v, 0, sizeof(v));
		v.turntable_deg = tt;
		rnd_view_set_monitors(&rig, &v);
		/* bottom pixel under object point (60, 0, 0): it turns with the object, so
		 * in the object frame the direction from (0, 0, 60) is the same at any angle */
		struct em_lobe l = { { 1, 1, 1 }, 0, 0, 20, 10, 0 };
		bottom_px(60, 0, &l.u, &l.v);
		CHECK_OK(rnd_lobe_direction(&v, RIG_BOTTOM, &l, v3(0, 0, 60), &d, &smaj, &smin));
		CHECK_NEAR(d.x, M_SQRT1_2, 1e-9);
		CHECK_NEAR(d.y, 0, 1e-9);
		CHECK_NEAR(d.z, -M_SQRT1_2, 1e-9);
		/* widths: under the point, 20 and 10 px of 0.75 mm seen from 60 mm */
		bottom_px(0, 0, &l.u, &l.v);
		CHECK_OK(rnd_lobe_direction(&v, RIG_BOTTOM, &l, v3(0, 0, 60), &d, &smaj, &smin));
		CHECK_NEAR(d.z, -1, 1e-12);
		CHECK_NEAR(smaj, atan(15.0 / 60), 1e-9);
		CHECK_NEAR(smin, atan(7.5 / 60), 1e-9);
		/* the back monitor stays in the lab: its pixel (480, 320) is at lab (0, 320, 70),
		 * in the object frame R_z(-tt) of that */
		struct em_lobe b = { { 1, 1, 1 }, 480, 320, 2, 1, 0 };
		CHECK_OK(rnd_lobe_direction(&v, RIG_BACK, &b, v3(0, 0, 70), &d, &smaj, &smin));
		CHECK_NEAR(d.x, sin(tt * DEG), 1e-9);
		CHECK_NEAR(d.y, cos(tt * DEG), 1e-9);
		CHECK_NEAR(d.z, 0, 1e-9);
	}
	/* a rig without a bottom monitor has no bottom lobe */
	rig.n_monitors = 1;
	rnd_view_set_monitors(&rig, &v);
	struct em_lobe l = { { 1, 1, 1 }, 320, 180, 2, 1, 0 };
	CHECK(rnd_lobe_direction(&v, RIG_BOTTOM, &l, v3(0, 0, 60), &d, &smaj, &smin) == -VT_EMISSING);
	CHECK(rnd_lobe_direction(&v, 5, &l, v3(0, 0, 60), &d, &smaj, &smin) == -VT_EMISSING);
}

/*
 * A sphere model whose envmatte cameras carry a bottom matte only: every object
 * pixel sees bottom pixel `lobe_px` (object point (200, 0, 0)) with amplitude 0.5 alpha.
 */
static struct rnd_model model;

static int setup(void)
{
	struct vt_err err = { "" };
	double lu, lv;
	bottom_px(200, 0, &lu, &lv);
	if (rig_load("etc/rig-sim.json", &model.rig, &err))
		return -1;
	model.view = calloc(NPOS * model.rig.n_cameras, sizeof(struct rnd_view));
	if (!model.view)
		return -1;
	for (int p = 0; p < NPOS; p++)
		for (size_t c = 0; c < model.rig.n_cameras; c++) {
			struct rnd_view *v = &model.view[model.n_views++];
			struct rig_camera cam = model.rig.cam[c];
			rig_camera_resize(&cam, W, H, NULL);
			v->pos = p;
			v->camera = (int)c;
			v->turntable_deg = 90.0 * p;
			hull_camera_to_object(&cam, v->turntable_deg, &v->cam);
			rnd_view_set_monitors(&model.rig, v);
			img_alloc(&v->alpha, W, H, 2, NULL);
			bool em = model.rig.cam[c].envmatte && c > 0;
			if (em)
				img_alloc(&v->em_bottom, W, H, EM_CHANNELS, NULL);
			for (size_t y = 0; y < H; y++)
				for (size_t x = 0; x < W; x++) {
					int hits = 0;
					for (int k = 0; k < 16; k++) {
						struct vec3 o, d;
						rig_camera_ray(&v->cam, (double)x + (k % 4 + 0.5) / 4,
							       (double)y + (k / 4 + 0.5) / 4, &o, &d);
						hits += hits_sphere(o, d, C0, R0);
					}
					float a = (float)hits / 16.0f;
					img_px(&v->alpha, x, y)[0] = a;
					img_px(&v->alpha, x, y)[1] = a > 0.05f;
					if (!em)
						continue;
					struct em_fit f = { 0 };
					if (a > 0.05f) {
						f.count = 1;
						f.lobe[0] = (struct em_lobe){ { 0.5 * a, 0.5 * a, 0.5 * a },
									      lu, lv, 3, 2, 0.2 };
					}
					em_pack(&f, img_px(&v->em_bottom, x, y));
				}
		}
	model.relit_tt_deg = NAN;
	struct hull_opts ho;
	hull_opts_default(&ho);
	ho.resolution = 64;
	if (rnd_model_build_hull(&model, &ho, &err)) {
		printf("  setup: %s\n", err.msg);
		return -1;
	}
	return 0;
}

/* A map lit (1, 1, 1) only where x > 0.3 and z < 0 (lab frame). */
static int quadrant_env(struct env_map *env)
{
	struct vt_image img;
	if (img_alloc(&img, 256, 128, 3, NULL))
		return -1;
	for (size_t y = 0; y < 128; y++)
		for (size_t x = 0; x < 256; x++) {
			double az = ((double)x + 0.5) / 256 * 2 * VT_PI - VT_PI;
			double po = ((double)y + 0.5) / 128 * VT_PI;
			bool lit = sin(po) * cos(az) > 0.3 && cos(po) < 0;
			for (int c = 0; c < 3; c++)
				img_px(&img, x, y)[c] = lit ? 1.0f : 0.0f;
		}
	int rc = env_init(env, &img, NULL);
	img_free(&img);
	return rc;
}

/* rnd_opts.per_monitor_lobes of mean_cpp_cam (the blend before the lobes crossed monitors) */
static bool per_monitor;
/* rnd_opts.carry_transmissive of mean_cpp_cam */
static bool carry_cpp;

/*
 * Mean C'' over the pixels the render covers fully (and ta, when not NULL,
 * too) of camera lab (lab frame) with the object at tt_deg.
 */
static double mean_cpp_cam(const struct env_map *env, const struct rig_camera *lab, double tt_deg,
			   unsigned monitors, const struct vt_image *ta, size_t *n)
{
	struct rnd_opts o;
	struct vt_image out = { 0 }, al = { 0 };
	struct vt_err err = { "" };
	double sum = 0;
	rnd_opts_default(&o);
	o.terms = RND_TERM_ENVMATTE;
	o.em_monitors = monitors;
	o.per_monitor_lobes = per_monitor;
	o.carry_transmissive = carry_cpp;
	*n = 0;
	if (rnd_render(&model, env, lab, tt_deg, &o, &out, &al, NULL, &err)) {
		printf("  render: %s\n", err.msg);
		return NAN;
	}
	for (size_t y = 0; y < H; y++)
		for (size_t x = 0; x < W; x++)
			if ((!ta || img_px(ta, x, y)[0] >= 1.0f) && img_px(&al, x, y)[0] >= 0.999f) {
				sum += img_px(&out, x, y)[1];
				(*n)++;
			}
	img_free(&out);
	img_free(&al);
	return *n ? sum / (double)*n : NAN;
}

/* Mean C'' over the fully covered pixels of captured view (camera cam, position p). */
static double mean_cpp(const struct env_map *env, int cam, int p, unsigned monitors, size_t *n)
{
	struct rig_camera lab = model.rig.cam[cam];
	rig_camera_resize(&lab, W, H, NULL);
	return mean_cpp_cam(env, &lab, 90.0 * p, monitors,
			    &model.view[(size_t)p * model.rig.n_cameras + (size_t)cam].alpha, n);
}

/*
 * At position 0 the lobe's monitor pixel is at lab (200, 0, 0), in the lit
 * quadrant: C'' = 0.5. At position 2 (180 deg) the monitor has turned with the
 * table and that pixel is at lab (-200, 0, 0), unlit: C'' = 0 (a renderer that
 * kept the bottom monitor fixed in the lab would light it). Without the bottom
 * mattes (em_monitors = back) this model has no C''.
 */
static void test_bottom_term(void)
{
	struct env_map env;
	size_t n;
	if (quadrant_env(&env)) {
		CHECK(0);
		return;
	}
	double c0 = mean_cpp(&env, 4, 0, 0, &n);
	CHECK(n > 50);
	CHECK_NEAR(c0, 0.5, 0.03);
	double c2 = mean_cpp(&env, 4, 2, 0, &n);
	CHECK(n > 50);
	CHECK_NEAR(c2, 0, 0.02);
	/* camera 0 has no matte at all: its C'' is the mattes of cameras 4 and 5, interpolated */
	double c0cam0 = mean_cpp(&env, 0, 0, 0, &n);
	CHECK(n > 50 && c0cam0 > 0.25);
	double off = mean_cpp(&env, 4, 0, 1u << RIG_BACK, &n);
	CHECK_NEAR(off, 0, 1e-9);
	env_free(&env);
}

/*
 * Camera 0's back-monitor matte: none (frac < 0), else on every covered pixel
 * one lobe of amplitude frac alpha at the monitor's centre (unlit in
 * quadrant_env: it adds nothing to C'' but says where that much of the
 * pixel's light comes from).
 */
static void set_cam0_back(double frac)
{
	for (size_t v = 0; v < model.n_views; v++) {
		struct rnd_view *vw = &model.view[v];
		if (vw->camera != 0)
			continue;
		img_free(&vw->em);
		vw->em_footprint[RIG_BACK] = false;
		vw->lobes[RIG_BACK].src = NULL; /* the lobe table is built again */
		if (frac < 0 || img_alloc(&vw->em, W, H, EM_CHANNELS, NULL))
			continue;
		for (size_t i = 0; i < W * H; i++) {
			float a = vw->alpha.data[2 * i];
			struct em_fit f = { 0 };
			if (a > 0.05f) {
				f.count = 1;
				f.lobe[0] = (struct em_lobe){ { frac * a, frac * a, frac * a }, 0.5 * vw->mon_w_px,
							      0.5 * vw->mon_h_px, 3, 2, 0 };
			}
			em_pack(&f, vw->em.data + EM_CHANNELS * i);
		}
	}
}

/* Where the ray of pixel (x, y) of view vw meets its monitor's plane (monitor px). */
/* Where the line o + t d meets the view's monitor, in monitor pixels. */
static void monitor_px(const struct rnd_view *vw, int monitor, struct vec3 o, struct vec3 d, double *u, double *v)
{
	struct vec3 org = monitor == RIG_BOTTOM ? vw->bot_origin : vw->mon_origin;
	struct vec3 mu = monitor == RIG_BOTTOM ? vw->bot_u : vw->mon_u;
	struct vec3 mv = monitor == RIG_BOTTOM ? vw->bot_v : vw->mon_v;
	double pitch = monitor == RIG_BOTTOM ? vw->bot_pitch_mm : vw->mon_pitch_mm;
	struct vec3 nm = v3_cross(mu, mv);
	double t = v3_dot(v3_sub(org, o), nm) / v3_dot(d, nm);
	struct vec3 q = v3_sub(v3_madd(o, d, t), org);
	*u = v3_dot(q, mu) / pitch;
	*v = v3_dot(q, mv) / pitch;
}

static void window_px(const struct rnd_view *vw, int monitor, size_t x, size_t y, double *u, double *v)
{
	struct vec3 o, d;
	rig_camera_ray(&vw->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
	monitor_px(vw, monitor, o, d, u, v);
}

/*
 * A bundle bent by a flat internal reflection (the beer's thick base, whose
 * exit elevation flips between views): a ray d leaves the sphere as d
 * mirrored in a plane tilted MIRROR_DEG from the horizontal, so camera 0's
 * rays leave 2 MIRROR_DEG above themselves, and an eye's ray lower by E
 * leaves E higher still.
 */
#define MIRROR_DEG 10.0
static struct vec3 mirrored(struct vec3 d)
{
	struct vec3 m = v3(0, -sin(MIRROR_DEG * DEG), cos(MIRROR_DEG * DEG));
	return v3_sub(d, v3_scale(m, 2 * v3_dot(d, m)));
}

/*
 * The lobe at pixel (x, y) of view vw on `monitor` of a bundle that leaves
 * the sphere where the pixel's ray meets it along exit_dir(ray): false when it
 * misses the sphere or the monitor.
 */
static bool exit_px(const struct rnd_view *vw, int monitor, struct vec3 (*exit_dir)(struct vec3), size_t x, size_t y,
		    double *u, double *v)
{
	struct vec3 o, d;
	struct geom_shape sh;
	struct geom_hit h;
	rig_camera_ray(&vw->cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
	geom_sphere(&sh, C0, R0);
	if (!geom_intersect(&sh, o, d, 0, INFINITY, false, &h))
		return false;
	monitor_px(vw, monitor, v3_madd(o, d, h.t), exit_dir(d), u, v);
	double w = monitor == RIG_BOTTOM ? vw->bot_w_px : vw->mon_w_px, hh = monitor == RIG_BOTTOM ? vw->bot_h_px : vw->mon_h_px;
	return *u >= 0 && *u <= w && *v >= 0 && *v <= hh;
}

/*
 * A lens-like bundle, rotationally symmetric about the vertical: a ray d
 * leaves at d's azimuth, its elevation turned by a third of d's from
 * LENS_REF_DEG (a ball lens of n = 1.5 near its axis turns its exit ray by a
 * third of the entry's), so that it stays on the bottom monitor for cameras
 * 0, 4 and 5 and eyes near them; near cameras 4 and 5 it follows their rays
 * closely enough to pass for a window (env_blend.c window_turn).
 */
#define LENS_REF_DEG (-50.0)
static struct vec3 lens_exit(struct vec3 d)
{
	double el = asin(fmax(-1, fmin(1, d.z))), h = hypot(d.x, d.y);
	double ec = LENS_REF_DEG * DEG + (el - LENS_REF_DEG * DEG) / 3;
	return v3(cos(ec) * d.x / h, cos(ec) * d.y / h, sin(ec));
}

enum mattes { MATTES_SETUP, MATTES_WINDOW, MATTES_MIRROR, MATTES_LENS };

/*
 * The mattes of a window (light passes straight through): camera 0's back
 * matte and cameras 4 and 5's bottom ones get on every covered pixel one lobe
 * of amplitude alpha where the pixel's ray meets the monitor. MATTES_MIRROR:
 * camera 0's back matte at position 0 holds the lobes through the mirror
 * (mirrored) and every other matte is empty, so that one view holds all the
 * light, as at the beer's base. MATTES_LENS: cameras 0, 4 and 5 hold on
 * their bottom mattes (camera 0 none on the back) the lobes through the lens
 * (lens_exit). MATTES_SETUP: camera 0 without a matte, the bottom mattes as
 * setup() made them.
 */
static void set_mattes(enum mattes kind)
{
	bool window = kind != MATTES_SETUP;
	double lu, lv;
	bottom_px(200, 0, &lu, &lv);
	for (size_t v = 0; v < model.n_views; v++) {
		struct rnd_view *vw = &model.view[v];
		if (vw->camera == 0 && vw->em_bottom.data) {
			/* camera 0's bottom matte exists only with MATTES_LENS */
			img_free(&vw->em_bottom);
			vw->em_footprint[RIG_BOTTOM] = false;
			vw->lobes[RIG_BOTTOM].src = NULL;
		}
		int mo = vw->camera == 0 && kind != MATTES_LENS ? RIG_BACK : RIG_BOTTOM;
		struct vt_image *em = mo == RIG_BACK ? &vw->em : &vw->em_bottom;
		if (vw->camera == 0 && kind == MATTES_LENS) {
			/* its back matte goes: the lens sends every ray down */
			img_free(&vw->em);
			vw->em_footprint[RIG_BACK] = false;
			vw->lobes[RIG_BACK].src = NULL;
		} else if (vw->camera != 0 && !em->data)
			continue;
		img_free(em);
		vw->em_footprint[mo] = false;
		vw->lobes[mo].src = NULL; /* the lobe table is built again */
		if ((!window && mo == RIG_BACK) || img_alloc(em, W, H, EM_CHANNELS, NULL))
			continue;
		for (size_t i = 0; i < W * H; i++) {
			float a = vw->alpha.data[2 * i];
			struct em_fit f = { 0 };
			if (a > 0.05f) {
				f.count = 1;
				f.lobe[0] = (struct em_lobe){ { 0.5 * a, 0.5 * a, 0.5 * a }, lu, lv, 3, 2, 0.2 };
				if (window) {
					window_px(vw, mo, i % W, i / W, &f.lobe[0].u, &f.lobe[0].v);
					f.lobe[0].a[0] = f.lobe[0].a[1] = f.lobe[0].a[2] = a;
					f.lobe[0].theta = 0;
				}
				if (kind == MATTES_MIRROR &&
				    (mo != RIG_BACK || vw->pos != 0 || !exit_px(vw, RIG_BACK, mirrored, i % W, i / W, &f.lobe[0].u, &f.lobe[0].v)))
					f.count = 0;
				if (kind == MATTES_LENS && !exit_px(vw, RIG_BOTTOM, lens_exit, i % W, i / W, &f.lobe[0].u, &f.lobe[0].v))
					f.count = 0;
			}
			em_pack(&f, em->data + EM_CHANNELS * i);
		}
	}
}

/*
 * C'' is one blend over the viewpoints that have mattes, and a view of it
 * without the bottom monitor's matte takes the bottom term of the views that
 * have one, but per lobe class only what its own lobes on the back monitor
 * leave of the bundle those views see (render.h): cameras 4 and 5 see a
 * transmissive bundle of 0.5 alpha, all of it on the bottom monitor. Camera
 * 0 without any matte, or with a back matte whose lobes hold nothing: their
 * 0.5 alpha whole. With transmissive back lobes of 0.25 alpha, the bundle's
 * other 0.25: half (the cap alone, alpha minus its lobes, let all of it in).
 * With 0.75 alpha or alpha: none (the cap let in half of it at 0.75). Halfway
 * up to camera 4, a part.
 */
static void test_bottom_blend(void)
{
	struct env_map env;
	size_t n;
	if (quadrant_env(&env)) {
		CHECK(0);
		return;
	}
	struct rig_camera c0 = model.rig.cam[0], c4 = model.rig.cam[4], mid;
	rig_camera_resize(&c0, W, H, NULL);
	rig_camera_resize(&c4, W, H, NULL);
	mid = c0;
	mid.center = v3_scale(v3_add(c0.center, c4.center), 0.5);
	/* the mid pose looks at the sphere as camera 0 does: its rotation, re-aimed */
	struct vec3 f = v3_norm(v3_sub(C0, mid.center)), r = v3_norm(v3_cross(f, v3(0, 0, 1)));
	struct vec3 dn = v3_cross(f, r);
	mid.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	memset(mid.dist, 0, sizeof(mid.dist));
	double none0 = mean_cpp(&env, 0, 0, 0, &n);
	double none_mid = mean_cpp_cam(&env, &mid, 0, 0, NULL, &n);
	CHECK(n > 50);
	set_cam0_back(0);
	double empty0 = mean_cpp(&env, 0, 0, 0, &n);
	set_cam0_back(0.25);
	double quarter0 = mean_cpp(&env, 0, 0, 0, &n);
	set_cam0_back(0.75);
	double part0 = mean_cpp(&env, 0, 0, 0, &n);
	set_cam0_back(1);
	double full0 = mean_cpp(&env, 0, 0, 0, &n);
	CHECK(n > 50);
	double full_mid = mean_cpp_cam(&env, &mid, 0, 0, NULL, &n);
	per_monitor = true;
	double full_mid_pm = mean_cpp_cam(&env, &mid, 0, 0, NULL, &n);
	per_monitor = false;
	printf("  camera 0's C'': no matte %.3f, empty back matte %.3f, back lobes 0.25 alpha %.3f, "
	       "0.75 alpha %.3f, alpha %.3f; halfway to camera 4: %.3f -> %.3f (lobes per monitor %.3f)\n",
	       none0, empty0, quarter0, part0, full0, none_mid, full_mid, full_mid_pm);
	CHECK(none0 > 0.25);
	CHECK_NEAR(empty0, none0, 1e-6);
	CHECK_NEAR(quarter0, 0.5 * none0, 0.03);
	CHECK(part0 < 0.01);
	CHECK_NEAR(full0, 0, 1e-6);
	/*
	 * Halfway, camera 0's unlit back bundle (alpha) and camera 4's lit bottom
	 * one (0.5 alpha) are one transmissive lobe between them
	 * (test_cross_monitor_bundle), its amplitude the blend of the two, so at
	 * most 0.75 in a map of at most 1 (none of it counted twice; measured
	 * 0.41). Blended per monitor, the imputation's cap shows: less.
	 */
	CHECK(full_mid > 0.05 && full_mid < 0.8);
	CHECK(full_mid_pm > 0.05 && full_mid_pm < 0.8 * none_mid);
	/*
	 * With carry_transmissive the eye's blend turns the bottom bundle of
	 * cameras 4 and 5 (camera 0 without a matte) as the imputation of camera
	 * 0's missing bottom matte does (an empty back matte): the same C''.
	 * Measured 0.268 both; 0.252 against 0.276 when the imputation did not turn.
	 */
	carry_cpp = true;
	set_cam0_back(-1);
	double none0c = mean_cpp(&env, 0, 0, 0, &n);
	set_cam0_back(0);
	double empty0c = mean_cpp(&env, 0, 0, 0, &n);
	carry_cpp = false;
	printf("  carried: camera 0's C'': no matte %.3f, empty back matte %.3f\n", none0c, empty0c);
	CHECK(none0c > 0.25);
	CHECK_NEAR(empty0c, none0c, 1e-6);
	set_cam0_back(-1);
	env_free(&env);
}

/*
 * A lamp below the horizon (elevation -60 deg): its light cell lies over the
 * bottom monitor. A map lit only below reaches it without the flag, and
 * (nearly) not with RELIGHT_SKIP_BOTTOM.
 */
static void test_relight_skip_bottom(void)
{
	struct rig rig = model.rig;
	struct vt_image li[4], img;
	struct pca_model pca;
	struct pca_opts po;
	struct env_map env;
	struct vt_err err = { "" };
	int light[4] = { 0, 1, 2, 3 };
	double rot[4] = { 0, 0, 0, 0 }, w0[12], w1[12];
	rig.light[0].elevation_deg = -60;
	for (int j = 0; j < 4; j++) {
		img_alloc(&li[j], 8, 8, 3, NULL);
		for (size_t i = 0; i < 8 * 8 * 3; i++)
			li[j].data[i] = 0.01f * (float)(j + 1);
	}
	pca_opts_default(&po);
	CHECK_OK(pca_fit(li, 4, light, rot, NULL, &po, &pca, &err));
	img_alloc(&img, 128, 64, 3, NULL);
	for (size_t y = 0; y < 64; y++)
		for (size_t x = 0; x < 128; x++)
			for (int c = 0; c < 3; c++)
				img_px(&img, x, y)[c] = y >= 44 ? 1.0f : 0.0f; /* polar > 123 deg */
	CHECK_OK(env_init(&env, &img, &err));
	CHECK_OK(relight_weights(&rig, &pca, 30, &env, 30, 0, w0, &err));
	CHECK_OK(relight_weights(&rig, &pca, 30, &env, 30, RELIGHT_SKIP_BOTTOM, w1, &err));
	CHECK(w0[0] > 0);
	CHECK(w1[0] < 0.2 * w0[0]);
	/* the back flag alone does not touch the bottom directions */
	CHECK_OK(relight_weights(&rig, &pca, 30, &env, 30, RELIGHT_SKIP_BACK, w1, &err));
	CHECK_NEAR(w1[0], w0[0], 1e-12 + 1e-9 * w0[0]);
	env_free(&env);
	img_free(&img);
	pca_free(&pca);
	for (int j = 0; j < 4; j++)
		img_free(&li[j]);
}

/*
 * One transmissive bundle that camera 0 sees on the back monitor and camera
 * 4 on the bottom one (a refractor whose exit ray turns with the view, as
 * through the beer's upright cylinder: there the exit elevation is minus the
 * eye's) is one lobe at a view between them, its direction between the two
 * measured ones (paper §6.4: lobes matched by class, not by monitor). Blended
 * per monitor, each monitor's lobe kept its own view's direction, and a small
 * bright source behind the object at camera 0's direction was pasted at
 * camera 0's weight onto every view up to camera 4 (the demo's sunset orbit,
 * frames 19-22: the sun as a vertical line through the beer, C'' 14-58
 * against the truth's 0.14). The mattes of a window (set_mattes: camera 0's
 * on the back monitor, cameras 4 and 5's on the bottom one, each pixel's ray
 * continued); the map a "sun" of radiance 100 within 5 deg of camera 0's
 * view direction, 0 elsewhere. Camera 0 itself catches it (alpha L, its own
 * lobes); the mid pose, whose window looks 20 deg lower, does not. Measured:
 * camera 0 99.9; mid 1.76, per monitor 37.4.
 */
static void test_cross_monitor_bundle(void)
{
	struct env_map env;
	struct vt_image img;
	size_t n;
	const struct rnd_view *v0 = &model.view[0];
	struct vec3 sun = v3_norm(v3_sub(C0, model.rig.cam[0].center));
	CHECK(v0->camera == 0 && v0->turntable_deg == 0);
	if (img_alloc(&img, 512, 256, 3, NULL)) {
		CHECK(0);
		return;
	}
	for (size_t y = 0; y < 256; y++)
		for (size_t x = 0; x < 512; x++) {
			double az = ((double)x + 0.5) / 512 * 2 * VT_PI - VT_PI;
			double po = ((double)y + 0.5) / 256 * VT_PI;
			struct vec3 d = v3(sin(po) * cos(az), sin(po) * sin(az), cos(po));
			for (int c = 0; c < 3; c++)
				img_px(&img, x, y)[c] = v3_dot(d, sun) > cos(5 * DEG) ? 100.0f : 0.0f;
		}
	int rc = env_init(&env, &img, NULL);
	img_free(&img);
	if (rc) {
		CHECK(0);
		return;
	}
	/* the map as env_lookup reads it: the sun where the lobe of camera 0 points */
	double probe[3];
	env_lookup(&env, sun, probe);
	CHECK(probe[1] > 50);
	struct rig_camera c0 = model.rig.cam[0], c4 = model.rig.cam[4], mid;
	rig_camera_resize(&c0, W, H, NULL);
	rig_camera_resize(&c4, W, H, NULL);
	mid = c0;
	mid.center = v3_scale(v3_add(c0.center, c4.center), 0.5);
	struct vec3 f = v3_norm(v3_sub(C0, mid.center)), r = v3_norm(v3_cross(f, v3(0, 0, 1)));
	struct vec3 dn = v3_cross(f, r);
	mid.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	memset(mid.dist, 0, sizeof(mid.dist));
	set_mattes(MATTES_WINDOW);
	double own0 = mean_cpp(&env, 0, 0, 0, &n);
	CHECK(n > 50);
	double joint = mean_cpp_cam(&env, &mid, 0, 0, NULL, &n);
	CHECK(n > 50);
	per_monitor = true;
	double pm = mean_cpp_cam(&env, &mid, 0, 0, NULL, &n);
	per_monitor = false;
	set_mattes(MATTES_SETUP);
	printf("  sun behind the object: camera 0 %.3g; halfway to camera 4 %.3g (lobes per monitor %.3g)\n",
	       own0, joint, pm);
	CHECK(own0 > 50);
	CHECK(pm > 10);          /* the failure this guards against: camera 0's weight of the sun */
	CHECK(joint < 0.02 * own0);
	env_free(&env);
}

/*
 * The direction of a transmissive lobe between views has linear precision
 * (env_blend.c direction_weights): through a window (set_mattes) every
 * view's lobe is its own ray continued, so at any pose C'' is alpha times the
 * map along the pose's own ray. Pose: a quarter of the way from camera 0 up
 * to camera 4 (10 deg above camera 0, 30 below camera 4), where ULR's weights
 * are about 0.8 on camera 0 and the amplitude-weighted mean of the views'
 * directions lands above the ray. Map: exp(8 z) of the direction (a smooth
 * ramp in elevation, 14 % per degree). Measured: mean relative error over
 * the fully covered pixels 7.0 % with linear precision (the ridge keeps part
 * of the ULR weights' bias), 39.8 % with the ULR weights alone.
 */
/* The map exp(k z) of the direction (lab frame): a ramp in elevation. */
static int ramp_env(struct env_map *env, double k)
{
	struct vt_image img;
	if (img_alloc(&img, 512, 256, 3, NULL))
		return -1;
	for (size_t y = 0; y < 256; y++)
		for (size_t x = 0; x < 512; x++)
			for (int c = 0; c < 3; c++)
				img_px(&img, x, y)[c] = (float)exp(k * cos(((double)y + 0.5) / 256 * VT_PI));
	int rc = env_init(env, &img, NULL);
	img_free(&img);
	return rc;
}

/* Camera 0's intrinsics at centre, looking at the sphere (undistorted). */
static struct rig_camera aimed_pose(struct vec3 centre)
{
	struct rig_camera q = model.rig.cam[0];
	rig_camera_resize(&q, W, H, NULL);
	q.center = centre;
	struct vec3 f = v3_norm(v3_sub(C0, q.center)), r = v3_norm(v3_cross(f, v3(0, 0, 1)));
	struct vec3 dn = v3_cross(f, r);
	q.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	memset(q.dist, 0, sizeof(q.dist));
	return q;
}

/* A pose a quarter of the way from camera 0 up to camera 4, looking at the sphere as camera 0 does. */
static struct rig_camera quarter_pose(void)
{
	return aimed_pose(v3_add(v3_scale(model.rig.cam[0].center, 0.75), v3_scale(model.rig.cam[4].center, 0.25)));
}

/*
 * C'' at pose q over mattes `kind` (MATTES_WINDOW or MATTES_LENS) in the map
 * exp(8 z) against alpha times the map along the exit ray (the pixel's ray,
 * or lens_exit of it): mean relative error over the fully covered pixels.
 */
static double ramp_error(enum mattes kind, const struct rig_camera *q, bool carry, size_t *n_out)
{
	struct env_map env;
	struct vt_image out = { 0 }, al = { 0 };
	struct rnd_opts o;
	struct vt_err err = { "" };
	if (ramp_env(&env, 8)) {
		CHECK(0);
		*n_out = 0;
		return NAN;
	}
	/* the lens's light leaves from the point where the pixel's ray meets the sphere (exit_px), as paper
	 * §6.2 reprojects it; exit points (render/lobe_exit.h) would take it for a refraction through the hull */
	model.no_exit_points = kind == MATTES_LENS;
	set_mattes(kind);
	rnd_opts_default(&o);
	o.terms = RND_TERM_ENVMATTE;
	o.carry_transmissive = carry;
	CHECK_OK(rnd_render(&model, &env, q, 0, &o, &out, &al, NULL, &err));
	double se = 0;
	size_t n = 0;
	for (size_t y = 0; out.data && y < H; y++)
		for (size_t x = 0; x < W; x++) {
			if (img_px(&al, x, y)[0] < 0.999f)
				continue;
			struct vec3 org, d;
			rig_camera_ray(q, (double)x + 0.5, (double)y + 0.5, &org, &d);
			double want = exp(8 * (kind == MATTES_LENS ? lens_exit(d) : d).z);
			se += fabs(img_px(&out, x, y)[1] / want - 1);
			n++;
		}
	set_mattes(MATTES_SETUP);
	model.no_exit_points = false;
	img_free(&out);
	img_free(&al);
	env_free(&env);
	*n_out = n;
	return n ? se / (double)n : NAN;
}

static double window_error(bool carry, size_t *n_out)
{
	struct rig_camera q = quarter_pose();
	return ramp_error(MATTES_WINDOW, &q, carry, n_out);
}

static void test_window_direction(void)
{
	size_t n;
	double e = window_error(false, &n);
	printf("  window a quarter up to camera 4: C'' against the map along the ray, mean relative error "
	       "%.4f over %zu px\n", e, n);
	CHECK(n > 50);
	CHECK(n && e < 0.12);
}

/*
 * rnd_opts.carry_transmissive: the blended lobe turned from the views' rays
 * to the eye's where it follows its ray (env_blend.c window_turn), so through
 * the window (every lobe its own ray continued) C'' is alpha times the map
 * along the eye's own ray however far the eye is from the views (the demo's
 * sunset frame 20: camera 0's lobe through the empty glass above the foam,
 * for an eye 15 deg above it). What is left is the lobes' widths over a
 * convex map and the bilinear taps (and camera 4's back term, imputed from
 * camera 0's lobes, is not turned). Measured: 0.036 against 0.070 without the
 * turn (test_window_direction).
 */
static void test_window_carried(void)
{
	size_t n;
	double e = window_error(true, &n);
	printf("  window, lobes carried to the eye's ray: mean relative error %.4f over %zu px\n", e, n);
	CHECK(n > 50);
	CHECK(n && e < 0.045);
}

/*
 * The same carry through the mirror (MATTES_MIRROR): camera 0's lobes lie 20
 * deg above its rays and the turn to the quarter pose is 10 deg down, so they
 * are not seen through a window (env_blend.c window_turn) and keep their
 * measured direction; turned with the eye they would point further from the
 * exit direction (the eye's ray mirrored, 10 deg above camera 0's lobes) by
 * the turn's twice (the demo's sunset frames 1 and 17 at the base, -2.3 dB).
 * The direction C'' looks along, from the map exp(2 z) over the constant map:
 * z = ln(ratio) / 2. Measured: 10.5 deg from the exit direction (camera
 * 0's lobes as measured); 20.9 when every lobe is turned (window_turn always
 * true).
 */
static void test_mirror_kept(void)
{
	struct env_map ramp, one;
	struct vt_image out[2] = { { 0 }, { 0 } }, al[2] = { { 0 }, { 0 } };
	struct rnd_opts o;
	struct vt_err err = { "" };
	if (ramp_env(&ramp, 2)) {
		CHECK(0);
		return;
	}
	if (ramp_env(&one, 0)) {
		env_free(&ramp);
		CHECK(0);
		return;
	}
	struct rig_camera q = quarter_pose();
	set_mattes(MATTES_MIRROR);
	rnd_opts_default(&o);
	o.terms = RND_TERM_ENVMATTE;
	o.carry_transmissive = true;
	CHECK_OK(rnd_render(&model, &ramp, &q, 0, &o, &out[0], &al[0], NULL, &err));
	CHECK_OK(rnd_render(&model, &one, &q, 0, &o, &out[1], &al[1], NULL, &err));
	double se = 0;
	size_t n = 0;
	for (size_t y = 0; out[0].data && out[1].data && y < H; y++)
		for (size_t x = 0; x < W; x++) {
			double c = img_px(&out[0], x, y)[1], u = img_px(&out[1], x, y)[1];
			if (img_px(&al[0], x, y)[0] < 0.999f || !(u > 0.05) || !(c > 0))
				continue;
			struct vec3 org, d;
			rig_camera_ray(&q, (double)x + 0.5, (double)y + 0.5, &org, &d);
			double z = fmax(-1, fmin(1, log(c / u) / 2));
			se += fabs(asin(z) - asin(mirrored(d).z)) / DEG;
			n++;
		}
	set_mattes(MATTES_SETUP);
	for (int k = 0; k < 2; k++) {
		img_free(&out[k]);
		img_free(&al[k]);
	}
	env_free(&ramp);
	env_free(&one);
	double e = n ? se / (double)n : NAN;
	printf("  mirror, lobes 20 deg above camera 0's rays: C'' looks %.2f deg from the exit direction over %zu px\n", e, n);
	CHECK(n > 50);
	CHECK(n && e < 15);
}

/* Unit i refracted at unit normal nn facing it, ratio eta = n1 / n2 (the truth's Snell, for test_exit_sphere). */
static bool snell(struct vec3 i, struct vec3 nn, double eta, struct vec3 *t)
{
	double c = -v3_dot(nn, i), k = 1 - eta * eta * (1 - c * c);
	if (k < 0)
		return false;
	*t = v3_norm(v3_add(v3_scale(i, eta), v3_scale(nn, eta * c - sqrt(k))));
	return true;
}

/* The directions of test_exit_sphere's paths, as means over them (degrees) */
struct exit_errs {
	int n, n_eta, n_straight;
	double eta, from_q, from_blend, from_p, worst_straight;
};

/*
 * test_exit_sphere's sphere of splats, each moved along its (exact) normal
 * by up to +-jitter mm: a hull whose points are off but whose normals are
 * not.
 */
static void exit_sphere_errs(double jitter, struct exit_errs *out)
{
	const double eta = 1.5, spacing = 1.0;
	const size_t np = 40000;
	struct hull h = { 0 };
	struct ray_grid *g = NULL;
	memset(out, 0, sizeof(*out));
	h.pt = calloc(np, sizeof(*h.pt));
	CHECK(h.pt != NULL);
	if (!h.pt)
		return;
	h.n_points = np;
	h.spacing = spacing;
	for (int k = 0; k < 3; k++) {
		h.bmin[k] = (k == 0 ? C0.x : k == 1 ? C0.y : C0.z) - R0 - spacing - jitter;
		h.bmax[k] = (k == 0 ? C0.x : k == 1 ? C0.y : C0.z) + R0 + spacing + jitter;
	}
	for (size_t i = 0; i < np; i++) { /* a Fibonacci sphere: even splats */
		double z = 1 - (2.0 * (double)i + 1) / (double)np, r = sqrt(1 - z * z), ph = (double)i * 2.399963229728653;
		double hash = sin((double)i * 12.9898) * 43758.5453, off = jitter * (2 * (hash - floor(hash)) - 1);
		struct vec3 u = v3(r * cos(ph), r * sin(ph), z), q = v3_madd(C0, u, R0 + off);
		h.pt[i] = (struct hull_point){ { (float)q.x, (float)q.y, (float)q.z },
					       { (float)u.x, (float)u.y, (float)u.z }, 1.2f, 0 };
	}
	CHECK_OK(ray_grid_build(&h, &g));
	double eta_sum = 0, size = rnd_exit_size(&h);
	for (size_t vi = 0; g && vi < model.n_views; vi++) {
		const struct rnd_view *v = &model.view[vi];
		if (v->camera < 4)
			continue;
		struct vec3 nm = v3_norm(v3_cross(v->bot_u, v->bot_v));
		for (size_t y = 0; y < H; y += 2)
			for (size_t x = 0; x < W; x += 2) {
				struct vec3 o, d, t_in, t_out, m, q, e_dir;
				struct ray_hit hh;
				rig_camera_ray(&v->cam, x + 0.5, y + 0.5, &o, &d);
				d = v3_norm(d);
				if (!ray_cast(&h, g, o, d, &hh))
					continue;
				/* the true path: the sphere's own point and normal */
				struct geom_shape s;
				struct geom_hit gh;
				geom_sphere(&s, C0, R0);
				if (!geom_intersect(&s, o, d, 0, INFINITY, true, &gh))
					continue;
				struct vec3 P = v3_madd(o, d, gh.t), N = v3_norm(v3_sub(P, C0));
				if (!snell(d, N, 1 / eta, &t_in))
					continue;
				struct vec3 Q = v3_madd(P, t_in, -2 * v3_dot(v3_sub(P, C0), t_in));
				double den, tm;
				if (!snell(t_in, v3_neg(v3_norm(v3_sub(Q, C0))), eta, &t_out) ||
				    !(fabs(den = v3_dot(t_out, nm)) > 1e-9) ||
				    !((tm = v3_dot(v3_sub(v->bot_origin, Q), nm) / den) > 0))
					continue;
				m = v3_madd(Q, t_out, tm);
				struct vec3 p = hh.p, nn = v3_norm(hh.n);
				double e;
				if (rnd_exit_eta(&h, g, p, nn, d, m, RND_EXIT_ETA_MIN, RND_EXIT_ETA_MAX, &e))
					eta_sum += e, out->n_eta++;
				if (rnd_exit_point(&h, g, p, nn, d, eta, m, &q, &e_dir)) {
					struct vec3 qb = rnd_exit_from(q, e_dir, m, size);
					out->from_q += acos(fmin(1, v3_dot(v3_norm(v3_sub(m, q)), t_out))) / DEG;
					out->from_blend += acos(fmin(1, v3_dot(v3_norm(v3_sub(m, qb)), t_out))) / DEG;
					out->from_p += acos(fmin(1, v3_dot(v3_norm(v3_sub(m, p)), t_out))) / DEG;
					out->n++;
				}
				/* straight through: the monitor point on the pixel's own ray */
				double ts = v3_dot(v3_sub(v->bot_origin, p), nm) / v3_dot(d, nm);
				struct vec3 ms = v3_madd(p, d, ts);
				if (ts > 0) {
					struct vec3 dq = d;
					if (rnd_exit_point(&h, g, p, nn, d, 1.0, ms, &q, &e_dir))
						dq = v3_norm(v3_sub(ms, rnd_exit_from(q, e_dir, ms, size)));
					out->worst_straight = fmax(out->worst_straight, acos(fmin(1, v3_dot(dq, d))) / DEG);
					out->n_straight++;
				}
			}
	}
	out->eta = out->n_eta ? eta_sum / out->n_eta : NAN;
	if (out->n) {
		out->from_q /= out->n;
		out->from_blend /= out->n;
		out->from_p /= out->n;
	}
	ray_grid_free(g);
	free(h.pt);
}

/*
 * render/lobe_exit on a solid glass sphere (index 1.5, the setup's sphere as
 * exact splats: the silhouettes' hull of 4 positions is too coarse for its
 * normals) seen by the upper cameras, the bottom monitor's point of each
 * pixel's true refracted path. The index the lobes say is the glass's; from
 * their exit points the directions are the paths' last segments, which the
 * shaded point's direction is not. A straight path (index 1) keeps its
 * direction.
 */
static void test_exit_sphere(void)
{
	struct exit_errs r;
	exit_sphere_errs(0, &r);
	printf("  %d paths through the sphere: index %.4f (true 1.50); from the exit points %.3f deg off the "
	       "last segment (the renderer's, weighed with the refraction: %.3f), from the shaded points %.2f; "
	       "%d straight paths, directions within %.2g deg\n",
	       r.n, r.eta, r.from_q, r.from_blend, r.from_p, r.n_straight, r.worst_straight);
	CHECK(r.n > 100 && r.n_eta > 100 && r.n_straight > 100);
	CHECK_NEAR(r.eta, 1.5, 0.01);
	CHECK(r.from_q < 0.5);
	CHECK(r.from_blend < 0.7 * r.from_q); /* flat splats: q is a little off, and m is near */
	CHECK(r.from_p > 3);
	CHECK(r.worst_straight < 1e-3);
}

/*
 * The bottom monitor lies a few mm under the sphere, so a hull point 1 mm
 * off turns q -> m by degrees. The refraction at exact normals is turned
 * too (the path inside starts and ends elsewhere), but less:
 * rnd_exit_from weighs the two (render/lobe_exit.h).
 */
static void test_exit_blend(void)
{
	struct exit_errs r;
	exit_sphere_errs(1.0, &r);
	printf("  hull points up to 1 mm off, normals exact: %d paths, from the exit points %.2f deg off the last "
	       "segment, weighed with the refraction %.2f, from the shaded points %.2f\n",
	       r.n, r.from_q, r.from_blend, r.from_p);
	CHECK(r.n > 100);
	CHECK(r.from_q > 1);
	CHECK(r.from_blend < 0.9 * r.from_q);
}

/* The exact sphere's path of camera ray (o, d): its exit point *q and last segment *t, the bottom monitor's point *m. */
static bool sphere_path(const struct rnd_view *v, struct vec3 o, struct vec3 d, double eta, struct vec3 *q,
			struct vec3 *t, struct vec3 *m)
{
	struct geom_shape s;
	struct geom_hit gh;
	struct vec3 t_in, nm = v3_norm(v3_cross(v->bot_u, v->bot_v));
	geom_sphere(&s, C0, R0);
	if (!geom_intersect(&s, o, d, 0, INFINITY, true, &gh))
		return false;
	struct vec3 P = v3_madd(o, d, gh.t), N = v3_norm(v3_sub(P, C0));
	double den, tm;
	if (!snell(d, N, 1 / eta, &t_in))
		return false;
	*q = v3_madd(P, t_in, -2 * v3_dot(v3_sub(P, C0), t_in));
	if (!snell(t_in, v3_neg(v3_norm(v3_sub(*q, C0))), eta, t) || !(fabs(den = v3_dot(*t, nm)) > 1e-9) ||
	    !((tm = v3_dot(v3_sub(v->bot_origin, *q), nm) / den) > 0))
		return false;
	*m = v3_madd(*q, *t, tm);
	return true;
}

/*
 * rnd_exit_widths on the glass sphere's bottom lobes: a table of camera 4's
 * pixels, each with a lobe at its centre ray's true monitor point seen from
 * its true exit point and a matte's width of 3 mm (what the pixel's
 * footprint on the hull makes of it 10 - 40 mm away). Their angular widths
 * against the spread of 4 x 4 rays over the pixel through the sphere.
 */
static void test_exit_widths(void)
{
	const double eta = 1.5;
	const struct rnd_view *v = NULL;
	for (size_t vi = 0; vi < model.n_views && !v; vi++)
		if (model.view[vi].camera == 4)
			v = &model.view[vi];
	CHECK(v != NULL);
	if (!v)
		return;
	struct mon_frame fr;
	view_frame(v, RIG_BOTTOM, &fr);
	struct rnd_lobe_table t = { .w = W, .h = H };
	uint32_t first[W * H + 1];
	struct rnd_lobe lobe[W * H];
	struct vec3 from[W * H];
	double spread[W * H];
	t.first = first;
	t.lobe = lobe;
	size_t nl = 0;
	for (size_t i = 0; i < W * H; i++) {
		struct vec3 o, d, q, tt, m;
		first[i] = (uint32_t)nl;
		rig_camera_ray(&v->cam, i % W + 0.5, i / W + 0.5, &o, &d);
		if (!sphere_path(v, o, v3_norm(d), eta, &q, &tt, &m))
			continue;
		/* the spread: RMS angle of the pixel's rays' last segments to the centre's */
		double s2 = 0;
		int ns = 0;
		for (int k = 0; k < 16; k++) {
			struct vec3 o2, d2, q2, t2, m2;
			rig_camera_ray(&v->cam, i % W + (k % 4 + 0.5) / 4, i / W + (k / 4 + 0.5) / 4, &o2, &d2);
			if (sphere_path(v, o2, v3_norm(d2), eta, &q2, &t2, &m2)) {
				double a = acos(fmin(1, v3_dot(t2, tt)));
				s2 += a * a, ns++;
			}
		}
		if (ns < 16)
			continue; /* the sphere's rim or the monitor's edge */
		struct rnd_lobe *l = &lobe[nl];
		struct vec3 e1 = v3_scale(fr.u, 3.0), e2 = v3_scale(fr.v, 3.0);
		*l = (struct rnd_lobe){ { 1, 1, 1 }, { (float)m.x, (float)m.y, (float)m.z },
					{ (float)e1.x, (float)e1.y, (float)e1.z }, { (float)e2.x, (float)e2.y, (float)e2.z },
					{ (float)q.x, (float)q.y, (float)q.z } };
		from[nl] = q;
		spread[nl] = sqrt(s2 / ns);
		nl++;
	}
	first[W * H] = (uint32_t)nl;
	double before = 0, after = 0, lobe_w[W * H];
	for (int pass = 0; pass < 2; pass++) {
		if (pass)
			rnd_exit_widths(&t, &fr, from, 0.5 * sqrt(3) * 2 * R0);
		double sum = 0;
		for (size_t k = 0; k < nl; k++) {
			const struct rnd_lobe *l = &lobe[k];
			struct vec3 m0 = v3(l->m0[0], l->m0[1], l->m0[2]);
			struct vec3 c = v3_norm(v3_sub(m0, from[k]));
			double sa = acos(fmin(1, v3_dot(c, v3_norm(v3_sub(v3_add(m0, v3(l->e1[0], l->e1[1], l->e1[2])), from[k])))));
			double sb = acos(fmin(1, v3_dot(c, v3_norm(v3_sub(v3_add(m0, v3(l->e2[0], l->e2[1], l->e2[2])), from[k])))));
			lobe_w[k] = sqrt(sa * sa + sb * sb);
			sum += fabs(lobe_w[k] - spread[k]);
		}
		*(pass ? &after : &before) = nl ? sum / (double)nl / DEG : NAN;
	}
	double mean_spread = 0;
	for (size_t k = 0; k < nl; k++)
		mean_spread += spread[k] / DEG / (double)nl;
	printf("  %zu bottom lobes of camera 4 through the sphere: traced spread %.2f deg; the matte's 3 mm widths "
	       "%.2f deg off it, from the directions' change over the pixel %.2f deg off\n",
	       nl, mean_spread, before, after);
	CHECK(nl > 100);
	CHECK(after < 0.4 * before);
	CHECK(after < 0.35 * mean_spread);
}

/*
 * rnd_opts.carry_transmissive through a lens (MATTES_LENS), for an eye half a
 * camera step above camera 5 (above every view, so the views span none of the
 * turn): the views' lobes move by a third of their rays, and the blend's turn
 * is that much of the eye's (env_blend.c turn_gain, fitted over cameras 0, 4
 * and 5), not a window's whole. C'' against alpha times the map exp(8 z)
 * along the lens's exit ray for the eye's: mean relative error over the fully
 * covered pixels. Measured: 0.131 turned by the gain; 0.239 turned as a
 * window (turn_gain 1), 0.160 not carried (carry_transmissive off).
 */
static void test_lens_gain(void)
{
	size_t n;
	struct vec3 c4 = model.rig.cam[4].center, c5 = model.rig.cam[5].center;
	struct rig_camera q = aimed_pose(v3_add(c5, v3_scale(v3_sub(c5, c4), 0.5)));
	double e = ramp_error(MATTES_LENS, &q, true, &n);
	printf("  lens, eye above camera 5: C'' against the map along the lens's exit ray, mean relative error "
	       "%.4f over %zu px\n", e, n);
	CHECK(n > 50);
	CHECK(n && e < 0.145);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_reproject_geometry);
	if (setup()) {
		printf("FAIL test_render_bottom/setup\n");
		return 1;
	}
	RUN(test_bottom_term);
	RUN(test_bottom_blend);
	RUN(test_cross_monitor_bundle);
	RUN(test_window_direction);
	RUN(test_window_carried);
	RUN(test_mirror_kept);
	RUN(test_lens_gain);
	RUN(test_relight_skip_bottom);
	RUN(test_exit_sphere);
	RUN(test_exit_blend);
	RUN(test_exit_widths);
	rnd_model_free(&model);
	return check_done();
}
