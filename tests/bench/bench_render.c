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
 *                            [--env-back all|i,j,...] [--env-bottom all|i,j,...]
 *                            [--no-footprint-floor] [--no-extrapolation] [--truth-cosine-only] [--no-rim-lobes] [--all-scenes] [--env a,b,...]
 *                            [--views i,j,...] [--judge | --no-judge] [--plan FILE]
 *                            [--judge-views] [--no-depth-refine]
 *   build/bench/bench_render --account-spool SPOOL [--scene S] [--env NAME] [--views i]
 *                            [--truth-noise] [--sampled-ceiling]
 *
 * The default run ends with the judge (issue 14; judge_all() below; --judge
 * alone runs only it, --no-judge leaves it out, a diagnostic run with --diag,
 * --env or --views never runs it): scenes beer, glass-sphere, wine-glass and
 * mug in every probe of .cache/probes and the formula maps of tests/sim/envgen.h,
 * at 6 captured and 8 novel views (judge_views()), against the full truth and
 * the coverage ceiling; --quick: beer only at 80x60, 4 positions, 16 spp.
 * --plan FILE: the spools' plan (default etc/plans/demo.json; the turntable,
 * rotations and monitors are set as above).
 * --account-spool: the light-accounting table of one view (judge_views() index)
 * of an existing spool with its hull, such as the demo's scan (tests/demo.sh).
 * --truth-noise, --sampled-ceiling (account-spool): print_truth_noise(),
 * print_sampled_ceiling() below.
 * --env white (account-spool and --diag): a uniform map of 1, each part's
 * energy apart from where the lobes point.
 *
 * Spools are built once by tests/integration/render_spool.sh (scansim
 * capture-set + scanfit; the demo plan, 12 positions unless --positions, with
 * the paper's 11 light-arc rotations unless --rotations says otherwise; 160x120 captures unless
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
 * --env-back LIST, --env-bottom LIST ("all" or "0,4,5"): the cameras that
 * sweep each monitor in the spools (default 0,4,5 and 4,5 as the demo plan;
 * the envmatte cameras are their union; spools named ...-bottom-back<cams>-
 * bottom<cams> unless the default), e.g. --env-back all: every camera's matte.
 * --paper-envmatte emulates the paper's §5.3 plan on those spools (the lower
 * camera against the back monitor, the two upper ones against the bottom
 * monitor only): the back mattes of cameras 4 and 5 are dropped after loading.
 * Truth is tests/sim truth_render() (what `scansim truth-render` runs) of the
 * same camera. The mask: the bounding box of the object's true coverage
 * (truth_render's alpha > 0), padded by 2 px; PSNR and SSIM are lib/metrics.h
 * (DESIGN §9), as scansim compare and the demo use.
 * --diag adds the light accounting (issue 14), per scene x environment x
 * view: the map is cut into the parts the rig samples (render/coverage.h:
 * the back monitor's solid angle, the bottom monitor's, the light arc's
 * cells Omega_l, and "none", seen from the light arc's centre at the view's
 * turntable angle); the truth is split by them in one trace
 * (truth_render_parts: the same paths, so the parts sum to the truth), the
 * model is rendered in the map masked to each part (exact: the renderer is
 * linear in the map) with its terms kept apart (rnd_opts.term_out: alpha C''
 * of the back and of the bottom mattes, alpha C', (1 - alpha) map). One row
 * per part and for "covered" (the parts the model has) and "all": the
 * truth's mean luminance over the box and its share, the render's and each
 * term's, render / truth, the PSNR of the render's part against the truth's
 * (the full truth's peak, so parts compare); on the beer's foam (pixels
 * whose refracted centre ray ends on it) truth and render, and at the end
 * a foam table (truth, ceiling, render; ok within 10 % of the ceiling). Then the
 * coverage ceiling: the truth limited to the covered parts against the
 * truth, and the render against the ceiling and the truth; then the back,
 * bottom and covered parts by pixel class of the truth's alpha (print_classes).
 * With --diag, 6 captured views and 2 novel ones (indices 0-5, 6-7);
 * --views i,j,... keeps those, --env a,b,... takes any probes of
 * .cache/probes, the formula maps and white (default park, studio, sunset). The beer's table: bench_render --scene beer --diag --env
 * park,night,studio --views 0,6.
 * --truth-cosine-only: the judge's truth as before the map's light samples
 * (tests/sim/trace.c nee_env: diffuse vertices reach the map by their cosine
 * rays alone), to see what they change.
 * --no-extrapolation renders C' without the Lambertian extrapolation of the
 * directions no light cell holds (render/relight.h relight_smoothness);
 * --no-rim-lobes without the rim pixels' C'' lent by their neighbours
 * (rnd_opts.no_rim_lobes).
 * --judge-views (with --judge): the error budget per judged view over the
 * maps (judge_vb_add: the squared error against the ceiling by part of the
 * map and by pixel class, the foam by part); --judge --env a,b: the judge in
 * those maps only; $VT_JUDGE_SAVE (judge_save): the views as PNGs.
 * --no-depth-refine shades at the hull's first hit (render/depth_refine.h).
 * --no-footprint-floor renders the lobes as fitted,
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
#include "render/coverage.h"
#include "render/hullio.h"
#include "render/relight.h"
#include "render/render.h"
#include "tests/sim/envgen.h"
#include "tests/sim/scene.h"
#include "tests/sim/trace.h"
#include "tests/sim/transport.h"
#include "tests/sim/truth.h"

#define DEG (VT_PI / 180)

/* --no-extrapolation: C' without the Lambertian extrapolation (render/relight.h), for before/after */
static bool no_extrapolation;
/* --no-rim-lobes: rim pixels without their neighbour's C'' (rnd_opts.no_rim_lobes) */
static bool no_rim_lobes;
/* --no-depth-refine: shade at the hull's first hit (rnd_opts.no_depth_refine) */
static bool no_depth_refine;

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

/* ---- light accounting (--diag) ------------------------------------------ */

/* Max of the truth's channels over the mask: the peak every part's PSNR uses. */
static double box_peak(const struct vt_image *truth, const size_t box[4])
{
	double pk = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++)
			for (int c = 0; c < 3; c++)
				pk = fmax(pk, img_px(truth, x, y)[c]);
	return pk;
}

/*
 * PSNR (DESIGN §9) of channels ra.. of a against tb.. of b over the box (and
 * where sel is non-NULL, its pixels > 0.5), with a given peak.
 */
static double psnr_peak(const struct vt_image *a, size_t ra, const struct vt_image *b, size_t tb,
			const size_t box[4], const struct vt_image *sel, double peak)
{
	double se = 0;
	size_t n = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			if (sel && img_px(sel, x, y)[0] <= 0.5f)
				continue;
			for (int c = 0; c < 3; c++) {
				double d = (double)img_px(a, x, y)[ra + c] - (double)img_px(b, x, y)[tb + c];
				se += d * d;
			}
			n += 3;
		}
	if (!n || !(peak > 0))
		return NAN;
	return se > 0 ? 10 * log10(peak * peak / (se / (double)n)) : INFINITY;
}

/* Mean luminance of channels c0.. over the box (and sel's pixels > 0.5 if given). */
static double mean_lum(const struct vt_image *im, size_t c0, const size_t box[4],
		       const struct vt_image *sel)
{
	double s = 0;
	size_t n = 0;
	for (size_t y = box[1]; y < box[3]; y++)
		for (size_t x = box[0]; x < box[2]; x++) {
			if (sel && img_px(sel, x, y)[0] <= 0.5f)
				continue;
			s += lum(img_px(im, x, y) + c0);
			n++;
		}
	return n ? s / (double)n : NAN;
}

/*
 * The foam's pixels (beer): fully covered (true alpha >= 0.999) and the
 * pixel's centre ray, refracted at every smooth interface, ends on the scene
 * object named "foam". False (no mask) when the scene has none.
 */
static bool foam_mask(const struct scene *scene, const struct rig_camera *cam, double tt,
		      const struct vt_image *env, const struct vt_image *talpha,
		      struct vt_image *mask)
{
	int foam = -1;
	for (size_t i = 0; i < scene->n_objects; i++)
		if (!strcmp(scene->obj[i].name, "foam"))
			foam = (int)i;
	if (foam < 0)
		return false;
	struct trace_setup ts = { .scene = scene, .turntable_deg = tt, .envmap = env };
	struct trace_world *w = NULL;
	if (trace_world_new(&ts, &w, NULL) || img_alloc(mask, cam->width, cam->height, 1, NULL)) {
		trace_world_free(w);
		return false;
	}
	size_t n = 0;
	for (size_t y = 0; y < cam->height; y++)
		for (size_t x = 0; x < cam->width; x++) {
			struct vec3 o, d;
			struct trace_vertex tv[16];
			if (img_px(talpha, x, y)[0] < 0.999f)
				continue;
			rig_camera_ray(cam, (double)x + 0.5, (double)y + 0.5, &o, &d);
			int nv = trace_path(w, o, d, 0, tv, 16);
			for (int i = 0; i < nv; i++)
				if (tv[i].object == foam) {
					img_px(mask, x, y)[0] = 1;
					n++;
					break;
				}
		}
	trace_world_free(w);
	if (!n)
		img_free(mask);
	return n > 0;
}

/* The render split by part: RND_N_OUT terms x COV_N_PARTS parts, and their sums. */
struct light_split {
	struct vt_image term[COV_N_PARTS];      /* W x H x 3 RND_N_OUT: rnd_opts.term_out */
	struct vt_image part;                   /* W x H x 3 COV_N_PARTS: the render per part */
};

static void light_split_free(struct light_split *ls)
{
	for (int p = 0; p < COV_N_PARTS; p++)
		img_free(&ls->term[p]);
	img_free(&ls->part);
}

/* Render the model in env masked to each part (exact: the renderer is linear in the map). */
static int render_parts(struct rnd_model *m, const struct vt_image *env0, const uint8_t *label,
			const struct rig_camera *cam, double tt, struct light_split *ls,
			struct vt_err *err)
{
	int rc = img_alloc(&ls->part, cam->width, cam->height, 3 * COV_N_PARTS, err);
	for (int p = 0; p < COV_N_PARTS && !rc; p++) {
		struct vt_image masked = { 0 }, out = { 0 };
		struct env_map em;
		struct rnd_opts o;
		rnd_opts_default(&o);
		o.no_rim_lobes = no_rim_lobes;
		o.no_depth_refine = no_depth_refine;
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
static int sum_parts(const struct vt_image *im, unsigned parts, struct vt_image *out)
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
static void print_accounting(FILE *f, const char *sc, const char *view, const char *envn,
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
static void print_classes(FILE *f, const char *sc, const char *view, const char *envn,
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
static void print_speckle(FILE *f, const char *sc, const char *vn, const char *envn,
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

/* ---- judge on every environment (issue 14): every probe and formula maps, four scenes ---- */

/*
 * The bench spool of a scene (tests/integration/render_spool.sh builds it once
 * and later runs reuse it): its name carries what its captures depend on, the
 * size, positions, rotations, bottom sweeps, the simulator's version and a hash
 * of its plan (etc/plans/demo.json or --plan FILE: the sweeps, exposures and
 * backdrops a spool was taken with), so that a changed plan never reuses
 * another plan's spool.
 */
static const char *bench_plan = "etc/plans/demo.json"; /* --plan FILE */
/* --env-back, --env-bottom: the cameras (bit c: rig camera c) sweeping each monitor in the spools */
#define EM_BACK_DEFAULT 0x31u /* 0, 4, 5 */
#define EM_BOTTOM_DEFAULT 0x30u /* 4, 5 */
static unsigned g_em_back = EM_BACK_DEFAULT, g_em_bottom = EM_BOTTOM_DEFAULT;

/* A camera set as a JSON list "[0, 4, 5]" (json) and as digits "045" (tag). */
static void em_list(unsigned set, char *json, size_t nj, char *tag, size_t nt)
{
	size_t j = 0, t = 0;
	j += (size_t)snprintf(json + j, nj - j, "[");
	for (int c = 0; c < PLAN_MAX_CAMERAS; c++)
		if (set & (1u << c)) {
			j += (size_t)snprintf(json + j, j < nj ? nj - j : 0, "%s%d", j > 1 ? ", " : "", c);
			t += (size_t)snprintf(tag + t, t < nt ? nt - t : 0, "%d", c);
		}
	snprintf(json + j, j < nj ? nj - j : 0, "]");
	if (!t && nt)
		tag[0] = 0;
}

/* --env-back / --env-bottom LIST: "all" (the six cameras) or camera indices "0,4,5" (0-5). */
static int em_parse(const char *opt, const char *s, unsigned *set)
{
	if (!strcmp(s, "all")) {
		*set = 0x3f;
		return 0;
	}
	*set = 0;
	for (const char *p = s; *p;) {
		if (*p < '0' || *p > '5' || (p[1] && p[1] != ',') || (p[1] == ',' && !p[2])) {
			fprintf(stderr, "bench_render: %s %s: \"all\" or camera indices 0-5 separated by commas\n",
				opt, s);
			return -1;
		}
		*set |= 1u << (*p - '0');
		p += p[1] ? 2 : 1;
	}
	if (!*set) {
		fprintf(stderr, "bench_render: %s: no camera\n", opt);
		return -1;
	}
	return 0;
}

static void bench_spool(const char *build, const char *sc, size_t w, size_t h, size_t positions,
			size_t rotations, bool bottom, char *spool, size_t ns, char *cmd, size_t nc)
{
	uint32_t hash = 2166136261u; /* FNV-1a of the plan's bytes */
	FILE *f = fopen(bench_plan, "rb");
	for (int c; f && (c = fgetc(f)) != EOF;)
		hash = (hash ^ (uint32_t)c) * 16777619u;
	if (f)
		fclose(f);
	/* the monitors' cameras: today's (0, 4, 5 / 4, 5) keep the name "-bottom", others say theirs */
	char jb[64], ju[64], tb[20], tu[20], em[96] = "", mon[160] = "";
	em_list(g_em_back, jb, sizeof(jb), tb, sizeof(tb));
	em_list(g_em_bottom, ju, sizeof(ju), tu, sizeof(tu));
	if (bottom && (g_em_back != EM_BACK_DEFAULT || g_em_bottom != EM_BOTTOM_DEFAULT))
		snprintf(em, sizeof(em), "-back%s-bottom%s", tb, tu);
	if (bottom)
		snprintf(mon, sizeof(mon), " --env-monitors '{\"back\": %s, \"bottom\": %s}'", jb, ju);
	snprintf(spool, ns, "%s/bench/render-spools/%s-%zux%zu-%zu-r%zu%s%s-sim%d-plan%08x", build, sc, w, h,
		 positions, rotations, bottom ? "-bottom" : "", em, TR_VERSION, (unsigned)hash);
	snprintf(cmd, nc,
		 "sh tests/integration/render_spool.sh --out %s --scene %s --size %zux%zu "
		 "--positions %zu --step %g --rotations %zu --cache %s/bench/render-spools/cache --plan '%s'%s",
		 spool, sc, w, h, positions, 360.0 / (double)positions, rotations, build, bench_plan, mon);
}

/*
 * A camera at t along the way from rig camera a to b (t = 0.5: half-way; 1.5,
 * 2: past b, extrapolated): centre interpolated, aimed at the point of a's
 * axis nearest to b's (where both look), intrinsics of a at w x h.
 */
static struct rig_camera pose_lerp(const struct rig *rig, int a, int b, double t, size_t w, size_t h)
{
	const struct rig_camera *ca = &rig->cam[a], *cb = &rig->cam[b];
	struct rig_camera c = *ca;
	rig_camera_resize(&c, w, h, NULL);
	struct vec3 fa = v3(ca->R.m[2][0], ca->R.m[2][1], ca->R.m[2][2]);
	struct vec3 fb = v3(cb->R.m[2][0], cb->R.m[2][1], cb->R.m[2][2]);
	struct vec3 ctr = v3_add(ca->center, v3_scale(v3_sub(cb->center, ca->center), t));
	/* nearest point of a's axis to b's: s minimising |ca + s fa - (cb + r fb)| */
	struct vec3 d0 = v3_sub(ca->center, cb->center);
	double A = v3_dot(fa, fb), D = v3_dot(fa, d0), E = v3_dot(fb, d0), den = 1 - A * A;
	struct vec3 f;
	if (den > 1e-9) {
		double s = (A * E - D) / den;
		f = v3_norm(v3_sub(v3_add(ca->center, v3_scale(fa, s)), ctr));
	} else {
		f = v3_norm(v3_add(fa, v3_scale(v3_sub(fb, fa), t)));
	}
	struct vec3 r = v3_norm(v3_cross(f, v3(0, 0, 1)));
	struct vec3 dn = v3_cross(f, r);
	c.center = ctr;
	c.R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	return c;
}

#define JUDGE_CAPTURED 6
#define JUDGE_NOVEL 8
#define JUDGE_VIEWS (JUDGE_CAPTURED + JUDGE_NOVEL)

/*
 * The judged views of a scan of `positions` turntable positions (step deg
 * apart): 6 at the exact poses of captured viewpoints (one per camera, spread
 * over the positions), 4 novel ones between cameras in elevation at captured
 * turntable angles (c0/c1, c2/c3, c4/c5, and half a camera step above the top
 * camera c5) and 4 between turntable positions (c1, c3, c5, and a full camera
 * step above c5, each half a step past a position). Lab frame, w x h.
 */
static size_t judge_views(const struct rig *rig, size_t positions, double step, size_t w, size_t h,
			  struct vcase *vc)
{
	size_t n = 0, P = positions;
	for (int k = 0; k < JUDGE_CAPTURED; k++) {
		size_t p = (size_t)k * P / JUDGE_CAPTURED;
		int cam = k % (int)rig->n_cameras;
		vc[n].kind = "captured";
		snprintf(vc[n].name, sizeof(vc[n].name), "p%zu c%d", p, cam);
		vc[n].cam = rig->cam[cam];
		rig_camera_resize(&vc[n].cam, w, h, NULL);
		vc[n++].tt = (double)p * step;
	}
	/* elevation: (a, b, t) from camera a towards b; the last is above the top camera */
	static const struct { int a, b; double t; const char *what; } el[4] = {
		{ 0, 1, 0.5, "c0/c1" }, { 2, 3, 0.5, "c2/c3" }, { 4, 5, 0.5, "c4/c5" },
		{ 4, 5, 1.5, "c5 + half a step" } };
	static const struct { int a, b; double t; const char *what; } tt[4] = {
		{ 0, 1, 1.0, "c1" }, { 2, 3, 1.0, "c3" }, { 4, 5, 1.0, "c5" },
		{ 4, 5, 2.0, "c5 + a step" } };
	for (int k = 0; k < 4; k++) {
		size_t p = (size_t)k * P / 4;
		vc[n].kind = "novel";
		snprintf(vc[n].name, sizeof(vc[n].name), "%s at p%zu", el[k].what, p);
		vc[n].cam = pose_lerp(rig, el[k].a, el[k].b, el[k].t, w, h);
		vc[n++].tt = (double)p * step;
	}
	for (int k = 0; k < 4; k++) {
		double t = ((double)((size_t)k * P / 4) + 0.5) * step;
		vc[n].kind = "novel";
		snprintf(vc[n].name, sizeof(vc[n].name), "%s at %.1f deg", tt[k].what, t);
		vc[n].cam = pose_lerp(rig, tt[k].a, tt[k].b, tt[k].t, w, h);
		vc[n++].tt = t;
	}
	return n;
}

#define JUDGE_MAX_ENVS 40


struct judge_env {
	char name[64];
	struct env_map env;
};

/*
 * A map by name: a formula map of tests/sim/envgen.h ("sun-sky", "bands",
 * 512 x 256 like the probes) or .cache/probes/NAME.exr.
 */
static int judge_env_load(const char *name, struct env_map *env, struct vt_err *err)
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
static const char *g_judge_env_only; /* --judge --env a,b: those maps only */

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

/* The parts of the map the model samples (render/coverage.h), and the lights its plan lit. */
struct judge_cov {
	unsigned covered;
	size_t n;
	int light[PLAN_MAX_LIGHTS * PLAN_MAX_ROTATIONS];
	double rot[PLAN_MAX_LIGHTS * PLAN_MAX_ROTATIONS];
};

static int judge_cov_of(const char *spool, const struct rnd_model *m, struct judge_cov *jc,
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
static bool g_truth_cosine_only;
/* the truth's seed (--truth-noise renders it again at seed 2) */
static uint64_t g_truth_seed = 1;

static int judge_truth(const struct rnd_model *m, const struct judge_cov *jc, const struct scene *scene,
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
 * --judge-views: the error budget per judged view, summed over the maps: the
 * render's squared error against the ceiling over the box, normalised by the
 * ceiling's peak squared (what PSNR reads), split by part of the map (each
 * part of the render, rnd_opts.term_out's renders in the masked map, against
 * the truth's part; "none" against 0, as the ceiling has none) and by pixel
 * class of the truth's alpha (0, edge, the foam, other 1). The parts' errors
 * do not sum to the whole (cross terms); they say where it lies.
 */
static bool g_judge_views;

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
 * preview DIR/SCENE-VIEW.png (to look at, not judged).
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
				rnd_opts_default(&o);
				o.no_rim_lobes = no_rim_lobes;
				o.no_depth_refine = no_depth_refine;
				if (!rnd_render(&m, &je[e].env, &vc[k].cam, vc[k].tt, &o, &out, NULL, &st, &err)) {
					struct metrics ct, rcm = { .psnr_db = NAN }, rt;
					struct judge_acc *ja = &acc[e][!strcmp(vc[k].kind, "novel")];
					if (!metrics_compare(&ceil, &truth, &mask, &ct) &&
					    !metrics_compare(&out, &ceil, &mask, &rcm) &&
					    !metrics_compare(&out, &truth, &mask, &rt))
						judge_add(ja, ct.psnr_db, rcm.psnr_db, rt.psnr_db);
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
						if (se ? !strcmp(se, je[e].name) : e == 0)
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
 * The judge (bench_render's default run; --judge alone; BENCH_QUICK: --quick):
 * scenes beer, glass-sphere, wine-glass and mug (quick: beer) in every probe of
 * .cache/probes and the formula maps of tests/sim/envgen.h, at the views of
 * judge_views(); tables per scene x environment (captured and novel means of
 * ceiling vs truth, render vs ceiling, render vs truth; "rig" where the
 * ceiling itself is below 30 dB), per environment over the scenes, per scene,
 * and the overall means.
 */
static int judge_all(const char *build, bool quick, size_t w, size_t h, size_t positions,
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
				       "captured and for the novel views\n\n| scene | environment | truth: captured / "
				       "novel | ceiling | render | render / truth: captured / novel | worst view | |\n"
				       "| --- | --- | --- | --- | --- | --- | --- | --- |\n");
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
			printf("| %s | %s | %.4g / %.4g | %.4g / %.4g | %.4g / %.4g | %.3f / %.3f | %.2f .. %.2f | %s |\n",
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
static bool g_truth_noise;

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
static bool g_sampled_ceiling;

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
static int account_spool(const char *spool, const char *sc, const char *env_name, const char *view_list,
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

static const char usage[] =
	"usage: bench_render [--quick] [--size WxH] [--positions N] [--rotations N]\n"
	"                    [--scene NAME] [--diag] [--no-bottom-sweeps] [--paper-envmatte]\n"
	"                    [--env-back all|i,j,...] [--env-bottom all|i,j,...]\n"
	"                    [--no-footprint-floor] [--no-extrapolation] [--no-rim-lobes] [--no-depth-refine]\n"
	"                    [--judge-views]\n"
	"                    [--all-scenes] [--env a,b,...] [--views i,j,...]\n"
	"                    [--judge | --no-judge] [--plan FILE]\n"
	"       bench_render --account-spool SPOOL [--scene S] [--env NAME] [--views i] [--truth-noise]\n"
	"                    [--sampled-ceiling]\n"
	"The default run builds missing spools and ends with the judge (tens of minutes);\n"
	"the options are described at the top of tests/bench/bench_render.c.\n";

int main(int argc, char **argv)
{
	bool quick = false, diag = false, bottom = true, paper_em = false, floor = true,
	     all_scenes = false;
	const char *only_scene = NULL, *env_list = NULL, *view_list = NULL, *account = NULL;
	bool judge_only = false, no_judge = false;
	size_t W = 160, H = 120, positions = 12, rotations = 11;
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
		else if (!strcmp(argv[i], "--judge"))
			judge_only = true;
		else if (!strcmp(argv[i], "--no-judge"))
			no_judge = true;
		else if (!strcmp(argv[i], "--account-spool") && i + 1 < argc)
			account = argv[++i];
		else if (!strcmp(argv[i], "--plan") && i + 1 < argc)
			bench_plan = argv[++i];
		else if (!strcmp(argv[i], "--env") && i + 1 < argc)
			env_list = argv[++i];
		else if (!strcmp(argv[i], "--views") && i + 1 < argc)
			view_list = argv[++i];
		else if (!strcmp(argv[i], "--no-bottom-sweeps"))
			bottom = false;
		else if (!strcmp(argv[i], "--paper-envmatte"))
			paper_em = true;
		else if ((!strcmp(argv[i], "--env-back") || !strcmp(argv[i], "--env-bottom")) && i + 1 < argc) {
			if (em_parse(argv[i], argv[i + 1], argv[i][7] == 'a' ? &g_em_back : &g_em_bottom))
				return 2;
			i++;
		}
		else if (!strcmp(argv[i], "--no-footprint-floor"))
			floor = false;
		else if (!strcmp(argv[i], "--sampled-ceiling"))
			g_sampled_ceiling = true;
		else if (!strcmp(argv[i], "--truth-noise"))
			g_truth_noise = true;
		else if (!strcmp(argv[i], "--truth-cosine-only"))
			g_truth_cosine_only = true;
		else if (!strcmp(argv[i], "--no-extrapolation"))
			no_extrapolation = true;
		else if (!strcmp(argv[i], "--no-depth-refine"))
			no_depth_refine = true;
		else if (!strcmp(argv[i], "--judge-views"))
			g_judge_views = true;
		else if (!strcmp(argv[i], "--no-rim-lobes"))
			no_rim_lobes = true;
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
		} else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
			fputs(usage, stdout);
			return 0;
		} else {
			fprintf(stderr, "bench_render: unknown option %s (--help lists them)\n", argv[i]);
			return 2;
		}
	}
	if (quick) {
		positions = 4;
		W = 80;
		H = 60;
	}
	const char *build = getenv("BUILD") ? getenv("BUILD") : "build";
	if (account)
		return account_spool(account, only_scene ? only_scene : "beer", env_list ? env_list : "city",
				     view_list, 64);
	if (judge_only) {
		g_judge_env_only = env_list;
		return judge_all(build, quick, W, H, positions, rotations, only_scene);
	}
	/* the target scenes and the mug by default; --all-scenes or --scene: any of six */
	static const char *const scenes_all[] = { "glass-sphere", "beer",	"mug",
						  "mirror-ball",  "wine-glass", "frosted" };
	static const char *const envs_def[] = { "park", "studio", "sunset", "venice" };
	size_t n_scenes = all_scenes || only_scene ? 6 : quick ? 1 : 3, n_envs = quick ? 1 : 3;
	/* --env a,b,c: any probes of .cache/probes, in that order */
	const char *envs_all[32];
	char env_buf[1024];
	size_t n_all = 0;
	if (env_list) {
		snprintf(env_buf, sizeof(env_buf), "%s", env_list);
		for (char *sv = NULL, *t = strtok_r(env_buf, ",", &sv); t && n_all < 32;
		     t = strtok_r(NULL, ",", &sv))
			envs_all[n_all++] = t;
		n_envs = n_all;
	} else {
		for (size_t i = 0; i < 4; i++)
			envs_all[n_all++] = envs_def[i];
	}
	const char *envs[32];
	size_t ne = 0;
	for (size_t i = 0; i < n_all && ne < n_envs; i++) {
		char p[256];
		snprintf(p, sizeof(p), ".cache/probes/%s.exr", envs_all[i]);
		/* white and the formula maps (judge_env_load) are built, not read */
		if (exists(p) || !strcmp(envs_all[i], "white") || envgen_kind_of(envs_all[i]) >= 0)
			envs[ne++] = envs_all[i];
		else if (env_list)
			printf("bench_render: no %s (skipped)\n", p);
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
	char *acc_buf = NULL;
	size_t acc_len = 0;
	FILE *acc = diag ? open_memstream(&acc_buf, &acc_len) : NULL;
	char *facc_buf = NULL;
	size_t facc_len = 0, n_foam = 0, n_foam_t = 0, n_foam_c = 0;
	FILE *facc = diag ? open_memstream(&facc_buf, &facc_len) : NULL;
	char *sp_buf = NULL;
	size_t sp_len = 0;
	FILE *acc_speckle = diag ? open_memstream(&sp_buf, &sp_len) : NULL;
	if (diag && (!acc || !facc)) {
		printf("FAIL bench_render: no memory for the light accounting\n");
		return 1;
	}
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
		bench_spool(build, sc, W, H, positions, rotations, bottom, spool, sizeof(spool), cmd, sizeof(cmd));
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
		m.no_extrapolation = no_extrapolation;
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
		if (view_list) { /* --views i,j: those of the list above only */
			struct vcase keep[12];
			size_t nk = 0;
			char vb[256];
			snprintf(vb, sizeof(vb), "%s", view_list);
			for (char *sv = NULL, *t = strtok_r(vb, ",", &sv); t; t = strtok_r(NULL, ",", &sv)) {
				size_t i = strtoul(t, NULL, 10);
				if (i < nvc && nk < 12)
					keep[nk++] = vc[i];
			}
			memcpy(vc, keep, nk * sizeof(*vc));
			nvc = nk;
		}
		/* light accounting: the lights the plan lit, and the parts the model samples */
		int cov_light[PLAN_MAX_LIGHTS * PLAN_MAX_ROTATIONS];
		double cov_rot[PLAN_MAX_LIGHTS * PLAN_MAX_ROTATIONS];
		size_t n_cov = 0;
		unsigned covered = 0;
		if (diag) {
			struct plan plan;
			sl_path(spool, SL_PLAN, path, sizeof(path));
			if (plan_load(path, &plan, &err)) {
				printf("FAIL bench_render: %s\n", err.msg);
				return 1;
			}
			for (size_t r = 0; r < plan.rotations; r++)
				for (size_t l = 0; l < plan.n_lights; l++) {
					cov_light[n_cov] = plan.light[l];
					cov_rot[n_cov++] = (double)r * plan.rotation_step_deg;
				}
			for (size_t v = 0; v < m.n_views; v++)
				covered |= (m.view[v].em.data ? 1u << COV_BACK : 0) |
					   (m.view[v].em_bottom.data ? 1u << COV_BOTTOM : 0) |
					   (m.view[v].has_pca ? 1u << COV_LIGHTS : 0);
		}
		for (size_t ei = 0; ei < ne; ei++) {
			struct env_map env;
			if (judge_env_load(envs[ei], &env, &err)) {
				printf("FAIL bench_render: %s\n", err.msg);
				return 1;
			}
			for (size_t k = 0; k < nvc; k++) {
				struct vt_image truth = { 0 }, talpha = { 0 }, tparts = { 0 };
				struct truth_render_opts to = { .spp = 64, .seed = 1, .threads = 0, .cosine_only = g_truth_cosine_only };
				size_t box[4];
				uint8_t *label = NULL;
				int trc;
				if (diag) {
					/* the parts of the map at this turntable angle; the truth split by them
					 * (the same paths: the parts sum to truth_render's image) */
					struct cov cv;
					label = malloc(env.level[0].width * env.level[0].height);
					trc = !label ? -ENOMEM
						     : cov_init(&m.rig, vc[k].tt, NULL, cov_light, cov_rot, n_cov,
								&cv, &err);
					if (!trc) {
						cov_label_map(&cv, env.level[0].width, env.level[0].height, label);
						cov_free(&cv);
						trc = truth_render_parts(&vc[k].cam, scene, vc[k].tt, &env.level[0],
									 label, COV_N_PARTS, &to, &tparts, &talpha,
									 &err);
					}
					if (!trc)
						trc = sum_parts(&tparts, 0xf, &truth);
				} else {
					trc = truth_render(&vc[k].cam, scene, vc[k].tt, &env.level[0], &to, &truth,
							   &talpha, &err);
				}
				if (trc || !object_box(&talpha, box)) {
					printf("| %s | %s %s | %s | - | truth failed: %s |\n", sc, vc[k].kind,
					       vc[k].name, envs[ei], err.msg);
					img_free(&truth);
					img_free(&talpha);
					img_free(&tparts);
					free(label);
					continue;
				}
				struct vt_image mask = { 0 };
				if (box_mask(truth.width, truth.height, box, &mask)) {
					img_free(&truth);
					img_free(&talpha);
					img_free(&tparts);
					free(label);
					continue;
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
					o.no_rim_lobes = no_rim_lobes;
					o.no_depth_refine = no_depth_refine;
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
				if (diag) {
					struct light_split ls;
					struct vt_image foam = { 0 };
					char vn[96];
					memset(&ls, 0, sizeof(ls));
					snprintf(vn, sizeof(vn), "%s %s", vc[k].kind, vc[k].name);
					bool has_foam = foam_mask(scene, &vc[k].cam, vc[k].tt, &env.level[0], &talpha,
								  &foam);
					if (render_parts(&m, &env.level[0], label, &vc[k].cam, vc[k].tt, &ls, &err))
						fprintf(acc, "| %s | %s | %s | render failed: %s |\n", sc, vn, envs[ei],
							err.msg);
					else {
						double fl[3] = { NAN, NAN, NAN };
						print_accounting(acc, sc, vn, envs[ei], &tparts, &ls, box,
								 has_foam ? &foam : NULL, covered, fl);
						print_classes(acc, sc, vn, envs[ei], &tparts, &ls, box, &talpha, covered);
						if (has_foam) {
							bool ok_t = fabs(fl[2] / fl[0] - 1) <= 0.1;
							bool ok_c = fabs(fl[2] / fl[1] - 1) <= 0.1;
							fprintf(facc, "| %s | %s | %s | %.4g | %.4g | %.4g | %.3f | %.3f | %s |\n",
								sc, vn, envs[ei], fl[0], fl[1], fl[2], fl[2] / fl[0],
								fl[2] / fl[1], ok_c ? "ok" : "FAIL");
							n_foam++;
							n_foam_t += ok_t;
							n_foam_c += ok_c;
						}
					}
					light_split_free(&ls);
					img_free(&foam);
					print_speckle(acc_speckle, sc, vn, envs[ei], &m, &env, &vc[k].cam, vc[k].tt, &truth, box);
				}
				img_free(&mask);
				img_free(&truth);
				img_free(&talpha);
				img_free(&tparts);
				free(label);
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
	if (acc) {
		fclose(acc);
		printf("\nlight accounting (render/coverage.h parts of the map, as seen from the light arc's "
		       "centre; means of luminance over the object box; PSNR with the full truth's peak)\n\n"
		       "| scene | view | environment | part | truth (share) | render | alpha C'' back | "
		       "alpha C'' bottom | alpha C' | (1 - alpha) map | render / truth | PSNR dB | "
		       "foam: truth (share) | foam: render |\n"
		       "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
		fwrite(acc_buf, 1, acc_len, stdout);
		free(acc_buf);
	}
	if (facc) {
		fclose(facc);
		if (n_foam) {
			printf("\nfoam (issue 14): mean luminance over the foam's pixels; ok: the render within 10 %% "
			       "of the coverage ceiling (the truth limited to the parts the rig samples)\n\n"
			       "| scene | view | environment | truth | ceiling | render | render / truth | "
			       "render / ceiling | |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
			fwrite(facc_buf, 1, facc_len, stdout);
			printf("\nfoam within 10 %% of the ceiling in %zu of %zu, of the truth in %zu of %zu\n",
			       n_foam_c, n_foam, n_foam_t, n_foam);
		}
		free(facc_buf);
	}
	if (acc_speckle) {
		fclose(acc_speckle);
		printf("\nspeckle (issue 14): pixels of the box more than 50 %% (and 1 %% of the box's peak) "
		       "off the median luminance of their 3x3 neighbourhood, and pixels not finite\n\n"
		       "| scene | view | environment | box px | render outliers | render not finite | "
		       "truth outliers |\n| --- | --- | --- | --- | --- | --- | --- |\n");
		if (sp_buf)
			fwrite(sp_buf, 1, sp_len, stdout);
		free(sp_buf);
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
	/* the judge: on the default run (not on a diagnostic one: --diag, --env, --views) */
	if (!no_judge && !diag && !env_list && !view_list)
		return judge_all(build, quick, W, H, positions, rotations, only_scene);
	return 0;
}
