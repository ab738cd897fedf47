/*
 * image — float images of any size and channel count.
 *
 * Pixels are interleaved, row-major, float: channel c of pixel (x, y) is
 * data[(y * width + x) * channels + c]. Sizes are size_t and every product is
 * overflow-checked; one image is capped at IMG_MAX_BYTES so a corrupt header
 * (10^6 x 10^6) fails with -VT_ERANGE instead of asking for terabytes.
 *
 * Workload: camera frames (up to 1360x1036x3), monitor images, fit results;
 * hundreds alive at once in a worker, so no hidden copies.
 */
#ifndef VT_IMAGE_H
#define VT_IMAGE_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"

#define IMG_MAX_BYTES ((size_t)4 << 30) /* 4 GiB per image */

struct vt_image {
	size_t width;    /* pixels */
	size_t height;   /* pixels */
	size_t channels; /* 1 or more */
	float *data;     /* owned; width*height*channels floats */
};

/* a * b * c without overflow; false if it would overflow. */
bool img_mul_ok(size_t a, size_t b, size_t c, size_t *out);

/*
 * Allocate a zeroed width x height x channels image into img (whose previous
 * contents are not freed). Returns 0, -VT_ERANGE (zero or absurd size, with the
 * size named in err) or -ENOMEM. Free with img_free().
 */
int img_alloc(struct vt_image *img, size_t width, size_t height, size_t channels,
	      struct vt_err *err);
/* Free the pixels and zero the struct. NULL and zeroed structs are fine. */
void img_free(struct vt_image *img);
/* Deep copy of src into dst (allocated here). */
int img_copy(struct vt_image *dst, const struct vt_image *src, struct vt_err *err);

/*
 * Channels c0 .. c0 + nc - 1 of img at (px, py) (pixel centres at .5),
 * bilinear, the border pixels held beyond the edges, into out[nc].
 */
void img_bilerp(const struct vt_image *img, double px, double py, size_t c0, size_t nc, double *out);

static inline size_t img_count(const struct vt_image *img)
{
	return img->width * img->height * img->channels;
}

static inline float *img_px(const struct vt_image *img, size_t x, size_t y)
{
	return img->data + (y * img->width + x) * img->channels;
}

#endif
