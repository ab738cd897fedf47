/*
 * nominal_rig — what a lab knows of the rig before calibrating (issue 15):
 * the true rig with CAD-level errors, seeded, so that calibration is always
 * judged from a start it has not seen (`scansim nominal-rig --seed N`;
 * etc/rig-nominal.json is seed 1).
 *
 * Every error is drawn uniformly within its bound: camera centres by a vector
 * of length <= 10 mm, rotations by <= 1.5 deg about a random axis, focal
 * lengths by <= 3 % (fx and fy together: square pixels as designed), the
 * principal point at the image centre, distortion zero; monitor origins by
 * <= 10 mm, their axes by <= 1 deg, pitch by <= 1 %; light positions by
 * <= 20 mm; the response a plain gamma 2.2 (no toe); the sensor's datasheet
 * figures (full well, read noise, sensitivity) by <= 10 %.
 */
#ifndef VT_NOMINAL_RIG_H
#define VT_NOMINAL_RIG_H

#include <stdint.h>

#include "lib/rig.h"

/* The bounds, for tests that check a nominal rig keeps within them. */
#define NOMINAL_CENTER_MM 10.0
#define NOMINAL_ROT_DEG 1.5
#define NOMINAL_FOCAL_REL 0.03
#define NOMINAL_MONITOR_MM 10.0
#define NOMINAL_MONITOR_DEG 1.0
#define NOMINAL_PITCH_REL 0.01
#define NOMINAL_LIGHT_MM 20.0
#define NOMINAL_SENSOR_REL 0.10

void nominal_rig_make(const struct rig *truth, uint64_t seed, struct rig *out);

#endif
