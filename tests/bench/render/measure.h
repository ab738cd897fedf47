/*
 * tests/bench/render/measure.h — bench_render's shared measures: CPU time, the object box, its
 * peak and PSNR, mean luminance, the foam mask; the judged view (struct vcase);
 * the renderer switches every part of the bench reads.
 */
#ifndef VT_BENCH_RENDER_MEASURE_H
#define VT_BENCH_RENDER_MEASURE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "render/render.h"
#include "tests/sim/scene.h"
#include "tests/sim/envgen.h"

struct vcase {
	const char *kind;       /* "captured" or "novel" */
	char name[48];
	struct rig_camera cam;  /* lab frame */
	double tt;
};

/* --no-extrapolation: C' without the Lambertian extrapolation (render/relight.h), for before/after */
extern bool no_extrapolation;
/* --no-exit-points: transmissive lobes seen from the shaded point (rnd_model.no_exit_points), for before/after */
extern bool no_exit_points;
/* --no-rim-lobes: rim pixels without their neighbour's C'' (rnd_opts.no_rim_lobes) */
extern bool no_rim_lobes;
/* --no-carry-transmissive: transmissive lobes not turned with the eye's ray (rnd_opts.carry_transmissive off) */
extern bool no_carry_transmissive;
extern bool no_mirror;
/* --no-depth-refine: shade at the hull's first hit (rnd_opts.no_depth_refine) */
extern bool no_depth_refine;
/* The renderer's defaults with the three switches above: every render the bench judges. */
void bench_rnd_opts(struct rnd_opts *o);

double cpu_s(void);
bool exists(const char *p);
double lum(const float *p);
bool object_box(const struct vt_image *alpha, size_t box[4]);
int box_mask(size_t w, size_t h, const size_t box[4], struct vt_image *mask);
double box_peak(const struct vt_image *truth, const size_t box[4]);
double psnr_peak(const struct vt_image *a, size_t ra, const struct vt_image *b, size_t tb,
			const size_t box[4], const struct vt_image *sel, double peak);
double mean_lum(const struct vt_image *im, size_t c0, const size_t box[4],
		       const struct vt_image *sel);
bool foam_mask(const struct scene *scene, const struct rig_camera *cam, double tt,
		      const struct vt_image *env, const struct vt_image *talpha,
		      struct vt_image *mask);
int cmp_double(const void *a, const void *b);

#endif
