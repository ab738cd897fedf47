/*
 * bench_frame — seconds per rendered frame and where they go (issue 14,
 * deliverable 5: <= 0.1 s per 512x512 frame, median): a spool's model
 * rendered from an orbit of frames (rnd_orbit_camera, as bench_render's
 * speed row), each frame timed in wall and process-CPU seconds and split
 * into its phases (rnd_stats: the relit images and the lobes' floor, the
 * centre rays against the hull, the per-pixel terms). Two rows: every
 * frame with a new relighting (the map changed: bench_render's figure),
 * and frames with the relit images cached (the map unchanged, an orbit).
 *
 *   build/bench/bench_frame [--spool DIR] [--env NAME] [--frames N] [--size N]
 *                           [--threads T] [--repeat N] [--save DIR] [--compare DIR]
 *                           [--terms all|envmatte|reflect] [--fill-tol X] [--bg-tol X]
 *
 * --env NAME: .cache/probes/NAME.exr, or a map's path when NAME has a '/'
 * (e.g. the demo's formula map, out/demo/env/bands.exr).
 * --fill-tol X: rnd_opts.fill_tol (render.h rnd_fill_agree: the test, the
 * 4- and 2-pixel levels; 0 shades every pixel, the
 * frame to --compare a filled one against).
 * --bg-tol X: rnd_opts.bg_tol (render.h: the map past the object looked up
 * along rows, its uv on lines within X texels; 0 every pixel's own lookup).
 * --terms renders only those terms (rnd_opts.terms), to see what each costs:
 * the frame without C'' (reflect) against the whole one is C'''s share.
 *
 * The spool defaults to bench_render's glass-sphere spool (built by a
 * bench_render run; without it the bench says so and exits 0). --repeat N
 * renders each frame N times (for perf record). Medians over the frames
 * (the object and filled pixels too).
 * --save DIR writes every frame of the first row (DIR/frame-NN.exr, float);
 * --compare DIR reads such frames (of the same options, e.g. from the
 * binary before a change) and prints the largest difference of any pixel
 * and channel, absolute and relative to the frame's largest value: a speed
 * change must leave the picture as it was but for float rounding; and the
 * lowest PSNR of a frame against its saved one over the object's box (the
 * bounding box of alpha > 0 padded by 2 px, lib/metrics.h as DESIGN §9),
 * for a change that is allowed to approximate.
 */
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
#include "render/render.h"
#include "tests/sim/transport.h"

#define MAX_FRAMES 64

static double cpu_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

static double median(double *v, size_t n)
{
	qsort(v, n, sizeof(double), cmp_double);
	return n ? (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2])) : 0;
}

/* The object's box: alpha > 0, padded by 2 px (a W x H x 1 mask; empty when alpha is 0 everywhere). */
static int box_mask(const struct vt_image *alpha, struct vt_image *mask, struct vt_err *err)
{
	long W = (long)alpha->width, H = (long)alpha->height, x0 = W, y0 = H, x1 = -1, y1 = -1;
	int rc = img_alloc(mask, alpha->width, alpha->height, 1, err);
	if (rc)
		return rc;
	for (long y = 0; y < H; y++)
		for (long x = 0; x < W; x++)
			if (img_px(alpha, (size_t)x, (size_t)y)[0] > 0) {
				x0 = x < x0 ? x : x0, x1 = x > x1 ? x : x1;
				y0 = y < y0 ? y : y0, y1 = y > y1 ? y : y1;
			}
	for (long y = y0 - 2; x1 >= 0 && y <= y1 + 2; y++)
		for (long x = x0 - 2; x <= x1 + 2; x++)
			if (x >= 0 && y >= 0 && x < W && y < H)
				img_px(mask, (size_t)x, (size_t)y)[0] = 1;
	return 0;
}

/*
 * The largest difference between out and the frame saved at path, into *abs,
 * *rel (kept if larger), and its PSNR over the object's box into *psnr (kept if lower).
 */
static int frame_diff(const char *path, const struct vt_image *out, const struct vt_image *alpha,
		      double *abs, double *rel, double *psnr, struct vt_err *err)
{
	struct vt_image ref = { 0 }, mask = { 0 };
	int rc = exrio_read_rgb(path, &ref, err);
	if (rc)
		return rc;
	if (ref.width != out->width || ref.height != out->height) {
		img_free(&ref);
		return vt_errf(err, -VT_ERANGE, "%s is %zux%zu, the frame %zux%zu", path, ref.width,
			       ref.height, out->width, out->height);
	}
	double peak = 0, d = 0;
	for (size_t i = 0; i < img_count(out); i++) {
		peak = fmax(peak, fabs(ref.data[i]));
		d = fmax(d, fabs((double)ref.data[i] - out->data[i]));
	}
	*abs = fmax(*abs, d);
	*rel = fmax(*rel, peak > 0 ? d / peak : d);
	struct metrics mt;
	if (!(rc = box_mask(alpha, &mask, err)) && !metrics_compare(out, &ref, &mask, &mt))
		*psnr = fmin(*psnr, mt.psnr_db);
	img_free(&mask);
	img_free(&ref);
	return rc;
}

int main(int argc, char **argv)
{
	const char *build = getenv("BUILD") ? getenv("BUILD") : "build";
	char spool_def[512], envp[512];
	const char *spool = NULL, *envn = "park", *save = NULL, *compare = NULL;
	long frames = 7, size = 512, threads = 0, repeat = 1;
	int terms = RND_TERM_ALL;
	double fill_tol = RND_FILL_TOL, bg_tol = RND_BG_TOL;
	for (int i = 1; i < argc; i++) {
		struct vt_err e = { "" };
		int rc = 0;
		if (!strcmp(argv[i], "--quick"))
			frames = 3;
		else if (!strcmp(argv[i], "--spool") && i + 1 < argc)
			spool = argv[++i];
		else if (!strcmp(argv[i], "--env") && i + 1 < argc)
			envn = argv[++i];
		else if (!strcmp(argv[i], "--frames") && i + 1 < argc)
			rc = cliarg_long("--frames", argv[++i], 1, MAX_FRAMES, &frames, &e);
		else if (!strcmp(argv[i], "--size") && i + 1 < argc)
			rc = cliarg_long("--size", argv[++i], 16, 4096, &size, &e);
		else if (!strcmp(argv[i], "--threads") && i + 1 < argc)
			rc = cliarg_long("--threads", argv[++i], 1, 256, &threads, &e);
		else if (!strcmp(argv[i], "--fill-tol") && i + 1 < argc)
			rc = cliarg_double("--fill-tol", argv[++i], 0, 1, &fill_tol, &e);
		else if (!strcmp(argv[i], "--bg-tol") && i + 1 < argc)
			rc = cliarg_double("--bg-tol", argv[++i], 0, 1, &bg_tol, &e);
		else if (!strcmp(argv[i], "--save") && i + 1 < argc)
			save = argv[++i];
		else if (!strcmp(argv[i], "--compare") && i + 1 < argc)
			compare = argv[++i];
		else if (!strcmp(argv[i], "--terms") && i + 1 < argc) {
			const char *t = argv[++i];
			terms = !strcmp(t, "all") ? RND_TERM_ALL : !strcmp(t, "envmatte") ? RND_TERM_ENVMATTE
				: !strcmp(t, "reflect") ? RND_TERM_REFLECT : 0;
			if (!terms) {
				fprintf(stderr, "bench_frame: --terms %s: all, envmatte or reflect\n", t);
				return 2;
			}
		} else if (!strcmp(argv[i], "--repeat") && i + 1 < argc)
			rc = cliarg_long("--repeat", argv[++i], 1, 1000, &repeat, &e);
		else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
			puts("usage: bench_frame [--spool DIR] [--env NAME] [--frames N] [--size N] [--threads T]\n"
			     "                   [--repeat N] [--save DIR] [--compare DIR] [--quick]\n"
			     "                   [--terms all|envmatte|reflect] [--fill-tol X] [--bg-tol X]\n"
			     "(described at the top of tests/bench/bench_frame.c; pass --spool: the default\n"
			     "is a bench_render glass-sphere spool that may not exist)");
			return 0;
		} else {
			fprintf(stderr, "bench_frame: unknown option %s (--help lists them)\n", argv[i]);
			return 2;
		}
		if (rc) {
			fprintf(stderr, "bench_frame: %s\n", e.msg);
			return 2;
		}
	}
	if (!spool) {
		snprintf(spool_def, sizeof(spool_def),
			 "%s/bench/render-spools/glass-sphere-160x120-8-r11-bottom-sim%d", build, TR_VERSION);
		spool = spool_def;
	}
	struct stat st;
	char hp[1024];
	if (stat(rnd_hull_path(spool, hp, sizeof(hp)), &st)) {
		printf("skip bench_frame: no model at %s (bench_render builds it)\n", spool);
		return 0;
	}
	if (strchr(envn, '/'))
		snprintf(envp, sizeof(envp), "%s", envn);
	else
		snprintf(envp, sizeof(envp), ".cache/probes/%s.exr", envn);
	if (stat(envp, &st)) {
		printf("skip bench_frame: no %s (run `make probes`)\n", envp);
		return 0;
	}
	struct rnd_model m;
	struct env_map env;
	struct vt_err err = { "" };
	if (rnd_model_load(spool, &m, &err) || env_load(envp, &env, &err)) {
		printf("FAIL bench_frame: %s\n", err.msg);
		return 1;
	}
	struct rnd_opts o;
	rnd_opts_default(&o);
	o.threads = (int)threads;
	o.terms = terms;
	o.fill_tol = fill_tol;
	o.bg_tol = bg_tol;
	printf("render %ldx%ld frames of %s in %s, %ld frames of an orbit (elevation 15 deg, 650 mm), "
	       "terms %s, fill tolerance %g, background tolerance %g texels, medians\n\n",
	       size, size, spool, envn, frames,
	       terms == RND_TERM_ALL ? "all" : terms == RND_TERM_ENVMATTE ? "envmatte" : "reflect", fill_tol, bg_tol);
	printf("| relit images | wall s | CPU s | prepare s | cast s | shade s | object px | filled px | frames |\n"
	       "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
	double max_abs = 0, max_rel = 0, min_psnr = INFINITY;
	long compared = 0;
	unsigned long long fresh_id = 1ull << 60; /* above env_init's ids */
	for (int cached = 0; cached < 2; cached++) {
		double wall[MAX_FRAMES], cpu[MAX_FRAMES], prep[MAX_FRAMES], cast[MAX_FRAMES],
			shade[MAX_FRAMES], px[MAX_FRAMES], filled[MAX_FRAMES];
		for (long f = 0; f < frames; f++) {
			struct rig_camera cam;
			rnd_orbit_camera(-90 + 360.0 * (double)f / (double)frames, 15, 650, (size_t)size,
					 (size_t)size, 30, &cam);
			for (long r = 0; r < repeat; r++) {
				struct vt_image out = { 0 }, alpha = { 0 };
				struct rnd_stats s;
				if (!cached) {
					/* a new map, as far as every cache keyed on its id knows: the
					 * relit images and the light cells' map tables are remade
					 * (render/shade.h), as after a real change of map */
					m.relit_env = 0;
					env.id = ++fresh_id;
				}
				double t0 = mono_s(), c0 = cpu_s();
				if (rnd_render(&m, &env, &cam, 0, &o, &out, compare ? &alpha : NULL, &s, &err)) {
					printf("FAIL bench_frame: %s\n", err.msg);
					return 1;
				}
				wall[f] = mono_s() - t0;
				cpu[f] = cpu_s() - c0;
				prep[f] = s.s_prepare;
				cast[f] = s.s_cast;
				shade[f] = s.s_shade;
				px[f] = (double)s.object_pixels;
				filled[f] = (double)s.filled;
				if (!cached && r == 0 && (save || compare)) {
					char fp[1024];
					snprintf(fp, sizeof(fp), "%s/frame-%02ld.exr", save ? save : compare, f);
					if (save) {
						mkdir(save, 0755);
						if (exrio_write_rgb(fp, &out, NULL, &err)) {
							printf("FAIL bench_frame: %s\n", err.msg);
							return 1;
						}
					} else if (frame_diff(fp, &out, &alpha, &max_abs, &max_rel, &min_psnr, &err)) {
						printf("FAIL bench_frame: %s\n", err.msg);
						return 1;
					} else {
						compared++;
					}
				}
				img_free(&out);
				img_free(&alpha);
			}
		}
		printf("| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.0f | %.0f | %ld |\n",
		       cached ? "cached (same map)" : "relit every frame", median(wall, (size_t)frames),
		       median(cpu, (size_t)frames), median(prep, (size_t)frames),
		       median(cast, (size_t)frames), median(shade, (size_t)frames), median(px, (size_t)frames),
		       median(filled, (size_t)frames), frames);
	}
	if (compare)
		printf("\nagainst %s: %ld frames, largest pixel difference %.3g (%.3g of the frame's "
		       "largest value); lowest PSNR over the object's box %.1f dB\n",
		       compare, compared, max_abs, max_rel, min_psnr);
	env_free(&env);
	rnd_model_free(&m);
	return 0;
}
