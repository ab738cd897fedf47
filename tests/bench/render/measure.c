/* tests/bench/render/measure.c — part of bench_render (tests/bench/bench_render.c); what it does: measure.h */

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
#include "tests/bench/render/measure.h"

#define DEG (VT_PI / 180)

/* --no-extrapolation: C' without the Lambertian extrapolation (render/relight.h), for before/after */
bool no_extrapolation;
/* --no-exit-points: transmissive lobes seen from the shaded point (rnd_model.no_exit_points), for before/after */
bool no_exit_points;
/* --no-rim-lobes: rim pixels without their neighbour's C'' (rnd_opts.no_rim_lobes) */
bool no_rim_lobes;
/* --no-carry-transmissive: transmissive lobes not turned with the eye's ray (rnd_opts.carry_transmissive off) */
bool no_carry_transmissive;
/* --no-depth-refine: shade at the hull's first hit (rnd_opts.no_depth_refine) */
bool no_depth_refine;
/* --no-mirror: no mirror term between the light arc's lamps (rnd_opts.mirror_eta 0) */
bool no_mirror;

void bench_rnd_opts(struct rnd_opts *o)
{
	rnd_opts_default(o);
	o->no_rim_lobes = no_rim_lobes;
	o->carry_transmissive = !no_carry_transmissive;
	o->no_depth_refine = no_depth_refine;
	if (no_mirror)
		o->mirror_eta = 0;
}

/* Process CPU seconds (all threads): the machine is shared, so wall time alone misleads. */
double cpu_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

bool exists(const char *p)
{
	struct stat st;
	return stat(p, &st) == 0;
}

double lum(const float *p)
{
	return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
}

/* The mask box: the bounding box of the true coverage (truth_render's alpha > 0), padded. */
bool object_box(const struct vt_image *alpha, size_t box[4])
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
int box_mask(size_t w, size_t h, const size_t box[4], struct vt_image *mask)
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
double box_peak(const struct vt_image *truth, const size_t box[4])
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
double psnr_peak(const struct vt_image *a, size_t ra, const struct vt_image *b, size_t tb,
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
double mean_lum(const struct vt_image *im, size_t c0, const size_t box[4],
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
bool foam_mask(const struct scene *scene, const struct rig_camera *cam, double tt,
		      const struct vt_image *env, const struct vt_image *talpha,
		      struct vt_image *mask)
{
	size_t np = cam->width * cam->height;
	uint8_t *hit = malloc(np);
	if (!hit || truth_object_mask(cam, scene, tt, env, "foam", hit, NULL) <= 0 ||
	    img_alloc(mask, cam->width, cam->height, 1, NULL)) {
		free(hit);
		return false;
	}
	size_t n = 0;
	for (size_t p = 0; p < np; p++)
		if (hit[p] && talpha->data[p * talpha->channels] >= 0.999f) {
			mask->data[p] = 1;
			n++;
		}
	free(hit);
	if (!n)
		img_free(mask);
	return n > 0;
}


int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}
