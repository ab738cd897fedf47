/*
 * calib_rig — writing a rig file (lib/rig.h format) from a struct rig, with the
 * calibration's uncertainties: the one writer of rig.json for every
 * calibration stage (cameras: workers/calib_cameras.h; monitors, response,
 * noise and lights add their parts to the same document).
 *
 * calib_rig_json builds the whole rig as JSON that rig_load reads back to the
 * same values (cameras by "rotation", row-major lab -> camera, and
 * "position_mm"; doubles printed to 17 digits). calib_rig_uncertainty adds
 * one standard deviation to the "uncertainty" object of a camera, monitor or
 * light, and calib_rig_note one value to the top-level "calibration" object
 * (both ignored by rig_load). Writes are atomic (lib/atomic_file.h).
 */
#ifndef VT_CALIB_RIG_H
#define VT_CALIB_RIG_H

#include <jansson.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/rig.h"

/* The rig as a new JSON document (caller owns: json_decref); NULL on OOM. */
json_t *calib_rig_json(const struct rig *rig);

/*
 * part: "cameras", "monitors" or "lights"; index into that array; key: the
 * estimate ("fx", "center_mm", ...); sd: its standard deviation (one value)
 * or n values (sd[0..n-1], an array in the file). -VT_ERANGE for a bad index.
 */
int calib_rig_uncertainty(json_t *doc, const char *part, size_t index, const char *key,
			  const double *sd, size_t n, struct vt_err *err);
/* Set doc.calibration[section][key] to value (the object steals the reference). */
int calib_rig_note(json_t *doc, const char *section, const char *key, json_t *value,
		   struct vt_err *err);

/* Write doc to path atomically, indented. */
int calib_rig_write(const json_t *doc, const char *path, struct vt_err *err);

#endif
