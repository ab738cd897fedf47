/*
 * calib_shots — what the non-board calibration shots are (issue 15), shared by
 * the simulator's offline session (tests/sim/calib_session) and scannerd's
 * calibration plans (daemon/seq_calplan), so that both write the same
 * calibration set (workers/calib_set.h, version 2) for `scanfit calibrate`:
 * the exposure series of the ramp stacks and flat-field pairs, the pictures
 * the monitors show for them, and the set's file names.
 */
#ifndef VT_CALIB_SHOTS_H
#define VT_CALIB_SHOTS_H

#include <jansson.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/pattern.h"
#include "lib/rig.h"

/*
 * Exposure k of n (ms) over the same span whatever the count: flats
 * geometric over 0.02 .. 20 ms (past the clip of a white monitor: 16.7 ms;
 * 18 flats step 1.5x), ramps over 0.5 .. 128 ms (the ramp's dark end 2 % of
 * white) in steps alternating 3:5 in log exposure (see calib_shots.c).
 */
double calib_shots_flat_ms(size_t k, size_t n);
double calib_shots_ramp_ms(size_t k, size_t n);
/*
 * What the two monitors (back, bottom) show for the ramp stacks (flat 0) or
 * the flat fields (flat 1): pat[2], and *specs their lib/pattern.h strings
 * (set.json's "patterns"; caller owns).
 */
int calib_shots_patterns(const struct rig *rig, int flat, struct pattern pat[2], json_t **specs,
			 struct vt_err *err);
/* File names: Gray-code frame i of camera cam on monitor mon at angle index a;
 * exposure k of a ramp stack or flat pair (frame f: 0 a, 1 b). */
void calib_shots_gray_file(char *buf, size_t size, int cam, int mon, size_t a, size_t i);
void calib_shots_stack_file(char *buf, size_t size, int cam, int flat, size_t k, size_t f);

/*
 * The flat section's shots of camera cam (white: its clip DN) into the
 * calibration set doc: pairs k = 0 .. n-1 at calib_shots_flat_ms(k, n), the
 * files of calib_shots_stack_file (what calib-set and scannerd both write);
 * "dn_step" (calnoise_solve's) when the frames came with dn_step > 1.
 */
int calib_shots_flat_entries(json_t *doc, int cam, double white, double dn_step, size_t n,
			     struct vt_err *err);

#endif
