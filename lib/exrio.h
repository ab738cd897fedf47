/*
 * exrio — OpenEXR files through OpenEXRCore's C API (openexr.h).
 *
 * Reads scanline and tiled files in every compression the library decodes
 * (DWAA/DWAB included), half/float/uint channels, any channel names, into
 * float images; can read just a pixel region, decoding only the chunks (tiles
 * or scanline blocks) that overlap it. Writes tiled or scanline, half or
 * float, ZIP or PIZ (or none), always atomically (lib/atomic_file.h).
 *
 * Workload: spool captures are tiled half RGB; a worker reads one tile of 300
 * images at a time, so region reads must not touch the rest of the file.
 * Errors name the file and what was wrong with it (truncated, corrupt,
 * absurd size, channel missing); never a crash.
 *
 * Every value a read returns is finite: a NaN or an infinity in any channel
 * read (half or float; uint is always finite) fails the read with
 * -VT_ERANGE naming the file, the pixel (x, y, from the data window's
 * origin) and the channel, so no stage turns bad input into NaN output.
 * Negative and large finite values are data and pass unchanged. (A float
 * above 65504 written as half becomes +Inf in the file and is refused when
 * read back.)
 */
#ifndef VT_EXRIO_H
#define VT_EXRIO_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"

#define EXRIO_MAX_CHANNELS 32

enum exrio_compression { EXRIO_NONE, EXRIO_ZIP, EXRIO_PIZ };

struct exrio_info {
	size_t width, height;       /* data window size, pixels */
	int x0, y0;                 /* data window origin */
	bool tiled;
	size_t tile_w, tile_h;      /* tiled only */
	int compression;            /* OpenEXRCore exr_compression_t value */
	size_t n_channels;
	char channel[EXRIO_MAX_CHANNELS][64];  /* names, in file (alphabetical) order */
	int channel_type[EXRIO_MAX_CHANNELS];  /* 0 uint, 1 half, 2 float */
};

struct exrio_write_opts {
	bool tiled;                 /* default scanline */
	size_t tile_w, tile_h;      /* default 64 x 64 */
	bool half;                  /* store half floats (default float) */
	enum exrio_compression compression; /* default ZIP */
};

/* Header facts of a file without decoding pixels. */
int exrio_info(const char *path, struct exrio_info *info, struct vt_err *err);

/*
 * Read channels `names` (n of them, e.g. {"R","G","B"}) of the whole image into
 * img (allocated here, n channels, caller frees with img_free). names == NULL
 * reads every channel in file order. A missing channel is -VT_EMISSING.
 */
int exrio_read(const char *path, const char *const *names, size_t n, struct vt_image *img,
	       struct vt_err *err);

/*
 * Read only the region [x, x+w) x [y, y+h) (in data-window pixel coordinates,
 * 0-based from the window's origin), decoding only the chunks that overlap it.
 * If chunks_decoded is not NULL it receives how many chunks were decoded.
 */
int exrio_read_region(const char *path, const char *const *names, size_t n, size_t x,
		      size_t y, size_t w, size_t h, struct vt_image *img,
		      size_t *chunks_decoded, struct vt_err *err);

/*
 * Write img with one channel per name (img->channels names) atomically to path.
 * opts == NULL: scanline, float, ZIP.
 */
int exrio_write(const char *path, const struct vt_image *img, const char *const *names,
		const struct exrio_write_opts *opts, struct vt_err *err);
/*
 * The same, but the file is left whole at "<path>.tmp", closed, neither
 * synced nor renamed: the caller commits it (af_commit(), or a group of
 * files together as lib/atomic_file.h says).
 */
int exrio_write_uncommitted(const char *path, const struct vt_image *img,
			    const char *const *names, const struct exrio_write_opts *opts,
			    struct vt_err *err);

/*
 * Either, with opts->half, keeping the channels k with bit k of float_mask
 * set as 32-bit float (values that span more decades than half holds).
 */
int exrio_write_mixed(const char *path, const struct vt_image *img, const char *const *names,
		      const struct exrio_write_opts *opts, uint32_t float_mask, bool commit,
		      struct vt_err *err);

/* Name of an OpenEXRCore compression value ("zip", "dwab", ...; "unknown" if out of range). */
const char *exrio_compression_name(int compression);

/* Convenience: RGB (3-channel) images. */
int exrio_read_rgb(const char *path, struct vt_image *img, struct vt_err *err);
int exrio_write_rgb(const char *path, const struct vt_image *img,
		    const struct exrio_write_opts *opts, struct vt_err *err);

#endif
