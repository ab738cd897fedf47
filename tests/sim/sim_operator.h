/*
 * sim_operator — `scansim operator`: the person at the rig during a
 * calibration plan (issue 15), so that a calibration with operator steps
 * runs unattended in tests and the demo.
 *
 * It watches scannerd as an operator's `scanctl status` would (scan.status
 * on the control socket, every 100 ms, reconnecting when the daemon is
 * restarted): when the run is paused at an operator step ("operator_step"
 * in the status), it does what the step asks to the simulated rig, through
 * `scansim serve`'s control socket ({"cmd": "scene"}, tests/sim/serve.c):
 *   "wedge", tilt_deg T  ->  {"scene": "board", "tilt_deg": T}
 *   "ball", center_mm C, radius_mm R  ->  {"scene": "ball", "center_mm": C,
 *                                          "radius_mm": R}
 *   "clear"              ->  {"scene": "empty"}
 * then calls scan.resume, as a person types `scanctl resume`. An unknown
 * action is an error (exit 1): the operator does not guess.
 * It exits 0 once a calibration it saw ends done, 1 if it ends otherwise
 * (aborted, faulted), 3 after --timeout seconds.
 */
#ifndef VT_SIM_OPERATOR_H
#define VT_SIM_OPERATOR_H

/* argv[0] is "operator"; returns the exit status. */
int simop_main(int argc, char **argv);

#endif
