/*
 * hullio — model/hull.bin, the opacity hull on disk (render/hull-format.md).
 *
 * A versioned little-endian file: a 128-byte header with its own CRC-32, then
 * four sections (viewpoints, points, visibility bits, occupancy grid), each
 * followed by its CRC-32. Writes are atomic (lib/atomic_file.h); reads check
 * the magic, version, sizes against the file length, every CRC and every
 * value a renderer relies on (finite positions, unit normals, positive radii),
 * and name the file and the fault: a corrupt or truncated hull.bin is a clear
 * error, never a crash or a half-read model.
 */
#ifndef VT_HULLIO_H
#define VT_HULLIO_H

#include "lib/error.h"
#include "render/hull.h"

#define HULLIO_VERSION 1

int hullio_write(const char *path, const struct hull *h, struct vt_err *err);
/* Read path into h (allocated here; free with hull_free). */
int hullio_read(const char *path, struct hull *h, struct vt_err *err);

#endif
