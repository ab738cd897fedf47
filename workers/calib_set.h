/*
 * calib_set — a captured geometric calibration set on disk, the input of
 * `scanfit calibrate SET` (issue 15): SET/set.json and one 16-bit grey PNG per
 * image holding the camera's digital numbers (DN = value * 65535).
 *
 * set.json (format "vitrine-calibration-set", version 1):
 *   "board": {squares_x, squares_y, square_mm, marker_mm, dictionary}  the print
 *   "pin":   {squares_x, squares_y, square_px, marker_px, dictionary,
 *             u0_px, v0_px}            the bottom monitor's picture and where
 *                                      its board origin sits on the monitor
 *   "tilts": N                          wedge tilts photographed
 *   "images": [{camera, tilt (-1: the pin), turntable_deg, white, file}]
 *             white: the DN of full scale (2^bits - 1)
 * Names are relative to SET; every field is checked and named on error.
 */
#ifndef VT_CALIB_SET_H
#define VT_CALIB_SET_H

#include <jansson.h>
#include <stddef.h>
#include <stdio.h>

#include "lib/error.h"
#include "lib/image.h"
#include "workers/calib_cameras.h"

/* A new set document for setup (caller owns: json_decref). */
json_t *calib_set_new(const struct calib_cameras_setup *setup);
/* Write dn (DN values, 1 channel) as SET/file and list it in doc. */
int calib_set_add(json_t *doc, const char *dir, const char *file, int cam, int tilt,
		  double tt_deg, const struct vt_image *dn, double white, struct vt_err *err);
/* Write SET/set.json. */
int calib_set_finish(const json_t *doc, const char *dir, struct vt_err *err);

/*
 * Read SET and detect every image's corners (threads: 0 = all cores).
 * *views is allocated here (caller frees with free()); n_cameras: the rig's,
 * an image of another camera is an error.
 */
int calib_set_load(const char *dir, size_t n_cameras, int threads,
		   struct calib_cameras_setup *setup, struct calib_view **views, size_t *n,
		   struct vt_err *err);

/*
 * `scanfit calibrate`: load SET, solve from the nominal rig (calib_cameras.h),
 * write OUT/rig.json and print one line per camera to report (may be NULL).
 */
int calib_set_calibrate(const char *set_dir, const char *nominal_rig, const char *out_dir,
			int threads, FILE *report, struct vt_err *err);

#endif
