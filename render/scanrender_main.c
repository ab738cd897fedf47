/*
 * scanrender — the opacity hull and the renderer from the command line.
 *
 *   scanrender hull SPOOL [--resolution N]
 *   scanrender image SPOOL --envmap E.exr (--pose FILE | --orbit AZ,EL,DIST)
 *              [--size WxH] [--fov DEG] [--turntable-deg T] [--terms all|envmatte|reflect]
 *              [--alpha-out FILE] --out FILE.exr|FILE.png
 *   scanrender orbit SPOOL --envmap E.exr --frames N --out DIR
 *              [--elevation DEG] [--distance MM] [--size WxH] [--frame K] [--exr]
 *   common: --threads N, --carry-transmissive (rnd_opts.carry_transmissive, for A/B),
 *           --fill-tol X (rnd_opts.fill_tol; 0: every pixel shaded),
 *           --bg-tol X (rnd_opts.bg_tol, texels; 0: the map past the object
 *           looked up at every pixel, exactly)
 *
 * --terms envmatte (alpha C''), reflect (alpha C') or alpha (neither): each
 * image is that part of the full render plus the map past the object,
 * (1 - alpha) times the map, so envmatte + reflect - alpha is the full render.
 * Pixel for pixel with --fill-tol 0: with the fill, each run fills the pixels
 * where its own terms agree.
 *
 * orbit --frame K renders frame K (0..N-1) alone, with the same camera and file
 * name (DIR/frame-KKKK.png) as the whole orbit: one Slurm array task per frame
 * (etc/slurm/orbit.sbatch).
 *
 * --pose FILE is JSON: {"camera": C, "turntable_deg": T} (a rig camera, e.g. a
 * captured viewpoint), or a camera model as scansim's truth.json writes it
 * ({"turntable_deg": T, "camera_model": {width, height, fx, fy, cx, cy,
 * distortion[5], center_mm[3], rotation[9] (lab -> camera, row-major)}}).
 * --orbit is scansim truth-render's: a pinhole at azimuth/elevation (degrees)
 * and distance (mm) from (0, 0, 70) looking at it, 30 degree vertical field of
 * view, 512x512 unless --size.
 * Numeric options are parsed strictly (lib/cliarg.h) and range-checked: AZ
 * and --turntable-deg in [-3600, 3600], EL and --elevation in [-90, 90], DIST
 * and --distance in [1, 1e6] mm, --fov in [0.1, 170], --size 1..16384 a side,
 * --frames 1..100000, --resolution 8..1024, --threads 1..256, --fill-tol 0..1, --bg-tol 0..1; anything else
 * (NaN, "inf", trailing text, a sign on a size) is a usage error naming the
 * option (exit 2).
 */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <jansson.h>

#include "lib/atomic_file.h"
#include "lib/cliarg.h"
#include "lib/exrio.h"
#include "lib/json_util.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/pngio.h"
#include "lib/spool_layout.h"
#include "render/hullio.h"
#include "render/render.h"

struct args {
	const char *spool, *envmap, *pose, *out, *alpha_out;
	bool have_orbit;
	bool exr;               /* orbit: frames as EXR (radiance), not PNG */
	double orbit[3], fov_deg, tt_deg, elevation, distance;
	size_t width, height, frames, resolution;
	long frame;             /* orbit: only this frame (0..frames-1), -1: all */
	int terms, threads;
	bool no_carry_t;        /* --no-carry-transmissive: rnd_opts.carry_transmissive off */
	double fill_tol;        /* --fill-tol: rnd_opts.fill_tol (default RND_FILL_TOL) */
	double bg_tol;          /* --bg-tol: rnd_opts.bg_tol (default RND_BG_TOL) */
	double mirror_eta;      /* --mirror-eta: rnd_opts.mirror_eta (default RND_MIRROR_ETA) */
};

static void usage(FILE *f)
{
	fprintf(f,
		"usage: scanrender COMMAND SPOOL [options]\n"
		"  hull   SPOOL [--resolution N (128)]          build SPOOL/model/hull.bin\n"
		"  image  SPOOL --envmap E.exr (--pose FILE | --orbit AZ,EL,DIST) [--size WxH]\n"
		"         [--fov DEG (30)] [--turntable-deg T] [--terms all|envmatte|reflect|alpha]\n"
		"         [--alpha-out FILE] --out FILE.exr|FILE.png\n"
		"  orbit  SPOOL --envmap E.exr --frames N --out DIR [--elevation DEG (15)]\n"
		"         [--distance MM (650)] [--size WxH (512x512)] [--frame K (one frame:\n"
		"         a cluster task, etc/slurm/orbit.sbatch)]\n"
		"         [--exr (frames as EXR)]\n"
		"  common: --threads N, --no-carry-transmissive (transmissive lobes not turned with\n"
		"          the eye's ray, render.h rnd_opts.carry_transmissive; --carry-transmissive,\n"
		"          the default, turns them),\n"
		"          --fill-tol X (0..1, default %g; 0: every pixel shaded, so --terms images\n"
		"          sum exactly), --bg-tol X (0..1 texel, default %g: the map past the\n"
		"          object looked up along rows, render.h rnd_opts.bg_tol; 0: every pixel's own),\n"
		"          --mirror-eta X (1..4 or 0, default %g: the index of the surface reflecting the\n"
		"          light arc's directions between its lamps where no lamp lit a pixel,\n"
		"          render/relight_mirror.h; 0: no such reflection)\n",
		RND_FILL_TOL, RND_BG_TOL, RND_MIRROR_ETA);
}

enum { O_ENV = 1, O_POSE, O_ORBIT, O_SIZE, O_FOV, O_TT, O_TERMS, O_OUT, O_AOUT, O_FRAMES,
       O_EL, O_DIST, O_RES, O_THREADS, O_FRAME, O_EXR, O_CARRY_T, O_NO_CARRY_T, O_FILL_TOL, O_BG_TOL, O_MIRROR_ETA };

static int parse(int argc, char **argv, struct args *a, struct vt_err *err)
{
	static const struct option opts[] = {
		{ "envmap", required_argument, 0, O_ENV },   { "pose", required_argument, 0, O_POSE },
		{ "orbit", required_argument, 0, O_ORBIT },  { "size", required_argument, 0, O_SIZE },
		{ "fov", required_argument, 0, O_FOV },      { "turntable-deg", required_argument, 0, O_TT },
		{ "terms", required_argument, 0, O_TERMS },  { "out", required_argument, 0, O_OUT },
		{ "alpha-out", required_argument, 0, O_AOUT }, { "frames", required_argument, 0, O_FRAMES },
		{ "elevation", required_argument, 0, O_EL }, { "distance", required_argument, 0, O_DIST },
		{ "resolution", required_argument, 0, O_RES }, { "threads", required_argument, 0, O_THREADS },
		{ "frame", required_argument, 0, O_FRAME },
		{ "exr", no_argument, 0, O_EXR },
		{ "carry-transmissive", no_argument, 0, O_CARRY_T },
		{ "no-carry-transmissive", no_argument, 0, O_NO_CARRY_T },
		{ "fill-tol", required_argument, 0, O_FILL_TOL },
		{ "bg-tol", required_argument, 0, O_BG_TOL },
		{ "mirror-eta", required_argument, 0, O_MIRROR_ETA },
		{ 0, 0, 0, 0 }
	};
	/* --orbit AZ,EL,DIST: degrees, degrees, mm from the target */
	static const double orbit_lo[3] = { -3600, -90, 1 }, orbit_hi[3] = { 3600, 90, 1e6 };
	memset(a, 0, sizeof(*a));
	a->fov_deg = 30;
	a->elevation = 15;
	a->distance = 650;
	a->terms = RND_TERM_ALL;
	a->fill_tol = RND_FILL_TOL;
	a->bg_tol = RND_BG_TOL;
	a->mirror_eta = RND_MIRROR_ETA;
	a->resolution = 128;
	a->frame = -1;
	optind = 1;
	opterr = 0;
	int c, rc = 0;
	long l;
	while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
		switch (c) {
		case O_ENV: a->envmap = optarg; break;
		case O_POSE: a->pose = optarg; break;
		case O_ORBIT:
			rc = cliarg_list("--orbit", optarg, 3, orbit_lo, orbit_hi, "AZ,EL,DIST", a->orbit,
					 err);
			a->have_orbit = true;
			break;
		case O_SIZE: rc = cliarg_size("--size", optarg, 16384, &a->width, &a->height, err); break;
		case O_FOV: rc = cliarg_double("--fov", optarg, 0.1, 170, &a->fov_deg, err); break;
		case O_TT:
			rc = cliarg_double("--turntable-deg", optarg, -3600, 3600, &a->tt_deg, err);
			break;
		case O_TERMS:
			if (!strcmp(optarg, "all"))
				a->terms = RND_TERM_ALL;
			else if (!strcmp(optarg, "envmatte"))
				a->terms = RND_TERM_ENVMATTE;
			else if (!strcmp(optarg, "reflect") || !strcmp(optarg, "reflectance"))
				a->terms = RND_TERM_REFLECT;
			else if (!strcmp(optarg, "alpha"))
				a->terms = 0;
			else
				return vt_errf(err, -VT_EUSAGE, "--terms %s: all, envmatte, reflect or alpha",
					       optarg);
			break;
		case O_FILL_TOL: rc = cliarg_double("--fill-tol", optarg, 0, 1, &a->fill_tol, err); break;
		case O_BG_TOL: rc = cliarg_double("--bg-tol", optarg, 0, 1, &a->bg_tol, err); break;
		case O_MIRROR_ETA:
			rc = cliarg_double("--mirror-eta", optarg, 0, 4, &a->mirror_eta, err);
			if (!rc && a->mirror_eta > 0 && a->mirror_eta < 1)
				rc = vt_errf(err, -VT_EUSAGE, "--mirror-eta %s: an index from 1 to 4, or 0 for none", optarg);
			break;
		case O_OUT: a->out = optarg; break;
		case O_AOUT: a->alpha_out = optarg; break;
		case O_FRAMES:
			if (!(rc = cliarg_long("--frames", optarg, 1, 100000, &l, err)))
				a->frames = (size_t)l;
			break;
		case O_FRAME: rc = cliarg_long("--frame", optarg, 0, 99999, &a->frame, err); break;
		case O_EL: rc = cliarg_double("--elevation", optarg, -90, 90, &a->elevation, err); break;
		case O_DIST: rc = cliarg_double("--distance", optarg, 1, 1e6, &a->distance, err); break;
		case O_RES:
			if (!(rc = cliarg_long("--resolution", optarg, 8, HULL_MAX_RESOLUTION, &l, err)))
				a->resolution = (size_t)l;
			break;
		case O_THREADS: rc = cliarg_int("--threads", optarg, 1, 256, &a->threads, err); break;
		case O_EXR: a->exr = true; break;
		case O_CARRY_T: a->no_carry_t = false; break;
		case O_NO_CARRY_T: a->no_carry_t = true; break;
		default:
			return vt_errf(err, -VT_EUSAGE, "unknown or incomplete option %s (see --help)",
				       argv[optind - 1]);
		}
		if (rc)
			return rc;
	}
	if (optind != argc - 1)
		return vt_errf(err, -VT_EUSAGE, "expected one SPOOL folder (see --help)");
	a->spool = argv[optind];
	return 0;
}

static int write_image(const char *path, const struct vt_image *img, struct vt_err *err)
{
	size_t n = strlen(path);
	if (n > 4 && !strcmp(path + n - 4, ".png"))
		return pngio_write_preview(path, img, 0, err);
	if (img->channels == 1) {
		static const char *const y[] = { "Y" };
		return exrio_write(path, img, y, NULL, err);
	}
	return exrio_write_rgb(path, img, NULL, err);
}

static int load_pose(const struct args *a, const struct rig *rig, struct rig_camera *cam,
		     double *tt, struct vt_err *err)
{
	json_t *doc = NULL, *cm;
	int rc;
	long ci;
	if ((rc = vtj_load(a->pose, &doc, err)))
		return rc;
	if ((rc = vtj_num_opt(doc, "turntable_deg", -1e6, 1e6, 0, tt, a->pose, err)))
		goto out;
	cm = json_object_get(doc, "camera_model");
	if (cm) {
		double v[9], w, h;
		*cam = rig->cam[0];
		if ((rc = vtj_num(cm, "width", 1, 16384, &w, a->pose, err)) ||
		    (rc = vtj_num(cm, "height", 1, 16384, &h, a->pose, err)) ||
		    (rc = vtj_num(cm, "fx", 1e-6, 1e9, &cam->fx, a->pose, err)) ||
		    (rc = vtj_num(cm, "fy", 1e-6, 1e9, &cam->fy, a->pose, err)) ||
		    (rc = vtj_num(cm, "cx", -1e9, 1e9, &cam->cx, a->pose, err)) ||
		    (rc = vtj_num(cm, "cy", -1e9, 1e9, &cam->cy, a->pose, err)) ||
		    (rc = vtj_vec(cm, "distortion", 5, -1e3, 1e3, cam->dist, a->pose, err)) ||
		    (rc = vtj_vec(cm, "center_mm", 3, -1e7, 1e7, v, a->pose, err)))
			goto out;
		cam->width = (size_t)w;
		cam->height = (size_t)h;
		cam->center = v3(v[0], v[1], v[2]);
		if ((rc = vtj_vec(cm, "rotation", 9, -1.001, 1.001, v, a->pose, err)))
			goto out;
		for (int i = 0; i < 9; i++)
			cam->R.m[i / 3][i % 3] = v[i];
	} else {
		if ((rc = vtj_int(doc, "camera", 0, (long)rig->n_cameras - 1, &ci, a->pose, err)))
			goto out;
		*cam = rig->cam[ci];
	}
	if (a->width && (rc = rig_camera_resize(cam, a->width, a->height, err)))
		goto out;
out:
	json_decref(doc);
	return rc;
}

static int cmd_hull(const struct args *a, struct vt_err *err)
{
	struct rnd_model m;
	struct hull_opts o;
	char path[4200];
	double t0 = mono_s();
	int rc;

	hull_opts_default(&o);
	o.resolution = a->resolution;
	o.threads = a->threads;
	if ((rc = rnd_model_load_views(a->spool, &m, err)))
		return rc;
	double t1 = mono_s();
	if ((rc = rnd_model_build_hull(&m, &o, err)))
		goto out;
	double t2 = mono_s();
	sl_path(a->spool, SL_MODEL, path, sizeof(path));
	if ((rc = af_mkdirs(path, err)))
		goto out;
	if ((rc = hullio_write(rnd_hull_path(a->spool, path, sizeof(path)), &m.hull, err)))
		goto out;
	printf("hull %s: %zu points from %zu viewpoints, spacing %.2f mm, built in %.2f s "
	       "(loading %.2f s)\n",
	       path, m.hull.n_points, m.n_views, m.hull.spacing, t2 - t1, t1 - t0);
out:
	rnd_model_free(&m);
	return rc;
}

static int render_one(struct rnd_model *m, const struct env_map *env, const struct rig_camera *cam,
		      double tt, const struct args *a, const char *out_path, struct vt_err *err)
{
	struct vt_image img = { 0 }, al = { 0 };
	struct rnd_opts o;
	struct rnd_stats st;
	int rc;

	rnd_opts_default(&o);
	o.terms = a->terms;
	o.threads = a->threads;
	o.carry_transmissive = !a->no_carry_t;
	o.fill_tol = a->fill_tol;
	o.bg_tol = a->bg_tol;
	o.mirror_eta = a->mirror_eta;
	if ((rc = rnd_render(m, env, cam, tt, &o, &img, a->alpha_out ? &al : NULL, &st, err)))
		return rc;
	if (!st.object_pixels)
		vt_warn("scanrender", "the object is not in view: the image shows the environment alone");
	rc = write_image(out_path, &img, err);
	if (!rc && a->alpha_out)
		rc = write_image(a->alpha_out, &al, err);
	if (!rc)
		printf("image %s: %zux%zu, %zu object pixels (%zu seen by no viewpoint), %.3f s\n",
		       out_path, img.width, img.height, st.object_pixels, st.unseen, st.seconds);
	img_free(&img);
	img_free(&al);
	return rc;
}

static int cmd_image(const struct args *a, struct vt_err *err)
{
	struct rnd_model m;
	struct env_map env;
	struct rig_camera cam;
	double tt = a->tt_deg;
	int rc;

	if (!a->envmap || !a->out || (!a->pose == !a->have_orbit))
		return vt_errf(err, -VT_EUSAGE,
			       "image needs --envmap, --out and one of --pose or --orbit");
	if ((rc = rnd_model_load(a->spool, &m, err)))
		return rc;
	if ((rc = env_load(a->envmap, &env, err)))
		goto out_model;
	if (a->have_orbit)
		rnd_orbit_camera(a->orbit[0], a->orbit[1], a->orbit[2], a->width ? a->width : 512,
				 a->height ? a->height : 512, a->fov_deg, &cam);
	else if ((rc = load_pose(a, &m.rig, &cam, &tt, err)))
		goto out_env;
	if (a->pose && a->tt_deg != 0)
		tt = a->tt_deg;
	rc = render_one(&m, &env, &cam, tt, a, a->out, err);
out_env:
	env_free(&env);
out_model:
	rnd_model_free(&m);
	return rc;
}

static int cmd_orbit(const struct args *a, struct vt_err *err)
{
	struct rnd_model m;
	struct env_map env;
	char path[4200];
	int rc;

	if (!a->envmap || !a->out || !a->frames)
		return vt_errf(err, -VT_EUSAGE, "orbit needs --envmap, --frames and --out");
	if (a->frame >= (long)a->frames)
		return vt_errf(err, -VT_EUSAGE, "--frame %ld: the orbit has frames 0 to %zu", a->frame,
			       a->frames - 1);
	if ((rc = af_mkdirs(a->out, err)))
		return rc;
	if ((rc = rnd_model_load(a->spool, &m, err)))
		return rc;
	if ((rc = env_load(a->envmap, &env, err)))
		goto out_model;
	/* --frame K: that frame alone, the same camera and file name as in the whole orbit */
	size_t f0 = a->frame >= 0 ? (size_t)a->frame : 0;
	size_t f1 = a->frame >= 0 ? f0 + 1 : a->frames;
	for (size_t f = f0; f < f1 && !rc; f++) {
		struct rig_camera cam;
		double az = -90 + 360.0 * (double)f / (double)a->frames;
		rnd_orbit_camera(az, a->elevation, a->distance, a->width ? a->width : 512,
				 a->height ? a->height : 512, a->fov_deg, &cam);
		snprintf(path, sizeof(path), "%s/frame-%04zu.%s", a->out, f, a->exr ? "exr" : "png");
		rc = render_one(&m, &env, &cam, a->tt_deg, a, path, err);
	}
	env_free(&env);
out_model:
	rnd_model_free(&m);
	return rc;
}

int main(int argc, char **argv)
{
	struct args a;
	struct vt_err err = { "" };
	const char *cmd;
	int rc;

	if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
		usage(argc < 2 ? stderr : stdout);
		return argc < 2 ? 2 : 0;
	}
	cmd = argv[1];
	if ((rc = parse(argc - 1, argv + 1, &a, &err)))
		goto fail;
	if (!strcmp(cmd, "hull"))
		rc = cmd_hull(&a, &err);
	else if (!strcmp(cmd, "image"))
		rc = cmd_image(&a, &err);
	else if (!strcmp(cmd, "orbit"))
		rc = cmd_orbit(&a, &err);
	else
		rc = vt_errf(&err, -VT_EUSAGE, "unknown command \"%s\" (see scanrender --help)", cmd);
	if (!rc)
		return 0;
fail:
	fprintf(stderr, "scanrender %s: %s\n", cmd, vt_err_msg(&err, rc));
	return rc == -VT_EUSAGE ? 2 : 1;
}
