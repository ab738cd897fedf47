/*
 * pngio — PNG previews and 16-bit linear PNG input (libpng).
 *
 * Previews: linear radiance times 2^exposure_stops, clamped, sRGB-encoded,
 * 8-bit RGB (1- and 3-channel images; other counts use the first channel).
 * Input: 8- or 16-bit grey/RGB(A) PNG as floats in [0, 1]; `linear` says whether
 * the values are already linear (DESIGN §3: 16-bit PNG with "linear": true) or
 * sRGB-encoded (decoded to linear). Writes are atomic.
 */
#ifndef VT_PNGIO_H
#define VT_PNGIO_H

#include <stdbool.h>

#include "lib/error.h"
#include "lib/image.h"

int pngio_write_preview(const char *path, const struct vt_image *img, double exposure_stops,
			struct vt_err *err);
/* 16-bit linear RGB PNG of values clamped to [0, 1] (exact for round trips at 1/65535). */
int pngio_write16(const char *path, const struct vt_image *img, struct vt_err *err);
int pngio_read(const char *path, bool linear, struct vt_image *img, struct vt_err *err);

#endif
