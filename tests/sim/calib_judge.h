/*
 * calib_judge — a whole calibrated rig judged against the simulator's true
 * rig (issue 15's targets table): cameras (reprojection RMS from the rig
 * file's uncertainty, focal length, principal point, distortion
 * displacement, centre, rotation), the turntable axis, each monitor's
 * origin / normal / pitch, each camera's inverse response over DN 5-95 %,
 * system gain and read noise, each light's direction from the object centre
 * (0, 0, 70 mm) and position over the light-arc angles 0..240 deg. The
 * corner error against the true corners needs the board's truth and is
 * bench_calib's (not here).
 *
 * Prints the table (markdown) with the worst value of each quantity and who
 * it belongs to, and names every quantity out of target in `failed`.
 * Returns the number out of target. scale > 1 loosens every target by that
 * factor, cam_scale > 1 the camera ones (reprojection, intrinsics,
 * distortion, pose, axis) on top: a test on a reduced board session; the
 * table says so.
 */
#ifndef VT_CALIB_JUDGE_H
#define VT_CALIB_JUDGE_H

#include <jansson.h>
#include <stdio.h>

#include "lib/rig.h"

int calib_judge_rig(const struct rig *truth, const struct rig *est, const json_t *est_doc,
		    double scale, double cam_scale, FILE *f, char *failed, size_t failed_size);

#endif
