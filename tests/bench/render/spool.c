/* tests/bench/render/spool.c — part of bench_render (tests/bench/bench_render.c); what it does: spool.h */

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
#include "tests/bench/render/spool.h"

/* A camera half-way between rig cameras a and b (centres and look), intrinsics of a. */
struct rig_camera between(const struct rig *rig, int a, int b, size_t w, size_t h)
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

/*
 * Hull build time for a 72-position scan from true silhouettes (truth_alpha >
 * 0.05), called with 80x60, the size of the first measurement.
 */
void hull72(const struct rig *rig0, const struct scene *scene, size_t w, size_t h)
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
void hull_demo(void)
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
const char *bench_plan = "etc/plans/demo.json"; /* --plan FILE */
/* --env-back, --env-bottom: the cameras (bit c: rig camera c) sweeping each monitor in the spools */
#define EM_BACK_DEFAULT 0x3fu /* 0-5, as etc/plans/demo.json */
#define EM_BOTTOM_DEFAULT 0x3fu /* 0-5 */
unsigned g_em_back = EM_BACK_DEFAULT, g_em_bottom = EM_BOTTOM_DEFAULT;

/* A camera set as a JSON list "[0, 4, 5]" (json) and as digits "045" (tag). */
void em_list(unsigned set, char *json, size_t nj, char *tag, size_t nt)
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
int em_parse(const char *opt, const char *s, unsigned *set)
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

void bench_spool(const char *build, const char *sc, size_t w, size_t h, size_t positions,
			size_t rotations, bool bottom, char *spool, size_t ns, char *cmd, size_t nc)
{
	uint32_t hash = 2166136261u; /* FNV-1a of the plan's bytes */
	FILE *f = fopen(bench_plan, "rb");
	for (int c; f && (c = fgetc(f)) != EOF;)
		hash = (hash ^ (uint32_t)c) * 16777619u;
	if (f)
		fclose(f);
	/* the monitors' cameras: the defaults (every camera on both) keep the name "-bottom", others say theirs */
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

/*
 * The judged views of a scan of `positions` turntable positions (step deg
 * apart): 6 at the exact poses of captured viewpoints (one per camera, spread
 * over the positions), 4 novel ones between cameras in elevation at captured
 * turntable angles (c0/c1, c2/c3, c4/c5, and half a camera step above the top
 * camera c5) and 4 between turntable positions (c1, c3, c5, and a full camera
 * step above c5, each half a step past a position). Lab frame, w x h.
 */
size_t judge_views(const struct rig *rig, size_t positions, double step, size_t w, size_t h,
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
