/*
 * bench_lightcells — the reflectance term C' (paper eq. 6) light by light, at
 * one captured viewpoint (issue 14: why the light arc's part disagrees with
 * the truth's). For every light image j the map is cut into the cells of
 * render/relight.h (each texel the arc light nearest to it, within the cap,
 * the monitors' directions left out); the truth is split by cell in one
 * trace (truth_render_parts, the same paths for every cell), and the model's
 * C' by image (w_j R_j, R_j the PCA reconstruction). Per image: its light,
 * arc rotation, direction, the cell's solid angle, the truth's and the
 * model's mean luminance over the object box and over the foam (beer), and
 * their ratios; then the sums. With --lamps also the lamp check: the truth in
 * a map holding only a disc of 8 degrees around the lamp's direction with its
 * power (radiance x solid angle) against R_j itself, for smooth (diffuse)
 * pixels such as the foam (a lamp at 700 mm against a light at infinity,
 * the captures' HDR merge and the PCA together).
 *
 *   build/bench/bench_lightcells --spool DIR --scene NAME [--pos P] [--camera C]
 *                                [--env NAME|uniform] [--spp N] [--lamps] [--smooth]
 *
 * --smooth: instead, render/relight.h relight_smoothness over the foam's
 * pixels and the others (quantiles): which pixels get the extrapolated light.
 *
 * Without arguments (make bench) it says it needs them and exits 0.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/cliarg.h"
#include "render/coverage.h"
#include "render/relight.h"
#include "render/render.h"
#include "tests/sim/scene.h"
#include "tests/sim/trace.h"
#include "tests/sim/truth.h"

#define DEG (VT_PI / 180)
#define MAXJ 256

static double lum3(const float *p)
{
	return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
}

/* Pixels of the foam (centre ray ends on an object named "foam"), 0/1; false if none. */
static bool foam_pixels(const struct scene *scene, const struct rig_camera *cam, double tt,
			const struct vt_image *env, uint8_t *mask)
{
	int foam = -1;
	for (size_t i = 0; i < scene->n_objects; i++)
		if (!strcmp(scene->obj[i].name, "foam"))
			foam = (int)i;
	if (foam < 0)
		return false;
	struct trace_setup ts = { .scene = scene, .turntable_deg = tt, .envmap = env };
	struct trace_world *w = NULL;
	if (trace_world_new(&ts, &w, NULL))
		return false;
	size_t n = 0;
	for (size_t y = 0; y < cam->height; y++)
		for (size_t x = 0; x < cam->width; x++) {
			struct vec3 o, d;
			struct trace_vertex tv[16];
			rig_camera_ray(cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
			int nv = trace_path(w, o, d, 0, tv, 16);
			mask[y * cam->width + x] = 0;
			for (int i = 0; i < nv; i++)
				if (tv[i].object == foam) {
					mask[y * cam->width + x] = 1;
					n++;
					break;
				}
		}
	trace_world_free(w);
	return n > 0;
}

/* Mean luminance of channels c0.. over pixels with sel != 0 (sel NULL: box). */
static double mean_sel(const struct vt_image *im, size_t c0, const uint8_t *sel, const size_t box[4])
{
	double s = 0;
	size_t n = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			if (sel && !sel[y * im->width + x])
				continue;
			s += lum3(img_px(im, x, y) + c0);
			n++;
		}
	return n ? s / (double)n : NAN;
}

int main(int argc, char **argv)
{
	const char *spool = NULL, *scn = NULL, *envn = "uniform";
	long pos = 0, camera = 0, spp = 16;
	bool lamps = false, bands = false, smooth = false;
	for (int i = 1; i < argc; i++) {
		struct vt_err e = { "" };
		int rc = 0;
		if (!strcmp(argv[i], "--spool") && i + 1 < argc)
			spool = argv[++i];
		else if (!strcmp(argv[i], "--scene") && i + 1 < argc)
			scn = argv[++i];
		else if (!strcmp(argv[i], "--env") && i + 1 < argc)
			envn = argv[++i];
		else if (!strcmp(argv[i], "--pos") && i + 1 < argc)
			rc = cliarg_long("--pos", argv[++i], 0, 10000, &pos, &e);
		else if (!strcmp(argv[i], "--camera") && i + 1 < argc)
			rc = cliarg_long("--camera", argv[++i], 0, 63, &camera, &e);
		else if (!strcmp(argv[i], "--spp") && i + 1 < argc)
			rc = cliarg_long("--spp", argv[++i], 1, 4096, &spp, &e);
		else if (!strcmp(argv[i], "--lamps"))
			lamps = true;
		else if (!strcmp(argv[i], "--bands"))
			bands = true;
		else if (!strcmp(argv[i], "--smooth"))
			smooth = true;
		else if (!strcmp(argv[i], "--quick"))
			;
		else {
			fprintf(stderr, "bench_lightcells: unknown option %s\n", argv[i]);
			return 2;
		}
		if (rc) {
			fprintf(stderr, "bench_lightcells: %s\n", e.msg);
			return 2;
		}
	}
	if (!spool || !scn) {
		printf("skip bench_lightcells: needs --spool DIR --scene NAME (a diagnostic, README)\n");
		return 0;
	}
	struct vt_err err = { "" };
	struct rnd_model m;
	if (rnd_model_load_views(spool, &m, &err)) {
		printf("FAIL bench_lightcells: %s\n", err.msg);
		return 1;
	}
	struct rnd_view *v = NULL;
	for (size_t i = 0; i < m.n_views; i++)
		if (m.view[i].pos == pos && m.view[i].camera == camera)
			v = &m.view[i];
	if (!v || !v->has_pca) {
		printf("FAIL bench_lightcells: no viewpoint p%ld c%ld with light images\n", pos, camera);
		return 1;
	}
	char path[512];
	struct scene *scene = NULL;
	snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", scn);
	if (scene_load(path, &scene, &err)) {
		printf("FAIL bench_lightcells: %s\n", err.msg);
		return 1;
	}
	/* the map: a probe, or uniform radiance 1 (then the cell's truth is its W integral) */
	struct vt_image envimg = { 0 };
	if (!strcmp(envn, "uniform")) {
		if (img_alloc(&envimg, 512, 256, 3, &err))
			return 1;
		for (size_t i = 0; i < 512 * 256 * 3; i++)
			envimg.data[i] = 1;
	} else {
		struct env_map em;
		snprintf(path, sizeof(path), ".cache/probes/%s.exr", envn);
		if (env_load(path, &em, &err)) {
			printf("FAIL bench_lightcells: %s\n", err.msg);
			return 1;
		}
		envimg = em.level[0];
		em.level[0] = (struct vt_image){ 0 };
		env_free(&em);
	}
	struct pca_model *pca = &v->pca;
	size_t n = pca->n_images;
	if (n > MAXJ)
		n = MAXJ;
	double tt = v->turntable_deg;
	struct rig_camera cam = m.rig.cam[camera];
	rig_camera_resize(&cam, v->cam.width, v->cam.height, NULL);
	/* cells: relight.h's rule at a captured turntable angle */
	int lights[MAXJ];
	double rots[MAXJ];
	for (size_t j = 0; j < n; j++) {
		lights[j] = pca->light[j];
		rots[j] = pca->rotation_deg[j];
	}
	struct cov cv;
	if (cov_init(&m.rig, tt, NULL, lights, rots, n, &cv, &err)) {
		printf("FAIL bench_lightcells: %s\n", err.msg);
		return 1;
	}
	size_t W = envimg.width, H = envimg.height;
	int *cell = malloc(W * H * sizeof(int));
	double omega_cell[MAXJ] = { 0 };
	for (size_t y = 0; y < H; y++) {
		double po = ((double)y + 0.5) / (double)H * VT_PI, sp = sin(po), cp = cos(po);
		for (size_t x = 0; x < W; x++) {
			double az = ((double)x + 0.5) / (double)W * 2 * VT_PI - VT_PI;
			struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
			int best = -1;
			if (cov_classify(&cv, d) == COV_LIGHTS) {
				double bd = -2;
				for (size_t j = 0; j < n; j++)
					if (v3_dot(d, cv.light[j]) > bd)
						bd = v3_dot(d, cv.light[j]), best = (int)j;
				omega_cell[best] += (2 * VT_PI / (double)W) * (VT_PI / (double)H) * sp;
			}
			cell[y * W + x] = best;
		}
	}
	uint8_t *foam = malloc(cam.width * cam.height);
	bool has_foam = foam && foam_pixels(scene, &cam, tt, &envimg, foam);
	if (smooth) {
		/* relight_smoothness (the weight of the extrapolated directions) on the foam and elsewhere */
		struct vt_image sm = { 0 };
		if (relight_smoothness(&m.rig, pca, &sm, &err)) {
			printf("FAIL bench_lightcells: %s\n", err.msg);
			return 1;
		}
		printf("relight_smoothness of p%ld c%ld: quantiles 10/25/50/75/90 %% over the foam's pixels and "
		       "over the other pixels of alpha > 0.5\n\n| pixels | n | q10 | q25 | q50 | q75 | q90 |\n| --- | --- | --- | --- | --- | --- | --- |\n",
		       pos, camera);
		for (int f = 1; f >= 0; f--) {
			size_t np = cam.width * cam.height, k = 0;
			float *q = malloc(np * sizeof(float));
			for (size_t i = 0; q && i < np; i++)
				if ((has_foam && foam[i]) == f && img_px(&v->alpha, i % cam.width, i / cam.width)[0] > 0.5f)
					q[k++] = sm.data[i];
			for (size_t a = 1; q && a < k; a++) /* insertion sort: a few thousand values */
				for (size_t b = a; b > 0 && q[b - 1] > q[b]; b--) {
					float t = q[b];
					q[b] = q[b - 1];
					q[b - 1] = t;
				}
			if (q && k)
				printf("| %s | %zu | %.3f | %.3f | %.3f | %.3f | %.3f |\n", f ? "foam" : "other", k,
				       q[k / 10], q[k / 4], q[k / 2], q[3 * k / 4], q[9 * k / 10]);
			free(q);
		}
		img_free(&sm);
		return 0;
	}
	if (bands && has_foam) {
		/* W of the foam by elevation: 5 deg bands, +-15 deg of azimuth around the camera's side */
		uint8_t *lb = malloc(W * H);
		struct vt_image parts = { 0 };
		double om[16] = { 0 };
		struct vec3 cd = v3_norm(v3_sub(cam.center, v3(0, 0, cam.center.z)));
		double caz = atan2(cd.y, cd.x);
		for (size_t y = 0; y < H; y++) {
			double po = ((double)y + 0.5) / (double)H * VT_PI, el = VT_PI / 2 - po;
			for (size_t x = 0; x < W; x++) {
				double az = ((double)x + 0.5) / (double)W * 2 * VT_PI - VT_PI, da = remainder(az - caz, 2 * VT_PI);
				int b = (int)floor((el / DEG + 40) / 5);
				lb[y * W + x] = fabs(da) <= 15 * DEG && b >= 0 && b < 15 ? (uint8_t)b : 15;
				if (lb[y * W + x] < 15)
					om[lb[y * W + x]] += (2 * VT_PI / (double)W) * (VT_PI / (double)H) * sin(po);
			}
		}
		struct truth_render_opts to = { .spp = (int)spp, .seed = 1, .threads = 0 };
		if (!truth_render_parts(&cam, scene, tt, &envimg, lb, 16, &to, &parts, NULL, &err)) {
			printf("foam's W by elevation (uniform map: truth per sr of the band)\n\n| elevation | foam per sr |\n| --- | --- |\n");
			size_t box0[4] = { 0, 0, cam.width, cam.height };
			for (int b = 0; b < 15; b++)
				printf("| %d .. %d | %.4g |\n", -40 + 5 * b, -35 + 5 * b, mean_sel(&parts, 3 * (size_t)b, foam, box0) / om[b]);
		}
		img_free(&parts);
		free(lb);
		return 0;
	}
	/* the model: weights for the whole map, then each image alone */
	double *w = calloc(3 * n, sizeof(double)), *wj = calloc(3 * n, sizeof(double));
	struct env_map full;
	if (!w || !wj || env_init(&full, &envimg, &err) ||
	    relight_weights(&m.rig, pca, tt, &full, tt, RELIGHT_SKIP_BACK | RELIGHT_SKIP_BOTTOM, w, &err)) {
		printf("FAIL bench_lightcells: %s\n", err.msg);
		return 1;
	}
	/* the box: alpha > 0.05 of the view's matte, padded 2 px */
	size_t box[4] = { cam.width, cam.height, 0, 0 };
	for (size_t y = 0; y < cam.height; y++)
		for (size_t x = 0; x < cam.width; x++)
			if (img_px(&v->alpha, x, y)[0] > 0.05f) {
				box[0] = x < box[0] ? x : box[0];
				box[1] = y < box[1] ? y : box[1];
				box[2] = x + 1 > box[2] ? x + 1 : box[2];
				box[3] = y + 1 > box[3] ? y + 1 : box[3];
			}
	box[0] = box[0] > 2 ? box[0] - 2 : 0;
	box[1] = box[1] > 2 ? box[1] - 2 : 0;
	box[2] = box[2] + 2 < cam.width ? box[2] + 2 : cam.width;
	box[3] = box[3] + 2 < cam.height ? box[3] + 2 : cam.height;
	printf("C' by light image: %s p%ld c%ld (turntable %.1f deg), map %s, truth %ld spp; means of "
	       "luminance over the object box%s\n\n",
	       scn, pos, camera, tt, envn, spp, has_foam ? " and over the foam" : "");
	printf("| image | light | rotation | elevation, azimuth | cell sr | weight G | truth | C' | C' / truth "
	       "| foam truth | foam C' | foam C' / truth |\n"
	       "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
	double st = 0, sm = 0, sft = 0, sfm = 0;
	struct truth_render_opts to = { .spp = (int)spp, .seed = 1, .threads = 0 };
	uint8_t *label = malloc(W * H);
	for (size_t j0 = 0; j0 < n; j0 += 15) {
		size_t nj = n - j0 < 15 ? n - j0 : 15;
		for (size_t i = 0; i < W * H; i++)
			label[i] = cell[i] >= (int)j0 && cell[i] < (int)(j0 + nj) ? (uint8_t)(cell[i] - (int)j0)
										  : 15;
		struct vt_image parts = { 0 };
		if (truth_render_parts(&cam, scene, tt, &envimg, label, 16, &to, &parts, NULL, &err)) {
			printf("FAIL bench_lightcells: %s\n", err.msg);
			return 1;
		}
		for (size_t k = 0; k < nj; k++) {
			size_t j = j0 + k;
			memset(wj, 0, 3 * n * sizeof(double));
			for (int c = 0; c < 3; c++)
				wj[3 * j + c] = w[3 * j + c];
			struct vt_image cj = { 0 };
			if (pca_relight(pca, wj, &cj, &err)) {
				printf("FAIL bench_lightcells: %s\n", err.msg);
				return 1;
			}
			double T = mean_sel(&parts, 3 * k, NULL, box), M = mean_sel(&cj, 0, NULL, box);
			double FT = has_foam ? mean_sel(&parts, 3 * k, foam, box) : NAN;
			double FM = has_foam ? mean_sel(&cj, 0, foam, box) : NAN;
			struct vec3 d = cv.light[j];
			double el = asin(d.z) / DEG, az = atan2(d.y, d.x) / DEG;
			const struct rig_light *lt = &m.rig.light[pca->light[j]];
			double s = fmin(1, lt->radius_mm / lt->distance_mm);
			double om = 2 * VT_PI * (1 - sqrt(1 - s * s));
			printf("| %zu | %d | %.0f | %.1f, %.1f | %.4f | %.3g | %.4g | %.4g | %.3f | %.4g | %.4g | %.3f |\n",
			       j, pca->light[j], pca->rotation_deg[j], el, az, omega_cell[j],
			       omega_cell[j] / om, T, M, T > 0 ? M / T : NAN, FT, FM, FT > 0 ? FM / FT : NAN);
			st += T;
			sm += M;
			if (has_foam) {
				sft += FT;
				sfm += FM;
			}
			img_free(&cj);
		}
		img_free(&parts);
	}
	printf("| all | | | | | | %.4g | %.4g | %.3f | %.4g | %.4g | %.3f |\n", st, sm, sm / st, sft, sfm,
	       sfm / sft);
	if (lamps) {
		/* the lamp check: a disc of 8 deg radius with the lamp's power in an empty map (the
		 * lamp's own 1.2 deg are too small for the truth's BSDF sampling to find) */
		printf("\nlamp check: truth in a map with only a disc of 8 deg radius around the lamp's "
		       "direction holding its power (radiance x solid angle from the arc centre) vs the "
		       "light image R_j (PCA); smooth (diffuse) pixels only are comparable\n\n"
		       "| image | light | rotation | truth | R_j | R_j / truth | foam truth | foam R_j | ratio |\n"
		       "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
		size_t LW = 2048, LH = 1024;
		struct vt_image lm = { 0 };
		if (img_alloc(&lm, LW, LH, 3, &err))
			return 1;
		for (size_t j = 0; j < n; j++) {
			const struct rig_light *lt = &m.rig.light[pca->light[j]];
			double s = fmin(1, lt->radius_mm / lt->distance_mm), cap = 8 * DEG, om_px = 0;
			memset(lm.data, 0, LW * LH * 3 * sizeof(float));
			/* texels within the lamp's angular radius; radiance scaled to the exact solid angle */
			for (size_t y = 0; y < LH; y++) {
				double po = ((double)y + 0.5) / (double)LH * VT_PI, sp = sin(po), cp = cos(po);
				for (size_t x = 0; x < LW; x++) {
					double az = ((double)x + 0.5) / (double)LW * 2 * VT_PI - VT_PI;
					struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
					if (v3_dot(d, cv.light[j]) >= cos(cap)) {
						om_px += (2 * VT_PI / (double)LW) * (VT_PI / (double)LH) * sp;
						for (int c = 0; c < 3; c++)
							img_px(&lm, x, y)[c] = 1;
					}
				}
			}
			double om = 2 * VT_PI * (1 - sqrt(1 - s * s));
			for (size_t i = 0; i < LW * LH; i++)
				for (int c = 0; c < 3; c++)
					if (lm.data[3 * i + (size_t)c] > 0)
						lm.data[3 * i + (size_t)c] = (float)(lt->radiance[c] * om / om_px);
			struct vt_image tr = { 0 }, rj = { 0 };
			if (truth_render(&cam, scene, tt, &lm, &to, &tr, NULL, &err) ||
			    pca_reconstruct(pca, j, &rj, &err)) {
				printf("FAIL bench_lightcells: %s\n", err.msg);
				return 1;
			}
			double T = mean_sel(&tr, 0, NULL, box), R = mean_sel(&rj, 0, NULL, box);
			double FT = has_foam ? mean_sel(&tr, 0, foam, box) : NAN;
			double FR = has_foam ? mean_sel(&rj, 0, foam, box) : NAN;
			printf("| %zu | %d | %.0f | %.4g | %.4g | %.3f | %.4g | %.4g | %.3f |\n", j, pca->light[j],
			       pca->rotation_deg[j], T, R, R / T, FT, FR, FR / FT);
			img_free(&tr);
			img_free(&rj);
		}
		img_free(&lm);
	}
	free(label);
	free(cell);
	free(foam);
	free(w);
	free(wj);
	env_free(&full);
	img_free(&envimg);
	cov_free(&cv);
	scene_free(scene);
	rnd_model_free(&m);
	return 0;
}
