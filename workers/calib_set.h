/*
 * calib_set — a captured calibration set on disk, the input of
 * `scanfit calibrate SET` (issue 15): SET/set.json and one 16-bit grey PNG per
 * image holding the camera's raw digital numbers (DN = value * 65535).
 *
 * set.json (format "vitrine-calibration-set", version 2; version 1 sets,
 * the board and the pin only, still load):
 *   "board": {squares_x, squares_y, square_mm, marker_mm, dictionary}  the print
 *   "pin":   {squares_x, squares_y, square_px, marker_px, dictionary,
 *             u0_px, v0_px}            the bottom monitor's picture and where
 *                                      its board origin sits on the monitor
 *   "tilts": N                          wedge tilts photographed
 *   "images": [{camera, tilt (-1: the pin), turntable_deg, white, file}]
 *             white: the DN of full scale (2^bits - 1)
 * Version 2 adds optional sections, each {parameters..., "shots": [...]}:
 *   "graycode": {period_px, steps, shots: [{camera, monitor (0 back, 1 bottom),
 *               turntable_deg, exposure_ms, white, files: [n_frames]}]}
 *               files in the order of calib_graycode.h's sequence for that
 *               monitor's size in the rig (graycode_plan(w, h, period, steps));
 *               the other monitor black, the lights off
 *   "response": {patterns: [back, bottom] (lib/pattern.h strings: the smooth
 *               ramps shown), shots: [{camera, turntable_deg, white,
 *               exposure_ms: [n], files: [n], dn_step (optional, as for
 *               "flat")}]}   one exposure stack each
 *   "flat":     {patterns: [back, bottom], shots: [{camera, turntable_deg,
 *               white, exposure_ms, files: [a, b], dn_step (optional, 1: the DN
 *               between two codes of the frames as delivered)}]}  one flat-field
 *               pair each, two separate frames (distinct noise)
 *   "ball":     {radius_mm, center_mm: [x, y, z] (the ball's place on the
 *               turntable at angle 0, nominal), positions_deg: [turntable
 *               angles, one per place], places_mm (optional: [[x, y, z]] one
 *               per place, the ball set down there, in place of center_mm;
 *               scannerd's plans, positions_deg all 0), shots: [{camera,
 *               position (index), light, arc_deg, exposure_ms, white, file}]}
 *               one light on alone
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
/*
 * Version 2 sections: write one DN image (1 channel, or the given channel of
 * a multi-channel one) as SET/file; add a section's parameters (merged into
 * doc[section], which gets an empty "shots" array when new; params are
 * borrowed); append a shot to doc[section].shots (the reference is stolen).
 */
int calib_set_png(const char *dir, const char *file, const struct vt_image *dn, size_t channel,
		  struct vt_err *err);
int calib_set_section(json_t *doc, const char *section, const json_t *params, struct vt_err *err);
int calib_set_shot(json_t *doc, const char *section, json_t *shot, struct vt_err *err);
/* Read SET/file (a checked plain name) as DN, 1 channel (img allocated here). */
int calib_set_read(const char *dir, const char *file, struct vt_image *dn, struct vt_err *err);
/*
 * A board of set.json or a calibration plan: {squares_x, squares_y,
 * square_<unit>, marker_<unit>, dictionary} (unit "mm": the print, "px": the
 * pin's picture), checked (calib_board_check); errors name where.
 */
int calib_set_board(const json_t *o, const char *unit, struct calib_board *b, const char *where,
		    struct vt_err *err);
/* A file name of the set is a plain name inside it (no "..", no "/"). */
int calib_set_check_name(const char *file, const char *where, struct vt_err *err);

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

/* `scanfit calibrate SET` is workers/calib_chain.h. */

#endif
