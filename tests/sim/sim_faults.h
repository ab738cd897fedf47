/*
 * sim_faults — fault injection for `scansim serve`: a JSON schedule of faults
 * (--faults FILE) and a small control socket to inject them at run time.
 *
 * A fault is a JSON object (the same in the schedule and on the socket):
 *   {"device": D, "fault": F, ...parameters..., "for_s": S, "end": false}
 * devices and faults:
 *   "camera:SERIAL" or "camera:N"  "packet_loss" {"ratio": 0..1}   each GVSP packet dropped at random
 *                                  "packet_loss" {"frames": N}      every packet of the next N frames lost
 *                                  "vanish"      {"for_s": S}       no answer for S s, then back (power-up state)
 *   "turntable:object" | "turntable:lights"
 *                                  "stall"                          moves stop halfway, FAULT + STALL
 *                                  "silent"      {"for_s": S}       requests read, never answered
 *                                  "exception"   {"code": 1..11, "count": N}  the next N requests get exception code (default 4, 1)
 *   "lights"                       "unplug"                         USB device removed; "end" or for_s replugs
 *   "backdrop:back" | "backdrop:bottom"
 *                                  "frozen"                         the panel keeps its picture
 * "for_s" ends a fault after S seconds of real time (for vanish and silent
 * it is the duration itself); "end": true ends it now (loss 0, stall off,
 * replug, unfreeze, camera back, silence over). In the schedule each fault
 * also has "at_s": seconds after the simulator became ready:
 *   {"faults": [{"at_s": 2, "device": "camera:VT-GV02", "fault": "packet_loss", "ratio": 0.2, "for_s": 3}]}
 * Times are never scaled by --time-scale (faults are about the test, not the rig).
 *
 * Control socket: a Unix stream socket (mode 0600); each request is one JSON
 * object on one line, each reply one line: {"ok": true} or
 * {"ok": false, "error": "..."}. {"cmd": "status"} replies with the state of
 * every device. {"cmd": "scene", ...} changes what the cameras see (the
 * operator's actions of a calibration plan; serve.c says which scenes):
 * handed to the targets' scene callback. At most 8 clients, 4096 bytes per
 * line.
 */
#ifndef VT_SIM_FAULTS_H
#define VT_SIM_FAULTS_H

#include <stddef.h>

#include <jansson.h>

#include "lib/error.h"
#include "tests/sim/sim_backdrop.h"
#include "tests/sim/sim_camera.h"
#include "tests/sim/sim_lights.h"
#include "tests/sim/sim_turntable.h"

/* The devices faults act on (all borrowed; any may be NULL / absent). */
struct simfault_targets {
	struct simcam *cam[RIG_MAX_CAMERAS];
	size_t n_cams;
	struct simtt *object_tt, *light_tt;
	struct simlight *lights;
	struct simbd *backdrop[RIG_MAX_MONITORS]; /* RIG_BACK, RIG_BOTTOM */
	/* {"cmd": "scene"} requests (NULL: refused as an unknown cmd) */
	int (*scene)(void *ctx, const json_t *request, struct vt_err *err);
	void *scene_ctx;
};

struct simfault;

/*
 * Parse the schedule (NULL: none; every entry is checked before anything
 * starts), bind the control socket (NULL: none) and start the thread that
 * applies the schedule, counted from now. Caller owns *out: simfault_stop().
 */
int simfault_start(const struct simfault_targets *t, const char *schedule_path,
		   const char *socket_path, struct simfault **out, struct vt_err *err);
/* Stop the thread, close and unlink the socket. NULL is fine. */
void simfault_stop(struct simfault *f);

/* Apply one fault object now (what the socket and the schedule do). */
int simfault_apply(struct simfault *f, const json_t *fault, struct vt_err *err);
/* Check a fault object without applying it. */
int simfault_check(const struct simfault_targets *t, const json_t *fault, const char *where,
		   struct vt_err *err);

#endif
