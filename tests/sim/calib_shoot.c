/* calib_shoot — the simulated calibration session (calib_shoot.h). */
#include "tests/sim/calib_shoot.h"

#include <math.h>
#include <string.h>

#include "lib/rng.h"
#include "tests/sim/calib_scene.h"

#define DEG (VT_PI / 180.0)

void calib_shoot_default(struct calib_shoot_opts *o)
{
	memset(o, 0, sizeof(*o));
	o->n_tilts = 3;
	o->tilt_deg[0] = 45;
	o->tilt_deg[1] = 65;
	o->tilt_deg[2] = 85;
	o->steps = 24;
	o->pin_shots = 4;
	o->ss = 4;
	o->noise = 1;
	o->seed = 1;
}

/* 13 x 7 squares of 40 monitor pixels (30 mm at 0.75 mm), 30-pixel markers. */
static const struct calib_board pin_board = { 13, 7, 40, 30, 0 };

static void print_scene(const struct calib_shoot_opts *o, size_t t, struct calib_scene *s)
{
	calib_scene_default(s);
	s->wedge_deg = o->tilt_deg[t];
}

int calib_shoot_setup(const struct rig *truth, const struct calib_shoot_opts *o,
		      struct calib_cameras_setup *setup, struct vt_err *err)
{
	struct calib_scene s;
	int rc;

	memset(setup, 0, sizeof(*setup));
	calib_scene_default(&s);
	setup->board = s.board;
	setup->pin = pin_board;
	setup->n_tilts = o->n_tilts;
	rc = calib_scene_monitor(&s, truth, &pin_board, &setup->pin_u0, &setup->pin_v0, err);
	calib_scene_free(&s);
	return rc;
}

struct vec3 calib_shoot_true_corner(const struct rig *truth, const struct calib_shoot_opts *o,
				    int tilt, double tt_deg, int id)
{
	struct calib_scene s;
	struct mat3 rz = m3_rot_z(tt_deg * DEG);
	print_scene(o, (size_t)tilt, &s);
	struct vt_err e;
	calib_scene_pose(&s, &e);
	struct vec3 p = m3_apply(&rz, calib_scene_corner(&s, id));
	(void)truth;
	return p;
}

int calib_shoot(const struct rig *truth, const struct calib_shoot_opts *o, calib_shoot_sink sink,
		void *ctx, struct vt_err *err)
{
	struct calib_scene scenes[CALIB_MAX_TILTS + 1];
	int rc = 0;
	size_t ns = 0;
	double u0, v0;

	if (o->n_tilts < 1 || o->n_tilts > CALIB_MAX_TILTS || o->steps < 1 || o->steps > 360)
		return vt_errf(err, -VT_ERANGE, "calibration session: %zu tilts, %zu steps", o->n_tilts,
			       o->steps);
	memset(scenes, 0, sizeof(scenes));
	for (; ns < o->n_tilts; ns++) {
		print_scene(o, ns, &scenes[ns]);
		if ((rc = calib_scene_setup(&scenes[ns], err)))
			goto out_free;
	}
	calib_scene_default(&scenes[ns]);
	if ((rc = calib_scene_monitor(&scenes[ns], truth, &pin_board, &u0, &v0, err)))
		goto out_free;
	ns++;
	for (size_t c = 0; c < truth->n_cameras && !rc; c++) {
		const struct rig_camera *cam = &truth->cam[c];
		struct calib_lens lens = { 0 };
		double white = (double)((1u << cam->bits) - 1);
		if (o->camera_mask && !(o->camera_mask & (1u << c)))
			continue;
		if ((rc = calib_lens_prepare(cam, &lens, err)))
			break;
		for (size_t t = 0; t <= o->n_tilts && !rc; t++) {
			int pin = t == o->n_tilts;
			const struct calib_scene *s = &scenes[t];
			double L = pin ? truth->mon[RIG_BOTTOM].max_radiance : s->white;
			double t_ms = 0.8 * cam->full_well_e / (L * cam->e_per_radiance_ms);
			size_t n = pin ? o->pin_shots : o->steps;
			for (size_t k = 0; k < n && !rc; k++) {
				struct vt_image dn = { 0 };
				double tt = 360.0 * (double)k / (double)n;
				if (!pin && o->max_step_deg > 0 && fmin(tt, 360 - tt) > o->max_step_deg + 1e-9)
					continue;
				uint64_t seed = rng_hash(rng_hash(rng_hash(o->seed, c), t), k);
				if ((rc = calib_scene_capture(s, &lens, tt, o->ss, t_ms, o->noise, seed,
							      o->threads, &dn, err)))
					break;
				rc = sink(ctx, (int)c, pin ? -1 : (int)t, tt, &dn, white, err);
				img_free(&dn);
			}
		}
		calib_lens_free(&lens);
	}
out_free:
	for (size_t i = 0; i < ns; i++)
		calib_scene_free(&scenes[i]);
	return rc;
}

const struct calib_targets calib_targets_issue15 = {
	.corner_px = 0.08, .reproj_px = 0.15, .focal_rel = 0.001, .pp_px = 1, .dist_px = 0.2,
	.center_mm = 0.5, .rot_deg = 0.03, .axis_deg = 0.02, .axis_mm = 0.2
};

static void judge(FILE *f, char *failed, size_t size, int *nfail, const char *what,
		  const char *who, double value, double target, const char *unit, double scale)
{
	int ok = value <= target;
	if (f)
		fprintf(f, "  %-34s %-8s %10.4f %-3s (target <= %g %s)%s\n", what, who, value * scale,
			unit, target * scale, unit, ok ? "" : "  OUT OF TARGET");
	if (!ok) {
		size_t l = strlen(failed);
		snprintf(failed + l, size - l, "%s%s %s %.4g %s > %g %s", l ? "; " : "", what, who,
			 value * scale, unit, target * scale, unit);
		(*nfail)++;
	}
}

int calib_shoot_judge(const struct rig *truth, const struct calib_cameras_result *res,
		      double corner_rms_px, FILE *f, char *failed, size_t failed_size)
{
	const struct calib_targets *t = &calib_targets_issue15;
	int nfail = 0;

	failed[0] = 0;
	if (corner_rms_px >= 0)
		judge(f, failed, failed_size, &nfail, "corner error vs truth (RMS)", "all",
		      corner_rms_px, t->corner_px, "px", 1);
	for (size_t c = 0; c < res->n_cams && c < truth->n_cameras; c++) {
		struct calib_cam_error e;
		const char *who = truth->cam[c].serial;
		calib_cam_compare(&res->rig.cam[c], &truth->cam[c], &e);
		judge(f, failed, failed_size, &nfail, "reprojection RMS", who, res->cam[c].rms_px,
		      t->reproj_px, "px", 1);
		judge(f, failed, failed_size, &nfail, "focal length", who, e.focal_rel, t->focal_rel,
		      "%", 100);
		judge(f, failed, failed_size, &nfail, "principal point", who, e.pp_px, t->pp_px, "px", 1);
		judge(f, failed, failed_size, &nfail, "distortion (max displacement)", who, e.dist_px,
		      t->dist_px, "px", 1);
		judge(f, failed, failed_size, &nfail, "camera centre (turntable frame)", who,
		      e.center_mm, t->center_mm, "mm", 1);
		judge(f, failed, failed_size, &nfail, "camera rotation", who, e.rot_deg, t->rot_deg,
		      "deg", 1);
	}
	double ad, ap;
	calib_axis_compare(&res->rig, truth, &ad, &ap);
	judge(f, failed, failed_size, &nfail, "axis direction", "rig", ad, t->axis_deg, "deg", 1);
	judge(f, failed, failed_size, &nfail, "axis position", "rig", ap, t->axis_mm, "mm", 1);
	return nfail;
}
