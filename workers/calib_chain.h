/*
 * calib_chain — `scanfit calibrate SET`: the whole calibration of a set
 * (workers/calib_set.h) from the nominal rig (issue 15), each stage fed by
 * the ones before as in the lab:
 *   1. cameras   the board and the pin: intrinsics, distortion, poses in
 *                the turntable frame (calib_cameras.h, the bundle adjustment);
 *   2. response  per camera, Debevec–Malik from its ramp exposure stack
 *                (calib_response.h): every later stage works on linear values;
 *   3. monitors  Gray codes + phase shifts decoded through the fitted response,
 *                each monitor's pose and pitch fitted with the calibrated
 *                cameras held fixed (calib_monitor.h; the bottom monitor in the
 *                turntable frame over all its turntable angles);
 *   4. lights    mirror-ball highlights, found around the ball's nominal place
 *                as the calibrated cameras see it, fitted with those cameras
 *                (calib_lights.h);
 *   5. noise     EMVA 1288 photon transfer of the flat-field pairs through the
 *                fitted response (calib_noise.h) into each camera's "noise".
 * The response comes before the monitors (the order of the list puts
 * it last): decoding phase shifts on raw DN would bend the phases.
 *
 * A section missing from the set leaves that part of the rig at its nominal
 * value, and the report says so ("not calibrated: nominal"); a section that
 * is present but cannot be solved (a monitor seen by one camera only: its
 * pitch is unobservable; too few ball places; all flat fields saturated) is
 * an error naming the stage and the part, unless the caller gives the
 * documented way out (calib_chain_opts.monitor_pitch_prior_mm: the panel's
 * datasheet pitch, then held fixed and reported as such).
 *
 * Output: OUT/rig.json (calib_rig.h, every estimate's uncertainty in its
 * "uncertainty" objects and the solvers' figures in "calibration"),
 * OUT/calibration-report.json and OUT/calibration-report.md (every estimate
 * with its uncertainty, the reprojection RMS per camera and per monitor, the
 * time of each stage). Progress lines go to stderr.
 */
#ifndef VT_CALIB_CHAIN_H
#define VT_CALIB_CHAIN_H

#include <stdio.h>

#include "lib/error.h"

struct calib_chain_opts {
	int threads;                   /* 0: all cores */
	double monitor_pitch_prior_mm; /* > 0: monitors' pitch held at this value */
	int quiet;                     /* no progress lines */
	FILE *summary;                 /* one line per camera and stage (may be NULL) */
};

int calib_chain_run(const char *set_dir, const char *nominal_rig, const char *out_dir,
		    const struct calib_chain_opts *o, struct vt_err *err);

#endif
