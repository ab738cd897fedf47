/*
 * calib_cameras — the geometric camera calibration (issue 15, item 1): from
 * ChArUco corners seen by all cameras, with a nominal rig to start from, to
 * every camera's intrinsics, distortion and pose in the turntable frame.
 *
 * Captures: the printed board on the wedge at n_tilts tilts x N turntable
 * steps, all cameras at once; and the bottom monitor showing a ChArUco
 * picture (the pin) at turntable angle 0 (or several), wedge removed.
 *
 *  1. per camera, intrinsics and distortion from its board views
 *     (calib_board_init_camera: OpenCV calibrateCamera; refuses coplanar poses);
 *  2. each tilt's board pose on the turntable from those views and the nominal
 *     camera poses, then each camera's pose from the boards (one alternation);
 *  3. the joint bundle adjustment (calib_ba.h) of all cameras, board poses and
 *     the pin, whose grid fixes the turntable zero and the origin height (the
 *     frame: z = the turntable axis, origin where it meets the bottom
 *     monitor's face, x = that monitor's rows at turntable angle 0 — the lab
 *     frame of DESIGN §1).
 *
 * Oblique views are left out: sub-pixel corners lose their accuracy beyond
 * ~50 deg between the board's normal and the line of sight (bench_calib:
 * 0.06-0.07 px RMS below 50 deg, 0.11 at 50-60, 0.22 at 60-70), so a view
 * whose initial pose is more oblique than max_obliquity_deg is dropped.
 *
 * A camera with fewer than 3 usable board views (>= 12 corners each) is an
 * error naming it: it is never left silently at its nominal values.
 *
 * How many views: a camera's rotation and its principal point trade off (a
 * shift of (cx, cy) by d px and a turn by d / f rad move the central rays
 * alike; only the perspective across the field tells them apart), so the
 * rotation target (0.03 deg = 0.58 px at f = 1100 px) needs ~20 board views a
 * camera. bench_calib, 6 cameras, ss 4: 3 tilts x 3 steps (9 views) give a
 * rotation sigma of 0.016-0.024 deg and errors up to 0.029 deg, 3 tilts x 7
 * steps (19-21 views) 0.012-0.019 deg and at most 0.017 deg.
 */
#ifndef VT_CALIB_CAMERAS_H
#define VT_CALIB_CAMERAS_H

#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/rig.h"
#include "workers/calib_ba.h"
#include "workers/calib_board.h"

#define CALIB_MAX_TILTS 8
#define CALIB_MIN_CORNERS 12  /* a view with fewer corners is not used */

/* One detected image. */
struct calib_view {
	int cam;                /* rig camera index */
	int tilt;               /* 0 .. n_tilts-1 for the board; -1 for the pin (bottom monitor) */
	double tt_deg;          /* turntable angle */
	struct calib_corners c; /* detected corners (calib_board_detect) */
};

struct calib_cameras_setup {
	struct calib_board board; /* the print, mm */
	struct calib_board pin;   /* the bottom monitor's picture, monitor pixels */
	double pin_u0, pin_v0;    /* monitor pixel of the pin board's origin (calib_scene_monitor) */
	size_t n_tilts;
	bool free_k3;
	double huber_px;          /* 0: 1 px */
	double max_obliquity_deg; /* views of the board more oblique are not used; 0: 50 */
	double max_pin_obliquity_deg; /* the same for the pin's views; 0: 50 */
};

struct calib_cameras_result {
	struct rig rig;           /* the nominal rig with the cameras replaced */
	size_t n_cams, n_targets;
	struct calib_ba_camera cam[RIG_MAX_CAMERAS];
	struct calib_ba_target target[CALIB_MAX_TILTS + 1]; /* tilts, then the pin */
	size_t views_used[RIG_MAX_CAMERAS];     /* board views in the solve */
	size_t pin_views_used[RIG_MAX_CAMERAS]; /* pin views in the solve */
	size_t views_oblique[RIG_MAX_CAMERAS];  /* board views left out as too oblique */
	double init_rms_px[RIG_MAX_CAMERAS]; /* OpenCV's per-camera initial RMS */
	double rms_px, sigma_px;
	int iterations;
};

/* Solve. On error *res may hold partial values; err names the camera or stage. */
int calib_cameras_solve(const struct rig *nominal, const struct calib_cameras_setup *setup,
			const struct calib_view *views, size_t n_views,
			struct calib_cameras_result *res, struct vt_err *err);

/*
 * The calibrated rig as rig.json (calib_rig.h) with every camera's
 * uncertainty ("fx", "fy", "cx", "cy", "distortion", "rotation_deg",
 * "center_mm") and reprojection RMS, and calibration.cameras
 * {rms_px, sigma_px, frame, board poses}. Caller owns the document.
 */
json_t *calib_cameras_rig_json(const struct calib_cameras_result *res);

/* Errors of an estimate against a true camera (the targets of issue 15). */
struct calib_cam_error {
	double focal_rel;         /* max(|fx - fx*|/fx*, |fy - fy*|/fy*) */
	double pp_px;             /* |(cx, cy) - (cx*, cy*)| */
	double dist_px;           /* max over the frame of the distortion displacement error */
	double center_mm;         /* |C - C*| */
	double rot_deg;           /* angle of R R*^T */
};
void calib_cam_compare(const struct rig_camera *est, const struct rig_camera *truth,
		       struct calib_cam_error *e);
/*
 * The turntable axis as the cameras see it: the rigid motion that best maps
 * the estimated cameras onto the true ones (centres and points 500 mm ahead),
 * applied to the estimated axis (z through the origin), against the true axis
 * (z through the origin): direction (deg) and distance at height 0..150 mm (mm).
 */
void calib_axis_compare(const struct rig *est, const struct rig *truth, double *dir_deg,
			double *pos_mm);

#endif
