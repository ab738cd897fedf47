/*
 * exrcpp — pixel decoding through the OpenEXR C++ library, for what
 * OpenEXRCore 3.1 cannot decode.
 *
 * Debian 12's OpenEXRCore (3.1.5) parses DWAA/DWAB files but its decoder
 * answers "DWA/B decompression not yet implemented in C"; the C++ library of
 * the same release decodes them. lib/exrio.c uses OpenEXRCore for everything
 * and falls back to this shim only when Core reports
 * EXR_ERR_FEATURE_NOT_IMPLEMENTED for a chunk. Like exrio, it decodes only the
 * chunks (scanline blocks or tiles) that overlap the region, one at a time,
 * and converts C++ exceptions into vt_err messages naming the file.
 * Part 0, level (0, 0), unsubsampled channels only: exrio checks that first.
 */
#ifndef VT_EXRCPP_H
#define VT_EXRCPP_H

#include <stdbool.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "lib/error.h"

/*
 * Decode channels names[0..n) of the region [x, x+w) x [y, y+h) (data-window
 * relative) of path into out (caller-owned, w*h*n interleaved floats).
 * tiled says which reader to use; lines_per_chunk is the scanline block
 * height (scanline files). chunks (may be NULL) receives how many chunks
 * were decoded. Returns 0, -VT_ECORRUPT (library error, message in err) or
 * -ENOMEM.
 */
int exrcpp_read_region(const char *path, bool tiled, size_t lines_per_chunk,
		       const char *const *names, size_t n, size_t x, size_t y, size_t w,
		       size_t h, float *out, size_t *chunks, struct vt_err *err);

#ifdef __cplusplus
}
#endif

#endif
