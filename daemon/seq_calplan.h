/*
 * seq_calplan — the rig steps of a calibration plan (issue 15), run by
 * `scanctl calibrate PLAN` before the plan's alpha references.
 *
 * A plan's optional "calibration" section (README "Calibration plans"):
 *   "calibration": {
 *     "cameras": [0, 1, 2, 3, 4, 5],
 *     "board": {"squares_x": 15, "squares_y": 11, "square_mm": 24, "marker_mm": 14,
 *               "dictionary": 1, "tilts_deg": [45, 65, 85], "steps": 24,
 *               "max_step_deg": 0, "exposure_us": 15686},
 *     "pin":   {"squares_x": 13, "squares_y": 7, "square_px": 40, "marker_px": 30,
 *               "dictionary": 0, "shots": 4, "exposure_us": 8000},
 *     "graycode": {"period_px": 32, "steps": 8, "exposure_us": 12000,
 *                  "bottom_angles": 4},          (optional)
 *     "response": {"exposures": 17},             (optional)
 *     "flat": {"pairs": 18},                     (optional)
 *     "ball": {"radius_mm": 40, "places_mm": [[150, 0], [0, 150], [-150, 0],
 *              [0, -150]], "arcs_deg": [0, 24, ...], "exposure_us": 10},  (optional)
 *     "solve": true}
 * expands into steps, in this order:
 *   per tilt: an operator step "wedge" (set the wedge to the tilt, the printed
 *     board on it), then `steps` board captures (turntable at 360 k / steps,
 *     only those within max_step_deg of 0 when it is > 0), every camera at
 *     exposure_us, monitors black, lamps off;
 *   an operator step "clear" (board and wedge off: the turntable empty);
 *   `shots` pin captures: the bottom monitor shows the pin ChArUco picture
 *     (centred; calib_board_draw), the turntable at 360 k / shots;
 *   with "graycode": the Gray codes + inverses + phase shifts of
 *     calib_graycode.h on the back monitor at turntable 0 and on the bottom
 *     one at bottom_angles angles 360 / n apart (the other monitor black),
 *     one capture of every camera a frame at exposure_us;
 *   with "response": the ramp stack (both monitors the ramps of
 *     calib_shots_patterns), `exposures` captures over calib_shots_ramp_ms;
 *   with "flat": the flat-field pairs (both monitors white), `pairs`
 *     exposures over calib_shots_flat_ms, two captures each; the two frames
 *     of a pair show the same pixels, so each carries its own shot tag
 *     (bd_set_shot: named by the pair and the frame, the same on a re-shot
 *     after a restart), which the simulator's noise keys on;
 *   lamps off throughout but for the mirror ball.
 * With "ball": {"radius_mm": R, "places_mm": [[x, y], ...], "arcs_deg": [...],
 *               "exposure_us": T}, after the board tilts and before "clear":
 *   per place k an operator step "ball" (board and wedge off, the mirror ball
 *     of radius R at (x, y) mm on the turntable, turntable at 0), then per
 *     light-arc angle (the arc turned with the lamps off; in the listed order at
 *     even places, backwards at odd ones) each rig light on alone, every camera
 *     at T, monitors black. At least
 *     CALLIGHT_MIN_POSITIONS places whose path (each to the next) is at least
 *     CALLIGHT_MIN_PATH_MM (workers/calib_lights.h: the lights' distances come
 *     from the parallax between places), else a plan error naming them.
 *   set.json's "ball" section as calib-set's, with "places_mm" (the nominal
 *   centres; positions_deg all 0); the solve fits the lights (calib_lights)
 *   into solved/rig.json.
 * Captures go to <calibration>/set/ as the calibration set of
 * workers/calib_set.h (set.json written when the last capture is durable;
 * its graycode, response and flat sections as `scansim calib-set` writes them).
 * After the alpha references, with "solve", a child `scanfit calibrate`
 * writes <calibration>/solved/rig.json (and the report scanfit writes there)
 * from the calibration's own copy of the configured (nominal) rig.
 *
 * At an operator step the run pauses (state "paused", the prompt as its
 * reason, "operator_step" in the status) until `scanctl resume`. Journal
 * (JR_NOTE, JSON): {"calib": "operator", "step": i, "prompt": P} when the
 * pause begins, {"calib": "confirmed", "step": i} on resume,
 * {"calib": "captured", "step": i} once a capture's files are durable,
 * {"calib": "solved"} once the solve's files are. A resume redoes only the
 * steps without their record (an unconfirmed operator step asks again).
 */
#ifndef VT_SEQ_CALPLAN_H
#define VT_SEQ_CALPLAN_H

#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "lib/error.h"
#include "lib/rig.h"
#include "workers/calib_board.h"
#include "workers/calib_graycode.h"

#define CALPLAN_MAX_TILTS 8
#define CALPLAN_MAX_STEPS 1024
#define CALPLAN_MAX_PLACES 32   /* = CALLIGHT_MAX_POSITIONS (workers/calib_lights.h) */
#define CALPLAN_MAX_ARCS 64

enum calstep_kind { CALSTEP_WEDGE, CALSTEP_CLEAR, CALSTEP_BOARD, CALSTEP_PIN, CALSTEP_GRAY,
		    CALSTEP_RAMP, CALSTEP_FLAT, CALSTEP_BALLPOS, CALSTEP_BALL };

struct calstep {
	enum calstep_kind kind;
	int tilt;               /* board / wedge: 0 .. n_tilts-1; others -1 */
	int k;                  /* the turntable step (board, pin), the frame (gray), the
				 * exposure (ramp, flat) or the ball's place (ballpos, ball):
				 * file names */
	int mon, a;             /* gray: the monitor and the angle index; flat: a the frame
				 * of the pair (0, 1); ball: a the arc angle's index, mon the
				 * light on alone */
	double tt_deg;
};

struct calplan {
	bool enabled;           /* the plan has a "calibration" section */
	size_t n_cameras;
	int camera[RIG_MAX_CAMERAS];
	struct calib_board board, pin;
	size_t n_tilts;
	double tilt_deg[CALPLAN_MAX_TILTS];
	size_t steps, pin_shots;
	double max_step_deg, board_us, pin_us;
	/* the optional empty-rig sections (workers/calib_shots.h: what calib-set shoots) */
	bool gray, ramp, flat;
	int period_px, gray_steps;
	double gray_us;
	size_t bottom_angles, ramp_n, flat_pairs;
	struct graycode_seq seq[2];
	/* the mirror ball: its places (x, y on the turntable at angle 0; the centre at
	 * z = radius), the light-arc angles, each light alone at ball_us */
	bool ball;
	double ball_r, ball_us;
	size_t n_places, n_arcs;
	double place[CALPLAN_MAX_PLACES][2], arc_deg[CALPLAN_MAX_ARCS];
	bool solve;
	size_t n;
	struct calstep step[CALPLAN_MAX_STEPS];
};

struct sequencer;

/* The "calibration" section of plan_path into cp (cp->enabled false if none). */
int seq_calplan_load(const char *plan_path, const struct rig *rig, struct calplan *cp,
		     struct vt_err *err);
/* A journal note of a calibration step (replay, before the run starts). */
void seq_calplan_replay(struct sequencer *s, const json_t *note);
/* The steps not yet journalled; 0, -ECANCELED (aborted), else a fault (*why set). */
int seq_calplan_run(struct sequencer *s, const char **why);
/* The solve (after the references); 0 or a fault with err set. */
int seq_calplan_solve(struct sequencer *s, struct vt_err *err);
/* Status: {"steps", "steps_done", "solved", "set", "solved_dir"} (under mu). */
json_t *seq_calplan_status_locked(struct sequencer *s);

#endif
