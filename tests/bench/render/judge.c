/* tests/bench/render/judge.c — part of bench_render (tests/bench/bench_render.c); what it does: judge.h */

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
#include "render/coverage.h"
#include "render/hullio.h"
#include "render/relight.h"
#include "render/render.h"
#include "tests/sim/envgen.h"
#include "tests/sim/scene.h"
#include "tests/sim/trace.h"
#include "tests/sim/transport.h"
#include "tests/sim/truth.h"
#include "tests/bench/render/judge.h"
#include "tests/bench/render/account.h"
#include "tests/bench/render/spool.h"

#define JUDGE_MAX_ENVS 40


struct judge_env {
	char name[64];
	struct env_map env;
};

/*
 * A map by name: a formula map of tests/sim/envgen.h ("sun-sky", "bands",
 * 512 x 256 like the probes) or .cache/probes/NAME.exr.
 */
int judge_env_load(const char *name, struct env_map *env, struct vt_err *err)
{
	int kind = envgen_kind_of(name);
	if (!strcmp(name, "white")) {
		/* a uniform map of 1: each part's energy without the lobes' directions (diagnostics) */
		struct vt_image img = { 0 };
		int rc = img_alloc(&img, 512, 256, 3, err);
		for (size_t i = 0; !rc && i < 512 * 256 * 3; i++)
			img.data[i] = 1;
		if (!rc)
			rc = env_init(env, &img, err);
		img_free(&img);
		return rc;
	}
	if (kind >= 0) {
		struct vt_image img = { 0 };
		int rc = envgen_make((enum envgen_kind)kind, 512, 256, &img, err);
		if (!rc)
			rc = env_init(env, &img, err);
		img_free(&img);
		return rc;
	}
	char path[512];
	snprintf(path, sizeof(path), ".cache/probes/%s.exr", name);
	return env_load(path, env, err);
}

static int cmp_str(const void *a, const void *b)
{
	return strcmp(*(const char *const *)a, *(const char *const *)b);
}

/* Every probe of .cache/probes (sorted by name), then the formula maps; the count loaded. */
const char *g_judge_env_only; /* --judge --env a,b: those maps only */

static bool judge_env_wanted(const char *name)
{
	if (!g_judge_env_only)
		return true;
	size_t n = strlen(name);
	for (const char *p = g_judge_env_only; (p = strstr(p, name)); p += n)
		if ((p == g_judge_env_only || p[-1] == ',') && (p[n] == ',' || !p[n]))
			return true;
	return false;
}

static size_t judge_envs(struct judge_env *je, size_t max)
{
	glob_t g;
	size_t n = 0;
	const char *names[JUDGE_MAX_ENVS];
	size_t nn = 0;
	char buf[JUDGE_MAX_ENVS][64];
	if (!glob(".cache/probes/*.exr", 0, NULL, &g)) {
		for (size_t i = 0; i < g.gl_pathc && nn + ENVGEN_N_KINDS < JUDGE_MAX_ENVS; i++) {
			const char *b = strrchr(g.gl_pathv[i], '/') + 1;
			snprintf(buf[nn], sizeof(buf[nn]), "%.*s", (int)(strlen(b) - 4), b);
			names[nn] = buf[nn];
			nn++;
		}
		globfree(&g);
	}
	qsort(names, nn, sizeof(names[0]), cmp_str);
	for (int k = 0; k < ENVGEN_N_KINDS; k++)
		names[nn++] = envgen_name[k];
	for (size_t i = 0; i < nn && n < max; i++) {
		struct vt_err err = { "" };
		if (!judge_env_wanted(names[i]))
			continue;
		if (judge_env_load(names[i], &je[n].env, &err)) {
			printf("bench_render: map %s: %s (skipped)\n", names[i], err.msg);
			continue;
		}
		snprintf(je[n].name, sizeof(je[n].name), "%s", names[i]);
		n++;
	}
	return n;
}

int judge_cov_of(const char *spool, const struct rnd_model *m, struct judge_cov *jc,
			struct vt_err *err)
{
	struct plan plan;
	char path[1024];
	int rc = plan_load(sl_path(spool, SL_PLAN, path, sizeof(path)), &plan, err);
	if (rc)
		return rc;
	jc->n = 0;
	for (size_t r = 0; r < plan.rotations; r++)
		for (size_t l = 0; l < plan.n_lights; l++) {
			jc->light[jc->n] = plan.light[l];
			jc->rot[jc->n++] = (double)r * plan.rotation_step_deg;
		}
	jc->covered = 0;
	for (size_t v = 0; v < m->n_views; v++)
		jc->covered |= (m->view[v].em.data ? 1u << COV_BACK : 0) |
			       (m->view[v].em_bottom.data ? 1u << COV_BOTTOM : 0) |
			       (m->view[v].has_pca ? 1u << COV_LIGHTS : 0);
	return 0;
}

/*
 * The truth of one view split by the map's parts (truth_render_parts), with
 * its coverage; tparts and talpha allocated here. label: the env's texels'
 * parts at the view's turntable angle, returned too (caller frees).
 */
/* --truth-cosine-only: the judge's truth without the map's light samples (trace.c nee_env), for A/B */
bool g_truth_cosine_only;
/* the truth's seed (--truth-noise renders it again at seed 2) */
uint64_t g_truth_seed = 1;
int g_truth_seeds = 2;

int judge_truth(const struct rnd_model *m, const struct judge_cov *jc, const struct scene *scene,
		       const struct vcase *v, const struct env_map *env, int spp, struct vt_image *tparts,
		       struct vt_image *talpha, uint8_t **label, struct vt_err *err)
{
	struct cov cv;
	struct truth_render_opts to = { .spp = spp, .seed = g_truth_seed, .threads = 0, .cosine_only = g_truth_cosine_only };
	*label = malloc(env->level[0].width * env->level[0].height);
	if (!*label)
		return vt_errf(err, -ENOMEM, "no memory for the map's labels");
	int rc = cov_init(&m->rig, v->tt, NULL, jc->light, jc->rot, jc->n, &cv, err);
	if (rc)
		return rc;
	cov_label_map(&cv, env->level[0].width, env->level[0].height, *label);
	cov_free(&cv);
	return truth_render_parts(&v->cam, scene, v->tt, &env->level[0], *label, COV_N_PARTS, &to, tparts,
				  talpha, err);
}

/* Sums per scene x environment x kind (captured 0, novel 1). */
struct judge_acc {
	double ceil_truth, r_ceil, r_truth; /* PSNR dB sums */
	int n;
	/* judge_noise: sums of the truth's own noise (seed 2 vs 1) and of the corrected PSNRs */
	double noise, r_ceil_c, r_truth_c;
	int n_c, n_floor; /* frames, and PSNRs at judge_noise's floor */
	/* pooled over the frames: MSE / peak^2 of the render against the ceiling (raw) and of the
	 * ceiling's seed 2 against seed 1 */
	double p_raw, p_noise;
	/* the foam (scenes with one): sums of its mean luminance, and the worst views' ratios */
	double foam_t, foam_c, foam_r, foam_lo, foam_hi;
	int foam_n;
};

/* One view's foam: mean luminance of truth, ceiling and render over the foam's pixels. */
static void judge_add_foam(struct judge_acc *a, double t, double c, double r)
{
	if (!(t > 0) || !isfinite(c) || !isfinite(r))
		return;
	double q = r / t;
	if (!a->foam_n || q < a->foam_lo)
		a->foam_lo = q;
	if (!a->foam_n || q > a->foam_hi)
		a->foam_hi = q;
	a->foam_t += t;
	a->foam_c += c;
	a->foam_r += r;
	a->foam_n++;
}

/* PSNR for a mean: identical images (+inf) count as 100 dB; NaN (an empty box) drops the view. */
static double psnr_cap(double db)
{
	return db > 100 ? 100 : db;
}

static void judge_add(struct judge_acc *a, double ct, double rc, double rt)
{
	if (isnan(ct) || isnan(rc) || isnan(rt))
		return;
	ct = psnr_cap(ct);
	rc = psnr_cap(rc);
	rt = psnr_cap(rt);
	a->ceil_truth += ct;
	a->r_ceil += rc;
	a->r_truth += rt;
	a->n++;
}

static double jmean(double s, int n)
{
	return n ? s / n : NAN;
}

/*
 * The judge's truths are Monte Carlo renders (64 spp): their own noise is in
 * every PSNR against them, and where it is near the render's error it is
 * most of what the judge measures (measured, bench_render --account-spool
 * --truth-noise, mug p0 c0 venice: seed 2 against seed 1 30.28 dB, the
 * render 29.34 dB against the ceiling). The render does not depend on the
 * truth's seed, so with t1, t2 two seeds' truths and r the render,
 * E|r - t1|^2 = |r - T|^2 + s^2 and E|t1 - t2|^2 = 2 s^2 (T the converged
 * truth, s^2 its noise per sample): |r - T|^2 is estimated without bias by
 * MSE(r, t1) - MSE(t1, t2) / 2. The estimate is floored at 1 % of MSE(r, t1)
 * (a correction of 20 dB at most: where the render is within the truth's
 * noise the estimate is itself mostly noise), with t1's peak. Returns the
 * corrected PSNR; rt the render against t1, tt seed 2 against seed 1;
 * *floored counts the estimates at the floor.
 */
static double judge_noise(const struct metrics *rt, const struct metrics *tt, int *floored)
{
	if (!(rt->rmse > 0) || !isfinite(rt->rmse) || !isfinite(tt->rmse) || !(rt->peak > 0))
		return rt->psnr_db;
	double m = rt->rmse * rt->rmse, d = m - 0.5 * tt->rmse * tt->rmse;
	if (!(d > 0.01 * m)) {
		d = 0.01 * m;
		(*floored)++;
	}
	return 10 * log10(rt->peak * rt->peak / d);
}

static void judge_add_noise(struct judge_acc *a, double noise, double rc, double rt, const struct metrics *rcm,
			    const struct metrics *nc)
{
	if (isnan(noise) || isnan(rc) || isnan(rt) || !(rcm->peak > 0) || !isfinite(rcm->rmse) ||
	    !isfinite(nc->rmse))
		return;
	a->p_raw += rcm->rmse * rcm->rmse / (rcm->peak * rcm->peak);
	a->p_noise += nc->rmse * nc->rmse / (rcm->peak * rcm->peak);
	a->noise += psnr_cap(noise);
	a->r_ceil_c += psnr_cap(rc);
	a->r_truth_c += psnr_cap(rt);
	a->n_c++;
}

/*
 * --judge-views: the error budget per judged view, summed over the maps: the
 * render's squared error against the ceiling over the box, normalised by the
 * ceiling's peak squared (what PSNR reads), split by part of the map (each
 * part of the render, rnd_opts.term_out's renders in the masked map, against
 * the truth's part; "none" against 0, as the ceiling has none) and by pixel
 * class of the truth's alpha (0, edge, the foam, other 1). The parts' errors
 * do not sum to the whole (cross terms); they say where it lies.
 */
bool g_judge_views;

enum { JV_ALL, JV_BACK, JV_BOTTOM, JV_LIGHTS, JV_NONE, JV_OUT, JV_EDGE, JV_FOAM, JV_IN, JV_N };
static const char *const jv_name[JV_N] = { "all", "back", "bottom", "lights", "none",
					   "alpha 0", "edge", "foam", "inside" };

struct judge_vb {
	double db, nse[JV_N], foam_t, foam_r, foam_tp[COV_N_PARTS], foam_rp[COV_N_PARTS];
	int n, foam_n;
};

/* One frame's budget: out, ceil (W x H x 3), the parts (tparts, ls), truth's alpha, foam (or NULL). */
static void judge_vb_add(struct judge_vb *vb, double db, const struct vt_image *out, const struct vt_image *ceil,
			 const struct vt_image *tparts, const struct light_split *ls, const struct vt_image *talpha,
			 const struct vt_image *foam, const size_t box[4], unsigned covered)
{
	double pk = box_peak(ceil, box), se[JV_N] = { 0 };
	size_t n = 0;
	if (!(pk > 0) || isnan(db))
		return;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			const float *r = img_px(out, x, y), *c = img_px(ceil, x, y);
			const float *tp = img_px(tparts, x, y), *rp = img_px(&ls->part, x, y);
			double a = img_px(talpha, x, y)[0], d2 = 0;
			for (int k = 0; k < 3; k++)
				d2 += ((double)r[k] - c[k]) * ((double)r[k] - c[k]);
			se[JV_ALL] += d2;
			for (int p = 0; p < COV_N_PARTS; p++)
				for (int k = 0; k < 3; k++) {
					double t = (covered & (1u << p)) ? tp[3 * p + k] : 0, d = rp[3 * p + k] - t;
					se[JV_BACK + p] += d * d;
				}
			int cls = a <= 0 ? JV_OUT : a < 0.999 ? JV_EDGE
				  : foam && img_px(foam, x, y)[0] > 0.5f ? JV_FOAM : JV_IN;
			se[cls] += d2;
			n += 3;
		}
	for (int i = 0; i < JV_N; i++)
		vb->nse[i] += se[i] / ((double)n * pk * pk);
	vb->db += psnr_cap(db);
	vb->n++;
}

/*
 * $VT_JUDGE_SAVE=DIR (with --judge-views; $VT_JUDGE_SAVE_ENV: the map, default
 * the first): each view's ceiling | render | the foam, 4x enlarged, as a PNG
 * preview DIR/SCENE-VIEW.png (to look at, not judged); $VT_JUDGE_SAVE_PART:
 * one part of the map instead (judge_save_part).
 */
static void judge_save(const char *sc, size_t k, const struct vt_image *ceil, const struct vt_image *out,
		       const struct vt_image *foam)
{
	const char *dir = getenv("VT_JUDGE_SAVE");
	struct vt_image im = { 0 };
	size_t w = ceil->width, h = ceil->height, z = 4;
	if (!dir || img_alloc(&im, 3 * w * z, h * z, 3, NULL))
		return;
	for (size_t y = 0; y < h * z; y++)
		for (size_t x = 0; x < 3 * w * z; x++) {
			size_t pane = x / (w * z), sx = (x % (w * z)) / z, sy = y / z;
			float *d = img_px(&im, x, y);
			for (int c = 0; c < 3; c++)
				d[c] = pane == 0   ? img_px(ceil, sx, sy)[c]
				       : pane == 1 ? img_px(out, sx, sy)[c]
				       : foam ? img_px(foam, sx, sy)[0] : 0;
		}
	char path[1024];
	snprintf(path, sizeof(path), "%s/%s-v%02zu.png", dir, sc, k);
	pngio_write_preview(path, &im, 0, NULL);
	img_free(&im);
}

/*
 * $VT_JUDGE_SAVE_PART=back|bottom|lights|none (with $VT_JUDGE_SAVE): in place
 * of judge_save's panes, that part of the map, the truth's | the render's,
 * cropped to the object box and 10x enlarged (each pane scaled to its own
 * peak, so compare shapes, not levels). False when the variable is not set
 * or names no part (said once).
 */
static bool judge_save_part(const char *sc, size_t k, const struct vt_image *tparts, const struct vt_image *rparts,
			    const size_t box[4])
{
	const char *name = getenv("VT_JUDGE_SAVE_PART"), *dir = getenv("VT_JUDGE_SAVE");
	static bool said;
	int p = -1;
	for (int i = 0; name && i < COV_N_PARTS; i++)
		if (!strcmp(name, cov_part_name[i]))
			p = i;
	if (name && p < 0 && !said) {
		said = true;
		fprintf(stderr, "bench_render: VT_JUDGE_SAVE_PART=%s: not back, bottom, lights or none\n", name);
	}
	if (!dir || p < 0)
		return false;
	size_t bw = box[2] - box[0], bh = box[3] - box[1], z = 10, w = tparts->width;
	struct vt_image im = { 0 };
	if (img_alloc(&im, 2 * bw * z, bh * z, 3, NULL))
		return true;
	for (int pane = 0; pane < 2; pane++) {
		const struct vt_image *src = pane ? rparts : tparts;
		double peak = 0;
		for (size_t y = 0; y < bh; y++)
			for (size_t x = 0; x < bw; x++)
				for (int c = 0; c < 3; c++)
					peak = fmax(peak, src->data[src->channels * ((y + box[1]) * w + x + box[0]) + 3 * (size_t)p + (size_t)c]);
		for (size_t y = 0; y < bh * z; y++)
			for (size_t x = 0; x < bw * z; x++) {
				const float *s = src->data + src->channels * ((y / z + box[1]) * w + x / z + box[0]) + 3 * (size_t)p;
				float *d = img_px(&im, (size_t)pane * bw * z + x, y);
				for (int c = 0; c < 3; c++)
					d[c] = peak > 0 ? (float)(s[c] / peak) : 0;
			}
	}
	char path[1024];
	snprintf(path, sizeof(path), "%s/%s-v%02zu-%s.png", dir, sc, k, cov_part_name[p]);
	pngio_write_preview(path, &im, 0, NULL);
	img_free(&im);
	return true;
}

static void judge_vb_print(const char *sc, const struct vcase *vc, size_t nv, const struct judge_vb *vb)
{
	printf("\nerror budget of %s by view (--judge-views; means over the maps): render vs ceiling dB; its squared "
	       "error over the box / (n peak^2) x 1e3, by part of the map (the render's part against the truth's; "
	       "none against 0) and by pixel class of the truth's alpha (of all); foam render / truth\n\n"
	       "| view | kind | dB |", sc);
	for (int i = 0; i < JV_N; i++)
		printf(" %s |", jv_name[i]);
	printf(" foam r/t |\n|---|---|---|");
	for (int i = 0; i < JV_N; i++)
		printf("---|");
	printf("---|\n");
	double kind[2][JV_N] = { { 0 } };
	int kn[2] = { 0, 0 };
	for (size_t k = 0; k < nv; k++) {
		const struct judge_vb *b = &vb[k];
		if (!b->n)
			continue;
		int nov = !strcmp(vc[k].kind, "novel");
		printf("| %s | %s | %.2f |", vc[k].name, vc[k].kind, b->db / b->n);
		for (int i = 0; i < JV_N; i++) {
			printf(" %.3f |", 1e3 * b->nse[i] / b->n);
			kind[nov][i] += b->nse[i] / b->n;
		}
		kn[nov]++;
		printf(" %.3f |\n", b->foam_t > 0 ? b->foam_r / b->foam_t : NAN);
	}
	for (int q = 0; q < 2; q++) {
		if (!kn[q])
			continue;
		printf("| **%s mean** | | |", q ? "novel" : "captured");
		for (int i = 0; i < JV_N; i++)
			printf(" %.3f |", 1e3 * kind[q][i] / kn[q]);
		printf(" |\n");
	}
	bool foam = false;
	for (size_t k = 0; k < nv; k++)
		foam |= vb[k].foam_n > 0;
	if (foam) {
		printf("\nthe foam by part (means over the maps of its mean luminance): truth / render\n\n| view |");
		for (int p = 0; p < COV_N_PARTS; p++)
			printf(" %s |", cov_part_name[p]);
		printf("\n|---|---|---|---|---|\n");
		for (size_t k = 0; k < nv; k++) {
			if (!vb[k].foam_n)
				continue;
			printf("| %s |", vc[k].name);
			for (int p = 0; p < COV_N_PARTS; p++)
				printf(" %.4f / %.4f |", vb[k].foam_tp[p] / vb[k].foam_n, vb[k].foam_rp[p] / vb[k].foam_n);
			printf("\n");
		}
	}
}

/*
 * The view's truth again at seed 2 (judge_truth), and the noise-corrected
 * PSNRs (judge_noise) of the render against the ceiling and the truth into
 * a; its seconds into *truth_s.
 */
static void judge_second_seed(const struct rnd_model *m, const struct judge_cov *jc, const struct scene *scene,
			      const struct vcase *v, const struct env_map *env, int spp, const struct vt_image *mask,
			      unsigned covered, const struct vt_image *truth, const struct vt_image *ceil,
			      const struct metrics *rcm, const struct metrics *rt, struct judge_acc *a, double *truth_s)
{
	struct vt_image tp2 = { 0 }, ta2 = { 0 }, t2 = { 0 }, c2 = { 0 };
	uint8_t *label = NULL;
	struct vt_err err = { "" };
	struct metrics nt, nc;
	double t0 = mono_s();
	g_truth_seed = 2;
	int rc = judge_truth(m, jc, scene, v, env, spp, &tp2, &ta2, &label, &err);
	g_truth_seed = 1;
	*truth_s += mono_s() - t0;
	if (!rc && !sum_parts(&tp2, 0xf, &t2) && !sum_parts(&tp2, covered, &c2) &&
	    !metrics_compare(&t2, truth, mask, &nt) && !metrics_compare(&c2, ceil, mask, &nc))
		judge_add_noise(a, nt.psnr_db, judge_noise(rcm, &nc, &a->n_floor), judge_noise(rt, &nt, &a->n_floor), rcm,
				&nc);
	else if (rc)
		printf("| %s | %s | truth at seed 2 failed: %s |\n", v->kind, v->name, err.msg);
	free(label);
	img_free(&tp2);
	img_free(&ta2);
	img_free(&t2);
	img_free(&c2);
}

#define JUDGE_LOW_DB 30.0 /* the floor for a scene x environment mean */

/*
 * One scene in every map at every judged view: the truth and its coverage
 * ceiling (the truth limited to the parts the model samples), the render
 * (both terms), PSNR over the object box (DESIGN §9) of ceiling vs truth,
 * render vs ceiling and render vs truth. acc[e][kind] gets the sums; secs the
 * render and truth seconds. 0, or the first error (the scene is skipped).
 */
static int judge_scene(const char *build, const char *sc, size_t w, size_t h, size_t positions,
		       size_t rotations, int spp, struct judge_env *je, size_t ne,
		       struct judge_acc acc[][2], double *render_s, double *truth_s, size_t *n_frames)
{
	char spool[512], cmd[2048], path[1024];
	struct vt_err err = { "" };
	struct rnd_model m;
	struct scene *scene = NULL;
	struct judge_cov jc;
	bench_spool(build, sc, w, h, positions, rotations, true, spool, sizeof(spool), cmd, sizeof(cmd));
	if (system(cmd) != 0) {
		printf("FAIL bench_render judge: cannot build the %s spool\n", sc);
		return -1;
	}
	if (rnd_model_load_views(spool, &m, &err) || rnd_model_build_hull(&m, NULL, &err)) {
		printf("FAIL bench_render judge: %s: %s\n", sc, err.msg);
		return -1;
	}
	m.no_extrapolation = no_extrapolation;
	m.no_exit_points = no_exit_points;
	snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", sc);
	if (scene_load(path, &scene, &err) || judge_cov_of(spool, &m, &jc, &err)) {
		printf("FAIL bench_render judge: %s: %s\n", sc, err.msg);
		rnd_model_free(&m);
		scene_free(scene);
		return -1;
	}
	struct vcase vc[JUDGE_VIEWS];
	struct judge_vb vb[JUDGE_VIEWS];
	memset(vb, 0, sizeof(vb));
	size_t nv = judge_views(&m.rig, positions, 360.0 / (double)positions, w, h, vc);
	for (size_t e = 0; e < ne; e++)
		for (size_t k = 0; k < nv; k++) {
			struct vt_image tparts = { 0 }, talpha = { 0 }, truth = { 0 }, ceil = { 0 }, out = { 0 },
					mask = { 0 };
			uint8_t *label = NULL;
			size_t box[4];
			double t0 = mono_s();
			int rc = judge_truth(&m, &jc, scene, &vc[k], &je[e].env, spp, &tparts, &talpha, &label, &err);
			*truth_s += mono_s() - t0;
			if (!rc && object_box(&talpha, box) && !sum_parts(&tparts, 0xf, &truth) &&
			    !sum_parts(&tparts, jc.covered, &ceil) && !box_mask(w, h, box, &mask)) {
				struct rnd_opts o;
				struct rnd_stats st;
				bench_rnd_opts(&o);
				if (!rnd_render(&m, &je[e].env, &vc[k].cam, vc[k].tt, &o, &out, NULL, &st, &err)) {
					struct metrics ct, rcm = { .psnr_db = NAN }, rt;
					struct judge_acc *ja = &acc[e][!strcmp(vc[k].kind, "novel")];
					if (!metrics_compare(&ceil, &truth, &mask, &ct) &&
					    !metrics_compare(&out, &ceil, &mask, &rcm) &&
					    !metrics_compare(&out, &truth, &mask, &rt)) {
						judge_add(ja, ct.psnr_db, rcm.psnr_db, rt.psnr_db);
						if (g_truth_seeds > 1)
							judge_second_seed(&m, &jc, scene, &vc[k], &je[e].env, spp, &mask,
									  jc.covered, &truth, &ceil, &rcm, &rt, ja,
									  truth_s);
					}
					struct vt_image foam = { 0 };
					bool has_foam = foam_mask(scene, &vc[k].cam, vc[k].tt, &je[e].env.level[0], &talpha,
								  &foam);
					if (has_foam)
						judge_add_foam(ja, mean_lum(&truth, 0, box, &foam),
							       mean_lum(&ceil, 0, box, &foam),
							       mean_lum(&out, 0, box, &foam));
					struct light_split ls;
					memset(&ls, 0, sizeof(ls));
					if (g_judge_views &&
					    !render_parts(&m, &je[e].env.level[0], label, &vc[k].cam, vc[k].tt, &ls, &err)) {
						judge_vb_add(&vb[k], rcm.psnr_db, &out, &ceil, &tparts, &ls, &talpha,
							     has_foam ? &foam : NULL, box, jc.covered);
						const char *se = getenv("VT_JUDGE_SAVE_ENV");
						if ((se ? !strcmp(se, je[e].name) : e == 0) &&
						    !judge_save_part(sc, k, &tparts, &ls.part, box))
							judge_save(sc, k, &ceil, &out, has_foam ? &foam : NULL);
						if (has_foam) {
							vb[k].foam_t += mean_lum(&truth, 0, box, &foam);
							vb[k].foam_r += mean_lum(&out, 0, box, &foam);
							for (int p = 0; p < COV_N_PARTS; p++) {
								vb[k].foam_tp[p] += mean_lum(&tparts, 3 * (size_t)p, box, &foam);
								vb[k].foam_rp[p] += mean_lum(&ls.part, 3 * (size_t)p, box, &foam);
							}
							vb[k].foam_n++;
						}
					}
					light_split_free(&ls);
					img_free(&foam);
					*render_s += st.seconds;
					(*n_frames)++;
				} else {
					printf("| %s | %s | %s %s | render failed: %s |\n", sc, je[e].name, vc[k].kind,
					       vc[k].name, err.msg);
				}
			} else {
				printf("| %s | %s | %s %s | truth failed: %s |\n", sc, je[e].name, vc[k].kind,
				       vc[k].name, err.msg);
			}
			img_free(&tparts);
			img_free(&talpha);
			img_free(&truth);
			img_free(&ceil);
			img_free(&out);
			img_free(&mask);
			free(label);
		}
	if (g_judge_views)
		judge_vb_print(sc, vc, nv, vb);
	rnd_model_free(&m);
	scene_free(scene);
	return 0;
}

/*
 * The render against the ceiling pooled over a's frames (mean MSE / peak^2 in
 * dB, the worst frames weigh most), raw and less the noise: "raw -> corrected".
 * Monte Carlo noise has heavy tails (fireflies of a small sun on the mug's
 * coat): the estimate is unbiased but where a few pixels hold the noise it
 * can exceed the whole error, and then it says so.
 */
static void pooled(const struct judge_acc *a, char *buf, size_t len)
{
	if (!a->n_c) {
		snprintf(buf, len, "-");
		return;
	}
	double r = a->p_raw / a->n_c, d = r - 0.5 * a->p_noise / a->n_c;
	if (d > 0.01 * r)
		snprintf(buf, len, "%.2f -> %.2f", -10 * log10(r), -10 * log10(d));
	else /* the truth's outliers (a sun's fireflies) weigh more than the render's error */
		snprintf(buf, len, "%.2f -> (noise >= error)", -10 * log10(r));
}

/* One row of the noise table: a[0] captured, a[1] novel. */
static void noise_row(const char *scene, const char *env, const struct judge_acc a[2])
{
	char p0[48], p1[48];
	pooled(&a[0], p0, sizeof(p0));
	pooled(&a[1], p1, sizeof(p1));
	printf("| noise | %s | %s | %.2f / %.2f | %.2f / %.2f | %.2f / %.2f | %d of %d | %s / %s |\n", scene, env,
	       jmean(a[0].noise, a[0].n_c), jmean(a[1].noise, a[1].n_c), jmean(a[0].r_ceil_c, a[0].n_c),
	       jmean(a[1].r_ceil_c, a[1].n_c), jmean(a[0].r_truth_c, a[0].n_c), jmean(a[1].r_truth_c, a[1].n_c),
	       a[0].n_floor + a[1].n_floor, 2 * (a[0].n_c + a[1].n_c), p0, p1);
}

/* dst += src, the noise table's sums (captured and novel). */
static void noise_sum(struct judge_acc dst[2], const struct judge_acc src[2])
{
	for (int k = 0; k < 2; k++) {
		dst[k].noise += src[k].noise, dst[k].r_ceil_c += src[k].r_ceil_c, dst[k].r_truth_c += src[k].r_truth_c;
		dst[k].n_c += src[k].n_c, dst[k].n_floor += src[k].n_floor;
		dst[k].p_raw += src[k].p_raw, dst[k].p_noise += src[k].p_noise;
	}
}

/* The noise-corrected table (judge_noise): per scene x environment, per scene, and all. */
static void judge_print_noise(struct judge_acc (*acc)[JUDGE_MAX_ENVS][2], size_t n_sc, size_t ne, const bool *ran,
			      const char *only_scene, const char *const *scenes, const struct judge_env *je)
{
	printf("\nthe truth's own noise and the PSNRs less it (judge_noise: each truth again at seed 2; MSE(render, "
	       "truth) - MSE(seed 2, seed 1) / 2, the render against the converged truth without bias, at most 20 dB "
	       "above the raw figure; targets as above: 35 / 32 against the ceiling, 30 / 28 against the truth), "
	       "captured / novel\n\n| noise | scene | environment | truth seed 2 vs seed 1 | render vs ceiling, "
	       "noise-corrected | render vs truth, noise-corrected | at the floor | render vs ceiling pooled, raw -> "
	       "noise-corrected: captured / novel |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n");
	struct judge_acc tot[2] = { { 0 } };
	for (size_t s = 0; s < n_sc; s++) {
		if (!ran[s])
			continue;
		const char *name = only_scene ? only_scene : scenes[s];
		struct judge_acc sc[2] = { { 0 } };
		for (size_t e = 0; e < ne; e++) {
			noise_row(name, je[e].name, acc[s][e]);
			noise_sum(sc, acc[s][e]);
		}
		noise_row(name, "**mean**", sc);
		noise_sum(tot, sc);
	}
	noise_row("**all**", "", tot);
}

/*
 * The judge (bench_render's default run; --judge alone; BENCH_QUICK: --quick):
 * scenes beer, glass-sphere, wine-glass and mug (quick: beer) in every probe of
 * .cache/probes and the formula maps of tests/sim/envgen.h, at the views of
 * judge_views(); tables per scene x environment (captured and novel means of
 * ceiling vs truth, render vs ceiling, render vs truth; "rig" where the
 * ceiling itself is below 30 dB), per environment over the scenes, per scene,
 * and the overall means.
 */
int judge_all(const char *build, bool quick, size_t w, size_t h, size_t positions,
		     size_t rotations, const char *only_scene)
{
	static const char *const scenes[] = { "beer", "glass-sphere", "wine-glass", "mug" };
	size_t n_sc = quick ? 1 : 4;
	int spp = quick ? 16 : 64;
	static struct judge_env je[JUDGE_MAX_ENVS];
	size_t ne = judge_envs(je, JUDGE_MAX_ENVS);
	if (ne <= ENVGEN_N_KINDS)
		printf("bench_render judge: no light probes in .cache/probes (run `make probes`): formula maps only\n");
	struct judge_acc (*acc)[JUDGE_MAX_ENVS][2] = calloc(4, sizeof(*acc));
	double render_s[4] = { 0 }, truth_s[4] = { 0 };
	size_t n_frames[4] = { 0 };
	bool ran[4] = { false };
	int status = 0;
	if (!acc)
		return 1;
	char jb[64], ju[64], tb[20], tu[20];
	em_list(g_em_back, jb, sizeof(jb), tb, sizeof(tb));
	em_list(g_em_bottom, ju, sizeof(ju), tu, sizeof(tu));
	printf("\njudge: every environment (%zu: the probes of .cache/probes and the formula maps sun-sky, bands), "
	       "%zux%zu captures, %zu turntable positions, %zu light-arc rotations, envmatte cameras back %s, "
	       "bottom %s; %d captured and "
	       "%d novel views (judge_views), truth %d spp; PSNR dB over the object box (DESIGN §9); the ceiling is the "
	       "truth limited to the parts of the map the rig samples (render/coverage.h)\n\n",
	       ne, w, h, positions, rotations, jb, ju, JUDGE_CAPTURED, JUDGE_NOVEL, spp);
	for (size_t s = 0; s < n_sc; s++) {
		const char *sc = only_scene ? only_scene : scenes[s];
		if (only_scene && s)
			break;
		double t0 = mono_s();
		if (judge_scene(build, sc, w, h, positions, rotations, spp, je, ne, acc[s], &render_s[s],
				&truth_s[s], &n_frames[s])) {
			status = 1;
			continue;
		}
		ran[s] = true;
		printf("judge: %s: %zu frames in %.0f s\n", sc, n_frames[s], mono_s() - t0);
	}
	printf("\n| scene | environment | ceiling vs truth: captured / novel | render vs ceiling: captured / "
	       "novel | render vs truth: captured / novel | |\n| --- | --- | --- | --- | --- | --- |\n");
	for (size_t s = 0; s < n_sc; s++)
		for (size_t e = 0; ran[s] && e < ne; e++) {
			struct judge_acc *a = acc[s][e];
			double c0 = jmean(a[0].ceil_truth, a[0].n), c1 = jmean(a[1].ceil_truth, a[1].n);
			printf("| %s | %s | %.2f / %.2f | %.2f / %.2f | %.2f / %.2f | %s |\n",
			       only_scene ? only_scene : scenes[s], je[e].name, c0, c1, jmean(a[0].r_ceil, a[0].n),
			       jmean(a[1].r_ceil, a[1].n), jmean(a[0].r_truth, a[0].n), jmean(a[1].r_truth, a[1].n),
			       fmin(c0, c1) < JUDGE_LOW_DB ? "rig: the ceiling is low" : "");
		}
	/* per environment over the scenes, per scene over the environments, and all */
	struct judge_acc tot[2] = { { 0 } }, sce[4][2];
	memset(sce, 0, sizeof(sce));
	int low = 0, n_se = 0;
	printf("\n| environment (mean over the scenes) | ceiling vs truth: captured / novel | render vs "
	       "ceiling | render vs truth |\n| --- | --- | --- | --- |\n");
	for (size_t e = 0; e < ne; e++) {
		struct judge_acc en[2] = { { 0 } };
		for (size_t s = 0; s < n_sc; s++)
			for (int k = 0; ran[s] && k < 2; k++) {
				struct judge_acc *a = &acc[s][e][k];
				en[k].ceil_truth += a->ceil_truth, en[k].r_ceil += a->r_ceil;
				en[k].r_truth += a->r_truth, en[k].n += a->n;
				sce[s][k].ceil_truth += a->ceil_truth, sce[s][k].r_ceil += a->r_ceil;
				sce[s][k].r_truth += a->r_truth, sce[s][k].n += a->n;
				tot[k].ceil_truth += a->ceil_truth, tot[k].r_ceil += a->r_ceil;
				tot[k].r_truth += a->r_truth, tot[k].n += a->n;
			}
		for (size_t s = 0; s < n_sc; s++)
			if (ran[s] && acc[s][e][0].n + acc[s][e][1].n) {
				struct judge_acc *a = acc[s][e];
				double all = (a[0].r_ceil + a[1].r_ceil) / (a[0].n + a[1].n);
				low += all < JUDGE_LOW_DB;
				n_se++;
			}
		printf("| %s | %.2f / %.2f | %.2f / %.2f | %.2f / %.2f |\n", je[e].name,
		       jmean(en[0].ceil_truth, en[0].n), jmean(en[1].ceil_truth, en[1].n), jmean(en[0].r_ceil, en[0].n),
		       jmean(en[1].r_ceil, en[1].n), jmean(en[0].r_truth, en[0].n), jmean(en[1].r_truth, en[1].n));
	}
	printf("\n| scene (mean over the environments) | ceiling vs truth: captured / novel | render vs ceiling "
	       "| render vs truth | render s per frame (mean) | truth s per frame |\n| --- | --- | --- | --- | --- "
	       "| --- |\n");
	for (size_t s = 0; s < n_sc; s++)
		if (ran[s])
			printf("| %s | %.2f / %.2f | %.2f / %.2f | %.2f / %.2f | %.3f | %.3f |\n",
			       only_scene ? only_scene : scenes[s], jmean(sce[s][0].ceil_truth, sce[s][0].n),
			       jmean(sce[s][1].ceil_truth, sce[s][1].n), jmean(sce[s][0].r_ceil, sce[s][0].n),
			       jmean(sce[s][1].r_ceil, sce[s][1].n), jmean(sce[s][0].r_truth, sce[s][0].n),
			       jmean(sce[s][1].r_truth, sce[s][1].n),
			       n_frames[s] ? render_s[s] / (double)n_frames[s] : NAN,
			       n_frames[s] ? truth_s[s] / (double)n_frames[s] : NAN);
	printf("| **all** | %.2f / %.2f | **%.2f / %.2f** (target 35 / 32) | **%.2f / %.2f** (target 30 / 28) | | |\n",
	       jmean(tot[0].ceil_truth, tot[0].n), jmean(tot[1].ceil_truth, tot[1].n), jmean(tot[0].r_ceil, tot[0].n),
	       jmean(tot[1].r_ceil, tot[1].n), jmean(tot[0].r_truth, tot[0].n), jmean(tot[1].r_truth, tot[1].n));
	printf("\njudge: %d of %d scene x environment means (captured and novel) below %.0f dB against the "
	       "ceiling\n", low, n_se, JUDGE_LOW_DB);
	if (g_truth_seeds > 1)
		judge_print_noise(acc, n_sc, ne, ran, only_scene, scenes, je);
	/* the foam (issue 14's hard target: its mean luminance within 10 % of the truth's) */
	int foam_envs = 0, foam_ok = 0;
	for (size_t s = 0; s < n_sc; s++)
		for (size_t e = 0; ran[s] && e < ne; e++) {
			struct judge_acc *a = acc[s][e];
			if (!a[0].foam_n && !a[1].foam_n)
				continue;
			if (!foam_envs)
				printf("\nfoam (issue 14): mean luminance over the foam's pixels (truth alpha 1, centre ray "
				       "ends on the foam), means over the views; ok: render / truth within 10 %% for the "
				       "captured and for the novel views (rows start with \"foam\", so a parser of the main "
				       "table cannot take them for its own)\n\n| foam | scene | environment | truth: captured / "
				       "novel | ceiling | render | render / truth: captured / novel | worst view | |\n"
				       "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
			foam_envs++;
			double q[2], lo = 1e9, hi = -1e9;
			bool ok = true;
			for (int k = 0; k < 2; k++) {
				q[k] = a[k].foam_t > 0 ? a[k].foam_r / a[k].foam_t : NAN;
				if (a[k].foam_n) {
					ok = ok && fabs(q[k] - 1) <= 0.1;
					lo = fmin(lo, a[k].foam_lo);
					hi = fmax(hi, a[k].foam_hi);
				}
			}
			foam_ok += ok;
			printf("| foam | %s | %s | %.4g / %.4g | %.4g / %.4g | %.4g / %.4g | %.3f / %.3f | %.2f .. %.2f | %s |\n",
			       only_scene ? only_scene : scenes[s], je[e].name, jmean(a[0].foam_t, a[0].foam_n),
			       jmean(a[1].foam_t, a[1].foam_n), jmean(a[0].foam_c, a[0].foam_n),
			       jmean(a[1].foam_c, a[1].foam_n), jmean(a[0].foam_r, a[0].foam_n),
			       jmean(a[1].foam_r, a[1].foam_n), q[0], q[1], lo, hi, ok ? "ok" : "FAIL");
		}
	if (foam_envs)
		printf("\njudge: foam within 10 %% of the truth in %d of %d environments\n", foam_ok, foam_envs);
	free(acc);
	for (size_t e = 0; e < ne; e++)
		env_free(&je[e].env);
	return status;
}
