/*
 * bench_lightcells — the reflectance term C' (paper eq. 6) light by light, at
 * one captured viewpoint (issue 14: why the light arc's part disagrees with
 * the truth's). For every light image j the map is cut into the cells of
 * render/relight.h (each texel the arc light nearest to it, within the cap,
 * the monitors' directions left out); the truth is split by cell in one
 * trace (truth_render_parts, the same paths for every cell), and the model's
 * C' by image (w_j R_j, R_j the PCA reconstruction, w_j the box's weight:
 * its cell's light, RELIGHT_BOX; the renderer shares a texel between the
 * lamps around it, render/relight.h). Per image: its light,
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
 *                                [--classes [--disc-deg D]] [--lampfield]
 *
 * --classes: also the light arc's part by pixel class (print_classes), with
 * the lamps at infinity D degrees wide (default: the lamp's own radius; the
 * foam needs ~6 for the truth's BSDF sampling to find them).
 * --smooth: instead, render/relight.h relight_smoothness over the foam's
 * pixels and the others (quantiles): which pixels get the extrapolated light.
 *
 * --lampfield: how a lamp's light reaches the foam in the simulator's captures
 * against how a map's light does in its truth (lampfield() below): per lamp
 * elevation, the foam's light from the rig's lamps as traced for the captures
 * (next-event estimation at 700 mm, no sensor, HDR or PCA), from the same
 * lamps 100 x as far and as wide (the same solid angle from the arc centre:
 * the map at infinity, the same shadow rays), from far lamps 3 degrees wide,
 * and from the truth's environment holding 3-degree discs of the lamps' power
 * at their directions (BSDF sampling, refraction through every glass).
 *
 * Without arguments (make bench) it says it needs them and exits 0.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/cliarg.h"
#include "lib/capture_set.h"
#include "lib/pngio.h"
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


/*
 * --classes: the light arc's part (the truth in every cell, summed) against
 * C' by pixel class, to say where the part's error is: the model as eq. 6
 * with the PCA's images (sum w_j R_j), with the captured light images
 * themselves (PCA left out), and as the renderer's C' (relight_view in the
 * map cut to the cells, with the Lambertian model of diffuse pixels), each
 * times the view's alpha. Classes: the foam; diffuse (relight_smoothness
 * g > 0.5); rim (0.05 < alpha < 0.95); the rest of alpha >= 0.95 (specular /
 * refracting); background (alpha <= 0.05). Per class: pixels, truth and
 * model means, and the class's share of the box's squared error.
 */
static const struct scene *g_scene;

static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

struct lf_acc {
	double *sum; /* per slot: luminance at the camera, summed over the foam's samples */
	double *spike; /* the part of sum from single hits above `big` (a lamp met by a BSDF-sampled ray) */
	double big;
};

static void lf_sink(void *ctx, const struct trace_hit *h)
{
	struct lf_acc *a = ctx;
	if (h->kind != TRACE_LIGHT)
		return;
	double y = lum3((const float[]){ (float)h->w[0], (float)h->w[1], (float)h->w[2] });
	a->sum[h->light_slot] += y;
	if (a->spike && y > a->big)
		a->spike[h->light_slot] += y;
}

/*
 * The foam's mean luminance per light slot (arc index x n_lights + light) with
 * the rig's lamps scaled `far` times in distance and `grow` x far in radius
 * (radiance scaled to keep each lamp's power), spp jittered rays a foam pixel.
 */
static void lf_rig(const struct rig *rig0, const struct scene *scene, const struct rig_camera *cam, double tt,
		   const double *arc, int n_arc, const uint8_t *foam, double far, double grow, int spp, double *out,
		   double *spike, uint64_t seed)
{
	struct rig rig = *rig0;
	for (size_t l = 0; l < rig.n_lights; l++) {
		struct rig_light *lt = &rig.light[l];
		double s0 = lt->radius_mm / lt->distance_mm, s1 = fmin(0.5, s0 * grow);
		double om0 = 2 * VT_PI * (1 - sqrt(1 - s0 * s0)), om1 = 2 * VT_PI * (1 - sqrt(1 - s1 * s1));
		lt->distance_mm *= far;
		lt->radius_mm = lt->distance_mm * s1;
		for (int c = 0; c < 3; c++)
			lt->radiance[c] *= om0 / om1;
	}
	struct trace_setup ts = { .scene = scene, .rig = &rig, .turntable_deg = tt, .arc_deg = arc, .n_arc = n_arc };
	struct trace_world *w = NULL;
	size_t ns = (size_t)n_arc * rig.n_lights, nf = 0;
	memset(out, 0, ns * sizeof(double));
	if (spike)
		memset(spike, 0, ns * sizeof(double));
	if (trace_world_new(&ts, &w, NULL))
		return;
	/* a hit worth a tenth of the lamp's radiance on a ray: a BSDF-sampled ray that met the lamp
	 * (next-event estimation gives ~ albedo cos Omega / pi of it, 1e-4) */
	struct lf_acc a = { out, spike, 0.1 * rig.light[0].radiance[1] / spp };
	struct rng rng;
	rng_seed(&rng, seed);
	int foam_obj = -1, liquid = -1;
	for (size_t i = 0; i < scene->n_objects; i++) {
		foam_obj = !strcmp(scene->obj[i].name, "foam") ? (int)i : foam_obj;
		liquid = !strcmp(scene->obj[i].name, "beer") ? (int)i : liquid;
	}
	size_t n_wet = 0;
	double wet_sum = 0, wet_spike = 0, tot_sum = 0, tot_spike = 0;
	for (size_t y = 0; y < cam->height; y++)
		for (size_t x = 0; x < cam->width; x++) {
			if (!foam[y * cam->width + x])
				continue;
			nf++;
			/* the foam seen through the liquid (the vertex before it on the beer): no light samples there */
			struct vec3 o0, d0;
			struct trace_vertex tv[16];
			rig_camera_ray(cam, (double)x + 0.5, (double)y + 0.5, &o0, &d0);
			int nv = trace_path(w, o0, d0, 0, tv, 16);
			bool wet = false;
			for (int i = 1; i < nv; i++)
				if (tv[i].object == foam_obj && tv[i - 1].object == liquid && liquid >= 0)
					wet = true;
			double s0 = 0, k0 = 0;
			for (size_t j = 0; j < ns; j++)
				s0 += out[j], k0 += spike ? spike[j] : 0;
			for (int k = 0; k < spp; k++) {
				struct vec3 o, d;
				rig_camera_ray(cam, (double)x + rng_uniform(&rng), (double)y + rng_uniform(&rng), &o, &d);
				trace_ray(w, o, d, (const double[]){ 1.0 / spp, 1.0 / spp, 1.0 / spp }, &rng, lf_sink, &a);
			}
			double s1 = 0, k1 = 0;
			for (size_t j = 0; j < ns; j++)
				s1 += out[j], k1 += spike ? spike[j] : 0;
			tot_sum += s1 - s0, tot_spike += k1 - k0;
			if (wet)
				n_wet++, wet_sum += s1 - s0, wet_spike += k1 - k0;
		}
	if (spike && seed == 7)
		printf("(the foam's pixels seen through the liquid, where no light is sampled: %zu of %zu, %.3f of "
		       "the foam's lamp light and %.3f of its BSDF-sampled lamp hits)\n", n_wet, nf,
		       tot_sum > 0 ? wet_sum / tot_sum : 0, tot_spike > 0 ? wet_spike / tot_spike : 0);
	for (size_t j = 0; j < ns; j++) {
		out[j] /= (double)(nf ? nf : 1);
		if (spike)
			spike[j] /= (double)(nf ? nf : 1);
	}
	trace_world_free(w);
}

/* --lampfield (header): the foam's light per lamp elevation, four ways. */
static int lampfield(const struct rig *rig, const struct scene *scene, const struct rig_camera *cam, double tt,
		     const struct pca_model *pca, const uint8_t *foam, const size_t box[4], int spp)
{
	double arc[64];
	int n_arc = 0;
	for (size_t j = 0; j < pca->n_images; j++) {
		bool have = false;
		for (int a = 0; a < n_arc; a++)
			have |= fabs(arc[a] - pca->rotation_deg[j]) < 1e-6;
		if (!have && n_arc < 64)
			arc[n_arc++] = pca->rotation_deg[j];
	}
	size_t nl = rig->n_lights, ns = (size_t)n_arc * nl;
	double *near = calloc(7 * ns, sizeof(double)), *farl = near + ns, *far3 = farl + ns, *env3 = far3 + ns;
	double *img = env3 + ns, *spk = img + ns, *glass = spk + ns;
	struct vt_err err = { "" };
	if (!near)
		return 1;
	/* the light images as the renderer reads them (the PCA's reconstruction) */
	for (size_t j = 0; j < pca->n_images; j++) {
		struct vt_image r = { 0 };
		int a = 0;
		while (a < n_arc && fabs(arc[a] - pca->rotation_deg[j]) > 1e-6)
			a++;
		if (pca->light[j] < 0 || (size_t)pca->light[j] >= rig->n_lights || pca_reconstruct(pca, j, &r, &err))
			continue;
		if (r.width == cam->width && r.height == cam->height)
			img[(size_t)a * rig->n_lights + (size_t)pca->light[j]] = mean_sel(&r, 0, foam, box);
		img_free(&r);
	}
	double grow3 = sin(3 * DEG) / (rig->light[0].radius_mm / rig->light[0].distance_mm);
	lf_rig(rig, scene, cam, tt, arc, n_arc, foam, 1, 1, spp, near, spk, 7);
	lf_rig(rig, scene, cam, tt, arc, n_arc, foam, 100, 1, spp, farl, NULL, 7);
	lf_rig(rig, scene, cam, tt, arc, n_arc, foam, 100, grow3, spp, far3, NULL, 7);
	/* as the captures' transport draws it: 16 rays a pixel, 9 seeds (the median against the mean) */
	double s16[9], s16m = 0;
	double *tmp = calloc(ns, sizeof(double));
	for (int q = 0; tmp && q < 9; q++) {
		lf_rig(rig, scene, cam, tt, arc, n_arc, foam, 1, 1, 16, tmp, NULL, 100 + (uint64_t)q);
		s16[q] = 0;
		for (size_t j = 0; j < ns; j++)
			s16[q] += tmp[j];
		s16m += s16[q] / 9;
	}
	free(tmp);
	qsort(s16, 9, sizeof(double), cmp_dbl);
	/* the same pixels with the foam black: the lamps' light off and through the glass alone */
	struct scene *dark = malloc(sizeof(*dark));
	if (dark) {
		*dark = *scene;
		for (size_t i = 0; i < dark->n_objects; i++)
			if (!strcmp(dark->obj[i].name, "foam"))
				memset(dark->obj[i].mat.albedo, 0, sizeof(dark->obj[i].mat.albedo));
		lf_rig(rig, dark, cam, tt, arc, n_arc, foam, 1, 1, spp, glass, NULL, 7);
		free(dark);
	}
	/* the truth: discs of 3 degrees at the lamps' directions from the arc centre, their power */
	size_t LW = 2048, LH = 1024;
	struct vt_image lm = { 0 };
	uint8_t *lab = malloc(LW * LH);
	if (!lab || img_alloc(&lm, LW, LH, 3, &err))
		return 1;
	struct vec3 centre = v3(0, 0, rig->light_arc_z0_mm);
	for (size_t s0 = 0; s0 < ns; s0 += 15) {
		memset(lm.data, 0, LW * LH * 3 * sizeof(float));
		memset(lab, 15, LW * LH);
		double om_px[15] = { 0 };
		for (size_t y = 0; y < LH; y++) {
			double po = ((double)y + 0.5) / (double)LH * VT_PI, sp = sin(po), cp = cos(po);
			for (size_t x = 0; x < LW; x++) {
				double az = ((double)x + 0.5) / (double)LW * 2 * VT_PI - VT_PI;
				struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
				for (size_t s = s0; s < s0 + 15 && s < ns; s++) {
					struct vec3 ld = v3_norm(v3_sub(rig_light_position(rig, s % nl, arc[s / nl]), centre));
					if (v3_dot(d, ld) >= cos(3 * DEG)) {
						lab[y * LW + x] = (uint8_t)(s - s0);
						om_px[s - s0] += (2 * VT_PI / (double)LW) * (VT_PI / (double)LH) * sp;
					}
				}
			}
		}
		for (size_t i = 0; i < LW * LH; i++)
			if (lab[i] < 15) {
				const struct rig_light *lt = &rig->light[(s0 + lab[i]) % nl];
				double sr = lt->radius_mm / lt->distance_mm, om = 2 * VT_PI * (1 - sqrt(1 - sr * sr));
				for (int c = 0; c < 3; c++)
					lm.data[3 * i + (size_t)c] = (float)(lt->radiance[c] * om / om_px[lab[i]]);
			}
		struct vt_image parts = { 0 };
		struct truth_render_opts to = { .spp = spp, .seed = 3, .threads = 0 };
		if (truth_render_parts(cam, scene, tt, &lm, lab, 16, &to, &parts, NULL, &err)) {
			printf("FAIL bench_lightcells: %s\n", err.msg);
			return 1;
		}
		for (size_t s = s0; s < s0 + 15 && s < ns; s++)
			env3[s] = mean_sel(&parts, 3 * (s - s0), foam, box);
		img_free(&parts);
	}
	printf("lampfield: the foam's mean luminance (%ld spp), summed over the %d arc rotations, per lamp: "
	       "as captured (700 mm), the lamps 100 x as far and as wide (the map at infinity), far and 3 "
	       "degrees wide, and the truth's map with 3-degree discs of the lamps' power\n\n"
	       "(last: the PCA's light images, what the renderer reads, against the captures' transport)\n\n"
	       "| light | elevation | captured | far | far, 3 deg | truth, discs | captured / far | far 3 / truth | "
	       "PCA images | PCA / captured | captured: share of single hits above 0.1 x the lamp | captured: share with the foam black |\n"
	       "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n", (long)spp, n_arc);
	double t[7] = { 0 };
	for (size_t l = 0; l < nl; l++) {
		double a[7] = { 0 };
		for (int r = 0; r < n_arc; r++)
			for (int q = 0; q < 7; q++)
				a[q] += near[q * ns + (size_t)r * nl + l];
		for (int q = 0; q < 7; q++)
			t[q] += a[q];
		printf("| %zu | %.0f | %.4g | %.4g | %.4g | %.4g | %.3f | %.3f | %.4g | %.3f | %.3f | %.3f |\n", l,
		       rig->light[l].elevation_deg, a[0], a[1], a[2], a[3], a[0] / a[1], a[2] / a[3], a[4], a[4] / a[0],
		       a[5] / a[0], a[6] / a[0]);
	}
	printf("| all | | %.4g | %.4g | %.4g | %.4g | %.3f | %.3f | %.4g | %.3f | %.3f | %.3f |\n", t[0], t[1], t[2],
	       t[3], t[0] / t[1], t[2] / t[3], t[4], t[4] / t[0], t[5] / t[0], t[6] / t[0]);
	printf("\nas captured at 16 rays a pixel (the transport's spp), 9 seeds: sum over every lamp %.4g .. %.4g, "
	       "median %.4g, mean %.4g (%ld rays: %.4g)\n", s16[0], s16[8], s16[4], s16m, (long)spp, t[0]);
	free(near);
	free(lab);
	img_free(&lm);
	return 0;
}
static double g_disc_deg; /* --disc-deg: the ideal lamps' radius (0: the lamp's own) */

static void print_classes(struct rnd_model *m, struct rnd_view *v, const char *spool, long pos,
			  long camera, const struct vt_image *envimg, const struct cov *cv, const double *w,
			  const struct vt_image *tsum, const uint8_t *foam, const size_t box[4])
{
	struct vt_err err = { "" };
	struct pca_model *pca = &v->pca;
	size_t n = pca->n_images, np = tsum->width * tsum->height;
	struct vt_image mod[4] = { { 0 }, { 0 }, { 0 }, { 0 } }, sm = { 0 };
	const char *mname[4];
	const char *mname0[4] = { "eq. 6, PCA", "eq. 6, captured images", "renderer's C'",
				 "eq. 6, truth's lamps at infinity" };
	memcpy(mname, mname0, sizeof(mname));
	if (pca_relight(pca, w, &mod[0], &err) || img_alloc(&mod[1], tsum->width, tsum->height, 3, &err) ||
	    relight_smoothness(&m->rig, pca, &sm, &err)) {
		printf("FAIL bench_lightcells: %s\n", err.msg);
		return;
	}
	bool raw_ok = true;
	struct capture_set cs;
	char dir[1024];
	snprintf(dir, sizeof(dir), "%s/captures/p%03ld/c%ld", spool, pos, camera);
	if (cs_load(dir, &cs, &err)) {
		printf("(no captured light images compared: %s)\n", err.msg);
		raw_ok = false;
	}
	for (size_t j = 0; j < n && raw_ok; j++) {
		const struct cs_image *ci = NULL;
		for (size_t q = 0; q < cs.n_images; q++)
			if (cs.image[q].kind == CS_LIGHT && cs.image[q].light == pca->light[j] &&
			    fabs(cs.image[q].rotation_deg - pca->rotation_deg[j]) < 1e-3)
				ci = &cs.image[q];
		struct vt_image raw = { 0 };
		if (!ci || cs_read_image(&cs, ci, &raw, &err) || raw.width != tsum->width ||
		    raw.height != tsum->height) {
			printf("(no captured light images compared: image %zu: %s)\n", j, ci ? err.msg : "not in the set");
			raw_ok = false;
			img_free(&raw);
			break;
		}
		for (size_t i = 0; i < 3 * np; i++)
			mod[1].data[i] += (float)(w[3 * j + i % 3] * raw.data[i]);
		img_free(&raw);
	}
	/* the set's black frame (monitors as in the light images, lamps off): every image holds it */
	struct vt_image black = { 0 };
	if (raw_ok) {
		size_t *bi = NULL, nb = cs_select(&cs, CS_BLACK, &bi);
		if (nb && !cs_read_image(&cs, &cs.image[bi[0]], &black, &err) && black.width == tsum->width &&
		    black.height == tsum->height) {
			double sw[3] = { 0 };
			for (size_t j = 0; j < n; j++)
				for (int c = 0; c < 3; c++)
					sw[c] += w[3 * j + c];
			for (size_t i = 0; i < 3 * np; i++)
				mod[1].data[i] -= (float)(sw[i % 3] * black.data[i]);
			mname[1] = "eq. 6, captured images less the black frame";
		} else {
			img_free(&black);
		}
		free(bi);
		cs_free(&cs);
	}
	/* the renderer's C': the map cut to the light cells */
	struct vt_image cut = { 0 };
	struct env_map em;
	if (img_alloc(&cut, envimg->width, envimg->height, 3, &err))
		return;
	for (size_t y = 0; y < envimg->height; y++) {
		double po = ((double)y + 0.5) / (double)envimg->height * VT_PI;
		for (size_t x = 0; x < envimg->width; x++) {
			double az = ((double)x + 0.5) / (double)envimg->width * 2 * VT_PI - VT_PI;
			struct vec3 d = v3(sin(po) * cos(az), sin(po) * sin(az), cos(po));
			if (cov_classify(cv, d) == COV_LIGHTS)
				memcpy(img_px(&cut, x, y), img_px(envimg, x, y), 3 * sizeof(float));
		}
	}
	struct relight_cells cells = { 0 };
	if (env_init(&em, &cut, &err) ||
	    relight_view(&m->rig, pca, v->turntable_deg, &em, v->turntable_deg,
			 RELIGHT_SKIP_BACK | RELIGHT_SKIP_BOTTOM, &cells, &sm, &mod[2], &err)) {
		printf("FAIL bench_lightcells: %s\n", err.msg);
		return;
	}
	relight_cells_free(&cells);
	env_free(&em);
	img_free(&cut);
	/* eq. 6 with ideal light images: the truth lit by each lamp as a disc of its own
	 * angular radius at infinity (the lamp's direction from the arc centre, its power) */
	{
		size_t LW = 2048, LH = 1024;
		struct vt_image lm = { 0 };
		struct truth_render_opts to = { .spp = 16, .seed = 1, .threads = 0 };
		if (img_alloc(&lm, LW, LH, 3, &err) || img_alloc(&mod[3], tsum->width, tsum->height, 3, &err))
			return;
		for (size_t j = 0; j < n; j++) {
			const struct rig_light *lt = &m->rig.light[pca->light[j]];
			double sr = fmin(1, lt->radius_mm / lt->distance_mm), om_px = 0;
			double cap = g_disc_deg > 0 ? g_disc_deg * DEG : asin(sr);
			double om = 2 * VT_PI * (1 - sqrt(1 - sr * sr));
			memset(lm.data, 0, LW * LH * 3 * sizeof(float));
			for (size_t y = 0; y < LH; y++) {
				double po = ((double)y + 0.5) / (double)LH * VT_PI, sp = sin(po), cp = cos(po);
				for (size_t x = 0; x < LW; x++) {
					double az = ((double)x + 0.5) / (double)LW * 2 * VT_PI - VT_PI;
					struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
					if (v3_dot(d, cv->light[j]) >= cos(cap)) {
						om_px += (2 * VT_PI / (double)LW) * (VT_PI / (double)LH) * sp;
						img_px(&lm, x, y)[0] = 1;
					}
				}
			}
			for (size_t i = 0; i < LW * LH; i++)
				if (lm.data[3 * i] > 0)
					for (int c = 0; c < 3; c++)
						lm.data[3 * i + (size_t)c] = (float)(lt->radiance[c] * om / om_px);
			struct vt_image tr = { 0 };
			struct rig_camera cam = m->rig.cam[camera];
			rig_camera_resize(&cam, tsum->width, tsum->height, NULL);
			if (truth_render(&cam, g_scene, v->turntable_deg, &lm, &to, &tr, NULL, &err)) {
				printf("FAIL bench_lightcells: %s\n", err.msg);
				return;
			}
			for (size_t i = 0; i < 3 * np; i++)
				mod[3].data[i] += (float)(w[3 * j + i % 3] * tr.data[i]);
			img_free(&tr);
		}
		img_free(&lm);
	}
	for (int k = 0; k < 3; k++)
		for (size_t i = 0; i < np; i++)
			for (int c = 0; c < 3; c++)
				mod[k].data[3 * i + c] *= v->alpha.data[i * v->alpha.channels];
	enum { FOAM, DIFFUSE, RIM, SPECULAR, BACKGROUND, NCLASS };
	const char *cname[NCLASS] = { "foam", "diffuse (g > 0.5)", "rim (0.05 < alpha < 0.95)",
				      "specular / refracting", "background (alpha <= 0.05)" };
	double cnt[NCLASS] = { 0 }, tl[NCLASS] = { 0 }, ml[4][NCLASS] = { { 0 } }, se[4][NCLASS] = { { 0 } };
	double peak = 0, set[4] = { 0 }, nn = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++)
			for (int c = 0; c < 3; c++)
				peak = fmax(peak, img_px(tsum, x, y)[c]);
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			size_t i = y * tsum->width + x;
			double a = v->alpha.data[i * v->alpha.channels], g = sm.data[i * sm.channels];
			int k = foam && foam[i] ? FOAM : a <= 0.05 ? BACKGROUND : a < 0.95 ? RIM : g > 0.5 ? DIFFUSE : SPECULAR;
			cnt[k]++;
			nn++;
			tl[k] += lum3(img_px(tsum, x, y));
			for (int q = 0; q < 4; q++) {
				ml[q][k] += lum3(img_px(&mod[q], x, y));
				for (int c = 0; c < 3; c++) {
					double d = img_px(&mod[q], x, y)[c] - img_px(tsum, x, y)[c];
					se[q][k] += d * d;
					set[q] += d * d;
				}
			}
		}
	printf("\nthe light arc's part by pixel class, p%ld c%ld: truth (every cell) against alpha x C'; "
	       "mean luminance per pixel of the class, and the class's share of the box's squared error\n\n"
	       "| class | pixels | truth |", pos, camera);
	for (int q = 0; q < 4; q++)
		printf(" %s | share of error |", mname[q]);
	printf("\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
	for (int k = 0; k < NCLASS; k++) {
		printf("| %s | %.0f | %.4g |", cname[k], cnt[k], cnt[k] ? tl[k] / cnt[k] : 0);
		for (int q = 0; q < 4; q++)
			printf(" %.4g | %.0f %% |", cnt[k] ? ml[q][k] / cnt[k] : 0, set[q] > 0 ? 100 * se[q][k] / set[q] : 0);
		printf("\n");
	}
	{
		size_t nl = 0, nlb = 0;
		for (size_t i = 0; i < np; i++)
			if (sm.data[i * sm.channels + RELIGHT_LOBE_CHANNEL] > 0) {
				nl++;
				size_t x = i % tsum->width, y = i / tsum->width;
				nlb += x >= box[0] && x < box[2] && y >= box[1] && y < box[3];
			}
		printf("(pixels with a lobe, render/relight_lobe.h: %zu, %zu in the box; PCA rms bound %.4g, "
		       "achieved %.4g, noise floor %.4g)\n", nl, nlb, pca->rms_bound, pca->rms_error, pca->noise_rms);
	}
	printf("| PSNR over the box (truth's peak) | | |");
	for (int q = 0; q < 4; q++)
		printf(" %.2f dB | |", (q == 1 && !raw_ok) ? NAN : 10 * log10(peak * peak / (set[q] / (3 * nn))));
	printf("\n");
	if (getenv("BENCH_LIGHTCELLS_DUMP")) {
		/* truth | eq. 6 | the renderer's C', side by side, 4x (sRGB previews at one exposure) */
		size_t W = tsum->width, H = tsum->height, S = 4;
		struct vt_image big = { 0 };
		if (!img_alloc(&big, 3 * W * S, H * S, 3, &err)) {
			const struct vt_image *src[3] = { tsum, &mod[0], &mod[2] };
			for (int q = 0; q < 3; q++)
				for (size_t y = 0; y < H * S; y++)
					for (size_t x = 0; x < W * S; x++)
						memcpy(img_px(&big, (size_t)q * W * S + x, y), img_px(src[q], x / S, y / S),
						       3 * sizeof(float));
			double ex = log2(0.5 / fmax(1e-9, peak));
			if (pngio_write_preview(getenv("BENCH_LIGHTCELLS_DUMP"), &big, ex, &err))
				printf("(dump: %s)\n", err.msg);
			img_free(&big);
		}
	}
	/* the specular / refracting and rim pixels by how many lights they respond to: the
	 * participation ratio (sum l)^2 / sum l^2 of their luminance over the images */
	double bt[6] = { 0 }, bm[6] = { 0 }, bn[6] = { 0 }, bse[6] = { 0 };
	static const char *bname[6] = { "none (< 1e-4 of the peak)", "1 - 1.5", "1.5 - 3", "3 - 6",
					"6 - 12", "> 12" };
	double *lj = calloc(n, sizeof(double)), lmax = 0;
	struct vt_image *rj = calloc(n, sizeof(*rj));
	for (size_t j = 0; lj && rj && j < n; j++)
		if (pca_reconstruct(pca, j, &rj[j], &err))
			break;
	for (size_t j = 0; rj && j < n; j++)
		for (size_t i = 0; rj[j].data && i < np; i++)
			lmax = fmax(lmax, lum3(rj[j].data + 3 * i));
	for (size_t y = box[1]; lj && rj && rj[n - 1].data && y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			size_t i = y * tsum->width + x;
			double a = v->alpha.data[i * v->alpha.channels], g = sm.data[i * sm.channels];
			if ((foam && foam[i]) || a <= 0.05 || g > 0.5)
				continue;
			double s1 = 0, s2 = 0, mx = 0;
			for (size_t j = 0; j < n; j++) {
				double l = fmax(0, lum3(rj[j].data + 3 * i));
				s1 += l, s2 += l * l, mx = fmax(mx, l);
			}
			double pr = s2 > 0 ? s1 * s1 / s2 : 0;
			int b = mx < 1e-4 * lmax ? 0 : pr < 1.5 ? 1 : pr < 3 ? 2 : pr < 6 ? 3 : pr < 12 ? 4 : 5;
			bn[b]++;
			bt[b] += lum3(img_px(tsum, x, y));
			bm[b] += lum3(img_px(&mod[0], x, y));
			for (int c = 0; c < 3; c++) {
				double d = img_px(&mod[0], x, y)[c] - img_px(tsum, x, y)[c];
				bse[b] += d * d;
			}
		}
	/* the specular pixels' mean response per lamp, by lamp and arc rotation (PCA images, RGB) */
	if (black.data) {
		double bs[3] = { 0 }, bc = 0;
		for (size_t y = box[1]; y < box[3]; y++)
			for (size_t x = box[0]; x < box[2]; x++) {
				size_t i = y * tsum->width + x;
				if ((foam && foam[i]) || v->alpha.data[i * v->alpha.channels] < 0.95 ||
				    sm.data[i * sm.channels] > 0.5)
					continue;
				for (int c = 0; c < 3; c++)
					bs[c] += black.data[3 * i + c];
				bc++;
			}
		printf("\nthe black frame over the specular / refracting pixels: %.3g %.3g %.3g", bs[0] / bc,
		       bs[1] / bc, bs[2] / bc);
	}
	img_free(&black);
	printf("\nspecular / refracting pixels' mean light image (radiance), by image: ");
	for (size_t j = 0; rj && j < n; j++) {
		double sr[3] = { 0 }, cn = 0;
		for (size_t y = box[1]; y < box[3]; y++)
			for (size_t x = box[0]; x < box[2]; x++) {
				size_t i = y * tsum->width + x;
				double a = v->alpha.data[i * v->alpha.channels], g = sm.data[i * sm.channels];
				if ((foam && foam[i]) || a < 0.95 || g > 0.5)
					continue;
				for (int c = 0; c < 3; c++)
					sr[c] += rj[j].data[3 * i + c];
				cn++;
			}
		printf("%s[L%d r%.0f %.3g %.3g %.3g]", j % 4 ? " " : "\n", pca->light[j], pca->rotation_deg[j],
		       sr[0] / cn, sr[1] / cn, sr[2] / cn);
	}
	printf("\n");
	printf("\nrim and specular / refracting pixels by the number of lights they respond to "
	       "(participation ratio of their light images): sums of luminance, eq. 6 with the PCA\n\n"
	       "| lights | pixels | truth | eq. 6 | share of the box's squared error |\n| --- | --- | --- | --- | --- |\n");
	for (int b = 0; b < 6; b++)
		printf("| %s | %.0f | %.4g | %.4g | %.0f %% |\n", bname[b], bn[b], bt[b], bm[b],
		       set[0] > 0 ? 100 * bse[b] / set[0] : 0);
	for (size_t j = 0; rj && j < n; j++)
		img_free(&rj[j]);
	free(rj);
	free(lj);
	for (int k = 0; k < 4; k++)
		img_free(&mod[k]);
	img_free(&sm);
}

int main(int argc, char **argv)
{
	const char *spool = NULL, *scn = NULL, *envn = "uniform";
	long pos = 0, camera = 0, spp = 16;
	bool lamps = false, bands = false, smooth = false, classes = false, lampf = false;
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
		else if (!strcmp(argv[i], "--lampfield"))
			lampf = true;
		else if (!strcmp(argv[i], "--classes"))
			classes = true;
		else if (!strcmp(argv[i], "--disc-deg") && i + 1 < argc)
			rc = cliarg_double("--disc-deg", argv[++i], 0, 30, &g_disc_deg, &e);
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
	bool has_foam = foam && truth_object_mask(&cam, scene, tt, &envimg, "foam", foam, NULL) > 0;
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
	if (lampf && has_foam) {
		size_t box0[4] = { 0, 0, cam.width, cam.height };
		int rc = lampfield(&m.rig, scene, &cam, tt, pca, foam, box0, (int)spp);
		free(foam);
		scene_free(scene);
		rnd_model_free(&m);
		return rc;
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
	/* the model: weights for the whole map, then each image alone; the box (RELIGHT_BOX, not the
	 * renderer's tent), so that image j's weight is its cell's light, as the truth is split */
	double *w = calloc(3 * n, sizeof(double)), *wj = calloc(3 * n, sizeof(double));
	struct env_map full;
	if (!w || !wj || env_init(&full, &envimg, &err) ||
	    relight_weights(&m.rig, pca, tt, &full, tt, RELIGHT_SKIP_BACK | RELIGHT_SKIP_BOTTOM | RELIGHT_BOX, w,
			    &err)) {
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
	struct vt_image tsum = { 0 };
	if (img_alloc(&tsum, cam.width, cam.height, 3, &err))
		return 1;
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
			for (size_t i = 0; i < cam.width * cam.height; i++)
				for (int c = 0; c < 3; c++)
					tsum.data[3 * i + c] += parts.data[i * parts.channels + 3 * k + c];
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
	{
		double so = 0, sw = 0;
		for (size_t j = 0; j < n; j++) {
			const struct rig_light *lt = &m.rig.light[pca->light[j]];
			double s = fmin(1, lt->radius_mm / lt->distance_mm);
			so += omega_cell[j];
			sw += w[3 * j + 1] * lt->radiance[1] * 2 * VT_PI * (1 - sqrt(1 - s * s));
		}
		printf("(cells' solid angle: render/coverage.h %.4f sr; relight's weights hold %.4f sr x the map's G)\n",
		       so, sw);
	}
	printf("| all | | | | | | %.4g | %.4g | %.3f | %.4g | %.4g | %.3f |\n", st, sm, sm / st, sft, sfm,
	       sfm / sft);
	g_scene = scene;
	if (classes)
		print_classes(&m, v, spool, pos, camera, &envimg, &cv, w, &tsum, has_foam ? foam : NULL, box);
	img_free(&tsum);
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
