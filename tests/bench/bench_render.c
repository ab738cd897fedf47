/*
 * bench_render — the renderer against the simulator's ray-traced truth
 * (DESIGN §9, issue 6): PSNR and SSIM over the object's bounding box at
 * captured and novel viewpoints, under several real light probes, with the
 * environment-matte term only, the reflectance term only, and both (paper
 * Fig. 8); the rendered alpha against the truth's coverage; seconds per
 * 512x512 frame (median of 3) and hull build times: each bench spool, the
 * last `make demo` scan, and a 72-position plan from true silhouettes.
 *
 *   build/bench/bench_render [--quick] [--size WxH] [--positions N] [--rotations N]
 *                            [--scene NAME] [--diag] [--no-bottom-sweeps] [--paper-envmatte]
 *                            [--no-footprint-floor] [--all-scenes]
 *
 * Spools are built once by tests/integration/render_spool.sh (scansim
 * capture-set + scanfit; the demo plan with the paper's 11 light-arc
 * rotations unless --rotations says otherwise; 160x120 captures unless
 * --size: at 80x60 the object box is 22x22 px and the upper cameras' rims
 * dominate) under $BUILD/bench/render-spools/ and reused: the first run
 * builds them (~12 min per scene on a loaded 2-core machine), later runs
 * take a few minutes. --quick: 80x60, 4 positions, one scene and map.
 * Scenes: glass-sphere, beer (the targets) and mug; --all-scenes
 * adds mirror-ball, wine-glass and frosted (--scene NAME: any one of six).
 * The plan's envmatte cameras 4 and 5 sweep the bottom monitor as well as
 * the back one (lib/plan.h "monitors": {"back": [0, 4, 5], "bottom":
 * [4, 5]}; spools named ...-bottom); --no-bottom-sweeps builds and uses
 * spools of the plan as it is. The column "both, back mattes only" renders
 * the same model without the bottom monitor's mattes (rnd_opts.em_monitors).
 * --paper-envmatte emulates the paper's §5.3 plan on those spools (the lower
 * camera against the back monitor, the two upper ones against the bottom
 * monitor only): the back mattes of cameras 4 and 5 are dropped after loading.
 * Truth is tests/sim truth_render() (what `scansim truth-render` runs) of the
 * same camera. The mask: the bounding box of the object's true coverage
 * (truth_render's alpha > 0), padded by 2 px; PSNR and SSIM are lib/metrics.h
 * (DESIGN §9), as scansim compare and the demo use.
 * --diag adds, per view, where the truth's light comes from (the map split
 * by the direction from the object's centre: onto the back monitor, the
 * bottom monitor, within 10 deg of a light the plan lit, elsewhere; truth
 * rendered under each part) and the rendered terms' share of the truth, over
 * fully covered pixels. --no-footprint-floor renders the lobes as fitted,
 * without raising them to their pixels' footprints (render.h), for
 * before/after comparisons.
 */
#include <errno.h>
#include <glob.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "lib/cliarg.h"
#include "lib/exrio.h"
#include "lib/metrics.h"
#include "lib/monoclock.h"
#include "lib/plan.h"
#include "lib/pngio.h"
#include "lib/spool_layout.h"
#include "render/hullio.h"
#include "render/render.h"
#include "tests/sim/scene.h"
#include "tests/sim/transport.h"
#include "tests/sim/truth.h"

#define DEG (VT_PI / 180)

/* Process CPU seconds (all threads): the machine is shared, so wall time alone misleads. */
static double cpu_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static bool exists(const char *p)
{
	struct stat st;
	return stat(p, &st) == 0;
}

static double lum(const float *p)
{
	return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
}

/* The mask box: the bounding box of the true coverage (truth_render's alpha > 0), padded. */
static bool object_box(const struct vt_image *alpha, size_t box[4])
{
	long x0 = (long)alpha->width, y0 = (long)alpha->height, x1 = -1, y1 = -1;
	for (size_t y = 0; y < alpha->height; y++)
		for (size_t x = 0; x < alpha->width; x++)
			if (alpha->data[y * alpha->width + x] > 0) {
				x0 = (long)x < x0 ? (long)x : x0;
				y0 = (long)y < y0 ? (long)y : y0;
				x1 = (long)x > x1 ? (long)x : x1;
				y1 = (long)y > y1 ? (long)y : y1;
			}
	if (x1 < 0)
		return false;
	box[0] = (size_t)(x0 > 2 ? x0 - 2 : 0);
	box[1] = (size_t)(y0 > 2 ? y0 - 2 : 0);
	box[2] = (size_t)(x1 + 3 < (long)alpha->width ? x1 + 3 : (long)alpha->width);
	box[3] = (size_t)(y1 + 3 < (long)alpha->height ? y1 + 3 : (long)alpha->height);
	return true;
}

/* The box as a metrics mask (W x H x 1, 1 inside). */
static int box_mask(size_t w, size_t h, const size_t box[4], struct vt_image *mask)
{
	int rc = img_alloc(mask, w, h, 1, NULL);
	if (rc)
		return rc;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++)
			mask->data[y * w + x] = 1;
	return 0;
}

/* ---- diagnosis: where the truth's light comes from --------------------- */

enum { REG_BACK, REG_BOTTOM, REG_LIGHTS, REG_OTHER, N_REG };

/* Distance along c + t d to the rectangle o + [0, w] u + [0, h] v, or 1e30. */
static double hits_rect(struct vec3 c, struct vec3 d, struct vec3 o, struct vec3 u, struct vec3 v,
			double w_mm, double h_mm)
{
	struct vec3 n = v3_cross(u, v);
	double den = v3_dot(d, n);
	if (fabs(den) < 1e-12)
		return 1e30;
	double t = v3_dot(v3_sub(o, c), n) / den;
	if (t <= 0)
		return 1e30;
	struct vec3 q = v3_sub(v3_madd(c, d, t), o);
	double a = v3_dot(q, u), b = v3_dot(q, v);
	return a >= 0 && a <= w_mm && b >= 0 && b <= h_mm ? t : 1e30;
}

/*
 * Region of each lat-long texel's direction seen from the object centre c (lab
 * frame) at turntable angle tt: the back monitor, the bottom monitor, within
 * 10 deg of a light the plan lit (from the arc centre), or elsewhere.
 */
static void region_maps(const struct rig *rig, const struct plan *plan, struct vec3 c, double tt,
			const struct vt_image *env, struct vt_image out[N_REG])
{
	for (int r = 0; r < N_REG; r++)
		img_alloc(&out[r], env->width, env->height, 3, NULL);
	struct vec3 bo, bu, bv, mo, mu, mv;
	rig_monitor_frame(&rig->mon[RIG_BACK], tt, &bo, &bu, &bv);
	rig_monitor_frame(&rig->mon[RIG_BOTTOM], tt, &mo, &mu, &mv);
	const struct rig_monitor *B = &rig->mon[RIG_BACK], *M = &rig->mon[RIG_BOTTOM];
	struct vec3 ld[PLAN_MAX_LIGHTS * PLAN_MAX_ROTATIONS];
	size_t nl = 0;
	for (size_t r = 0; r < plan->rotations; r++)
		for (size_t l = 0; l < plan->n_lights; l++)
			ld[nl++] = v3_norm(v3_sub(rig_light_position(rig, (size_t)plan->light[l],
								    (double)r * plan->rotation_step_deg),
						  v3(0, 0, rig->light_arc_z0_mm)));
	for (size_t y = 0; y < env->height; y++)
		for (size_t x = 0; x < env->width; x++) {
			double az = ((double)x + 0.5) / (double)env->width * 2 * VT_PI - VT_PI;
			double po = ((double)y + 0.5) / (double)env->height * VT_PI;
			struct vec3 d = v3(sin(po) * cos(az), sin(po) * sin(az), cos(po));
			int reg = REG_OTHER;
			double tb = hits_rect(c, d, bo, bu, bv, (double)B->width_px * B->pitch_mm,
					      (double)B->height_px * B->pitch_mm);
			double tm = hits_rect(c, d, mo, mu, mv, (double)M->width_px * M->pitch_mm,
					      (double)M->height_px * M->pitch_mm);
			if (tb < 1e30 || tm < 1e30)
				reg = tb < tm ? REG_BACK : REG_BOTTOM;
			else
				for (size_t j = 0; j < nl; j++)
					if (v3_dot(d, ld[j]) > cos(10 * DEG)) {
						reg = REG_LIGHTS;
						break;
					}
			for (int k = 0; k < 3; k++)
				img_px(&out[reg], x, y)[k] = img_px(env, x, y)[k];
		}
}

struct vcase {
	const char *kind;       /* "captured" or "novel" */
	char name[48];
	struct rig_camera cam;  /* lab frame */
	double tt;
};

/* A camera half-way between rig cameras a and b (centres and look), intrinsics of a. */
static struct rig_camera between(const struct rig *rig, int a, int b, size_t w, size_t h)
{
	struct rig_camera c = rig->cam[a];
	rig_camera_resize(&c, w, h, NULL);
	struct vec3 mid = v3_scale(v3_add(rig->cam[a].center, rig->cam[b].center), 0.5);
	struct vec3 fa = v3(rig->cam[a].R.m[2][0], rig->cam[a].R.m[2][1], rig->cam[a].R.m[2][2]);
	struct vec3 fb = v3(rig->cam[b].R.m[2][0], rig->cam[b].R.m[2][1], rig->cam[b].R.m[2][2]);
	struct vec3 f = v3_norm(v3_add(fa, fb));
	struct vec3 r = v3_norm(v3_cross(f, v3(0, 0, 1)));
	struct vec3 dn = v3_cross(f, r);
	c.center = mid;
	c.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	return c;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/*
 * Hull build time for a 72-position scan from true silhouettes (truth_alpha >
 * 0.05), called with 80x60, the size of the first measurement.
 */
static void hull72(const struct rig *rig0, const struct scene *scene, size_t w, size_t h)
{
	size_t n = 72 * rig0->n_cameras;
	struct hull_view *hv = calloc(n, sizeof(*hv));
	struct vt_image *sil = calloc(n, sizeof(*sil));
	struct rig rig = *rig0;
	double t0 = mono_s();
	if (!hv || !sil)
		goto out;
	for (size_t c = 0; c < rig.n_cameras; c++)
		rig_camera_resize(&rig.cam[c], w, h, NULL);
	for (size_t p = 0; p < 72; p++)
		for (size_t c = 0; c < rig.n_cameras; c++) {
			size_t i = p * rig.n_cameras + c;
			struct truth_alpha_opts ao = { .depth = 3, .threads = 0 };
			if (truth_alpha(&rig, scene, (int)c, 5.0 * (double)p, &ao, &sil[i], NULL))
				goto out;
			for (size_t k = 0; k < w * h; k++)
				sil[i].data[k] = sil[i].data[k] > 0.05f;
			hull_camera_to_object(&rig.cam[c], 5.0 * (double)p, &hv[i].cam);
			hv[i].sil = &sil[i];
			hv[i].pos = (int32_t)p;
			hv[i].camera = (int32_t)c;
			hv[i].turntable_deg = 5.0 * (double)p;
		}
	double t1 = mono_s(), c1 = cpu_s();
	struct hull hull;
	struct hull_opts o;
	hull_opts_default(&o);
	if (!hull_build(hv, n, &o, &hull, NULL)) {
		double t2 = mono_s(), c2 = cpu_s();
		printf("| hull, 72-position plan (true silhouettes %zux%zu) | %zu viewpoints | %zu points, "
		       "h %.2f mm | %.2f s wall, %.2f s CPU (silhouettes %.1f s) |\n",
		       w, h, n, hull.n_points, hull.spacing, t2 - t1, c2 - c1, t1 - t0);
		hull_free(&hull);
	}
out:
	for (size_t i = 0; sil && i < n; i++)
		img_free(&sil[i]);
	free(sil);
	free(hv);
}

/* Hull build time on the last `make demo` scan (out/demo/scan/<id>/), if there is one; not written. */
static void hull_demo(void)
{
	glob_t g;
	if (glob("out/demo/scan/2*/plan.json", 0, NULL, &g) || !g.gl_pathc) {
		printf("| hull, demo scan | - | no out/demo/scan/<id> (run `make demo`) | - |\n");
		return;
	}
	char spool[4096];
	snprintf(spool, sizeof(spool), "%s", g.gl_pathv[g.gl_pathc - 1]);
	globfree(&g);
	*strrchr(spool, '/') = 0;
	struct rnd_model m;
	struct vt_err err = { "" };
	if (rnd_model_load_views(spool, &m, &err)) {
		printf("| hull, demo scan %s | - | %s | - |\n", spool, err.msg);
		return;
	}
	double t0 = mono_s(), c0 = cpu_s();
	if (!rnd_model_build_hull(&m, NULL, &err))
		printf("| hull, demo scan (%s) | %zu viewpoints, fitted silhouettes %zux%zu | %zu points, "
		       "h %.2f mm | %.2f s wall, %.2f s CPU |\n",
		       spool, m.n_views, m.view[0].alpha.width, m.view[0].alpha.height, m.hull.n_points,
		       m.hull.spacing, mono_s() - t0, cpu_s() - c0);
	else
		printf("| hull, demo scan %s | - | %s | - |\n", spool, err.msg);
	rnd_model_free(&m);
}

int main(int argc, char **argv)
{
	bool quick = false, diag = false, bottom = true, paper_em = false, floor = true,
	     all_scenes = false;
	const char *only_scene = NULL;
	size_t W = 160, H = 120, positions = 8, rotations = 11;
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--quick"))
			quick = true;
		else if (!strcmp(argv[i], "--size") && i + 1 < argc) {
			struct vt_err e = { "" };
			if (cliarg_size("--size", argv[++i], 16384, &W, &H, &e)) {
				fprintf(stderr, "bench_render: %s\n", e.msg);
				return 2;
			}
		}
		else if (!strcmp(argv[i], "--scene") && i + 1 < argc)
			only_scene = argv[++i];
		else if (!strcmp(argv[i], "--diag"))
			diag = true;
		else if (!strcmp(argv[i], "--no-bottom-sweeps"))
			bottom = false;
		else if (!strcmp(argv[i], "--paper-envmatte"))
			paper_em = true;
		else if (!strcmp(argv[i], "--no-footprint-floor"))
			floor = false;
		else if (!strcmp(argv[i], "--all-scenes"))
			all_scenes = true;
		else if ((!strcmp(argv[i], "--rotations") || !strcmp(argv[i], "--positions")) &&
			 i + 1 < argc) {
			struct vt_err e = { "" };
			long l;
			if (cliarg_long(argv[i], argv[i + 1], 1, 3600, &l, &e)) {
				fprintf(stderr, "bench_render: %s\n", e.msg);
				return 2;
			}
			*(argv[i][2] == 'r' ? &rotations : &positions) = (size_t)l;
			i++;
		}
	}
	if (quick) {
		positions = 4;
		W = 80;
		H = 60;
	}
	const char *build = getenv("BUILD") ? getenv("BUILD") : "build";
	/* the target scenes and the mug by default; --all-scenes or --scene: any of six */
	static const char *const scenes_all[] = { "glass-sphere", "beer",	"mug",
						  "mirror-ball",  "wine-glass", "frosted" };
	static const char *const envs_all[] = { "park", "studio", "sunset", "venice" };
	size_t n_scenes = quick ? 1 : all_scenes || only_scene ? 6 : 3, n_envs = quick ? 1 : 3;
	const char *envs[4];
	size_t ne = 0;
	for (size_t i = 0; i < 4 && ne < n_envs; i++) {
		char p[256];
		snprintf(p, sizeof(p), ".cache/probes/%s.exr", envs_all[i]);
		if (exists(p))
			envs[ne++] = envs_all[i];
	}
	if (!ne) {
		printf("skip bench_render: no light probes in .cache/probes (run `make probes`)\n");
		return 0;
	}
	double step = 360.0 / (double)positions;
	printf("renderer vs truth-render: %zux%zu captures, %zu turntable positions x 6 cameras\n\n", W,
	       H, positions);
	printf("| scene | viewpoint | environment | envmatte term only: PSNR dB / SSIM | reflectance "
	       "term only | both terms | both, back mattes only | alpha: area / true, mean abs err | "
	       "box px | render s |\n");
	printf("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
	double frame_s[3] = { 0, 0, 0 }, frame_cpu[3] = { 0, 0, 0 };
	char hull_lines[6][256];
	size_t n_hull_lines = 0;
	double sum_all[6][2] = { { 0 } }, sum_back[6][2] = { { 0 } };
	int cnt_all[6][2] = { { 0 } }, cnt_back[6][2] = { { 0 } };
	struct scene *first_scene = NULL;
	struct rig first_rig;
	for (size_t si = 0; si < n_scenes; si++) {
		const char *sc = scenes_all[si];
		if (only_scene && strcmp(sc, only_scene))
			continue;
		char spool[512], cmd[2048], path[1024];
		/* the simulator's version in the name: its captures change with it */
		snprintf(spool, sizeof(spool), "%s/bench/render-spools/%s-%zux%zu-%zu-r%zu%s-sim%d", build,
			 sc, W, H, positions, rotations, bottom ? "-bottom" : "", TR_VERSION);
		snprintf(cmd, sizeof(cmd),
			 "sh tests/integration/render_spool.sh --out %s --scene %s --size %zux%zu "
			 "--positions %zu --step %g --rotations %zu --cache %s/bench/render-spools/cache%s",
			 spool, sc, W, H, positions, step, rotations, build,
			 bottom ? " --env-monitors '{\"back\": [0, 4, 5], \"bottom\": [4, 5]}'" : "");
		double t0 = mono_s();
		if (system(cmd) != 0) {
			printf("FAIL bench_render: cannot build the %s spool\n", sc);
			return 1;
		}
		double t_spool = mono_s() - t0;
		struct rnd_model m;
		struct vt_err err = { "" };
		if (rnd_model_load_views(spool, &m, &err)) {
			printf("FAIL bench_render: %s\n", err.msg);
			return 1;
		}
		if (!floor) /* marked as done: rnd_render leaves the fitted lobes as they are */
			for (size_t v = 0; v < m.n_views; v++)
				m.view[v].em_footprint[0] = m.view[v].em_footprint[1] = true;
		if (paper_em)
			for (size_t v = 0; v < m.n_views; v++)
				if (m.view[v].camera == 4 || m.view[v].camera == 5)
					img_free(&m.view[v].em);
		t0 = mono_s();
		double c0 = cpu_s();
		if (rnd_model_build_hull(&m, NULL, &err)) {
			printf("FAIL bench_render: %s\n", err.msg);
			return 1;
		}
		double t_hull = mono_s() - t0, c_hull = cpu_s() - c0;
		mkdir(sl_path(spool, SL_MODEL, path, sizeof(path)), 0755);
		hullio_write(sl_path(spool, SL_HULL, path, sizeof(path)), &m.hull, NULL);
		snprintf(hull_lines[n_hull_lines++], 256,
			 "| hull, %s (%zu positions, fitted silhouettes %zux%zu) | %zu viewpoints | %zu "
			 "points, h %.2f mm | %.2f s wall, %.2f s CPU (spool %.0f s) |",
			 sc, positions, W, H, m.n_views, m.hull.n_points, m.hull.spacing, t_hull, c_hull,
			 t_spool);
		struct scene *scene = NULL;
		snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", sc);
		if (scene_load(path, &scene, &err)) {
			printf("FAIL bench_render: %s\n", err.msg);
			return 1;
		}
		struct vcase vc[12];
		size_t nvc = 0;
		static const int capt[][2] = { { 0, 0 }, { 1, 2 }, { 2, 4 }, { 0, 1 }, { 0, 3 }, { 0, 5 } };
		for (size_t k = 0; k < (diag ? 6u : 3u); k++) {
			size_t p = (size_t)capt[k][0] % positions;
			struct vcase *c = &vc[nvc++];
			c->kind = "captured";
			snprintf(c->name, sizeof(c->name), "p%zu c%d", p, capt[k][1]);
			c->cam = m.rig.cam[capt[k][1]];
			rig_camera_resize(&c->cam, W, H, NULL);
			c->tt = (double)p * step;
		}
		static const int nov[][3] = { { 0, 1, 0 }, { 3, 4, 1 } };
		for (size_t k = 0; k < 2; k++) {
			struct vcase *c = &vc[nvc++];
			c->kind = "novel";
			c->tt = ((double)nov[k][2] + 0.5) * step;
			snprintf(c->name, sizeof(c->name), "c%d/c%d at %.1f deg", nov[k][0], nov[k][1], c->tt);
			c->cam = between(&m.rig, nov[k][0], nov[k][1], W, H);
		}
		for (size_t ei = 0; ei < ne; ei++) {
			struct env_map env;
			snprintf(path, sizeof(path), ".cache/probes/%s.exr", envs[ei]);
			if (env_load(path, &env, &err)) {
				printf("FAIL bench_render: %s\n", err.msg);
				return 1;
			}
			for (size_t k = 0; k < nvc; k++) {
				struct vt_image truth = { 0 }, talpha = { 0 };
				struct truth_render_opts to = { .spp = 64, .seed = 1, .threads = 0 };
				size_t box[4];
				if (truth_render(&vc[k].cam, scene, vc[k].tt, &env.level[0], &to, &truth,
						 &talpha, &err) ||
				    !object_box(&talpha, box)) {
					printf("| %s | %s %s | %s | - | truth failed: %s |\n", sc, vc[k].kind,
					       vc[k].name, envs[ei], err.msg);
					img_free(&truth);
					img_free(&talpha);
					continue;
				}
				struct vt_image mask = { 0 };
				if (box_mask(truth.width, truth.height, box, &mask)) {
					img_free(&truth);
					img_free(&talpha);
					continue;
				}
				double tsum = 0, rsum[4] = { 0, 0, 0, 0 }, regsum[N_REG] = { 0 };
				if (diag) {
					struct vt_image rm[N_REG];
					struct plan plan;
					sl_path(spool, SL_PLAN, path, sizeof(path));
					plan_load(path, &plan, NULL);
					struct vec3 cen = v3(0, 0, 0.5 * (m.hull.bmin[2] + m.hull.bmax[2]));
					region_maps(&m.rig, &plan, cen, vc[k].tt, &env.level[0], rm);
					for (int r = 0; r < N_REG; r++) {
						struct vt_image tr = { 0 };
						struct truth_render_opts to2 = { .spp = 16, .seed = 1, .threads = 0 };
						truth_render(&vc[k].cam, scene, vc[k].tt, &rm[r], &to2, &tr, NULL, NULL);
						for (size_t y = box[1]; y < box[3]; y++)
							for (size_t x = box[0]; x < box[2]; x++)
								if (img_px(&talpha, x, y)[0] >= 0.999f)
									regsum[r] += lum(img_px(&tr, x, y));
						img_free(&tr);
						img_free(&rm[r]);
					}
					for (size_t y = box[1]; y < box[3]; y++)
						for (size_t x = box[0]; x < box[2]; x++)
							if (img_px(&talpha, x, y)[0] >= 0.999f)
								tsum += lum(img_px(&truth, x, y));
				}
				static const int terms[4] = { RND_TERM_ENVMATTE, RND_TERM_REFLECT, RND_TERM_ALL,
							      RND_TERM_ALL };
				static const char *const tn[4] = { "envmatte", "reflectance", "both", "both-back" };
				struct metrics sc3[4];
				double area = 0, a_mae = 0, secs = 0;
				bool ok3[4] = { false, false, false, false };
				for (int t = 0; t < 4; t++) {
					struct vt_image out = { 0 }, ral = { 0 };
					struct rnd_opts o;
					struct rnd_stats st;
					rnd_opts_default(&o);
					o.terms = terms[t];
					if (t == 3)
						o.em_monitors = 1u << RIG_BACK;
					if (rnd_render(&m, &env, &vc[k].cam, vc[k].tt, &o, &out, &ral, &st, &err)) {
						printf("| %s | %s %s | %s | %s | render failed: %s |\n", sc, vc[k].kind,
						       vc[k].name, envs[ei], tn[t], err.msg);
						continue;
					}
					struct metrics s;
					ok3[t] = metrics_compare(&out, &truth, &mask, &s) == 0;
					sc3[t] = s;
					double sa = 0, sta = 0, ae = 0;
					for (size_t y = box[1]; y < box[3]; y++)
						for (size_t x = box[0]; x < box[2]; x++) {
							double a = img_px(&ral, x, y)[0], ta = img_px(&talpha, x, y)[0];
							sa += a;
							sta += ta;
							ae += fabs(a - ta);
						}
					if (t == 2) {
						area = sta > 0 ? sa / sta : 0;
						a_mae = ae / (double)((box[2] - box[0]) * (box[3] - box[1]));
						secs = st.seconds;
					}
					img_free(&ral);
					if (diag)
						for (size_t y = box[1]; y < box[3]; y++)
							for (size_t x = box[0]; x < box[2]; x++)
								if (img_px(&talpha, x, y)[0] >= 0.999f)
									rsum[t] += lum(img_px(&out, x, y));
					if (t >= 2 && ok3[t]) {
						int kind = !strcmp(vc[k].kind, "novel");
						(t == 2 ? sum_all : sum_back)[si][kind] += s.psnr_db;
						(t == 2 ? cnt_all : cnt_back)[si][kind]++;
					}
					if (getenv("BENCH_RENDER_DUMP")) {
						char f[1024];
						snprintf(f, sizeof(f), "%s/%s-%zu-%s-%s.png", getenv("BENCH_RENDER_DUMP"),
							 sc, k, envs[ei], tn[t]);
						pngio_write_preview(f, &out, 0, NULL);
						snprintf(f, sizeof(f), "%s/%s-%zu-%s-truth.png",
							 getenv("BENCH_RENDER_DUMP"), sc, k, envs[ei]);
						pngio_write_preview(f, &truth, 0, NULL);
					}
					img_free(&out);
				}
				printf("| %s | %s %s | %s |", sc, vc[k].kind, vc[k].name, envs[ei]);
				for (int t = 0; t < 4; t++)
					if (ok3[t])
						printf(" %.2f / %.3f |", sc3[t].psnr_db, sc3[t].ssim);
					else
						printf(" - |");
				printf(" %.3f / %.3f | %zu | %.3f |\n", area, a_mae, ok3[2] ? sc3[2].n : 0, secs);
				if (diag && tsum > 0)
					printf("| diag %s | %s %s | %s | truth: back %.0f%%, bottom %.0f%%, "
					       "lights %.0f%%, else %.0f%% | render/truth: em %.2f, refl %.2f, both %.2f, "
					       "both without bottom mattes %.2f |\n",
					       sc, vc[k].kind, vc[k].name, envs[ei], 100 * regsum[0] / tsum,
					       100 * regsum[1] / tsum, 100 * regsum[2] / tsum, 100 * regsum[3] / tsum,
					       rsum[0] / tsum, rsum[1] / tsum, rsum[2] / tsum, rsum[3] / tsum);
				img_free(&mask);
				img_free(&truth);
				img_free(&talpha);
			}
			/* speed: a 512x512 frame, median of 3, first scene and map */
			if (si == 0 && ei == 0) {
				for (int r = 0; r < 3; r++) {
					struct rig_camera oc;
					struct vt_image out = { 0 };
					struct rnd_stats st;
					rnd_orbit_camera(-90 + 40.0 * r, 15, 650, 512, 512, 30, &oc);
					m.relit_env = 0; /* count the relighting too */
					double t1 = mono_s(), c1 = cpu_s();
					rnd_render(&m, &env, &oc, 0, NULL, &out, NULL, &st, NULL);
					frame_s[r] = mono_s() - t1;
					frame_cpu[r] = cpu_s() - c1;
					img_free(&out);
				}
			}
			env_free(&env);
		}
		if (si == 0) {
			first_scene = scene;
			first_rig = m.rig;
		} else {
			scene_free(scene);
		}
		rnd_model_free(&m);
	}
	printf("\n| summary | mean PSNR, both terms, captured | novel | back mattes only: captured | "
	       "novel |\n| --- | --- | --- | --- | --- |\n");
	for (size_t si = 0; si < n_scenes; si++)
		if (cnt_all[si][0] || cnt_all[si][1]) /* scenes not run (--scene) are left out */
			printf("| %s | %.2f dB | %.2f dB | %.2f dB | %.2f dB |\n", scenes_all[si],
			       cnt_all[si][0] ? sum_all[si][0] / cnt_all[si][0] : 0,
			       cnt_all[si][1] ? sum_all[si][1] / cnt_all[si][1] : 0,
			       cnt_back[si][0] ? sum_back[si][0] / cnt_back[si][0] : 0,
			       cnt_back[si][1] ? sum_back[si][1] / cnt_back[si][1] : 0);
	qsort(frame_s, 3, sizeof(double), cmp_double);
	qsort(frame_cpu, 3, sizeof(double), cmp_double);
	printf("\n| speed | work | size | time |\n| --- | --- | --- | --- |\n");
	if (frame_s[2] > 0) /* measured on the first scene: not with --scene another */
		printf("| render 512x512, glass-sphere, %s, both terms | 262144 rays | median of 3 | "
		       "%.3f s wall (min %.3f, max %.3f), %.3f s CPU |\n",
		       envs[0], frame_s[1], frame_s[0], frame_s[2], frame_cpu[1]);
	for (size_t i = 0; i < n_hull_lines; i++)
		printf("%s\n", hull_lines[i]);
	hull_demo();
	if (!quick && first_scene)
		hull72(&first_rig, first_scene, 80, 60);
	scene_free(first_scene);
	return 0;
}
