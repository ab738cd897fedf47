/*
 * calib_monitor — a monitor's plane and pixel pitch from camera <-> monitor
 * correspondences (issue 15): its origin (the corner at monitor pixel
 * (0, 0)), its axes (normal and in-plane rotation) and its pitch, fitted
 * across every camera that sees it by non-linear least squares (Ceres):
 * residual = the camera pixel minus the projection of
 * origin + pitch * (u * u_axis + v * v_axis) through that camera's model
 * (rig.h, distortion included), Huber loss of 1 px, then one re-fit without
 * the residuals above 5 robust sigmas (a wrong Gray-code period).
 *
 * A monitor "on_turntable" is fitted in the turntable frame: the view at
 * turntable angle theta sees it rotated by theta about the lab z axis (the
 * turntable's axis, which defines the lab frame), and every angle enters the
 * one fit. Cameras are an input (the true rig in tests, the calibrated
 * cameras once calibrated) and are held fixed.
 *
 * Observability: seen from one camera centre only, distance and pitch trade
 * off along that camera's rays (the plane may slide along them and scale),
 * so the fit refuses (-VT_ERANGE, naming the monitor and the camera) unless
 * the caller gives pitch_prior_mm, the documented way out: the panel's
 * datasheet pitch, then held fixed (its sigma is reported as 0, and
 * pitch_fixed says so). Any fit whose pitch or origin is that poorly
 * conditioned (pitch sigma above 1 % of the pitch) is refused the same way.
 *
 * Uncertainties are the Gauss-Newton covariance scaled by the residual
 * variance; neighbouring pixels share monitor pixels, so they understate the
 * error (the bench measures it against the true rig).
 */
#ifndef VT_CALIB_MONITOR_H
#define VT_CALIB_MONITOR_H

#include <jansson.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/rig.h"

#ifdef __cplusplus
extern "C" {
#endif

/* One camera at one turntable angle: n correspondences. */
struct calmon_view {
	int camera;             /* index into cams */
	double turntable_deg;
	size_t n;
	double *px;             /* 2n: camera pixel, continuous (pixel centres at +0.5) */
	double *uv;             /* 2n: monitor coordinate, monitor pixels */
};

struct calmon_opts {
	double pitch_prior_mm;  /* > 0: pitch held at this (datasheet) value */
	int max_iterations;     /* default 50 */
};

struct calmon_result {
	struct rig_monitor mon; /* the fitted monitor (its other fields from init) */
	double sigma_origin_mm[3];
	double sigma_normal_deg;   /* RMS tilt of the normal */
	double sigma_inplane_deg;  /* rotation about the normal */
	double sigma_pitch_mm;
	int pitch_fixed;
	double rms_px;             /* over the inliers */
	double cam_rms_px[RIG_MAX_CAMERAS];
	size_t cam_n[RIG_MAX_CAMERAS];
	size_t n_used, n_outliers;
};

/*
 * Fit monitor `init` (its nominal pose starts the fit) from the views.
 * Errors name the monitor; cams[view.camera] must exist.
 */
int calmon_fit(const struct rig_camera *cams, size_t n_cams, const struct rig_monitor *init,
	       const struct calmon_view *views, size_t n_views, const struct calmon_opts *o,
	       struct calmon_result *r, struct vt_err *err);

/*
 * The view of a decoded map (graycode.h: u, v per camera pixel, NaN where
 * not decoded), every stride-th pixel in x and y. view->px/uv are allocated
 * here; free with calmon_view_free.
 */
int calmon_view_from_map(const float *u, const float *v, size_t width, size_t height,
			 size_t stride, int camera, double turntable_deg, struct calmon_view *view,
			 struct vt_err *err);
void calmon_view_free(struct calmon_view *view);

/*
 * The estimate with its uncertainties as JSON, for the rig file's
 * "calibration" section (workers/calib_rig.h): origin_mm, u_axis, v_axis,
 * pitch_mm with sigma_*, the reprojection RMS overall and per camera.
 * NULL on out of memory.
 */
json_t *calmon_result_json(const struct calmon_result *r);

/* Errors of a fitted monitor against a reference (the true rig). */
void calmon_compare(const struct rig_monitor *fit, const struct rig_monitor *truth,
		    double *origin_mm, double *normal_deg, double *pitch_rel);

#ifdef __cplusplus
}
#endif

#endif
