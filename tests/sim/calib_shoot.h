/*
 * calib_shoot — the simulator's geometric calibration session (issue 15):
 * every true camera photographs the printed board on the wedge at each tilt
 * and each turntable step, and the bottom monitor's ChArUco picture (the frame
 * pin, wedge removed) at a few turntable angles. Each frame goes to a sink
 * (detect in memory, or write a calibration set: workers/calib_set.h).
 *
 * Frames are rendered by tests/sim/calib_scene.h through the true rig, with
 * sensor noise seeded by (seed, camera, tilt, step): the same options give the
 * same images. Exposure: 80 % of the full well on the print's white.
 */
#ifndef VT_CALIB_SHOOT_H
#define VT_CALIB_SHOOT_H

#include <stdint.h>
#include <stdio.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "workers/calib_cameras.h"

struct calib_shoot_opts {
	size_t n_tilts;
	double tilt_deg[CALIB_MAX_TILTS]; /* wedge tilts of the board's face from horizontal */
	size_t steps;           /* turntable steps per tilt (360 / steps apart) */
	size_t pin_shots;       /* bottom-monitor shots, 360 / pin_shots apart */
	int ss;                 /* rays a pixel side */
	int noise;              /* sensor noise on */
	uint64_t seed;
	int threads;
	unsigned camera_mask;   /* bit c: camera c takes part (0: all) */
	double max_step_deg;    /* > 0: only the steps within this angle of 0 (the board
				 * faces the cameras there; the others are too oblique to use) */
};

/* 3 tilts (45, 65, 85 deg: board normals 45, 25, 5 deg above the horizon, across the
 * cameras' 0..50 deg) x 24 steps, 4 pin shots, ss 4, noise on, seed 1. */
void calib_shoot_default(struct calib_shoot_opts *o);

/* The board and pin this session shows (for the solver's setup). */
int calib_shoot_setup(const struct rig *truth, const struct calib_shoot_opts *o,
		      struct calib_cameras_setup *setup, struct vt_err *err);

/* tilt -1: the pin. dn: DN image, 1 channel, white = 2^bits - 1; borrowed. */
typedef int (*calib_shoot_sink)(void *ctx, int cam, int tilt, double tt_deg,
				const struct vt_image *dn, double white, struct vt_err *err);

int calib_shoot(const struct rig *truth, const struct calib_shoot_opts *o, calib_shoot_sink sink,
		void *ctx, struct vt_err *err);

/* The true board corners for a view (tests): lab position of corner id. */
struct vec3 calib_shoot_true_corner(const struct rig *truth, const struct calib_shoot_opts *o,
				    int tilt, double tt_deg, int id);

/*
 * Judge a calibration against the true rig (issue 15's targets): print the
 * targets table to f (may be NULL) and return the number of quantities out of
 * target, naming them in `failed` ("focal length VT-GV02 0.13 % > 0.1 %; ...").
 * corner_rms_px < 0: not measured (not printed).
 */
struct calib_targets {
	double corner_px, reproj_px, focal_rel, pp_px, dist_px, center_mm, rot_deg, axis_deg,
		axis_mm;
};
extern const struct calib_targets calib_targets_issue15;
int calib_shoot_judge(const struct rig *truth, const struct calib_cameras_result *res,
		      double corner_rms_px, FILE *f, char *failed, size_t failed_size);

#endif
