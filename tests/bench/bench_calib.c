/*
 * bench_calib — the geometric camera calibration against the simulator's true
 * rig (issue 15): the full session (3 tilts x 24 steps, 4 pin shots, every
 * camera at 640x480, sensor noise on), solved from seeded nominal rigs.
 * Prints the corner error against truth by obliquity, the time of each part,
 * and the targets table per nominal rig; exits 1 naming every quantity out of
 * target.
 *
 *   build/bench/bench_calib [--set DIR] [--seeds 2,3] [--steps 24] [--ss 4]
 *       [--tilts 45,65,85] [--max-step-deg D] [--pin-shots 4] [--rig TRUE.json]
 *       [--max-obliquity DEG (the solver's, default 50)]
 *   --set DIR: detect the images of a calibration set (scansim calib-set)
 *   instead of rendering them.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/monoclock.h"
#include "lib/rig.h"
#include "tests/sim/calib_shoot.h"
#include "tests/sim/nominal_rig.h"
#include "workers/calib_cameras.h"
#include "workers/calib_set.h"

struct sink {
	const struct calib_cameras_setup *setup;
	struct calib_view *v;
	size_t n, cap;
};

static int sink(void *ctx, int cam, int tilt, double tt, const struct vt_image *dn, double white,
		struct vt_err *err)
{
	struct sink *s = ctx;
	if (s->n == s->cap) {
		s->cap = s->cap ? 2 * s->cap : 64;
		s->v = realloc(s->v, s->cap * sizeof(*s->v));
	}
	struct calib_view *v = &s->v[s->n++];
	memset(v, 0, sizeof(*v));
	v->cam = cam;
	v->tilt = tilt;
	v->tt_deg = tt;
	return calib_board_detect(tilt < 0 ? &s->setup->pin : &s->setup->board, dn, white, 0, &v->c,
				  err);
}

int main(int argc, char **argv)
{
	struct rig truth;
	struct vt_err err = { "" };
	struct calib_shoot_opts o;
	struct calib_cameras_setup setup;
	const char *set = NULL, *rigfile = "etc/rig-sim.json";
	char seeds[256] = "2,3";
	int status = 0;
	double max_obl = 0;

	calib_shoot_default(&o);
	o.threads = 0;
	for (int i = 1; i + 1 < argc; i += 2) {
		if (!strcmp(argv[i], "--set"))
			set = argv[i + 1];
		else if (!strcmp(argv[i], "--seeds"))
			snprintf(seeds, sizeof(seeds), "%s", argv[i + 1]);
		else if (!strcmp(argv[i], "--steps"))
			o.steps = (size_t)atoi(argv[i + 1]);
		else if (!strcmp(argv[i], "--ss"))
			o.ss = atoi(argv[i + 1]);
		else if (!strcmp(argv[i], "--max-step-deg"))
			o.max_step_deg = atof(argv[i + 1]);
		else if (!strcmp(argv[i], "--pin-shots"))
			o.pin_shots = (size_t)atoi(argv[i + 1]);
		else if (!strcmp(argv[i], "--max-obliquity"))
			max_obl = atof(argv[i + 1]);
		else if (!strcmp(argv[i], "--rig"))
			rigfile = argv[i + 1];
		else if (!strcmp(argv[i], "--tilts")) {
			char tb[128], *sv = NULL;
			snprintf(tb, sizeof(tb), "%s", argv[i + 1]);
			o.n_tilts = 0;
			for (char *t = strtok_r(tb, ",", &sv); t && o.n_tilts < CALIB_MAX_TILTS;
			     t = strtok_r(NULL, ",", &sv))
				o.tilt_deg[o.n_tilts++] = atof(t);
		}
		else {
			fprintf(stderr, "bench_calib: unknown option %s\n", argv[i]);
			return 2;
		}
	}
	if (rig_load(rigfile, &truth, &err) || calib_shoot_setup(&truth, &o, &setup, &err)) {
		fprintf(stderr, "bench_calib: %s\n", err.msg);
		return 1;
	}
	setup.max_obliquity_deg = max_obl;
	struct sink s = { &setup, NULL, 0, 0 };
	double t0 = mono_s();
	if (set) {
		struct calib_cameras_setup ss;
		if (calib_set_load(set, truth.n_cameras, 0, &ss, &s.v, &s.n, &err)) {
			fprintf(stderr, "bench_calib: %s\n", err.msg);
			return 1;
		}
		printf("calibration set %s: %zu images loaded and detected in %.1f s\n", set, s.n,
		       mono_s() - t0);
	} else {
		if (calib_shoot(&truth, &o, sink, &s, &err)) {
			fprintf(stderr, "bench_calib: %s\n", err.msg);
			return 1;
		}
		printf("session: %zu images (%zu tilts x %zu steps + %zu pin shots, %zu cameras, ss %d) "
		       "rendered and detected in %.1f s\n",
		       s.n, o.n_tilts, o.steps, o.pin_shots, truth.n_cameras, o.ss, mono_s() - t0);
	}

	/* corner error against the true projections, by obliquity */
	double e2[10] = { 0 }, emax[10] = { 0 }, used2 = 0;
	size_t en[10] = { 0 }, ev[10] = { 0 }, used_n = 0;
	for (size_t i = 0; i < s.n; i++) {
		const struct calib_view *v = &s.v[i];
		if (v->tilt < 0 || !v->c.n)
			continue;
		const struct rig_camera *cam = &truth.cam[v->cam];
		struct vec3 p0 = calib_shoot_true_corner(&truth, &o, v->tilt, v->tt_deg, 0);
		struct vec3 p1 = calib_shoot_true_corner(&truth, &o, v->tilt, v->tt_deg, 1);
		struct vec3 p2 = calib_shoot_true_corner(&truth, &o, v->tilt, v->tt_deg,
							 setup.board.squares_x - 1);
		struct vec3 n = v3_norm(v3_cross(v3_sub(p1, p0), v3_sub(p2, p0)));
		/* as the solver measures it: the line of sight to the board's centre */
		int nx = setup.board.squares_x - 1, mid = (setup.board.squares_y - 1) / 2 * nx + nx / 2;
		struct vec3 pc = v3_scale(v3_add(calib_shoot_true_corner(&truth, &o, v->tilt, v->tt_deg, mid),
						 calib_shoot_true_corner(&truth, &o, v->tilt, v->tt_deg,
									 mid + nx + 1)), 0.5);
		double obl = acos(fabs(v3_dot(n, v3_norm(v3_sub(cam->center, pc))))) * 180 / VT_PI;
		int b = (int)fmin(9, obl / 10);
		ev[b]++;
		for (size_t j = 0; j < v->c.n; j++) {
			struct vec3 p = calib_shoot_true_corner(&truth, &o, v->tilt, v->tt_deg, v->c.id[j]);
			double tx, ty;
			rig_camera_project(cam, p, &tx, &ty);
			double e = hypot(v->c.px[j] - tx, v->c.py[j] - ty);
			e2[b] += e * e;
			en[b]++;
			emax[b] = fmax(emax[b], e);
			if (obl <= 50 && v->c.n >= CALIB_MIN_CORNERS) {
				used2 += e * e;
				used_n++;
			}
		}
	}
	printf("\ncorner error against truth by obliquity (angle between the board's normal and "
	       "the line of sight)\n  %-10s %6s %8s %9s %9s\n", "obliquity", "views", "corners",
	       "RMS px", "max px");
	for (int b = 0; b < 10; b++)
		if (en[b])
			printf("  %3d-%-3d deg %6zu %8zu %9.4f %9.4f\n", 10 * b, 10 * b + 10, ev[b], en[b],
			       sqrt(e2[b] / (double)en[b]), emax[b]);
	double corner_rms = used_n ? sqrt(used2 / (double)used_n) : 1e9;
	printf("  views the solver uses (<= 50 deg): %zu corners, RMS %.4f px\n", used_n, corner_rms);

	char buf[256], *save = NULL;
	snprintf(buf, sizeof(buf), "%s", seeds);
	for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
		struct rig nom;
		struct calib_cameras_result *res = calloc(1, sizeof(*res));
		char failed[8192];
		uint64_t seed = strtoull(tok, NULL, 10);
		nominal_rig_make(&truth, seed, &nom);
		double t1 = mono_s();
		int rc = calib_cameras_solve(&nom, &setup, s.v, s.n, res, &err);
		double dt = mono_s() - t1;
		printf("\nnominal rig seed %llu: solve %s in %.2f s (%d iterations), reprojection RMS "
		       "%.4f px, sigma %.4f px\n",
		       (unsigned long long)seed, rc ? err.msg : "ok", dt, res->iterations, res->rms_px,
		       res->sigma_px);
		printf("  %-8s %5s %5s %5s %9s %9s %9s %9s %9s | %8s %8s %8s %8s %8s\n", "camera",
		       "views", "obliq", "pin", "sd fx px", "sd cx px", "sd cy px", "sd C mm", "sd R deg",
		       "err f %", "err pp", "err dist", "err C mm", "err R deg");
		for (size_t c = 0; c < truth.n_cameras; c++) {
			const struct calib_ba_camera *b = &res->cam[c];
			struct calib_cam_error ce;
			calib_cam_compare(&res->rig.cam[c], &truth.cam[c], &ce);
			printf("  %-8s %5zu %5zu %5zu %9.3f %9.3f %9.3f %9.3f %9.4f | %8.4f %8.3f %8.3f %8.3f %8.4f\n",
			       truth.cam[c].serial,
			       res->views_used[c], res->views_oblique[c], res->pin_views_used[c],
			       b->sd_intr[0], b->sd_intr[2], b->sd_intr[3],
			       sqrt(b->sd_center[0] * b->sd_center[0] + b->sd_center[1] * b->sd_center[1] +
				    b->sd_center[2] * b->sd_center[2]),
			       sqrt(b->sd_rot_deg[0] * b->sd_rot_deg[0] + b->sd_rot_deg[1] * b->sd_rot_deg[1] +
				    b->sd_rot_deg[2] * b->sd_rot_deg[2]),
			       100 * ce.focal_rel, ce.pp_px, ce.dist_px, ce.center_mm, ce.rot_deg);
			/* the rotation error as a vector in the turntable frame (deg): a common
			 * part about z is the frame pin's (turntable zero) */
			struct mat3 Rt = truth.cam[c].R, Rtt = m3_transpose(&Rt), Re = res->rig.cam[c].R;
			struct mat3 Ret = m3_transpose(&Re), D = m3_mul(&Ret, &Rt);
			(void)Rtt;
			printf("  %-8s rotation error (turntable frame, deg): %+.4f %+.4f %+.4f; cx %+.3f cy %+.3f\n",
			       "", (D.m[2][1] - D.m[1][2]) / 2 * 180 / VT_PI, (D.m[0][2] - D.m[2][0]) / 2 * 180 / VT_PI,
			       (D.m[1][0] - D.m[0][1]) / 2 * 180 / VT_PI, res->rig.cam[c].cx - truth.cam[c].cx,
			       res->rig.cam[c].cy - truth.cam[c].cy);
		}
		printf("  targets (issue 15) against the true rig:\n");
		int nf = rc ? 1 : calib_shoot_judge(&truth, res, corner_rms, stdout, failed, sizeof(failed));
		if (nf) {
			printf("FAIL nominal seed %llu: %s\n", (unsigned long long)seed, rc ? err.msg : failed);
			status = 1;
		}
		free(res);
	}
	free(s.v);
	return status;
}
