/* tests/bench/render/account.c — part of bench_render (tests/bench/bench_render.c); what it does: account.h */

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
#include "tests/bench/render/account.h"
#include "tests/bench/render/spool.h"

void light_split_free(struct light_split *ls)
{
	for (int p = 0; p < COV_N_PARTS; p++)
		img_free(&ls->term[p]);
	img_free(&ls->part);
}

/* Render the model in env masked to each part (exact: the renderer is linear in the map). */
int render_parts(struct rnd_model *m, const struct vt_image *env0, const uint8_t *label,
			const struct rig_camera *cam, double tt, struct light_split *ls,
			struct vt_err *err)
{
	int rc = img_alloc(&ls->part, cam->width, cam->height, 3 * COV_N_PARTS, err);
	for (int p = 0; p < COV_N_PARTS && !rc; p++) {
		struct vt_image masked = { 0 }, out = { 0 };
		struct env_map em;
		struct rnd_opts o;
		bench_rnd_opts(&o);
		o.term_out = &ls->term[p];
		if ((rc = cov_mask_map(env0, label, 1u << p, &masked, err)))
			break;
		rc = env_init(&em, &masked, err);
		img_free(&masked);
		if (rc)
			break;
		rc = rnd_render(m, &em, cam, tt, &o, &out, NULL, NULL, err);
		env_free(&em);
		if (rc)
			break;
		for (size_t i = 0; i < cam->width * cam->height; i++)
			for (int c = 0; c < 3; c++)
				ls->part.data[i * 3 * COV_N_PARTS + 3 * (size_t)p + c] =
					out.data[3 * i + (size_t)c];
		img_free(&out);
	}
	return rc;
}

/* Channels c0.. of im over the given parts summed into a W x H x 3 image. */
int sum_parts(const struct vt_image *im, unsigned parts, struct vt_image *out)
{
	int rc = img_alloc(out, im->width, im->height, 3, NULL);
	if (rc)
		return rc;
	for (size_t i = 0; i < im->width * im->height; i++)
		for (int p = 0; p < COV_N_PARTS; p++)
			if (parts & (1u << p))
				for (int c = 0; c < 3; c++)
					out->data[3 * i + (size_t)c] += im->data[i * im->channels + 3 * (size_t)p + (size_t)c];
	return 0;
}

/*
 * The light-accounting table of one scene x environment x view (bench_render
 * --diag, README): per part of the map (render/coverage.h) the truth's mean
 * luminance over the box and its share, the render's in that part by term
 * (alpha C'' of the back and the bottom mattes, alpha C', (1 - alpha) map),
 * render / truth, and the PSNR of the render's part against the truth's
 * part (the peak: the full truth's, so parts compare); on the foam (beer),
 * the mean luminance of truth and render per part. Then the coverage ceiling:
 * the truth limited to the parts the model samples against the full truth,
 * and the render against that ceiling and against the truth.
 */
void print_accounting(FILE *f, const char *sc, const char *view, const char *envn,
			     const struct vt_image *tparts, const struct light_split *ls,
			     const size_t box[4], const struct vt_image *foam, unsigned covered,
			     double foam_lum[3])
{
	struct vt_image tall = { 0 }, tcov = { 0 }, rall = { 0 };
	if (sum_parts(tparts, 0xf, &tall) || sum_parts(tparts, covered, &tcov) ||
	    sum_parts(&ls->part, 0xf, &rall)) {
		img_free(&tall);
		img_free(&tcov);
		img_free(&rall);
		return;
	}
	double peak = box_peak(&tall, box), tl = mean_lum(&tall, 0, box, NULL);
	double ftl = foam ? mean_lum(&tall, 0, box, foam) : NAN;
	for (int p = 0; p <= COV_N_PARTS + 1; p++) {
		/* rows: the parts, then "covered" (the ceiling's parts) and "all" */
		unsigned parts = p < COV_N_PARTS ? 1u << p : p == COV_N_PARTS ? covered : 0xfu;
		const char *name = p < COV_N_PARTS ? cov_part_name[p] : p == COV_N_PARTS ? "covered" : "all";
		struct vt_image t = { 0 }, r = { 0 }, rt[RND_N_OUT];
		double term[RND_N_OUT] = { 0 };
		memset(rt, 0, sizeof(rt));
		if (sum_parts(tparts, parts, &t) || sum_parts(&ls->part, parts, &r)) {
			img_free(&t);
			img_free(&r);
			break;
		}
		for (int k = 0; k < RND_N_OUT; k++)
			for (int q = 0; q < COV_N_PARTS; q++)
				if (parts & (1u << q))
					term[k] += mean_lum(&ls->term[q], 3 * (size_t)k, box, NULL);
		double T = mean_lum(&t, 0, box, NULL), R = mean_lum(&r, 0, box, NULL);
		fprintf(f, "| %s | %s | %s | %s | %.4g (%.0f %%) | %.4g | %.4g | %.4g | %.4g | %.4g | %.2f | "
		       "%.2f |",
		       sc, view, envn, name, T, tl > 0 ? 100 * T / tl : 0, R, term[RND_OUT_EM_BACK],
		       term[RND_OUT_EM_BOTTOM], term[RND_OUT_REFLECT], term[RND_OUT_BACKGROUND],
		       T > 0 ? R / T : NAN, psnr_peak(&r, 0, &t, 0, box, NULL, peak));
		if (foam)
			fprintf(f, " %.4g (%.0f %%) | %.4g |", mean_lum(&t, 0, box, foam),
			       ftl > 0 ? 100 * mean_lum(&t, 0, box, foam) / ftl : 0,
			       mean_lum(&r, 0, box, foam));
		else
			fprintf(f, " - | - |");
		fprintf(f, "\n");
		img_free(&t);
		img_free(&r);
	}
	fprintf(f, "| %s | %s | %s | ceiling | truth limited to the parts sampled vs truth: %.2f dB | "
	       "render vs ceiling: %.2f dB | render vs truth: %.2f dB |",
	       sc, view, envn, psnr_peak(&tcov, 0, &tall, 0, box, NULL, peak),
	       psnr_peak(&rall, 0, &tcov, 0, box, NULL, box_peak(&tcov, box)),
	       psnr_peak(&rall, 0, &tall, 0, box, NULL, peak));
	if (foam) {
		/* truth, ceiling, render */
		foam_lum[0] = ftl;
		foam_lum[1] = mean_lum(&tcov, 0, box, foam);
		foam_lum[2] = mean_lum(&rall, 0, box, foam);
		fprintf(f, " foam render / truth: %.3f |", foam_lum[2] / ftl);
	}
	fprintf(f, "\n");
	img_free(&tall);
	img_free(&tcov);
	img_free(&rall);
}

/*
 * The back and the bottom part and the covered parts by pixel class
 * (--diag): the box's pixels outside the true coverage (truth alpha <= 0.02),
 * on its edge (partly covered) and inside (>= 0.98); per class the truth's
 * and the render's luminance summed over the class and divided by the box's
 * pixels (so the classes add to the part's mean), the render's alpha C''
 * (back and bottom mattes) and (1 - alpha) map apart, and the class's share
 * of the part's squared error.
 */
void print_classes(FILE *f, const char *sc, const char *view, const char *envn,
			  const struct vt_image *tparts, const struct light_split *ls, const size_t box[4],
			  const struct vt_image *talpha, unsigned covered)
{
	static const char *const cn[3] = { "outside", "edge", "inside" };
	size_t n = (box[2] - box[0]) * (box[3] - box[1]);
	for (int row = 0; row < 3; row++) {
		unsigned parts = row == 0 ? 1u << COV_BACK : row == 1 ? 1u << COV_BOTTOM : covered;
		double T[3] = { 0 }, R[3] = { 0 }, E[3] = { 0 }, Bg[3] = { 0 }, sek[3] = { 0 }, se = 0;
		for (size_t y = box[1]; y < box[3]; y++)
			for (size_t x = box[0]; x < box[2]; x++) {
				double a = img_px(talpha, x, y)[0], t = 0, r = 0;
				int k = a <= 0.02 ? 0 : a < 0.98 ? 1 : 2;
				for (int q = 0; q < COV_N_PARTS; q++) {
					if (!(parts & (1u << q)))
						continue;
					const float *tq = img_px(&ls->term[q], x, y);
					t += lum(img_px(tparts, x, y) + 3 * q);
					r += lum(img_px(&ls->part, x, y) + 3 * q);
					E[k] += lum(tq + 3 * RND_OUT_EM_BACK) + lum(tq + 3 * RND_OUT_EM_BOTTOM);
					Bg[k] += lum(tq + 3 * RND_OUT_BACKGROUND);
				}
				T[k] += t;
				R[k] += r;
				sek[k] += (r - t) * (r - t);
				se += (r - t) * (r - t);
			}
		fprintf(f, "| %s | %s | %s | %s by truth alpha |", sc, view, envn,
			row == 0 ? "back" : row == 1 ? "bottom" : "covered");
		for (int k = 0; k < 3; k++)
			fprintf(f, " %s: truth %.4g render %.4g (C'' %.4g, bg %.4g), %.0f %% of the sq. error |",
				cn[k], T[k] / (double)n, R[k] / (double)n, E[k] / (double)n, Bg[k] / (double)n,
				se > 0 ? 100 * sek[k] / se : 0);
		fprintf(f, "\n");
	}
}

/*
 * Single-pixel outliers (issue 14, speckle): pixels of the box whose
 * luminance differs from the median of their 3x3 neighbourhood by more than
 * half of that median (and by more than 1 % of the box's peak luminance, so
 * that noise on black does not count); and pixels not finite.
 */
static void speckle_count(const struct vt_image *im, const size_t box[4], size_t *outliers,
			  size_t *nonfinite)
{
	double peak = 0;
	*outliers = *nonfinite = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++)
			peak = fmax(peak, lum(img_px(im, x, y)));
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			const float *p = img_px(im, x, y);
			if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2])) {
				(*nonfinite)++;
				continue;
			}
			if (x == 0 || y == 0 || x + 1 >= im->width || y + 1 >= im->height)
				continue;
			double v[9];
			int k = 0;
			for (int j = -1; j <= 1; j++)
				for (int i = -1; i <= 1; i++)
					v[k++] = lum(img_px(im, x + (size_t)i, y + (size_t)j));
			for (int a = 1; a < 9; a++) /* insertion sort: the median of 9 */
				for (int b = a; b > 0 && v[b - 1] > v[b]; b--) {
					double t = v[b];
					v[b] = v[b - 1];
					v[b - 1] = t;
				}
			double med = v[4], l = lum(p);
			if (fabs(l - med) > 0.5 * med && fabs(l - med) > 0.01 * peak)
				(*outliers)++;
		}
}

/* One speckle row (--diag): the render's outliers and the truth's, over the box. */
void print_speckle(FILE *f, const char *sc, const char *vn, const char *envn,
			  struct rnd_model *m, const struct env_map *env, const struct rig_camera *cam,
			  double tt, const struct vt_image *truth, const size_t box[4])
{
	struct vt_image out = { 0 };
	size_t ro, rn, to, tn;
	if (!f || rnd_render(m, env, cam, tt, NULL, &out, NULL, NULL, NULL))
		return;
	speckle_count(&out, box, &ro, &rn);
	speckle_count(truth, box, &to, &tn);
	fprintf(f, "| %s | %s | %s | %zu | %zu | %zu | %zu |\n", sc, vn, envn,
		(box[2] - box[0]) * (box[3] - box[1]), ro, rn, to);
	img_free(&out);
}

/*
 * Where the light arc's part errs, at a captured view (--account-spool): the
 * part's squared error split by pixel class (the truth's foam; diffuse: the
 * view's relight_smoothness g > 0.5; rim: 0.05 < the view's alpha < 0.95;
 * specular / refracting: the other pixels of alpha >= 0.95; background), for
 * the render and for the view's own alpha x C' (relight_view in the map cut
 * to that part): what the renderer adds to the view's data, and what the
 * data's model (eq. 6) leaves.
 */
static void print_lights_classes(struct rnd_model *m, const struct vcase *vc, const struct vt_image *env0,
				 const uint8_t *label, const struct vt_image *tparts,
				 const struct light_split *ls, const size_t box[4], const struct vt_image *foam)
{
	int pos = -1, camn = -1;
	if (strcmp(vc->kind, "captured") || sscanf(vc->name, "p%d c%d", &pos, &camn) != 2)
		return;
	struct rnd_view *v = NULL;
	for (size_t i = 0; i < m->n_views; i++)
		if (m->view[i].pos == pos && m->view[i].camera == camn && m->view[i].has_pca)
			v = &m->view[i];
	if (!v || v->alpha.width != tparts->width || v->alpha.height != tparts->height)
		return;
	struct vt_err err = { "" };
	struct vt_image cut = { 0 }, own = { 0 }, sm = { 0 };
	struct env_map em;
	struct relight_cells cells = { 0 };
	if (cov_mask_map(env0, label, 1u << COV_LIGHTS, &cut, &err) || env_init(&em, &cut, &err)) {
		img_free(&cut);
		return;
	}
	img_free(&cut);
	int rc = relight_smoothness(&m->rig, &v->pca, &sm, &err);
	if (!rc)
		rc = relight_view(&m->rig, &v->pca, v->turntable_deg, &em, vc->tt,
				  RELIGHT_SKIP_BACK | (v->em_bottom.data ? RELIGHT_SKIP_BOTTOM : 0), &cells,
				  m->no_extrapolation ? NULL : &sm, &own, &err);
	relight_cells_free(&cells);
	env_free(&em);
	if (rc) {
		printf("(no class split: %s)\n", err.msg);
		img_free(&sm);
		return;
	}
	/* BENCH_PIXELS="x,y x,y ...": the view's data at those pixels (diagnostics) */
	const char *pl = getenv("BENCH_PIXELS");
	struct vt_image li[64];
	size_t nli = v->pca.n_images < 64 ? v->pca.n_images : 64;
	memset(li, 0, sizeof(li));
	for (size_t j = 0; pl && j < nli; j++)
		pca_reconstruct(&v->pca, j, &li[j], &err);
	for (const char *q = pl; q && *q;) {
		unsigned px, py;
		int nch;
		if (sscanf(q, "%u,%u%n", &px, &py, &nch) != 2)
			break;
		q += nch;
		while (*q == ' ')
			q++;
		if (px >= v->alpha.width || py >= v->alpha.height)
			continue;
		const float *smp = img_px(&sm, px, py);
		printf("pixel %u,%u: alpha %.3f g %.3f lobe q %.2f sigma %.3f; own C' %.4g; truth lights %.4g; "
		       "responses (lum, light/rotation):", px, py, img_px(&v->alpha, px, py)[0], smp[0],
		       smp[RELIGHT_LOBE_CHANNEL], smp[RELIGHT_LOBE_CHANNEL + 4], lum(img_px(&own, px, py)),
		       lum(img_px(tparts, px, py) + 3 * COV_LIGHTS));
		for (size_t j = 0; j < nli; j++)
			if (li[j].data)
				printf(" %.3g", lum(img_px(&li[j], px, py)));
		printf("\n");
	}
	for (size_t j = 0; j < nli; j++)
		img_free(&li[j]);
	enum { FOAM, DIFFUSE, RIM, SPECULAR, BACKGROUND, NCLASS };
	static const char *cname[NCLASS] = { "foam", "diffuse (g > 0.5)", "rim (0.05 < alpha < 0.95)",
					     "specular / refracting", "background (alpha <= 0.05)" };
	double cnt[NCLASS] = { 0 }, tl[NCLASS] = { 0 }, ml[2][NCLASS] = { { 0 } }, se[2][NCLASS] = { { 0 } };
	double set[2] = { 0 }, nn = 0, peak = 0;
	size_t tc = 3 * COV_LIGHTS;
	for (size_t y = box[1]; y < box[3]; y++) /* the full truth's peak, as print_accounting */
		for (size_t x = box[0]; x < box[2]; x++)
			for (int c = 0; c < 3; c++) {
				double t = 0;
				for (int p = 0; p < COV_N_PARTS; p++)
					t += img_px(tparts, x, y)[3 * p + c];
				peak = fmax(peak, t);
			}
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			double a = img_px(&v->alpha, x, y)[0], g = img_px(&sm, x, y)[0];
			int k = foam && foam->data && img_px(foam, x, y)[0] > 0.5f ? FOAM
				: a <= 0.05 ? BACKGROUND : a < 0.95 ? RIM : g > 0.5 ? DIFFUSE : SPECULAR;
			const float *t = img_px(tparts, x, y) + tc, *r = img_px(&ls->part, x, y) + tc;
			float o[3];
			for (int c = 0; c < 3; c++)
				o[c] = (float)(a * img_px(&own, x, y)[c]);
			cnt[k]++;
			nn++;
			tl[k] += lum(t);
			ml[0][k] += lum(r);
			ml[1][k] += lum(o);
			for (int c = 0; c < 3; c++) {
				double d0 = r[c] - t[c], d1 = o[c] - t[c];
				se[0][k] += d0 * d0;
				se[1][k] += d1 * d1;
			}
		}
	set[0] = set[1] = 0;
	for (int k = 0; k < NCLASS; k++)
		set[0] += se[0][k], set[1] += se[1][k];
	printf("\nthe light arc's part by pixel class (view %s: the viewpoint's alpha, relight_smoothness and C'): "
	       "mean luminance per pixel and share of the part's squared error\n\n"
	       "| class | pixels | truth | render | share | alpha C' of the view | share |\n"
	       "| --- | --- | --- | --- | --- | --- | --- |\n", vc->name);
	for (int k = 0; k < NCLASS; k++)
		printf("| %s | %.0f | %.4g | %.4g | %.0f %% | %.4g | %.0f %% |\n", cname[k], cnt[k],
		       cnt[k] ? tl[k] / cnt[k] : 0, cnt[k] ? ml[0][k] / cnt[k] : 0,
		       set[0] > 0 ? 100 * se[0][k] / set[0] : 0, cnt[k] ? ml[1][k] / cnt[k] : 0,
		       set[1] > 0 ? 100 * se[1][k] / set[1] : 0);
	printf("| PSNR (the full truth's peak) | | | %.2f dB | | %.2f dB | |\n",
	       10 * log10(peak * peak / (set[0] / (3 * nn))), 10 * log10(peak * peak / (set[1] / (3 * nn))));
	img_free(&own);
	img_free(&sm);
}

/*
 * --truth-noise (account-spool): the truth's own Monte Carlo noise. The truth
 * is traced again at another seed; the two against each other, over the box,
 * whole and per part (the full truth's peak), give the noise floor of any
 * comparison with it: two independent estimates differ by sqrt(2) times the
 * noise of one, so the truth is that PSNR + 3 dB from its limit, and a
 * noise-free render of the limit no closer to the truth than that.
 */
bool g_truth_noise;

static void print_truth_noise(const struct rnd_model *m, const struct judge_cov *jc, const struct scene *scene,
			      const struct vcase *v, const struct env_map *env, int spp,
			      const struct vt_image *tparts, const struct light_split *ls, const size_t box[4])
{
	struct vt_image t2 = { 0 }, a2 = { 0 };
	uint8_t *label = NULL;
	struct vt_err err = { "" };
	g_truth_seed = 2;
	int rc = judge_truth(m, jc, scene, v, env, spp, &t2, &a2, &label, &err);
	g_truth_seed = 1;
	free(label);
	if (rc) {
		printf("(no truth noise: %s)\n", err.msg);
		return;
	}
	double peak = 0, se[COV_N_PARTS + 1] = { 0 }, n = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++)
			for (int c = 0; c < 3; c++) {
				double t = 0, u = 0;
				for (int p = 0; p < COV_N_PARTS; p++) {
					double a = img_px(tparts, x, y)[3 * p + c], b = img_px(&t2, x, y)[3 * p + c];
					t += a;
					u += b;
					se[p] += (a - b) * (a - b);
				}
				peak = fmax(peak, t);
				se[COV_N_PARTS] += (t - u) * (t - u);
				n++;
			}
	printf("\nthe truth's noise (%d spp, seed 2 against seed 1, the full truth's peak): all %.2f dB", spp,
	       10 * log10(peak * peak / (se[COV_N_PARTS] / n)));
	for (int p = 0; p < COV_N_PARTS; p++)
		printf(", %s %.2f dB", cov_part_name[p], 10 * log10(peak * peak / (se[p] / n)));
	printf(" (a noise-free render of the limit comes within that + 3 dB of the truth at best)\n");
	/* the render against each seed, and the pixels of the largest squared error against seed 1 */
	double sr[2] = { 0, 0 }, top[5] = { 0 };
	size_t tx[5] = { 0 }, ty[5] = { 0 };
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			double d1 = 0;
			for (int c = 0; c < 3; c++) {
				double t = 0, u = 0, r = 0;
				for (int p = 0; p < COV_N_PARTS; p++) {
					t += img_px(tparts, x, y)[3 * p + c];
					u += img_px(&t2, x, y)[3 * p + c];
					r += img_px(&ls->part, x, y)[3 * p + c];
				}
				sr[0] += (r - t) * (r - t);
				sr[1] += (r - u) * (r - u);
				d1 += (r - t) * (r - t);
			}
			for (int j = 0; j < 5; j++)
				if (d1 > top[j]) {
					for (int i = 4; i > j; i--)
						top[i] = top[i - 1], tx[i] = tx[i - 1], ty[i] = ty[i - 1];
					top[j] = d1, tx[j] = x, ty[j] = y;
					break;
				}
		}
	printf("render vs truth seed 1: %.2f dB, vs seed 2: %.2f dB; the 5 pixels of the largest error hold %.0f %% of "
	       "it:", 10 * log10(peak * peak / (sr[0] / n)), 10 * log10(peak * peak / (sr[1] / n)),
	       100 * (top[0] + top[1] + top[2] + top[3] + top[4]) / sr[0]);
	for (int j = 0; j < 5; j++) {
		double t = 0, u = 0, r = 0;
		for (int p = 0; p < COV_N_PARTS; p++)
			for (int c = 0; c < 3; c++) {
				t += img_px(tparts, tx[j], ty[j])[3 * p + c] / 3;
				u += img_px(&t2, tx[j], ty[j])[3 * p + c] / 3;
				r += img_px(&ls->part, tx[j], ty[j])[3 * p + c] / 3;
			}
		printf(" (%zu,%zu) truth %.3g / %.3g render %.3g;", tx[j], ty[j], t, u, r);
	}
	printf("\n");
	img_free(&t2);
	img_free(&a2);
}

/*
 * --sampled-ceiling (account-spool): what the light arc measured of the map.
 * The rig lit the object with 44 small lamps, not with the directions between
 * them, so the light part's truth holds glints and refractions of the map's
 * sources that no light image saw. The sampled map: every texel of the light
 * part given to the cell of its nearest lamp (as seen from the arc's centre,
 * render/coverage.h), each cell's light E_j put on a disc of that lamp's
 * angular radius at its direction (E_j / Omega_disc: the light images'
 * weights of eq. 6, render/relight.h, with each lamp as the rig's lamp), the
 * other parts as they are. Its truth is eq. 6 with exact, noise-free light
 * images and lamps at infinity: the ceiling of a reflectance field sampled at
 * the lamps. Printed: that truth against the ceiling (the light arc's
 * sampling), and the render against it (the fits), all and the light part.
 */
bool g_sampled_ceiling;

/*
 * The sampled ceiling through the renderer's own weights (render/relight.h):
 * the map's light part alone (label COV_LIGHTS) reduced to the lamps by
 * relight_weights with `flags` (RELIGHT_BOX: each texel to its nearest lamp;
 * 0: the tent), lamp j's light E_j = w_j Lrad_j Omega_j put on its disc as
 * above, the truth rendered in it: eq. 6 with exact light images under that
 * quadrature. Prints the light part against the ceiling's and the render's
 * against it.
 */
static void sampled_by_weights(const struct rnd_model *m, const struct judge_cov *jc, const struct scene *scene,
			       const struct vcase *v, const struct vt_image *e0, const uint8_t *label,
			       const struct cov *cv, unsigned flags, int spp, const struct vt_image *tparts,
			       const struct light_split *ls, const size_t box[4])
{
	struct vt_err err = { "" };
	size_t W = e0->width, H = e0->height, n = jc->n;
	struct vt_image lp = { 0 }, sm = { 0 }, t2 = { 0 }, a2 = { 0 };
	struct env_map le;
	bool have_le = false;
	int32_t *light = malloc(n * sizeof(int32_t));
	float *rot = malloc(n * sizeof(float));
	double *w = calloc(3 * n, sizeof(double)), *disc = calloc(n, sizeof(double));
	int rc = !light || !rot || !w || !disc ? vt_errf(&err, -ENOMEM, "no memory") : 0;
	if (!rc)
		rc = img_alloc(&lp, W, H, 3, &err);
	if (!rc)
		rc = img_alloc(&sm, W, H, 3, &err);
	for (size_t i = 0; !rc && i < W * H; i++)
		for (int c = 0; c < 3; c++) {
			float p = e0->data[3 * i + (size_t)c];
			lp.data[3 * i + (size_t)c] = label[i] == COV_LIGHTS ? p : 0;
			sm.data[3 * i + (size_t)c] = label[i] == COV_LIGHTS ? 0 : p;
		}
	if (!rc)
		have_le = !(rc = env_init(&le, &lp, &err));
	for (size_t j = 0; !rc && j < n; j++)
		light[j] = jc->light[j], rot[j] = (float)jc->rot[j];
	struct pca_model pm = { .n_images = (uint32_t)n, .light = light, .rotation_deg = rot };
	if (!rc)
		rc = relight_weights(&m->rig, &pm, v->tt, &le, v->tt, flags, w, &err);
	for (int pass = 0; !rc && pass < 2; pass++)
		for (size_t y = 0; y < H; y++) {
			double po = ((double)y + 0.5) / (double)H * VT_PI, sp = sin(po), cp = cos(po);
			double dom = (2 * VT_PI / (double)W) * (VT_PI / (double)H) * sp;
			for (size_t x = 0; x < W; x++) {
				double az = ((double)x + 0.5) / (double)W * 2 * VT_PI - VT_PI;
				struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
				for (size_t j = 0; j < cv->n_lights && j < n; j++) {
					const struct rig_light *lt = &m->rig.light[jc->light[j]];
					double sr = fmin(1, lt->radius_mm / lt->distance_mm);
					double r = fmax(asin(sr), 0.75 * VT_PI / (double)H);
					double om = 2 * VT_PI * (1 - sqrt(1 - sr * sr));
					if (v3_dot(d, cv->light[j]) < cos(r))
						continue;
					if (!pass)
						disc[j] += dom;
					else
						for (int c = 0; c < 3; c++)
							img_px(&sm, x, y)[c] += (float)(disc[j] > 0 ? w[3 * j + (size_t)c] *
											      lt->radiance[c] * om / disc[j] : 0);
				}
			}
		}
	if (!rc) {
		struct truth_render_opts to = { .spp = spp, .seed = g_truth_seed, .threads = 0,
						.cosine_only = g_truth_cosine_only };
		rc = truth_render_parts(&v->cam, scene, v->tt, &sm, label, COV_N_PARTS, &to, &t2, &a2, &err);
	}
	if (rc) {
		printf("(no sampled ceiling by weights: %s)\n", err.msg);
	} else {
		double peak = 0, se[2] = { 0, 0 }, nn = 0, ml[2] = { 0, 0 };
		for (size_t y = box[1]; y < box[3]; y++)
			for (size_t x = box[0]; x < box[2]; x++)
				for (int c = 0; c < 3; c++) {
					double t = 0;
					for (int p = 0; p < COV_N_PARTS; p++)
						t += img_px(tparts, x, y)[3 * p + c];
					peak = fmax(peak, t);
					double tl = img_px(tparts, x, y)[3 * COV_LIGHTS + c], sl = img_px(&t2, x, y)[3 * COV_LIGHTS + c];
					double rl = img_px(&ls->part, x, y)[3 * COV_LIGHTS + c];
					se[0] += (sl - tl) * (sl - tl);
					se[1] += (rl - sl) * (rl - sl);
					ml[0] += tl;
					ml[1] += sl;
					nn++;
				}
		printf("eq. 6 by the renderer's weights, %s: the light part's sampled ceiling vs ceiling %.2f dB, render vs "
		       "it %.2f dB; mean %.4g (ceiling %.4g)\n", flags & RELIGHT_BOX ? "box" : "tent",
		       10 * log10(peak * peak / (se[0] / nn)), 10 * log10(peak * peak / (se[1] / nn)), ml[1] / nn,
		       ml[0] / nn);
	}
	if (have_le)
		env_free(&le);
	img_free(&lp);
	img_free(&sm);
	img_free(&t2);
	img_free(&a2);
	free(light);
	free(rot);
	free(w);
	free(disc);
}

static void print_sampled_ceiling(const struct rnd_model *m, const struct judge_cov *jc, const struct scene *scene,
				  const struct vcase *v, const struct env_map *env, int spp,
				  const struct vt_image *tparts, const struct light_split *ls, const size_t box[4])
{
	struct vt_err err = { "" };
	const struct vt_image *e0 = &env->level[0];
	size_t W = e0->width, H = e0->height;
	struct cov cv;
	struct vt_image sm = { 0 }, t2 = { 0 }, a2 = { 0 };
	uint8_t *label = malloc(W * H);
	double *cell = calloc(3 * (jc->n ? jc->n : 1), sizeof(double)), *disc = calloc(jc->n ? jc->n : 1, sizeof(double));
	int32_t *near = malloc(W * H * sizeof(int32_t));
	int rc = !label || !cell || !disc || !near ? vt_errf(&err, -ENOMEM, "no memory") : 0;
	bool have_cov = false;
	if (!rc)
		have_cov = !(rc = cov_init(&m->rig, v->tt, NULL, jc->light, jc->rot, jc->n, &cv, &err));
	if (!rc) {
		cov_label_map(&cv, W, H, label);
		rc = img_alloc(&sm, W, H, 3, &err);
	}
	for (size_t y = 0; !rc && y < H; y++) {
		double po = ((double)y + 0.5) / (double)H * VT_PI, sp = sin(po), cp = cos(po);
		double dom = (2 * VT_PI / (double)W) * (VT_PI / (double)H) * sp;
		for (size_t x = 0; x < W; x++) {
			double az = ((double)x + 0.5) / (double)W * 2 * VT_PI - VT_PI;
			struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
			size_t i = y * W + x;
			near[i] = -1;
			const float *p = img_px(e0, x, y);
			if (label[i] != COV_LIGHTS) {
				memcpy(img_px(&sm, x, y), p, 3 * sizeof(float));
				continue;
			}
			double best = -2;
			for (size_t j = 0; j < cv.n_lights; j++)
				if (v3_dot(d, cv.light[j]) > best)
					best = v3_dot(d, cv.light[j]), near[i] = (int32_t)j;
			for (int c = 0; c < 3; c++)
				cell[3 * near[i] + c] += p[c] * dom;
		}
	}
	/* each lamp's disc (its texels' solid angle, so the cell's light is kept) */
	for (int pass = 0; !rc && pass < 2; pass++)
		for (size_t y = 0; y < H; y++) {
			double po = ((double)y + 0.5) / (double)H * VT_PI, sp = sin(po), cp = cos(po);
			double dom = (2 * VT_PI / (double)W) * (VT_PI / (double)H) * sp;
			for (size_t x = 0; x < W; x++) {
				double az = ((double)x + 0.5) / (double)W * 2 * VT_PI - VT_PI;
				struct vec3 d = v3(sp * cos(az), sp * sin(az), cp);
				for (size_t j = 0; j < cv.n_lights; j++) {
					const struct rig_light *lt = &m->rig.light[jc->light[j]];
					/* at least a texel's half-diagonal, so every disc holds a texel */
					double r = fmax(asin(fmin(1, lt->radius_mm / lt->distance_mm)), 0.75 * VT_PI / (double)H);
					if (v3_dot(d, cv.light[j]) < cos(r))
						continue;
					if (!pass)
						disc[j] += dom;
					else
						for (int c = 0; c < 3; c++)
							img_px(&sm, x, y)[c] += (float)(disc[j] > 0 ? cell[3 * j + c] / disc[j] : 0);
				}
			}
		}
	for (int q = 0; !rc && q < 2; q++)
		sampled_by_weights(m, jc, scene, v, e0, label, &cv, q ? 0 : RELIGHT_BOX, spp, tparts, ls, box);
	if (have_cov)
		cov_free(&cv);
	if (!rc) {
		struct truth_render_opts to = { .spp = spp, .seed = g_truth_seed, .threads = 0,
						.cosine_only = g_truth_cosine_only };
		rc = truth_render_parts(&v->cam, scene, v->tt, &sm, label, COV_N_PARTS, &to, &t2, &a2, &err);
	}
	if (rc) {
		printf("(no sampled ceiling: %s)\n", err.msg);
	} else {
		/* over the box, the full truth's peak: sampled vs ceiling, render vs sampled; all and lights */
		double peak = 0, se[2][2] = { { 0 } }, n = 0, ml[3] = { 0, 0, 0 };
		for (size_t y = box[1]; y < box[3]; y++)
			for (size_t x = box[0]; x < box[2]; x++)
				for (int c = 0; c < 3; c++) {
					double t = 0, cl = 0, sa = 0, r = 0;
					for (int p = 0; p < COV_N_PARTS; p++) {
						t += img_px(tparts, x, y)[3 * p + c];
						if (!(jc->covered & (1u << p)))
							continue;
						cl += img_px(tparts, x, y)[3 * p + c];
						sa += img_px(&t2, x, y)[3 * p + c];
						r += img_px(&ls->part, x, y)[3 * p + c];
					}
					peak = fmax(peak, t);
					double tl = img_px(tparts, x, y)[3 * COV_LIGHTS + c], sl = img_px(&t2, x, y)[3 * COV_LIGHTS + c];
					double rl = img_px(&ls->part, x, y)[3 * COV_LIGHTS + c];
					se[0][0] += (sa - cl) * (sa - cl);
					se[0][1] += (r - sa) * (r - sa);
					se[1][0] += (sl - tl) * (sl - tl);
					se[1][1] += (rl - sl) * (rl - sl);
					ml[0] += tl;
					ml[1] += sl;
					ml[2] += rl;
					n++;
				}
		printf("\nthe light arc's sampling (the map's light part on its lamps, %zu; the full truth's peak): "
		       "sampled ceiling vs ceiling %.2f dB (light part %.2f dB), render vs sampled ceiling %.2f dB "
		       "(light part %.2f dB); the light part's mean: ceiling %.4g, sampled %.4g, render %.4g\n",
		       jc->n,
		       10 * log10(peak * peak / (se[0][0] / n)), 10 * log10(peak * peak / (se[1][0] / n)),
		       10 * log10(peak * peak / (se[0][1] / n)), 10 * log10(peak * peak / (se[1][1] / n)), ml[0] / n,
		       ml[1] / n, ml[2] / n);
	}
	img_free(&sm);
	img_free(&t2);
	img_free(&a2);
	free(label);
	free(cell);
	free(disc);
	free(near);
}

/*
 * The light-accounting table (print_accounting) of one view of an existing
 * spool with its hull, e.g. the demo's scan (tests/demo.sh): bench_render
 * --account-spool SPOOL [--scene beer] [--env NAME] [--views i] (i of
 * judge_views(), default 0: the captured p0 c0). NAME: a probe or a formula map.
 */
int account_spool(const char *spool, const char *sc, const char *env_name, const char *view_list,
			 int spp)
{
	struct vt_err err = { "" };
	struct rnd_model m;
	struct scene *scene = NULL;
	struct judge_cov jc;
	struct env_map env;
	struct plan plan;
	char path[1024];
	if (rnd_model_load(spool, &m, &err)) {
		printf("FAIL bench_render: %s\n", err.msg);
		return 1;
	}
	m.no_extrapolation = no_extrapolation;
	m.no_exit_points = no_exit_points;
	snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", sc);
	int rc = scene_load(path, &scene, &err);
	if (!rc)
		rc = judge_cov_of(spool, &m, &jc, &err);
	if (!rc)
		rc = plan_load(sl_path(spool, SL_PLAN, path, sizeof(path)), &plan, &err);
	if (!rc)
		rc = judge_env_load(env_name, &env, &err);
	if (rc) {
		printf("FAIL bench_render: %s\n", err.msg);
		rnd_model_free(&m);
		scene_free(scene);
		return 1;
	}
	struct vcase vc[JUDGE_VIEWS];
	size_t w = m.view[0].alpha.width, h = m.view[0].alpha.height;
	size_t nv = judge_views(&m.rig, plan.positions, plan.step_deg, w, h, vc);
	size_t k = view_list ? strtoul(view_list, NULL, 10) : 0;
	if (k >= nv)
		k = 0;
	struct vt_image tparts = { 0 }, talpha = { 0 }, foam = { 0 };
	struct light_split ls;
	uint8_t *label = NULL;
	size_t box[4];
	memset(&ls, 0, sizeof(ls));
	rc = judge_truth(&m, &jc, scene, &vc[k], &env, spp, &tparts, &talpha, &label, &err);
	if (!rc && !object_box(&talpha, box))
		rc = vt_errf(&err, -VT_ERANGE, "the object is outside view %s", vc[k].name);
	if (!rc)
		rc = render_parts(&m, &env.level[0], label, &vc[k].cam, vc[k].tt, &ls, &err);
	if (!rc) {
		char vn[96];
		double fl[3];
		bool has_foam = foam_mask(scene, &vc[k].cam, vc[k].tt, &env.level[0], &talpha, &foam);
		snprintf(vn, sizeof(vn), "%s %s", vc[k].kind, vc[k].name);
		printf("light accounting of %s (%zu viewpoints, %zux%zu) in %s, %s view %s (render/coverage.h "
		       "parts of the map, as seen from the light arc's centre; means of luminance over the object "
		       "box; PSNR with the full truth's peak)\n\n",
		       spool, m.n_views, w, h, env_name, vc[k].kind, vc[k].name);
		printf("| scene | view | environment | part | truth (share) | render | alpha C'' back | "
		       "alpha C'' bottom | alpha C' | (1 - alpha) map | render / truth | PSNR dB | "
		       "foam: truth (share) | foam: render |\n"
		       "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
		print_accounting(stdout, sc, vn, env_name, &tparts, &ls, box, has_foam ? &foam : NULL, jc.covered, fl);
		print_lights_classes(&m, &vc[k], &env.level[0], label, &tparts, &ls, box, has_foam ? &foam : NULL);
		if (g_truth_noise)
			print_truth_noise(&m, &jc, scene, &vc[k], &env, spp, &tparts, &ls, box);
		if (g_sampled_ceiling)
			print_sampled_ceiling(&m, &jc, scene, &vc[k], &env, spp, &tparts, &ls, box);
		const char *dump = getenv("BENCH_ACCOUNT_DUMP");
		FILE *df = dump ? fopen(dump, "w") : NULL;
		for (size_t y = box[1]; df && y < box[3]; y++) /* x y alpha foam, per part: truth render */
			for (size_t x = box[0]; x < box[2]; x++) {
				fprintf(df, "%zu %zu %.4f %d", x, y, img_px(&talpha, x, y)[0],
					has_foam && img_px(&foam, x, y)[0] > 0.5f);
				for (int p = 0; p < COV_N_PARTS; p++)
					fprintf(df, " %.5g %.5g", lum(img_px(&tparts, x, y) + 3 * p),
						lum(img_px(&ls.part, x, y) + 3 * p));
				fprintf(df, "\n");
			}
		if (df)
			fclose(df);
	} else {
		printf("FAIL bench_render: %s\n", err.msg);
	}
	light_split_free(&ls);
	img_free(&tparts);
	img_free(&talpha);
	img_free(&foam);
	free(label);
	env_free(&env);
	rnd_model_free(&m);
	scene_free(scene);
	return rc ? 1 : 0;
}
