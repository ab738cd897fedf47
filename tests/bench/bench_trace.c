/*
 * bench_trace — the ray tracer's raw speed (tests/sim/trace), one core.
 *
 * For each scene: camera 0 of etc/rig-sim.json at turntable 0 with the 11
 * standard light-arc angles, spp jittered camera rays per pixel over the
 * whole 640x480 view (so misses count too), and again over only the pixels
 * inside the projected bounding box of the object (the rays that matter);
 * one thread; prints camera rays per CPU-second (thread CPU time, so other
 * load on the machine does not count) for both, sink() calls per ray and
 * the fraction of pixels whose first ray meets the object. With
 * --ppm DIR also writes DIR/NAME.ppm, the scene against a checkerboard on
 * both monitors plus the lights (a visual check).
 * Usage: bench_trace [--quick] [--spp N] [--scenes a,b] [--ppm DIR]
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>

#include "lib/cliarg.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/scene.h"
#include "tests/sim/trace.h"

struct acc {
	double rgb[3];
	long calls;
};

static void sink(void *ctx, const struct trace_hit *h)
{
	struct acc *a = ctx;
	double e = 0;
	if (h->kind == TRACE_BACK)
		e = ((int)(h->u / 40) + (int)(h->v / 40)) % 2 ? 0.9 : 0.1;
	else if (h->kind == TRACE_BOTTOM)
		e = ((int)(h->u / 40) + (int)(h->v / 40)) % 2 ? 0.6 : 0.2;
	else if (h->kind == TRACE_LIGHT)
		e = h->light_slot < 4 ? 0.01 : 0; /* first arc angle only, dimmed */
	for (int c = 0; c < 3; c++)
		a->rgb[c] += h->w[c] * e;
	a->calls++;
}

/* CPU time of this thread: rays per CPU-second hold up on a shared, loaded machine. */
static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
	return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv)
{
	const char *scenes = "glass-sphere,mirror-ball,wine-glass,beer,mug,frosted", *ppm = NULL;
	int spp = 16;
	struct rig rig;
	struct vt_err err = { "" };
	char list[512], *save = NULL;
	double arc[11];

	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--quick"))
			spp = 2;
		else if (!strcmp(argv[i], "--spp") && i + 1 < argc) {
			if (cliarg_int("--spp", argv[++i], 1, 65536, &spp, &err)) {
				fprintf(stderr, "bench_trace: %s\n", err.msg);
				return 2;
			}
		}
		else if (!strcmp(argv[i], "--scenes") && i + 1 < argc)
			scenes = argv[++i];
		else if (!strcmp(argv[i], "--ppm") && i + 1 < argc)
			ppm = argv[++i];
		else {
			fprintf(stderr, "usage: bench_trace [--quick] [--spp N] [--scenes a,b] [--ppm DIR]\n");
			return 2;
		}
	}
	if (spp < 1)
		spp = 1;
	if (rig_load("etc/rig-sim.json", &rig, &err)) {
		fprintf(stderr, "bench_trace: %s\n", err.msg);
		return 1;
	}
	for (int i = 0; i < 11; i++)
		arc[i] = 24.0 * i;
	const struct rig_camera *cam = &rig.cam[0];
	size_t W = cam->width, H = cam->height;
	printf("| scene | view | rays/pixel | rays per CPU-s, whole view | rays per CPU-s, object box | "
	       "sink calls/ray | object hit %% |\n");
	printf("| --- | --- | --- | --- | --- | --- | --- |\n");
	snprintf(list, sizeof(list), "%s", scenes);
	for (char *name = strtok_r(list, ",", &save); name; name = strtok_r(NULL, ",", &save)) {
		char path[256];
		struct scene *s = NULL;
		struct trace_world *w = NULL;
		snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", name);
		if (scene_load(path, &s, &err)) {
			fprintf(stderr, "bench_trace: %s\n", err.msg);
			return 1;
		}
		struct trace_setup st = { s, &rig, 0, arc, 11, NULL, 0, 0, 0, false, false };
		if (trace_world_new(&st, &w, &err)) {
			fprintf(stderr, "bench_trace: %s\n", err.msg);
			return 1;
		}
		float *img = ppm ? calloc(W * H * 3, sizeof(float)) : NULL;
		long calls = 0, hits = 0, rays = 0;
		double t0 = now_s();
		for (size_t y = 0; y < H; y++) {
			for (size_t x = 0; x < W; x++) {
				struct rng rng;
				struct acc a = { { 0, 0, 0 }, 0 };
				rng_seed(&rng, rng_hash(rng_hash(1, x), y));
				for (int k = 0; k < spp; k++) {
					struct vec3 o, d;
					double w0[3] = { 1.0 / spp, 1.0 / spp, 1.0 / spp };
					rig_camera_ray(cam, (double)x + rng_uniform(&rng),
						       (double)y + rng_uniform(&rng), &o, &d);
					trace_ray(w, o, d, w0, &rng, sink, &a);
					if (k == 0)
						hits += trace_hits_object(w, o, d);
					rays++;
				}
				calls += a.calls;
				if (img)
					for (int c = 0; c < 3; c++)
						img[(y * W + x) * 3 + c] = (float)a.rgb[c];
			}
		}
		double dt = now_s() - t0;
		/* the object's box on screen */
		struct vec3 lo, hi;
		double x0 = (double)W, x1 = 0, y0 = (double)H, y1 = 0;
		scene_bounds(s, &lo, &hi);
		for (int c = 0; c < 8; c++) {
			double px, py;
			struct vec3 p = v3(c & 1 ? hi.x : lo.x, c & 2 ? hi.y : lo.y, c & 4 ? hi.z : lo.z);
			if (rig_camera_project(cam, p, &px, &py)) {
				x0 = fmin(x0, px);
				x1 = fmax(x1, px);
				y0 = fmin(y0, py);
				y1 = fmax(y1, py);
			}
		}
		size_t bx0 = (size_t)fmax(0, x0), bx1 = (size_t)fmin((double)W, x1 + 1);
		size_t by0 = (size_t)fmax(0, y0), by1 = (size_t)fmin((double)H, y1 + 1);
		long brays = 0;
		double tb0 = now_s();
		for (size_t y = by0; y < by1; y++) {
			for (size_t x = bx0; x < bx1; x++) {
				struct rng rng;
				struct acc a = { { 0, 0, 0 }, 0 };
				rng_seed(&rng, rng_hash(rng_hash(1, x), y));
				for (int k = 0; k < spp; k++) {
					struct vec3 o, d;
					double w0[3] = { 1.0 / spp, 1.0 / spp, 1.0 / spp };
					rig_camera_ray(cam, (double)x + rng_uniform(&rng),
						       (double)y + rng_uniform(&rng), &o, &d);
					trace_ray(w, o, d, w0, &rng, sink, &a);
					brays++;
				}
			}
		}
		double dtb = now_s() - tb0;
		printf("| %s | %zux%zu | %d | %.3g | %.3g | %.2f | %.1f |\n", name, W, H, spp,
		       (double)rays / dt, brays > 0 ? (double)brays / dtb : 0.0,
		       (double)calls / (double)rays, 100.0 * (double)hits / (double)(W * H));
		fflush(stdout);
		if (img) {
			snprintf(path, sizeof(path), "%s/%s.ppm", ppm, name);
			FILE *f = fopen(path, "wb");
			if (f) {
				fprintf(f, "P6\n%zu %zu\n255\n", W, H);
				for (size_t i = 0; i < W * H * 3; i++) {
					double v = img[i] <= 0 ? 0 : pow(img[i] > 1 ? 1 : img[i], 1 / 2.2);
					fputc((int)(v * 255 + 0.5), f);
				}
				fclose(f);
			}
			free(img);
		}
		trace_world_free(w);
		scene_free(s);
	}
	return 0;
}
