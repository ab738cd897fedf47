/*
 * bench_render — the renderer against the simulator's ray-traced truth
 * (DESIGN §9, issue 6): PSNR and SSIM over the object's bounding box at
 * captured and novel viewpoints, under several real light probes, with the
 * environment-matte term only, the reflectance term only, and both (paper
 * Fig. 8); the rendered alpha against the truth's coverage; seconds per
 * 512x512 frame (median of 3) and hull build times: each bench spool, the
 * last `make demo` scan, and a 72-position plan from true silhouettes.
 *
 * This file is the options and the default run (main); its parts are in
 * tests/bench/render/, one header each: spool (the bench spools' names and
 * building, hull build times, the judged views judge_views()), judge (--judge,
 * --judge-views, the maps by name, the truth split by part), account (the
 * light accounting: --diag's tables, --account-spool, --truth-noise,
 * --sampled-ceiling) and measure (CPU time, the object box, PSNR, mean
 * luminance, the foam mask).
 *
 *   build/bench/bench_render [--quick] [--size WxH] [--positions N] [--rotations N]
 *                            [--scene NAME] [--diag] [--no-bottom-sweeps] [--paper-envmatte]
 *                            [--env-back all|i,j,...] [--env-bottom all|i,j,...]
 *                            [--no-footprint-floor] [--no-extrapolation] [--no-exit-points] [--truth-cosine-only] [--truth-seeds 1|2] [--no-rim-lobes] [--no-carry-transmissive] [--all-scenes] [--env a,b,...]
 *                            [--views i,j,...] [--judge | --no-judge] [--plan FILE]
 *                            [--judge-views] [--no-depth-refine] [--no-mirror]
 *   build/bench/bench_render --account-spool SPOOL [--scene S] [--env NAME] [--views i]
 *                            [--truth-noise] [--sampled-ceiling]
 *
 * The default run ends with the judge (issue 14; judge_all() in render/judge.c; --judge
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
 * print_sampled_ceiling() in render/account.c.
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
 * Every camera of the plan sweeps both the back and the bottom monitor
 * (lib/plan.h "monitors": {"back": [0, 1, 2, 3, 4, 5], "bottom": [0, 1, 2,
 * 3, 4, 5]}; spools named ...-bottom); --no-bottom-sweeps builds and uses
 * spools of the plan as it is. The column "both, back mattes only" renders
 * the same model without the bottom monitor's mattes (rnd_opts.em_monitors).
 * --env-back LIST, --env-bottom LIST ("all" or "0,4,5"): the cameras that
 * sweep each monitor in the spools (default all six on both, as the demo
 * plan; the envmatte cameras are their union; spools named ...-bottom-back<cams>-
 * bottom<cams> unless the default), e.g. --env-back 0,4,5 --env-bottom 4,5:
 * the paper's cameras with the upper ones on the back monitor too (the demo
 * plan before issue 14's full-size judge, lib/plan.h).
 * --paper-envmatte emulates the paper's §5.3 plan on those spools (the lower
 * camera against the back monitor, the two upper ones against the bottom
 * monitor only): every other matte is dropped after loading.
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
 * --no-exit-points with the transmissive lobes seen from the shaded point
 * (paper §6.2), not from where their light leaves the hull
 * (rnd_model.no_exit_points, render/lobe_exit.h);
 * --no-rim-lobes without the rim pixels' C'' lent by their neighbours
 * (rnd_opts.no_rim_lobes); --no-carry-transmissive without the transmissive
 * lobes seen through a window turned with the eye's ray
 * (rnd_opts.carry_transmissive, on by default; --carry-transmissive is the
 * default).
 * --judge-views (with --judge): the error budget per judged view over the
 * maps (judge_vb_add: the squared error against the ceiling by part of the
 * map and by pixel class, the foam by part); --judge --env a,b: the judge in
 * those maps only; $VT_JUDGE_SAVE (judge_save): the views as PNGs.
 * --truth-seeds 1: the judge without its noise-corrected table (each truth
 * rendered once, not again at seed 2: 1.6x faster; judge.c judge_noise).
 * --no-depth-refine shades at the hull's first hit (render/depth_refine.h).
 * --no-mirror renders without the mirror term of the light arc's directions
 * between its lamps (rnd_opts.mirror_eta 0, render/relight_mirror.h).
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
#include "tests/bench/render/account.h"
#include "tests/bench/render/judge.h"
#include "tests/bench/render/measure.h"
#include "tests/bench/render/spool.h"


static const char usage[] =
	"usage: bench_render [--quick] [--size WxH] [--positions N] [--rotations N]\n"
	"                    [--scene NAME] [--diag] [--no-bottom-sweeps] [--paper-envmatte]\n"
	"                    [--env-back all|i,j,...] [--env-bottom all|i,j,...]\n"
	"                    [--no-footprint-floor] [--no-extrapolation] [--no-exit-points] [--no-rim-lobes] [--no-carry-transmissive] [--no-depth-refine] [--no-mirror]\n"
	"                    [--judge-views] [--truth-seeds 1|2]\n"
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
		else if (!strcmp(argv[i], "--truth-seeds") && i + 1 < argc) {
			g_truth_seeds = atoi(argv[++i]);
			if (g_truth_seeds != 1 && g_truth_seeds != 2) {
				fprintf(stderr, "bench_render: --truth-seeds %s: 1 or 2\n", argv[i]);
				return 2;
			}
		}
		else if (!strcmp(argv[i], "--no-extrapolation"))
			no_extrapolation = true;
		else if (!strcmp(argv[i], "--no-exit-points"))
			no_exit_points = true;
		else if (!strcmp(argv[i], "--no-depth-refine"))
			no_depth_refine = true;
		else if (!strcmp(argv[i], "--no-mirror"))
			no_mirror = true;
		else if (!strcmp(argv[i], "--judge-views"))
			g_judge_views = true;
		else if (!strcmp(argv[i], "--no-rim-lobes"))
			no_rim_lobes = true;
		else if (!strcmp(argv[i], "--carry-transmissive"))
			no_carry_transmissive = false;
		else if (!strcmp(argv[i], "--no-carry-transmissive"))
			no_carry_transmissive = true;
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
		m.no_exit_points = no_exit_points;
		if (!floor) /* marked as done: rnd_render leaves the fitted lobes as they are */
			for (size_t v = 0; v < m.n_views; v++)
				m.view[v].em_footprint[0] = m.view[v].em_footprint[1] = true;
		if (paper_em)
			for (size_t v = 0; v < m.n_views; v++) {
				int c = m.view[v].camera;
				if (c != 0)
					img_free(&m.view[v].em);
				if (c != 4 && c != 5)
					img_free(&m.view[v].em_bottom);
			}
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
					bench_rnd_opts(&o);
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
