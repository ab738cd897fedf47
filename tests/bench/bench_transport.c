/*
 * bench_transport — the virtual rig's cost (issue 2's benchmark).
 *
 * Per scene and camera size: transport precompute time, samples per pixel
 * and memory per viewpoint, and frame synthesis time (median of several
 * frames; a diagonal sweep on the back monitor, a sinusoid on the bottom one,
 * one light on). Usage: bench_transport [--quick] [--scenes a,b] [--sizes WxH,...]
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "lib/cliarg.h"
#include "lib/image.h"
#include "lib/monoclock.h"
#include "lib/pattern.h"
#include "lib/rig.h"
#include "tests/sim/scene.h"
#include "tests/sim/transport.h"

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

int main(int argc, char **argv)
{
	const char *scenes = "glass-sphere,mirror-ball,wine-glass,beer,mug,frosted";
	const char *sizes = "640x480,1360x1036";
	int spp = 16, spp_edge = 64, frames = 21, camera = 0;
	struct vt_err err = { "" };
	struct rig rig;
	char list[512], *save = NULL;

	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--quick")) {
			sizes = "320x240";
			frames = 7;
		} else if (!strcmp(argv[i], "--scenes") && i + 1 < argc) {
			scenes = argv[++i];
		} else if (!strcmp(argv[i], "--sizes") && i + 1 < argc) {
			sizes = argv[++i];
		} else if (!strcmp(argv[i], "--spp") && i + 1 < argc) {
			if (cliarg_int("--spp", argv[++i], 1, 65536, &spp, &err)) {
				fprintf(stderr, "bench_transport: %s\n", err.msg);
				return 2;
			}
		} else {
			fprintf(stderr, "usage: bench_transport [--quick] [--scenes a,b] [--sizes WxH,..] [--spp N]\n");
			return 2;
		}
	}
	if (rig_load("etc/rig-sim.json", &rig, &err)) {
		fprintf(stderr, "bench_transport: %s\n", err.msg);
		return 1;
	}
	printf("## Virtual rig: transport precompute and frame synthesis (camera %d, turntable 0 deg)\n\n", camera);
	printf("spp %d per pixel, %d on object-edge pixels; 4 light slots traced; %d frames per synthesis median\n\n",
	       spp, spp_edge, frames);
	printf("| scene | size | precompute s | samples/px | memory MiB | synth ms (median) | synth Mpx/s |\n");
	printf("|---|---|---:|---:|---:|---:|---:|\n");
	snprintf(list, sizeof(list), "%s", scenes);
	for (char *sc = strtok_r(list, ",", &save); sc; sc = strtok_r(NULL, ",", &save)) {
		char path[256], sl[256], *save2 = NULL;
		struct scene *scene = NULL;
		snprintf(path, sizeof(path), "tests/sim/scenes/%s.json", sc);
		if (scene_load(path, &scene, &err)) {
			fprintf(stderr, "bench_transport: %s\n", err.msg);
			return 1;
		}
		snprintf(sl, sizeof(sl), "%s", sizes);
		for (char *sz = strtok_r(sl, ",", &save2); sz; sz = strtok_r(NULL, ",", &save2)) {
			size_t w, h;
			struct rig r = rig;
			struct transport tr;
			double arc = 0;
			if (cliarg_size("--sizes", sz, 16384, &w, &h, &err) ||
			    rig_camera_resize(&r.cam[camera], w, h, &err)) {
				fprintf(stderr, "bench_transport: bad size %s %s\n", sz, err.msg);
				return 1;
			}
			struct tr_opts o = { .spp = spp, .spp_edge = spp_edge, .seed = 1, .n_arc = 1,
					     .arc_deg = &arc, .object_present = true };
			double t0 = mono_s();
			if (tr_compute(&r, scene, camera, 0, &o, &tr, &err)) {
				fprintf(stderr, "bench_transport: %s\n", err.msg);
				return 1;
			}
			double tc = mono_s() - t0;
			struct pattern pb, pbot;
			struct vt_image mb, mbot, frame;
			pat_parse("sweep:dir=0.7071,0.7071:offset=500:sigma=6", &pb, NULL);
			pat_parse("sinusoid:wavelength=40:dir=1,0", &pbot, NULL);
			pat_render(&pb, r.mon[0].width_px, r.mon[0].height_px, &mb, NULL);
			pat_render(&pbot, r.mon[1].width_px, r.mon[1].height_px, &mbot, NULL);
			img_alloc(&frame, w, h, 3, NULL);
			float levels[4 * 3] = { 0 };
			levels[0] = levels[1] = levels[2] = 1;
			const struct vt_image *const mon[2] = { &mb, &mbot };
			double t[64];
			for (int f = 0; f < frames && f < 64; f++) {
				double s = mono_s();
				tr_synthesize(&tr, mon, levels, &frame, 0, NULL);
				t[f] = mono_s() - s;
			}
			qsort(t, (size_t)frames, sizeof(double), cmp_double);
			double med = t[frames / 2];
			printf("| %s | %zux%zu | %.2f | %.2f | %.1f | %.2f | %.1f |\n", sc, w, h, tc,
			       (double)tr.n_samples / (double)(w * h), tr_bytes(&tr) / 1048576.0, med * 1e3,
			       (double)(w * h) / med / 1e6);
			fflush(stdout);
			img_free(&mb);
			img_free(&mbot);
			img_free(&frame);
			tr_free(&tr);
		}
		scene_free(scene);
	}
	return 0;
}
