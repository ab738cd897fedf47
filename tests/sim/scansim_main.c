/*
 * scansim — the simulated rig (DESIGN §8).
 *
 *   scansim render       one camera frame of a rig state (radiance, or sensor DN)
 *   scansim transport    trace and save one viewpoint's transport.bin
 *   scansim capture-set  a whole capture set of one viewpoint for a plan (DESIGN §3)
 *   scansim truth        true alpha, true transport and the rig of a viewpoint
 *   scansim truth-render the object alone in an environment map from any pose
 *   scansim serve        the rig's devices on their real protocols (tests/sim/serve.c)
 *   scansim operator     the person at the rig in a calibration plan (tests/sim/sim_operator.h)
 *   scansim nominal-rig  a seeded nominal rig: what a lab knows before calibrating
 *   scansim calib-set    the geometric calibration session's images (workers/calib_set.h)
 *   scansim envmap       a lat-long map from a formula (tests/sim/envgen.h)
 *
 * Every command takes --rig (default etc/rig-sim.json) and --scene NAME|FILE
 * (NAME is tests/sim/scenes/NAME.json); `scansim CMD --help` lists the rest.
 * Numeric options are parsed strictly and range-checked (lib/cliarg.h): a NaN,
 * an infinity, trailing text or a value out of range is a usage error naming
 * the option.
 */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "daemon/spool.h"
#include "lib/atomic_file.h"
#include "lib/blasthreads.h"
#include "lib/capture_set.h"
#include "lib/cliarg.h"
#include "lib/exrio.h"
#include "lib/log.h"
#include "lib/metrics.h"
#include "lib/monoclock.h"
#include "lib/pattern.h"
#include "lib/plan.h"
#include "lib/pngio.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "lib/json_util.h"
#include "tests/sim/calib_judge.h"
#include "tests/sim/calib_session.h"
#include "tests/sim/calib_shoot.h"
#include "tests/sim/nominal_rig.h"
#include "tests/sim/envgen.h"
#include "tests/sim/scene.h"
#include "tests/sim/sensor.h"
#include "tests/sim/serve.h"
#include "tests/sim/sim_operator.h"
#include "tests/sim/simopts.h"
#include "tests/sim/trace.h"
#include "tests/sim/transport.h"
#include "tests/sim/truth.h"
#include "workers/calib_rig.h"
#include "workers/calib_set.h"
#include "workers/hdr.h"

struct args {
	struct sim_common w;    /* the world and how to trace it (tests/sim/simopts.h);
				 * --scene none (render): w.empty, w.scene_arg NULL */
	const char *out, *plan_path, *transport_path;
	const char *pattern, *pattern_bottom, *envmap, *preview, *alpha_out;
	const char *merge_rig;  /* capture-set: the rig the HDR merge reads (scannerd's), else --rig */
	int camera, light, depth;
	double turntable_deg, arc_deg, exposure_ms, gain, orbit[3], fov_deg;
	bool have_orbit, noise, noiseless, direct, no_reference;
};

static void usage(FILE *f)
{
	fputs("usage: scansim COMMAND [options]\n"
	      "commands:\n"
	      "  render       --camera C --turntable-deg T --pattern SPEC [--pattern-bottom SPEC]\n"
	      "               [--light I [--arc-deg A]] [--exposure-ms E [--gain G] [--noise]]\n"
	      "               [--transport FILE] [--direct] --out FILE.exr|FILE.png\n"
	      "  transport    --camera C --turntable-deg T --out transport.bin\n"
	      "  capture-set  --camera C --turntable-deg T --plan P --out DIR [--noiseless]\n"
	      "               [--merge-rig FILE (the rig the HDR merge reads: response, noise;\n"
	      "               the one scannerd would be given; default --rig)]\n"
	      "  truth        --camera C --turntable-deg T --out DIR [--plan P]\n"
	      "  truth-render --envmap E.exr (--camera C | --orbit AZ,EL,DIST) [--turntable-deg T]\n"
	      "               --out FILE [--alpha-out A.exr (coverage from the same rays)]\n"
	      "  compare      RESULT.exr TRUTH.exr [--mask M.exr | --box A.exr] [--diff D.png]\n"
	      "               (PSNR, SSIM; DESIGN §9; --box: over the bounding box of A > 0, padded\n"
	      "               by 2 px, the object box of bench_render)\n"
	      "  tonemap      IN.exr OUT.png [--stops S]  (an sRGB preview)\n"
	      "  envmap       KIND OUT.exr [--size WxH (512x256)]  a lat-long map from a formula\n"
	      "               (tests/sim/envgen.h): sun-sky (a small bright sun), bands (colour bands\n"
	      "               round the horizon)\n"
	      "  serve        --scene S [--time-scale F] [--faults FILE] [--ready-file PATH]\n"
	      "  operator     --daemon SOCKET --sim CONTROL [--ss N] [--delay-ms MS] [--timeout S]\n"
	      "               (does a calibration plan's operator steps to the simulated rig)\n"
	      "  version      the simulator's version (transport N): caches of another are stale\n"
	      "  nominal-rig  --seed N --out FILE [--rig TRUE]  (CAD-level errors; etc/rig-nominal.json is seed 1)\n"
	      "  calib-set    --out DIR [--rig TRUE] [--preset full|demo (then the options it sets)]\n"
	      "               [--tilts A,B,C] [--steps N] [--pin-shots N] [--max-step-deg D]\n"
	      "               [--ss N] [--seed N] [--threads N] [--noiseless] [--sections board,graycode,response,flat,ball|all]\n"
	      "               [--bottom-angles N] [--ramp-exposures N] [--flat-pairs N] [--ball-positions N] [--arcs N]\n"
	      "               [--gray-steps N (phase steps, 8)]\n"
	      "               [--spp N] [--cache DIR] [--cameras I,J] [--quiet]  (every calibration image, from the true rig)\n"
	      "  calib-judge  --rig CALIBRATED [--truth TRUE] [--scale K] [--camera-scale K]  issue 15's targets\n"
	      "               table; exit 1 naming every quantity out of target (K > 1: targets loosened K times,\n"
	      "               all or the cameras' and the axis': reduced sets)\n"
	      "common options:\n"
	      "  --rig FILE (etc/rig-sim.json)   --scene NAME|FILE   --size WxH (resample the camera)\n"
	      "  --scene none: the empty turntable (render, serve: object-free references)\n"
	      "  --spp N (16)  --spp-edge N (64)  --seed N (1)  --threads N  --cache DIR\n"
	      "patterns: black | white | sweep:dir=DX,DY:offset=PX:sigma=PX |\n"
	      "          sinusoid:wavelength=PX:dir=DX,DY:phase=RAD:c0=R,G,B:c1=R,G,B | image:FILE\n",
	      f);
}

static int parse_args(int argc, char **argv, struct args *a, struct vt_err *err)
{
	enum { O_CAMERA = 256, O_TT, O_PATTERN, O_PATTERN_BOTTOM, O_LIGHT, O_ARC, O_EXPOSURE,
	       O_GAIN, O_NOISE, O_OUT, O_PLAN, O_NOISELESS, O_TRANSPORT, O_DIRECT, O_ENVMAP,
	       O_ORBIT, O_FOV, O_DEPTH, O_PREVIEW, O_NO_REF, O_ALPHA_OUT, O_MERGE_RIG, O_HELP };
	static const struct option opts[] = {
		{ "camera", required_argument, 0, O_CAMERA },
		{ "turntable-deg", required_argument, 0, O_TT },
		{ "pattern", required_argument, 0, O_PATTERN },
		{ "pattern-bottom", required_argument, 0, O_PATTERN_BOTTOM },
		{ "light", required_argument, 0, O_LIGHT },
		{ "arc-deg", required_argument, 0, O_ARC },
		{ "exposure-ms", required_argument, 0, O_EXPOSURE },
		{ "gain", required_argument, 0, O_GAIN },
		{ "noise", no_argument, 0, O_NOISE },
		{ "out", required_argument, 0, O_OUT },
		{ "plan", required_argument, 0, O_PLAN },
		{ "noiseless", no_argument, 0, O_NOISELESS },
		{ "transport", required_argument, 0, O_TRANSPORT },
		{ "direct", no_argument, 0, O_DIRECT },
		{ "envmap", required_argument, 0, O_ENVMAP },
		{ "orbit", required_argument, 0, O_ORBIT },
		{ "fov-deg", required_argument, 0, O_FOV },
		{ "alpha-depth", required_argument, 0, O_DEPTH },
		{ "preview", required_argument, 0, O_PREVIEW },
		{ "no-reference", no_argument, 0, O_NO_REF },
		{ "alpha-out", required_argument, 0, O_ALPHA_OUT },
		{ "merge-rig", required_argument, 0, O_MERGE_RIG },
		{ "help", no_argument, 0, O_HELP },
		SIMOPT_LONG_OPTIONS,
		{ 0, 0, 0, 0 },
	};
	/* --orbit AZ,EL,DIST: degrees, degrees, mm from the target */
	static const double orbit_lo[3] = { -3600, -90, 1 }, orbit_hi[3] = { 3600, 90, 1e6 };
	int c, rc = 0;

	memset(a, 0, sizeof(*a));
	simopt_defaults(&a->w, NULL);
	a->light = -1;
	a->fov_deg = 30;
	optind = 1;
	while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
		const char *o = c >= O_CAMERA && c < O_HELP ? opts[c - O_CAMERA].name : "";
		char opt[40];
		if (simopt_parse(c, optarg, &a->w, &rc, err)) {
			if (rc)
				return rc;
			continue;
		}
		snprintf(opt, sizeof(opt), "--%s", o);
		switch (c) {
		case O_CAMERA: rc = cliarg_int(opt, optarg, 0, RIG_MAX_CAMERAS - 1, &a->camera, err); break;
		case O_TT: rc = cliarg_double(opt, optarg, -3600, 3600, &a->turntable_deg, err); break;
		case O_PATTERN: a->pattern = optarg; break;
		case O_PATTERN_BOTTOM: a->pattern_bottom = optarg; break;
		case O_LIGHT: rc = cliarg_int(opt, optarg, 0, 63, &a->light, err); break;
		case O_ARC: rc = cliarg_double(opt, optarg, -3600, 3600, &a->arc_deg, err); break;
		case O_EXPOSURE: rc = cliarg_double(opt, optarg, 0, 1e7, &a->exposure_ms, err); break;
		case O_GAIN: rc = cliarg_double(opt, optarg, 0, 1e6, &a->gain, err); break;
		case O_NOISE: a->noise = true; break;
		case O_OUT: a->out = optarg; break;
		case O_PLAN: a->plan_path = optarg; break;
		case O_NOISELESS: a->noiseless = true; break;
		case O_TRANSPORT: a->transport_path = optarg; break;
		case O_DIRECT: a->direct = true; break;
		case O_ENVMAP: a->envmap = optarg; break;
		case O_ORBIT:
			rc = cliarg_list(opt, optarg, 3, orbit_lo, orbit_hi, "AZ,EL,DIST", a->orbit, err);
			a->have_orbit = true;
			break;
		case O_FOV: rc = cliarg_double(opt, optarg, 0.1, 170, &a->fov_deg, err); break;
		case O_DEPTH: rc = cliarg_int(opt, optarg, 1, 14, &a->depth, err); break;
		case O_PREVIEW: a->preview = optarg; break;
		case O_NO_REF: a->no_reference = true; break;
		case O_ALPHA_OUT: a->alpha_out = optarg; break;
		case O_MERGE_RIG: a->merge_rig = optarg; break;
		case O_HELP: usage(stdout); exit(0);
		default: return vt_errf(err, -VT_EUSAGE, "unknown option (see scansim --help)");
		}
		if (rc)
			return rc;
	}
	if (optind < argc)
		return vt_errf(err, -VT_EUSAGE, "unexpected argument \"%s\"", argv[optind]);
	simopt_finish(&a->w);
	if (a->w.empty)
		a->w.scene_arg = NULL; /* the rig without an object: only `render` takes it */
	return 0;
}

static int load_world(const struct args *a, struct rig *rig, struct scene **scene,
		      bool need_scene, struct vt_err *err)
{
	int rc = rig_load(a->w.rig_path, rig, err);

	if (rc)
		return rc;
	if (a->camera < 0 || (size_t)a->camera >= rig->n_cameras)
		return vt_errf(err, -VT_EUSAGE, "--camera %d: the rig has cameras 0..%zu", a->camera,
			       rig->n_cameras - 1);
	if (a->w.width && (rc = rig_camera_resize(&rig->cam[a->camera], a->w.width, a->w.height, err)))
		return rc;
	*scene = NULL;
	if (!a->w.scene_arg) {
		if (need_scene)
			return vt_errf(err, -VT_EUSAGE, "--scene is required");
		return 0;
	}
	return scene_load(a->w.scene_path, scene, err);
}

static uint64_t world_id(const struct args *a)
{
	uint64_t h = 0x76697472696e65ull;

	tr_hash_file(a->w.rig_path, &h, NULL);
	if (a->w.scene_arg)
		tr_hash_file(a->w.scene_path, &h, NULL);
	return h;
}

static struct tr_opts tr_opts_of(const struct args *a, bool object, const double *arc, int n_arc)
{
	struct tr_opts o = { .spp = a->w.spp, .spp_edge = a->w.spp_edge, .seed = a->w.seed,
			     .threads = a->w.threads, .n_arc = n_arc, .arc_deg = arc,
			     .object_present = object };
	return o;
}

/* Monitor images for a rig state; mon[m] stays zeroed (black) without a pattern. */
static int render_monitors(const struct rig *rig, const struct pattern *back,
			   const struct pattern *bottom, struct vt_image mon[2], struct vt_err *err)
{
	int rc;

	memset(mon, 0, 2 * sizeof(*mon));
	if (back && (rc = pat_render(back, rig->mon[RIG_BACK].width_px, rig->mon[RIG_BACK].height_px,
				     &mon[0], err)))
		return rc;
	if (bottom && rig->n_monitors > 1 &&
	    (rc = pat_render(bottom, rig->mon[RIG_BOTTOM].width_px, rig->mon[RIG_BOTTOM].height_px,
			     &mon[1], err))) {
		img_free(&mon[0]);
		return rc;
	}
	return 0;
}

static bool ends_with(const char *s, const char *suffix)
{
	size_t n = strlen(s), m = strlen(suffix);
	return n >= m && !strcasecmp(s + n - m, suffix);
}

static int write_image(const char *path, const struct vt_image *img, double preview_stops,
		       struct vt_err *err)
{
	if (ends_with(path, ".png"))
		return pngio_write_preview(path, img, preview_stops, err);
	return exrio_write_rgb(path, img, NULL, err);
}

/* The sensor and the HDR merge of one capture: radiance in, merged radiance out,
 * with the merge's variance and flags (the same hdr_merge_var as scannerd's
 * spool writer, so a capture set from here carries what a spool's does). The
 * sensor is cam (the truth); the merge reads mcam (response, noise: what
 * scannerd was given). */
static int shoot(const struct rig_camera *cam, const struct rig_camera *mcam,
		 const struct vt_image *radiance,
		 const double *exposures_ms, size_t n, double gain, uint64_t seed_base, int camera,
		 double tt, const char *spec, int light, double arc, struct vt_image *merged,
		 struct vt_image *var, struct vt_image *flags, struct vt_err *err)
{
	struct vt_image dn[HDR_MAX_EXPOSURES], rgb[HDR_MAX_EXPOSURES];
	struct hdr_exposure ex[HDR_MAX_EXPOSURES];
	int rc = 0;

	memset(dn, 0, sizeof(dn));
	memset(rgb, 0, sizeof(rgb));
	for (size_t i = 0; i < n && !rc; i++) {
		struct sensor_shot s = { .exposure_ms = exposures_ms[i], .gain = gain, .noise = true };
		s.seed = sensor_capture_seed(seed_base, camera, tt, spec, light, arc, exposures_ms[i]);
		/* capture sets hold RGB radiance: a Bayer camera is simulated unmosaiced here */
		struct rig_camera c = *cam;
		c.bayer = false;
		rc = sensor_expose(&c, radiance, &s, &dn[i], err);
		ex[i] = (struct hdr_exposure){ &dn[i], exposures_ms[i], gain };
	}
	if (!rc)
		rc = hdr_merge_var(mcam, ex, n, NULL, merged, var, flags, err);
	for (size_t i = 0; i < n; i++) {
		img_free(&dn[i]);
		img_free(&rgb[i]);
	}
	return rc;
}

static int cmd_render(struct args *a, struct vt_err *err)
{
	struct rig rig;
	struct scene *scene = NULL;
	struct pattern pb, pbot;
	struct vt_image mon[2], frame = { 0 }, out = { 0 };
	struct transport tr = { 0 };
	float *levels = NULL;
	double t0 = mono_s();
	int rc;

	if (!a->out || !a->pattern)
		return vt_errf(err, -VT_EUSAGE, "render needs --pattern and --out");
	if ((rc = pat_parse(a->pattern, &pb, err)) ||
	    (a->pattern_bottom && (rc = pat_parse(a->pattern_bottom, &pbot, err))))
		return rc;
	if ((rc = load_world(a, &rig, &scene, !a->transport_path && !a->w.empty, err)))
		return rc;
	if (a->light >= (int)rig.n_lights) {
		rc = vt_errf(err, -VT_EUSAGE, "--light %d: the rig has %zu lights", a->light, rig.n_lights);
		goto out;
	}
	if ((rc = render_monitors(&rig, &pb, a->pattern_bottom ? &pbot : NULL, mon, err)))
		goto out;
	const struct vt_image *const monp[2] = { &mon[0], mon[1].data ? &mon[1] : NULL };
	if (a->light >= 0) {
		levels = calloc(rig.n_lights * 3, sizeof(float));
		if (!levels) {
			rc = -ENOMEM;
			goto out;
		}
		for (int c = 0; c < 3; c++)
			levels[a->light * 3 + c] = 1.0f;
	}
	struct tr_opts o = tr_opts_of(a, !a->w.empty, &a->arc_deg, 1);
	if (a->direct) {
		rc = tr_render_direct(&rig, scene, a->camera, a->turntable_deg, &o, monp, levels, &frame,
				      err);
	} else {
		if (a->transport_path)
			rc = tr_load(a->transport_path, &tr, err);
		else
			rc = tr_cached(a->w.cache, world_id(a), &rig, scene, a->camera, a->turntable_deg, &o,
				       &tr, err);
		if (!rc && a->light >= 0 && tr.n_arc != 1)
			rc = vt_errf(err, -VT_EUSAGE, "--light with a transport of %u arc angles", tr.n_arc);
		if (!rc)
			rc = img_alloc(&frame, tr.width, tr.height, 3, err);
		if (!rc)
			rc = tr_synthesize(&tr, monp, levels, &frame, a->w.threads, err);
	}
	if (rc)
		goto out;
	if (a->exposure_ms > 0) {
		struct sensor_shot s = { .exposure_ms = a->exposure_ms, .gain = a->gain,
					 .noise = a->noise };
		s.seed = sensor_capture_seed(a->w.seed, a->camera, a->turntable_deg, a->pattern, a->light,
					     a->arc_deg, a->exposure_ms);
		if ((rc = sensor_expose(&rig.cam[a->camera], &frame, &s, &out, err)))
			goto out;
		if (ends_with(a->out, ".png")) {
			/* DN as 16-bit PNG, scaled to the full 16-bit range */
			double scale = 1.0 / (double)((1u << rig.cam[a->camera].bits) - 1);
			struct vt_image rgb = { 0 };
			if ((rc = img_alloc(&rgb, out.width, out.height, 3, err)))
				goto out;
			for (size_t p = 0; p < out.width * out.height; p++)
				for (int c = 0; c < 3; c++)
					rgb.data[p * 3 + c] = (float)(out.data[p * out.channels +
									    (out.channels == 3 ? c : 0)] * scale);
			rc = pngio_write16(a->out, &rgb, err);
			img_free(&rgb);
		} else {
			static const char *const rgbn[] = { "R", "G", "B" }, *const y[] = { "Y" };
			rc = exrio_write(a->out, &out, out.channels == 3 ? rgbn : y, NULL, err);
		}
	} else {
		rc = write_image(a->out, &frame, 0, err);
	}
	if (!rc)
		vt_info("scansim", "render: wrote %s (%.3f s)", a->out, mono_s() - t0);
out:
	free(levels);
	img_free(&mon[0]);
	img_free(&mon[1]);
	img_free(&frame);
	img_free(&out);
	tr_free(&tr);
	scene_free(scene);
	return rc;
}

static int cmd_transport(struct args *a, struct vt_err *err)
{
	struct rig rig;
	struct scene *scene = NULL;
	struct transport tr;
	double t0 = mono_s(), arc = a->arc_deg;
	int rc;

	if (!a->out)
		return vt_errf(err, -VT_EUSAGE, "transport needs --out");
	if ((rc = load_world(a, &rig, &scene, true, err)))
		return rc;
	struct tr_opts o = tr_opts_of(a, true, &arc, 1);
	if ((rc = tr_compute(&rig, scene, a->camera, a->turntable_deg, &o, &tr, err)) == 0) {
		double t = mono_s() - t0;
		rc = tr_save(&tr, a->out, err);
		printf("transport %s camera %d at %g deg: %ux%u, %llu samples (%.2f per pixel), %.1f MiB, %.2f s\n",
		       scene_name(scene), a->camera, a->turntable_deg, tr.width, tr.height,
		       (unsigned long long)tr.n_samples, (double)tr.n_samples / (tr.width * tr.height),
		       tr_bytes(&tr) / 1048576.0, t);
		tr_free(&tr);
	}
	scene_free(scene);
	return rc;
}

/* Light levels for the capture-set's lights: slot (rotation * n_lights + light) at full power. */
static void light_levels(float *levels, size_t n_slots, const struct plan_step *st, size_t n_lights)
{
	memset(levels, 0, n_slots * 3 * sizeof(float));
	if (st->light < 0)
		return;
	size_t slot = st->rotation * n_lights + (size_t)st->light;
	if (slot < n_slots)
		levels[slot * 3] = levels[slot * 3 + 1] = levels[slot * 3 + 2] = 1.0f;
}

static int cmd_capture_set(struct args *a, struct vt_err *err)
{
	struct rig rig;
	struct scene *scene = NULL;
	struct plan plan;
	struct transport tr = { 0 }, ref = { 0 };
	struct capture_set cs;
	struct rig *mrig = NULL;
	struct vt_image mon[2] = { { 0 } }, frame = { 0 }, merged = { 0 }, var = { 0 }, flags = { 0 };
	double *arcs = NULL, t0 = mono_s(), exposures[PLAN_MAX_BRACKET];
	float *levels = NULL;
	size_t n_slots, written = 0;
	int rc;

	memset(&cs, 0, sizeof(cs));
	if (!a->out || !a->plan_path)
		return vt_errf(err, -VT_EUSAGE, "capture-set needs --plan and --out");
	if ((rc = plan_load(a->plan_path, &plan, err)) ||
	    (rc = load_world(a, &rig, &scene, true, err)))
		return rc;
	if ((rc = af_mkdirs(a->out, err)))
		goto out;
	arcs = calloc(plan.rotations + 1, sizeof(double));
	n_slots = (plan.rotations ? plan.rotations : 1) * rig.n_lights;
	levels = calloc(n_slots * 3, sizeof(float));
	if (!arcs || !levels) {
		rc = -ENOMEM;
		goto out;
	}
	for (size_t r = 0; r < plan.rotations; r++)
		arcs[r] = (double)r * plan.rotation_step_deg;
	struct tr_opts o = tr_opts_of(a, true, arcs, (int)plan.rotations);
	vt_info("scansim", "capture-set: tracing %s camera %d at %g deg", scene_name(scene), a->camera,
		a->turntable_deg);
	if ((rc = tr_cached(a->w.cache, world_id(a), &rig, scene, a->camera, a->turntable_deg, &o, &tr,
			    err)))
		goto out;
	bool want_alpha = plan.stage[PLAN_ALPHA].enabled;
	if (want_alpha) {
		struct tr_opts r = tr_opts_of(a, false, NULL, 0);
		if ((rc = tr_cached(a->w.cache, world_id(a), &rig, NULL, a->camera, a->turntable_deg, &r,
				    &ref, err)))
			goto out;
	}
	const struct rig_camera *cam = &rig.cam[a->camera], *mcam = cam;
	if (a->merge_rig) {
		if (!(mrig = malloc(sizeof(*mrig)))) {
			rc = -ENOMEM;
			goto out;
		}
		if ((rc = rig_load(a->merge_rig, mrig, err)))
			goto out;
		if ((size_t)a->camera >= mrig->n_cameras) {
			rc = vt_errf(err, -VT_EUSAGE, "--merge-rig %s: no camera %d", a->merge_rig,
				     a->camera);
			goto out;
		}
		mcam = &mrig->cam[a->camera];
		if (a->w.width && (rc = rig_camera_resize(&mrig->cam[a->camera], a->w.width,
							   a->w.height, err)))
			goto out;
		if (mcam->width != cam->width || mcam->height != cam->height || mcam->bits != cam->bits) {
			rc = vt_errf(err, -VT_EUSAGE,
				     "--merge-rig %s: camera %d is %zux%zu at %d bits, the true one %zux%zu at %d",
				     a->merge_rig, a->camera, mcam->width, mcam->height, mcam->bits,
				     cam->width, cam->height, cam->bits);
			goto out;
		}
	}
	snprintf(cs.dir, sizeof(cs.dir), "%s", a->out);
	cs.camera = a->camera;
	snprintf(cs.serial, sizeof(cs.serial), "%s", cam->serial);
	cs.width = cam->width;
	cs.height = cam->height;
	cs.turntable_deg = a->turntable_deg;
	cs.noiseless = a->noiseless;
	for (size_t m = 0; m < rig.n_monitors; m++) {
		snprintf(cs.monitor[m].name, sizeof(cs.monitor[m].name), "%s", rig.mon[m].name);
		cs.monitor[m].width_px = rig.mon[m].width_px;
		cs.monitor[m].height_px = rig.mon[m].height_px;
	}
	cs.n_monitors = rig.n_monitors;
	if ((rc = img_alloc(&frame, cam->width, cam->height, 3, err)))
		goto out;
	for (size_t k = 0; k < plan.steps_per_position; k++) {
		struct plan_step st;
		char spec[512], path[PATH_MAX + 200];
		if ((rc = plan_step(&plan, k, rig.mon[RIG_BACK].width_px, rig.mon[RIG_BACK].height_px,
				    rig.mon[RIG_BOTTOM].width_px, rig.mon[RIG_BOTTOM].height_px, &st)))
			goto out;
		if (!plan_step_has_camera(&plan, &st, a->camera))
			continue;
		if ((rc = render_monitors(&rig, &st.back, rig.n_monitors > 1 ? &st.bottom : NULL, mon, err)))
			goto out;
		const struct vt_image *const monp[2] = { &mon[0], mon[1].data ? &mon[1] : NULL };
		light_levels(levels, n_slots, &st, rig.n_lights);
		/* the noise seed names what was shown: a bottom-monitor sweep by its own pattern */
		pat_format(st.image.monitor == RIG_BOTTOM ? &st.bottom : &st.back, spec, sizeof(spec));
		size_t n_exp = st.hdr ? plan.n_bracket : 1;
		for (size_t i = 0; i < n_exp; i++)
			exposures[i] = (st.hdr ? plan.bracket_us[i] : plan.single_us) / 1000.0;
		for (int pass = 0; pass < (st.stage == PLAN_ALPHA && !a->no_reference ? 2 : 1); pass++) {
			/* pass 1: the object-free reference of an alpha backdrop */
			const struct transport *t = pass ? &ref : &tr;
			const char *file = pass ? st.image.reference : st.image.file;
			if ((rc = tr_synthesize(t, monp, levels, &frame, a->w.threads, err)))
				goto out;
			const struct vt_image *result = &frame;
			if (!a->noiseless) {
				img_free(&merged);
				img_free(&var);
				img_free(&flags);
				/* the reference is another capture (the object away): its own
				 * noise, not the capture's draws again (C - B would cancel it) */
				char rspec[600];
				snprintf(rspec, sizeof(rspec), "%s%s", spec, pass ? " reference" : "");
				if ((rc = shoot(cam, mcam, &frame, exposures, n_exp, pow(10, plan.gain_db / 20),
						a->w.seed, a->camera, a->turntable_deg, rspec, st.light,
						st.arc_deg, &merged, &var, &flags, err)))
					goto out;
				result = &merged;
			}
			cs_path(&cs, file, path, sizeof(path));
			if (a->noiseless) {
				struct exrio_write_opts wo = { .tiled = true, .tile_w = plan.tile_px,
							       .tile_h = plan.tile_px, .half = true,
							       .compression = EXRIO_ZIP };
				rc = exrio_write_rgb(path, result, &wo, err);
			} else { /* R, G, B, flags, variance.R/G/B: the spool's capture form */
				rc = spool_write_capture(path, result, &var, &flags, plan.tile_px, NULL, err);
			}
			if (rc)
				goto out;
			written++;
			if (a->preview && !pass && (st.stage == PLAN_ALPHA ||
						    (st.stage == PLAN_ENVMATTE && st.image.kind == CS_SWEEP &&
						     st.image.pat.dir[0] > 0.1 && st.image.pat.dir[1] > 0.1))) {
				char png[PATH_MAX + 300];
				snprintf(png, sizeof(png), "%s/%s.png", a->preview, st.stem);
				if ((rc = af_mkdirs(a->preview, err)) ||
				    (rc = pngio_write_preview(png, result, 0, err)))
					goto out;
			}
		}
		if ((rc = cs_add(&cs, &st.image))) {
			rc = vt_errf(err, rc, "out of memory");
			goto out;
		}
		img_free(&mon[0]);
		img_free(&mon[1]);
	}
	if ((rc = cs_save(&cs, err)))
		goto out;
	printf("capture set %s: %zu images (%s) in %.1f s\n", a->out, written,
	       a->noiseless ? "noiseless radiance" : "HDR-merged from the bracket", mono_s() - t0);
out:
	img_free(&mon[0]);
	img_free(&mon[1]);
	img_free(&frame);
	img_free(&merged);
	img_free(&var);
	img_free(&flags);
	free(mrig);
	tr_free(&tr);
	tr_free(&ref);
	cs_free(&cs);
	free(arcs);
	free(levels);
	scene_free(scene);
	return rc;
}

static int cmd_truth(struct args *a, struct vt_err *err)
{
	struct rig rig;
	struct scene *scene = NULL;
	struct vt_image alpha = { 0 };
	struct transport tr = { 0 };
	struct plan plan;
	double *arcs = NULL, t0 = mono_s();
	int n_arc = 0, rc;
	char path[PATH_MAX + 64];

	if (!a->out)
		return vt_errf(err, -VT_EUSAGE, "truth needs --out");
	if ((rc = load_world(a, &rig, &scene, true, err)) || (rc = af_mkdirs(a->out, err)))
		goto out;
	if (a->plan_path) {
		if ((rc = plan_load(a->plan_path, &plan, err)))
			goto out;
		arcs = calloc(plan.rotations + 1, sizeof(double));
		if (!arcs) {
			rc = -ENOMEM;
			goto out;
		}
		for (size_t r = 0; r < plan.rotations; r++)
			arcs[r] = (double)r * plan.rotation_step_deg;
		n_arc = (int)plan.rotations;
	}
	struct truth_alpha_opts ao = { .depth = a->depth, .threads = a->w.threads };
	if ((rc = truth_alpha(&rig, scene, a->camera, a->turntable_deg, &ao, &alpha, err)))
		goto out;
	static const char *const an[] = { "A" };
	snprintf(path, sizeof(path), "%s/alpha.exr", a->out);
	if ((rc = exrio_write(path, &alpha, an, NULL, err)))
		goto out;
	struct tr_opts o = tr_opts_of(a, true, arcs, n_arc);
	if ((rc = tr_cached(a->w.cache, world_id(a), &rig, scene, a->camera, a->turntable_deg, &o, &tr,
			    err)))
		goto out;
	snprintf(path, sizeof(path), "%s/transport.bin", a->out);
	if ((rc = tr_save(&tr, path, err)))
		goto out;
	{
		const struct rig_camera *c = &rig.cam[a->camera];
		json_t *j = json_pack("{s:s,s:s,s:s,s:i,s:f,s:{s:I,s:I,s:f,s:f,s:f,s:f,s:[f,f,f,f,f],"
				      "s:[f,f,f],s:[f,f,f,f,f,f,f,f,f]}}",
				      "rig_file", a->w.rig_path, "scene", scene_name(scene), "alpha",
				      "alpha.exr (A: area coverage)", "camera", a->camera, "turntable_deg",
				      a->turntable_deg, "camera_model", "width", (json_int_t)c->width,
				      "height", (json_int_t)c->height, "fx", c->fx, "fy", c->fy, "cx", c->cx,
				      "cy", c->cy, "distortion", c->dist[0], c->dist[1], c->dist[2],
				      c->dist[3], c->dist[4], "center_mm", c->center.x, c->center.y,
				      c->center.z, "rotation", c->R.m[0][0], c->R.m[0][1], c->R.m[0][2],
				      c->R.m[1][0], c->R.m[1][1], c->R.m[1][2], c->R.m[2][0], c->R.m[2][1],
				      c->R.m[2][2]);
		char *text = json_dumps(j, JSON_INDENT(1) | JSON_REAL_PRECISION(17));
		snprintf(path, sizeof(path), "%s/truth.json", a->out);
		rc = text ? af_write(path, text, strlen(text), err) : -ENOMEM;
		free(text);
		json_decref(j);
	}
	if (!rc)
		printf("truth %s: alpha.exr, transport.bin (%llu samples), truth.json in %.1f s\n", a->out,
		       (unsigned long long)tr.n_samples, mono_s() - t0);
out:
	img_free(&alpha);
	tr_free(&tr);
	free(arcs);
	scene_free(scene);
	return rc;
}

static int cmd_truth_render(struct args *a, struct vt_err *err)
{
	struct rig rig;
	struct scene *scene = NULL;
	struct vt_image env = { 0 }, out = { 0 }, alpha = { 0 };
	struct rig_camera cam;
	int rc;

	size_t w = a->w.width, h = a->w.height;

	if (!a->out || !a->envmap)
		return vt_errf(err, -VT_EUSAGE, "truth-render needs --envmap and --out");
	if (a->have_orbit)
		a->w.width = a->w.height = 0; /* --size is the orbit camera's, not a rig camera's */
	rc = load_world(a, &rig, &scene, true, err);
	a->w.width = w;
	a->w.height = h;
	if (rc)
		return rc;
	if ((rc = exrio_read_rgb(a->envmap, &env, err)))
		goto out;
	cam = rig.cam[a->camera];
	if (a->have_orbit) {
		rig_orbit_camera(a->orbit[0], a->orbit[1], a->orbit[2], w ? w : 512, h ? h : 512,
				 a->fov_deg, &cam);
	}
	struct truth_render_opts o = { .spp = a->w.spp, .seed = a->w.seed, .threads = a->w.threads };
	if ((rc = truth_render(&cam, scene, a->turntable_deg, &env, &o, &out,
			       a->alpha_out ? &alpha : NULL, err)))
		goto out;
	rc = write_image(a->out, &out, 0, err);
	if (!rc && a->alpha_out) {
		static const char *const an[] = { "A" };
		rc = exrio_write(a->alpha_out, &alpha, an, NULL, err);
	}
out:
	img_free(&env);
	img_free(&out);
	img_free(&alpha);
	scene_free(scene);
	return rc;
}

/*
 * The object box of an alpha image (first channel): 1 over the bounding box of
 * its pixels > 0 padded by 2 px, 0 elsewhere (as bench_render's object_box).
 */
static int box_mask_of(const char *path, struct vt_image *mask, struct vt_err *err)
{
	struct vt_image al = { 0 };
	int rc = exrio_read(path, NULL, 0, &al, err);
	if (rc)
		return rc;
	long x0 = (long)al.width, y0 = (long)al.height, x1 = -1, y1 = -1;
	for (size_t y = 0; y < al.height; y++)
		for (size_t x = 0; x < al.width; x++)
			if (img_px(&al, x, y)[0] > 0) {
				x0 = (long)x < x0 ? (long)x : x0;
				y0 = (long)y < y0 ? (long)y : y0;
				x1 = (long)x > x1 ? (long)x : x1;
				y1 = (long)y > y1 ? (long)y : y1;
			}
	if (x1 < 0) {
		img_free(&al);
		return vt_errf(err, -VT_ERANGE, "%s: no pixel of the object (alpha > 0): no box", path);
	}
	if (!(rc = img_alloc(mask, al.width, al.height, 1, err)))
		for (long y = y0 - 2 < 0 ? 0 : y0 - 2; y <= y1 + 2 && y < (long)al.height; y++)
			for (long x = x0 - 2 < 0 ? 0 : x0 - 2; x <= x1 + 2 && x < (long)al.width; x++)
				mask->data[(size_t)y * al.width + (size_t)x] = 1;
	img_free(&al);
	return rc;
}

static int cmd_compare(int argc, char **argv, struct vt_err *err)
{
	struct vt_image a = { 0 }, b = { 0 }, mask = { 0 }, diff = { 0 };
	const char *mask_path = NULL, *diff_path = NULL, *box_path = NULL;
	struct metrics m;
	int rc;

	for (int i = 3; i + 1 < argc; i += 2) {
		if (!strcmp(argv[i], "--mask") && !box_path)
			mask_path = argv[i + 1];
		else if (!strcmp(argv[i], "--box") && !mask_path)
			box_path = argv[i + 1];
		else if (!strcmp(argv[i], "--diff"))
			diff_path = argv[i + 1];
		else
			argc = -1;
	}
	if (argc < 3 || argc % 2 == 0)
		return vt_errf(err, -VT_EUSAGE,
			       "usage: scansim compare RESULT.exr TRUTH.exr [--mask M.exr | --box A.exr] "
			       "[--diff D.png]");
	if ((rc = exrio_read_rgb(argv[1], &a, err)) || (rc = exrio_read_rgb(argv[2], &b, err)))
		goto out;
	if (mask_path && (rc = exrio_read(mask_path, NULL, 0, &mask, err)))
		goto out;
	if (box_path && (rc = box_mask_of(box_path, &mask, err)))
		goto out;
	if ((rc = metrics_compare(&a, &b, mask_path || box_path ? &mask : NULL, &m))) {
		rc = vt_errf(err, rc, "%s and %s differ in size, or the mask is empty", argv[1], argv[2]);
		goto out;
	}
	printf("pixels %zu  psnr_db %.3f  rmse %.6g  max_abs %.6g  peak %.6g  ssim %.5f\n", m.n,
	       m.psnr_db, m.rmse, m.max_abs, m.peak, m.ssim);
	if (diff_path) {
		/* |result - truth| scaled so the truth's peak is white, ten times amplified */
		if ((rc = img_copy(&diff, &a, err)))
			goto out;
		for (size_t i = 0; i < img_count(&diff); i++)
			diff.data[i] = (float)(10.0 * fabs((double)a.data[i] - b.data[i]) /
					       (m.peak > 0 ? m.peak : 1));
		rc = pngio_write_preview(diff_path, &diff, 0, err);
	}
out:
	img_free(&a);
	img_free(&b);
	img_free(&mask);
	img_free(&diff);
	return rc;
}

static int cmd_tonemap(int argc, char **argv, struct vt_err *err)
{
	struct vt_image img = { 0 };
	double stops = 0;
	int rc;

	if (argc == 5 && !strcmp(argv[3], "--stops")) {
		if ((rc = cliarg_double("--stops", argv[4], -64, 64, &stops, err)))
			return rc;
	} else if (argc != 3)
		return vt_errf(err, -VT_EUSAGE, "usage: scansim tonemap IN.exr OUT.png [--stops S]");
	if ((rc = exrio_read_rgb(argv[1], &img, err)) == 0)
		rc = pngio_write_preview(argv[2], &img, stops, err);
	img_free(&img);
	return rc;
}

/* scansim nominal-rig --seed N --out FILE [--rig TRUE] */
static int cmd_nominal_rig(int argc, char **argv, struct vt_err *err)
{
	const char *rig_path = "etc/rig-sim.json", *out = NULL;
	double seed = 1;
	struct rig truth, nom;
	int rc;

	for (int i = 1; i < argc; i++) {
		if (i + 1 >= argc)
			return vt_errf(err, -VT_EUSAGE, "%s needs a value", argv[i]);
		if (!strcmp(argv[i], "--seed")) {
			if ((rc = cliarg_double("--seed", argv[++i], 0, 4294967295.0, &seed, err)))
				return rc;
		} else if (!strcmp(argv[i], "--out")) {
			out = argv[++i];
		} else if (!strcmp(argv[i], "--rig")) {
			rig_path = argv[++i];
		} else {
			return vt_errf(err, -VT_EUSAGE, "unknown option %s", argv[i]);
		}
	}
	if (!out)
		return vt_errf(err, -VT_EUSAGE, "--out FILE is required");
	if ((rc = rig_load(rig_path, &truth, err)))
		return rc;
	nominal_rig_make(&truth, (uint64_t)seed, &nom);
	json_t *doc = calib_rig_json(&nom);
	if (!doc)
		return vt_errf(err, -ENOMEM, "nominal rig");
	rc = calib_rig_write(doc, out, err);
	json_decref(doc);
	return rc;
}

struct set_sink {
	json_t *doc;
	const char *dir;
	size_t n;
};

static int set_sink(void *ctx, int cam, int tilt, double tt, const struct vt_image *dn,
		    double white, struct vt_err *err)
{
	struct set_sink *s = ctx;
	char file[128];

	if (tilt < 0)
		snprintf(file, sizeof(file), "c%d-pin-%05.1f.png", cam, tt);
	else
		snprintf(file, sizeof(file), "c%d-t%d-%05.1f.png", cam, tilt, tt);
	s->n++;
	return calib_set_add(s->doc, s->dir, file, cam, tilt, tt, dn, white, err);
}

/*
 * --preset NAME: a named set of the options below (later options override it).
 *   full  the defaults: the full session of bench_calib_chain.sh.
 *   demo  make demo's set, every issue 15 target met at a third of the full
 *         set's images: the board's 7 turntable steps that face the cameras
 *         (24 steps, within 50 deg of 0: ~20 usable views a camera, which the
 *         camera rotation needs), 4 rays a pixel side (fewer bias the corners),
 *         2 pin shots; the bottom monitor at 1 angle, 4 phase steps; 9 ramp
 *         exposures (their steps alternate, calib_session.c), 14 flat pairs
 *         (at 10, 2.2x apart, the read noise came out 4 % low: the local slope
 *         of the mean against the exposure is then too coarse),
 *         the mirror ball at 4 places x 2 arc angles (the lights are ~10x
 *         within target at 4).
 */
static int calib_preset(const char *name, struct calib_shoot_opts *o, struct calib_session_opts *so,
			struct vt_err *err)
{
	if (!strcmp(name, "full")) {
		int progress = so->progress;
		calib_shoot_default(o);
		calib_session_default(so);
		so->progress = progress;
		return 0;
	}
	if (!strcmp(name, "demo")) {
		o->steps = 24;
		o->max_step_deg = 50;
		o->ss = 4;
		o->pin_shots = 2;
		so->bottom_angles = 1;
		so->steps = 4;
		so->ramp_exposures = 9;
		so->flat_pairs = 14;
		so->n_arc = 2;
		return 0;
	}
	return vt_errf(err, -VT_EUSAGE, "--preset %s: unknown (full, demo)", name);
}

/* scansim calib-set --out DIR [...]: every calibration image (calib_set.h), as a set */
static int cmd_calib_set(int argc, char **argv, struct vt_err *err)
{
	const char *rig_path = "etc/rig-sim.json", *out = NULL;
	struct calib_shoot_opts o;
	struct calib_session_opts so;
	struct calib_cameras_setup setup;
	struct rig truth;
	double v;
	int rc;

	calib_shoot_default(&o);
	calib_session_default(&so);
	so.progress = 1;
	for (int i = 1; i < argc; i++) {
		const char *k = argv[i];
		if (!strcmp(k, "--noiseless")) {
			o.noise = so.noise = 0;
			continue;
		}
		if (!strcmp(k, "--quiet")) {
			so.progress = 0;
			continue;
		}
		if (i + 1 >= argc)
			return vt_errf(err, -VT_EUSAGE, "%s needs a value", k);
		const char *val = argv[++i];
		if (!strcmp(k, "--out")) {
			out = val;
		} else if (!strcmp(k, "--rig")) {
			rig_path = val;
		} else if (!strcmp(k, "--cache")) {
			so.cache_dir = val;
		} else if (!strcmp(k, "--cameras")) {
			char buf[256], *save = NULL;
			snprintf(buf, sizeof(buf), "%s", val);
			for (char *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
				if ((rc = cliarg_double("--cameras", t, 0, RIG_MAX_CAMERAS - 1, &v, err)))
					return rc;
				o.camera_mask |= 1u << (int)v;
			}
			so.camera_mask = o.camera_mask;
		} else if (!strcmp(k, "--preset")) {
			if ((rc = calib_preset(val, &o, &so, err)))
				return rc;
		} else if (!strcmp(k, "--sections")) {
			if ((rc = calib_session_parse_sections(val, &so.sections, err)))
				return rc;
		} else if (!strcmp(k, "--tilts")) {
			char buf[256], *save = NULL;
			snprintf(buf, sizeof(buf), "%s", val);
			o.n_tilts = 0;
			for (char *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
				if (o.n_tilts >= CALIB_MAX_TILTS)
					return vt_errf(err, -VT_EUSAGE, "--tilts: at most %d", CALIB_MAX_TILTS);
				if ((rc = cliarg_double("--tilts", t, 1, 90, &o.tilt_deg[o.n_tilts++], err)))
					return rc;
			}
		} else if (!strcmp(k, "--bottom-angles") || !strcmp(k, "--ramp-exposures") ||
			   !strcmp(k, "--flat-pairs") || !strcmp(k, "--ball-positions") ||
			   !strcmp(k, "--arcs") || !strcmp(k, "--spp") || !strcmp(k, "--gray-steps")) {
			if ((rc = cliarg_double(k, val, !strcmp(k, "--bottom-angles") ? 0 : 1, 64, &v, err)))
				return rc;
			if (!strcmp(k, "--bottom-angles"))
				so.bottom_angles = (size_t)v;
			else if (!strcmp(k, "--ramp-exposures"))
				so.ramp_exposures = (size_t)v;
			else if (!strcmp(k, "--flat-pairs"))
				so.flat_pairs = (size_t)v;
			else if (!strcmp(k, "--ball-positions"))
				so.ball_positions = (size_t)v;
			else if (!strcmp(k, "--arcs"))
				so.n_arc = (size_t)v;
			else if (!strcmp(k, "--gray-steps"))
				so.steps = (int)v;
			else
				so.spp = (int)v;
		} else if (!strcmp(k, "--steps") || !strcmp(k, "--pin-shots") || !strcmp(k, "--ss") ||
			   !strcmp(k, "--seed") || !strcmp(k, "--threads") || !strcmp(k, "--max-step-deg")) {
			double hi = !strcmp(k, "--ss") ? 16 : !strcmp(k, "--seed") ? 4294967295.0 : 360;
			if ((rc = cliarg_double(k, val, !strcmp(k, "--threads") ? 0 : 1, hi, &v, err)))
				return rc;
			if (!strcmp(k, "--steps"))
				o.steps = (size_t)v;
			else if (!strcmp(k, "--pin-shots"))
				o.pin_shots = (size_t)v;
			else if (!strcmp(k, "--ss"))
				o.ss = (int)v;
			else if (!strcmp(k, "--seed"))
				o.seed = so.seed = (uint64_t)v;
			else if (!strcmp(k, "--max-step-deg"))
				o.max_step_deg = v;
			else
				o.threads = (int)v;
		} else {
			return vt_errf(err, -VT_EUSAGE, "unknown option %s", k);
		}
	}
	if (!out)
		return vt_errf(err, -VT_EUSAGE, "--out DIR is required");
	if ((rc = rig_load(rig_path, &truth, err)) || (rc = calib_shoot_setup(&truth, &o, &setup, err)) ||
	    (rc = af_mkdirs(out, err)))
		return rc;
	struct set_sink s = { calib_set_new(&setup), out, 0 };
	size_t n_more = 0;
	if (so.sections & CALSESS_BOARD) {
		if (so.progress)
			fprintf(stderr, "calib-set: the board on the wedge (%zu tilts x %zu steps) and the pin\n",
				o.n_tilts, o.steps);
		rc = calib_shoot(&truth, &o, set_sink, &s, err);
	}
	if (!rc)
		rc = calib_session_shoot(&truth, &so, s.doc, out, &n_more, err);
	if (!rc)
		rc = calib_set_finish(s.doc, out, err);
	json_decref(s.doc);
	if (!rc)
		printf("calib-set %s: %zu images (%zu board: %zu tilts x %zu steps + %zu pin shots per camera; "
		       "%zu Gray-code, ramp, flat-field and mirror-ball)\n",
		       out, s.n + n_more, s.n, o.n_tilts, o.steps, o.pin_shots, n_more);
	return rc;
}

/* scansim calib-judge --rig CAL [--truth TRUE] [--scale K] */
static int cmd_calib_judge(int argc, char **argv, struct vt_err *err)
{
	const char *truth_path = "etc/rig-sim.json", *cal = NULL;
	double scale = 1, cam_scale = 1;
	struct rig truth, est;
	json_t *doc = NULL;
	char failed[8192];
	int rc;

	for (int i = 1; i < argc; i++) {
		if (i + 1 >= argc)
			return vt_errf(err, -VT_EUSAGE, "%s needs a value", argv[i]);
		if (!strcmp(argv[i], "--rig"))
			cal = argv[++i];
		else if (!strcmp(argv[i], "--truth"))
			truth_path = argv[++i];
		else if (!strcmp(argv[i], "--scale")) {
			if ((rc = cliarg_double("--scale", argv[++i], 1, 1000, &scale, err)))
				return rc;
		} else if (!strcmp(argv[i], "--camera-scale")) {
			if ((rc = cliarg_double("--camera-scale", argv[++i], 1, 1000, &cam_scale, err)))
				return rc;
		} else
			return vt_errf(err, -VT_EUSAGE, "unknown option %s", argv[i]);
	}
	if (!cal)
		return vt_errf(err, -VT_EUSAGE, "--rig CALIBRATED is required");
	if ((rc = rig_load(truth_path, &truth, err)) || (rc = rig_load(cal, &est, err)) ||
	    (rc = vtj_load(cal, &doc, err)))
		return rc;
	if (est.n_cameras != truth.n_cameras || est.n_monitors != truth.n_monitors ||
	    est.n_lights != truth.n_lights) {
		json_decref(doc);
		return vt_errf(err, -VT_ECONFIG, "%s: %zu cameras, %zu monitors, %zu lights; %s has %zu, %zu, %zu",
			       cal, est.n_cameras, est.n_monitors, est.n_lights, truth_path, truth.n_cameras,
			       truth.n_monitors, truth.n_lights);
	}
	printf("Calibrated rig %s against the true rig %s%s:\n\n", cal, truth_path,
	       scale != 1 || cam_scale != 1 ? " (targets loosened for a reduced set)" : "");
	int nf = calib_judge_rig(&truth, &est, doc, scale, cam_scale, stdout, failed, sizeof(failed));
	printf("\n");
	json_decref(doc);
	if (nf)
		return vt_errf(err, -VT_ERANGE, "%d quantities out of target: %s", nf, failed);
	return 0;
}

/* scansim envmap KIND OUT.exr [--size WxH]: a formula map (envgen.h). */
static int cmd_envmap(int argc, char **argv, struct vt_err *err)
{
	struct vt_image img = { 0 };
	size_t w = 512, h = 256;
	int rc, kind;

	if (argc != 3 && !(argc == 5 && !strcmp(argv[3], "--size")))
		return vt_errf(err, -VT_EUSAGE, "usage: scansim envmap sun-sky|bands OUT.exr [--size WxH]");
	if ((kind = envgen_kind_of(argv[1])) < 0)
		return vt_errf(err, -VT_EUSAGE, "envmap: unknown kind \"%s\" (sun-sky or bands)", argv[1]);
	if (argc == 5 && (rc = cliarg_size("--size", argv[4], 16384, &w, &h, err)))
		return rc;
	if ((rc = envgen_make((enum envgen_kind)kind, w, h, &img, err)) == 0)
		rc = exrio_write_rgb(argv[2], &img, NULL, err);
	img_free(&img);
	return rc;
}

int main(int argc, char **argv)
{
	struct args a;
	struct vt_err err = { "" };
	const char *cmd;
	int rc;

	/* the simulator's threads are its own (lib/parallel.h): OpenBLAS's idle
	 * ones would spin beside them for their first 0.1 s (lib/blasthreads.h) */
	blasthreads_park();
	if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
		usage(argc < 2 ? stderr : stdout);
		return argc < 2 ? 2 : 0;
	}
	cmd = argv[1];
	if (!strcmp(cmd, "version")) {
		printf("scansim transport %d\n", TR_VERSION);
		return 0;
	}
	if (!strcmp(cmd, "serve"))
		return serve_main(argc - 1, argv + 1);
	if (!strcmp(cmd, "operator"))
		return simop_main(argc - 1, argv + 1);
	if (!strcmp(cmd, "nominal-rig") || !strcmp(cmd, "calib-set") || !strcmp(cmd, "calib-judge")) {
		rc = (cmd[0] == 'n' ? cmd_nominal_rig : !strcmp(cmd, "calib-set") ? cmd_calib_set
										   : cmd_calib_judge)(argc - 1, argv + 1, &err);
		if (!rc)
			return 0;
		goto fail;
	}
	if (!strcmp(cmd, "envmap")) {
		if (!(rc = cmd_envmap(argc - 1, argv + 1, &err)))
			return 0;
		goto fail;
	}
	if (!strcmp(cmd, "compare") || !strcmp(cmd, "tonemap")) {
		rc = (cmd[0] == 'c' ? cmd_compare : cmd_tonemap)(argc - 1, argv + 1, &err);
		if (!rc)
			return 0;
		goto fail;
	}
	if ((rc = parse_args(argc - 1, argv + 1, &a, &err)))
		goto fail;
	if (!strcmp(cmd, "render"))
		rc = cmd_render(&a, &err);
	else if (!strcmp(cmd, "transport"))
		rc = cmd_transport(&a, &err);
	else if (!strcmp(cmd, "capture-set"))
		rc = cmd_capture_set(&a, &err);
	else if (!strcmp(cmd, "truth"))
		rc = cmd_truth(&a, &err);
	else if (!strcmp(cmd, "truth-render"))
		rc = cmd_truth_render(&a, &err);
	else
		rc = vt_errf(&err, -VT_EUSAGE, "unknown command \"%s\" (see scansim --help)", cmd);
	if (!rc)
		return 0;
fail:
	fprintf(stderr, "scansim %s: %s\n", cmd, vt_err_msg(&err, rc));
	return rc == -VT_EUSAGE ? 2 : 1;
}
