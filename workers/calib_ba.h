/*
 * calib_ba — the joint bundle adjustment of the geometric calibration (Ceres,
 * behind this C interface; DESIGN §5, issue 15).
 *
 * Unknowns: every camera's intrinsics and distortion (fx fy cx cy k1 k2 p1 p2,
 * k3 optionally) and pose, every planar target's pose on the turntable, and
 * (through the frame, below) the turntable axis. An observation is a target
 * point P = (X, Y, 0) in the target's own units seen by camera c at turntable
 * angle theta at pixel (px, py) (rig convention, lib/rig.h):
 *
 *   X_lab = Rz(theta) (R_t S P + t_t),  X_cam = R_c (X_lab - C_c),
 *   pixel = Brown-Conrady(X_cam) as rig_camera_project.
 *
 * The frame is the turntable's: z is the axis (so the axis has no parameters of
 * its own and its error is carried by the camera poses relative to it). The
 * two things a rotation cannot show — the turntable zero and the origin height
 * — are pinned by one target of kind CALIB_BA_PIN, the bottom monitor's pixel
 * grid (it rides on the turntable): its plane passes through the origin
 * (origin height = where the axis meets the monitor's face) and its u axis has
 * no y component at turntable angle 0 (turntable zero = the monitor's rows).
 * Its tilt (2), in-plane offset (2) and pixel pitch S stay free. Without a pin
 * the problem has a 2-dimensional gauge and the solve refuses.
 *
 * Rotations are corrections to a reference (R = exp([w]x) R_ref, w starting at
 * 0), so the covariance of w is the rotation's covariance in radians.
 * Uncertainties: the diagonal of the covariance of all parameters, (J^T J)^-1
 * of the robustified Jacobian at the solution, by a Jacobi-scaled Cholesky in
 * a fixed block order (cameras, then targets), so a rank-deficient problem
 * (a pivot under 1e-15) is reported, not guessed, and the same problem gives
 * the same bytes (ceres::Covariance's blocks follow their memory addresses:
 * its values moved in the 11th digit from run to run), scaled by the residual
 * variance sigma^2 = SSR / (m - n). Residuals go through a Huber loss of
 * huber_px so a mis-detected corner cannot pull the fit.
 *
 * Workload: 6 cameras, 3 board poses + 1 pin, ~20 000 observations: < 10 s.
 */
#ifndef VT_CALIB_BA_H
#define VT_CALIB_BA_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"

#ifdef __cplusplus
extern "C" {
#endif

struct calib_ba_camera {
	double intr[9];         /* in/out: fx fy cx cy (px) k1 k2 p1 p2 k3 */
	double R[9];            /* in/out: turntable -> camera rotation, row-major */
	double center[3];       /* in/out: mm, turntable frame */
	bool free_k3;           /* estimate k3 (else held at its input value) */
	/* out */
	double sd_intr[9];      /* standard deviations (0 for held values) */
	double sd_rot_deg[3];   /* of the rotation correction w, per axis, degrees */
	double sd_center[3];    /* mm */
	double rms_px;          /* reprojection RMS over its observations */
	size_t n_obs;
};

enum calib_ba_kind { CALIB_BA_BOARD = 0, CALIB_BA_PIN = 1 };

struct calib_ba_target {
	enum calib_ba_kind kind;
	/* CALIB_BA_BOARD: X_tt = R P + t (R row-major; the print: S = 1) */
	double R[9], t[3];
	/* CALIB_BA_PIN: R = Ry(b) Rx(a) R0, with R0 = [x, y0, x cross y0] and the
	 * first column of R0 exactly (1, 0, 0); t = (ox, oy, oz) with oz on the
	 * plane through the origin; S = pitch. pin = { a, b (rad), ox, oy, pitch }. */
	double R0[9], pin[5];
	/* out */
	double sd[6];           /* board: rotation (deg) x3, t (mm) x3; pin: a, b (deg), ox, oy (mm), pitch, 0 */
	double rms_px;
	size_t n_obs;
};

struct calib_ba_obs {
	int cam, target;
	double tt_deg;          /* turntable angle of the capture */
	double X, Y;            /* target point, target units */
	double px, py;          /* observed pixel, rig convention */
};

struct calib_ba_problem {
	size_t n_cams, n_targets, n_obs;
	struct calib_ba_camera *cam;   /* borrowed, updated in place */
	struct calib_ba_target *target; /* borrowed, updated in place */
	const struct calib_ba_obs *obs; /* borrowed */
	double huber_px;        /* > 0; 1 is a good value */
	int max_iterations;     /* 0: 200 */
	/* out */
	double rms_px, sigma_px; /* all observations; sigma^2 = SSR / (m - n) */
	int iterations;
	bool covariance_ok;
};

/*
 * Solve in place. Errors: -VT_ECONFIG for a malformed problem (a camera or
 * target with no observation, no pin, an index out of range), -VT_ENUMERIC if
 * Ceres does not converge or the covariance is rank deficient (message says
 * which), with the estimates still written back.
 */
int calib_ba_solve(struct calib_ba_problem *p, struct vt_err *err);

/* X_lab of target point (X, Y) of target t at turntable angle tt_deg (mm). */
void calib_ba_target_point(const struct calib_ba_target *t, double X, double Y, double tt_deg,
			   double out[3]);

#ifdef __cplusplus
}
#endif

#endif
