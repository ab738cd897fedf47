/*
 * bench_render — the renderer against the simulator's ray-traced truth
 * (DESIGN §9, issue 6): PSNR and SSIM over the object's bounding box at
 * captured and novel viewpoints, under several real light probes, with the
 * environment-matte term only, the reflectance term only, and both; seconds
 * per 512x512 frame (median of 3) and hull build times, including a
 * 72-position hull from true silhouettes.
 *
 *   build/bench/bench_render [--quick] [--size WxH] [--positions N]
 *
 * Spools are built once by tests/integration/render_spool.sh (scansim
 * capture-set + scanfit) under $BUILD/bench/render-spools/ and reused.
 * Truth is tests/sim truth_render() (what `scansim truth-render` runs) of the
 * same camera. The mask: the bounding box of the object's true coverage
 * (truth_render's alpha > 0), padded by 2 px.
 * PSNR = 10 log10(max_M(truth)^2 / mean_M((result - truth)^2)) over RGB;
 * SSIM on luminance, 7x7 windows inside the box, C1 = (0.01 L)^2, C2 = (0.03 L)^2,
 * L = max luminance of the truth in the box.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "lib/exrio.h"
#include "lib/pngio.h"
#include "render/hullio.h"
#include "render/render.h"
#include "tests/sim/scene.h"
#include "tests/sim/truth.h"

#define DEG (VT_PI / 180)

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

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

struct score {
	double psnr, ssim;
	size_t n;
};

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

static struct score compare(const struct vt_image *res, const struct vt_image *truth,
			    const size_t box[4])
{
	struct score s = { 0, 0, 0 };
	double mx = 0, se = 0, L = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			const float *t = img_px(truth, x, y), *r = img_px(res, x, y);
			for (int c = 0; c < 3; c++) {
				mx = fmax(mx, t[c]);
				se += (r[c] - t[c]) * (r[c] - t[c]);
			}
			L = fmax(L, lum(t));
			s.n++;
		}
	double mse = se / (3.0 * (double)s.n);
	s.psnr = mse > 0 ? 10 * log10(mx * mx / mse) : 99;
	double c1 = (0.01 * L) * (0.01 * L), c2 = (0.03 * L) * (0.03 * L), acc = 0;
	size_t nw = 0;
	for (size_t y = box[1]; y + 7 <= box[3]; y++)
		for (size_t x = box[0]; x + 7 <= box[2]; x++) {
			double ma = 0, mb = 0, va = 0, vb = 0, cab = 0;
			for (size_t j = 0; j < 7; j++)
				for (size_t i = 0; i < 7; i++) {
					double a = lum(img_px(truth, x + i, y + j)), b = lum(img_px(res, x + i, y + j));
					ma += a;
					mb += b;
				}
			ma /= 49;
			mb /= 49;
			for (size_t j = 0; j < 7; j++)
				for (size_t i = 0; i < 7; i++) {
					double a = lum(img_px(truth, x + i, y + j)) - ma,
					       b = lum(img_px(res, x + i, y + j)) - mb;
					va += a * a;
					vb += b * b;
					cab += a * b;
				}
			va /= 48;
			vb /= 48;
			cab /= 48;
			acc += ((2 * ma * mb + c1) * (2 * cab + c2)) /
			       ((ma * ma + mb * mb + c1) * (va + vb + c2));
			nw++;
		}
	s.ssim = nw ? acc / (double)nw : 0;
	return s;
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

/* Hull build time for a 72-position scan from true silhouettes (truth_alpha > 0.05). */
static void hull72(const struct rig *rig0, const struct scene *scene, size_t w, size_t h)
{
	size_t n = 72 * rig0->n_cameras;
	struct hull_view *hv = calloc(n, sizeof(*hv));
	struct vt_image *sil = calloc(n, sizeof(*sil));
	struct rig rig = *rig0;
	double t0 = now_s();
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
	double t1 = now_s(), c1 = cpu_s();
	struct hull hull;
	struct hull_opts o;
	hull_opts_default(&o);
	if (!hull_build(hv, n, &o, &hull, NULL)) {
		double t2 = now_s(), c2 = cpu_s();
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

int main(int argc, char **argv)
{
	bool quick = false;
	size_t W = 80, H = 60, positions = 8;
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--quick"))
			quick = true;
		else if (!strcmp(argv[i], "--size") && i + 1 < argc)
			sscanf(argv[++i], "%zux%zu", &W, &H);
		else if (!strcmp(argv[i], "--positions") && i + 1 < argc)
			positions = strtoul(argv[++i], NULL, 10);
	}
	if (quick)
		positions = 4;
	const char *build = getenv("BUILD") ? getenv("BUILD") : "build";
	static const char *const scenes_all[] = { "glass-sphere", "beer", "mug" };
	static const char *const envs_all[] = { "park", "studio", "sunset", "venice" };
	size_t n_scenes = quick ? 1 : 3, n_envs = quick ? 1 : 3;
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
	printf("| scene | viewpoint | environment | terms | PSNR dB | SSIM | box px | render s |\n");
	printf("| --- | --- | --- | --- | --- | --- | --- | --- |\n");
	double frame_s[3] = { 0, 0, 0 }, frame_cpu[3] = { 0, 0, 0 };
	char hull_lines[3][256];
	size_t n_hull_lines = 0;
	double sum_all[3][2] = { { 0 } };
	int cnt_all[3][2] = { { 0 } };
	struct scene *first_scene = NULL;
	struct rig first_rig;
	for (size_t si = 0; si < n_scenes; si++) {
		const char *sc = scenes_all[si];
		char spool[512], cmd[2048], path[1024];
		snprintf(spool, sizeof(spool), "%s/bench/render-spools/%s-%zux%zu-%zu", build, sc, W, H,
			 positions);
		snprintf(cmd, sizeof(cmd),
			 "sh tests/integration/render_spool.sh --out %s --scene %s --size %zux%zu "
			 "--positions %zu --step %g --cache %s/bench/render-spools/cache",
			 spool, sc, W, H, positions, step, build);
		double t0 = now_s();
		if (system(cmd) != 0) {
			printf("FAIL bench_render: cannot build the %s spool\n", sc);
			return 1;
		}
		double t_spool = now_s() - t0;
		struct rnd_model m;
		struct vt_err err = { "" };
		if (rnd_model_load_views(spool, &m, &err)) {
			printf("FAIL bench_render: %s\n", err.msg);
			return 1;
		}
		t0 = now_s();
		double c0 = cpu_s();
		if (rnd_model_build_hull(&m, NULL, &err)) {
			printf("FAIL bench_render: %s\n", err.msg);
			return 1;
		}
		double t_hull = now_s() - t0, c_hull = cpu_s() - c0;
		snprintf(path, sizeof(path), "%s/model", spool);
		mkdir(path, 0755);
		hullio_write(rnd_hull_path(spool, path, sizeof(path)), &m.hull, NULL);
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
		struct vcase vc[6];
		size_t nvc = 0;
		static const int capt[][2] = { { 0, 0 }, { 1, 2 }, { 2, 4 } };
		for (size_t k = 0; k < 3; k++) {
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
			snprintf(c->name, sizeof(c->name), "c%d|c%d at %.1f deg", nov[k][0], nov[k][1], c->tt);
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
				static const int terms[3] = { RND_TERM_ENVMATTE, RND_TERM_REFLECT, RND_TERM_ALL };
				static const char *const tn[3] = { "envmatte", "reflectance", "both" };
				for (int t = 0; t < 3; t++) {
					struct vt_image out = { 0 };
					struct rnd_opts o;
					struct rnd_stats st;
					rnd_opts_default(&o);
					o.terms = terms[t];
					if (rnd_render(&m, &env, &vc[k].cam, vc[k].tt, &o, &out, NULL, &st, &err)) {
						printf("| %s | %s %s | %s | %s | render failed: %s |\n", sc, vc[k].kind,
						       vc[k].name, envs[ei], tn[t], err.msg);
						continue;
					}
					struct score s = compare(&out, &truth, box);
					printf("| %s | %s %s | %s | %s | %.2f | %.3f | %zu | %.3f |\n", sc,
					       vc[k].kind, vc[k].name, envs[ei], tn[t], s.psnr, s.ssim, s.n,
					       st.seconds);
					if (t == 2) {
						int kind = !strcmp(vc[k].kind, "novel");
						sum_all[si][kind] += s.psnr;
						cnt_all[si][kind]++;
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
					double t1 = now_s(), c1 = cpu_s();
					rnd_render(&m, &env, &oc, 0, NULL, &out, NULL, &st, NULL);
					frame_s[r] = now_s() - t1;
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
	printf("\n| summary | mean PSNR, both terms, captured | novel |\n| --- | --- | --- |\n");
	for (size_t si = 0; si < n_scenes; si++)
		printf("| %s | %.2f dB | %.2f dB |\n", scenes_all[si],
		       cnt_all[si][0] ? sum_all[si][0] / cnt_all[si][0] : 0,
		       cnt_all[si][1] ? sum_all[si][1] / cnt_all[si][1] : 0);
	qsort(frame_s, 3, sizeof(double), cmp_double);
	qsort(frame_cpu, 3, sizeof(double), cmp_double);
	printf("\n| speed | work | size | time |\n| --- | --- | --- | --- |\n");
	printf("| render 512x512, glass-sphere, %s, both terms | 262144 rays | median of 3 | %.3f s "
	       "wall (min %.3f, max %.3f), %.3f s CPU |\n",
	       envs[0], frame_s[1], frame_s[0], frame_s[2], frame_cpu[1]);
	for (size_t i = 0; i < n_hull_lines; i++)
		printf("%s\n", hull_lines[i]);
	if (!quick && first_scene)
		hull72(&first_rig, first_scene, W, H);
	scene_free(first_scene);
	return 0;
}
