/*
 * calib_lights — the overhead lights' positions and the light turntable's
 * axis from a mirror ball's highlights (issue 15).
 *
 * A mirror ball of known radius stands at several places on the object
 * turntable; for each place, each camera and each light-arc angle, each
 * light is switched on alone and its highlight found (callight_highlight:
 * the intensity-weighted centroid of the brightest spot in a linear frame).
 * The model: the camera ray through the highlight meets the ball (centre
 * c_k, radius r) at X with normal n and reflects to d - 2 (d.n) n; the light
 * lies on that reflected ray. Light i at arc angle phi is
 *   a + Rot(axis, phi) (P_i - a)
 * with P_i its position at arc angle 0 (lab frame), the axis through a
 * point a (x, y free at the height of the first light) with direction
 * (tx, ty, 1) normalised. Unknowns: the ball centres, P_i, the axis (4);
 * residual: the unit vector from X to the light minus the reflected
 * direction (radians), Huber 2 mrad, by Ceres. Highlights seen at more than
 * 75 degrees incidence (near the ball's rim, where a pixel moves the
 * reflection a lot) are left out.
 *
 * Ball centres start from the highlights (the rays through each camera's
 * mean highlight, closest point, pushed back by r); lights and axis start
 * from the nominal rig (init). Cameras are an input and held fixed.
 *
 * Observability: from one place the ball shows the lights' directions, not
 * their distances (the highlights of all cameras leave the ball within a
 * few cm); distances come from the parallax between places. Fewer than
 * CALLIGHT_MIN_POSITIONS places, or places whose path (each to the next,
 * in order) is shorter than CALLIGHT_MIN_PATH_MM, are refused (-VT_ERANGE).
 */
#ifndef VT_CALIB_LIGHTS_H
#define VT_CALIB_LIGHTS_H

#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

#ifdef __cplusplus
extern "C" {
#endif

#define CALLIGHT_MIN_POSITIONS 4
#define CALLIGHT_MIN_PATH_MM 300.0
#define CALLIGHT_MAX_POSITIONS 32

struct callight_obs {
	int position;           /* ball place index */
	int camera;
	int light;
	double arc_deg;
	double px, py;          /* highlight, camera pixels (continuous) */
};

struct callight_result {
	struct vec3 ball[CALLIGHT_MAX_POSITIONS]; /* fitted centres, lab frame */
	struct vec3 light[RIG_MAX_LIGHTS];        /* positions at arc angle 0 */
	double sigma_light_mm[RIG_MAX_LIGHTS][3];
	struct vec3 axis_point, axis_dir;         /* the light turntable's axis */
	double sigma_axis_deg, sigma_axis_mm;
	double rms_mrad;
	size_t n_used, n_rejected;
};

/*
 * Find the highlight in a linear frame: the brightest pixel inside `circle`
 * (cx, cy, radius in pixels: where the ball is, from its nominal place; NULL:
 * the whole frame; a light seen directly is outside it), if above min_peak,
 * and the centroid of (value - background) over a (2h+1)^2 window around it
 * (background: the window's median). False when there is none.
 */
bool callight_highlight(const struct vt_image *lin, const double *circle, double min_peak, int h,
			double *px, double *py, double *peak);

/*
 * Fit from the observations: n_positions ball places (0 .. n_positions-1),
 * radius_mm, nominal rig init (lights and cameras; cameras are held fixed).
 */
int callight_fit(const struct rig *init, const struct callight_obs *obs, size_t n_obs,
		 size_t n_positions, double radius_mm, struct callight_result *r,
		 struct vt_err *err);

/* Light i at arc angle arc_deg from a fit. */
struct vec3 callight_position(const struct callight_result *r, int light, double arc_deg);

/*
 * Put the fitted lights into rig (distance, elevation, azimuth about
 * (0, 0, light_arc_z0_mm) at arc angle 0). rig.h's model turns them about
 * the lab z axis; the fitted axis is reported beside it (callight_result_json)
 * and its tilt and offset against z say how far that model is off.
 */
void callight_apply(const struct callight_result *r, struct rig *rig);
/* Lights, axis and ball places with their uncertainties. NULL on out of memory. */
json_t *callight_result_json(const struct callight_result *r, size_t n_lights, size_t n_pos);

#ifdef __cplusplus
}
#endif

#endif
