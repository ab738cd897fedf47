/*
 * hullio — model/hull.bin, the opacity hull on disk (render/hull-format.md).
 *
 * A versioned little-endian file: a 128-byte header with its own CRC-32, then
 * four sections (viewpoints, points, visibility bits, occupancy grid), each
 * followed by its CRC-32. Writes are atomic (lib/atomic_file.h); reads check
 * the magic, version, sizes against the file length, every CRC, and every
 * field against its documented bounds (hull-format.md "Bounds": counts,
 * resolution, grid and box, viewpoint indices and angles, positions inside
 * the box, unit normals, radii up to 2 spacings, spare visibility bits), and
 * name the file, the field and the fault: a corrupt, truncated or absurd
 * hull.bin (valid CRCs, camera 99, radius 1e30) is a clear error
 * (-VT_EFORMAT for layout, -VT_ECORRUPT for CRCs, -VT_ERANGE for a value out
 * of bounds), never a crash or a half-read model. hullio_write refuses a
 * hull the reader would refuse.
 */
#ifndef VT_HULLIO_H
#define VT_HULLIO_H

#include <stdint.h>

#include "lib/error.h"
#include "render/hull.h"

#define HULLIO_VERSION 1

/*
 * Bounds every field is checked against on read (and before a write), as
 * render/hull-format.md "Bounds" lists them: what hull_build writes, with
 * room for rounding.
 */
#define HULLIO_MAX_POINTS ((uint64_t)1 << 32) /* n_points in [1, this] */
#define HULLIO_MAX_MM 1e5             /* |box coordinates|, spacing: mm (100 m) */
#define HULLIO_MAX_POSITIONS 3600     /* viewpoint position index < this (daemon/plan.h) */
#define HULLIO_MAX_RADIUS_H 2.0       /* splat radius <= this x spacing (hull_build: <= 1.42) */
#define HULLIO_MAX_TT_DEG 1.3e6       /* |viewpoint angle|: a plan's start 360 + 3599 steps of 360 */

int hullio_write(const char *path, const struct hull *h, struct vt_err *err);
/* Read path into h (allocated here; free with hull_free). */
int hullio_read(const char *path, struct hull *h, struct vt_err *err);

#endif
