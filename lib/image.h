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

#include <math.h>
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

static inline size_t img_count(const struct vt_image *img)
{
	return img->width * img->height * img->channels;
}

static inline float *img_px(const struct vt_image *img, size_t x, size_t y)
{
	return img->data + (y * img->width + x) * img->channels;
}

/*
 * Channels c0 .. c0 + nc - 1 of img at (px, py) (pixel centres at .5),
 * bilinear, the border pixels held beyond the edges, into out[nc].
 * Inline: the renderer's hot path, where nc is a constant the loops unroll on
 * (the same arithmetic).
 */
static inline void img_bilerp(const struct vt_image *img, double px, double py, size_t c0, size_t nc, double *out)
{
	double x = px - 0.5, y = py - 0.5;
	long x0, y0;
	/* floor without libm's call where the cast is exact (the renderer's hot path): the same values */
	if (fabs(x) < 1e15 && fabs(y) < 1e15) {
		x0 = (long)x;
		y0 = (long)y;
		x0 -= x < (double)x0;
		y0 -= y < (double)y0;
	} else {
		x0 = (long)floor(x);
		y0 = (long)floor(y);
	}
	double fx = x - (double)x0, fy = y - (double)y0;

	/* unrolled where nc is a constant (the renderer's 1, 3 and 10 channels); the same operations */
#pragma GCC unroll 16
	for (size_t c = 0; c < nc; c++)
		out[c] = 0;
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			long xi = x0 + i, yj = y0 + j;
			xi = xi < 0 ? 0 : xi >= (long)img->width ? (long)img->width - 1 : xi;
			yj = yj < 0 ? 0 : yj >= (long)img->height ? (long)img->height - 1 : yj;
			double w = (i ? fx : 1 - fx) * (j ? fy : 1 - fy);
			if (w == 0)
				continue;
			const float *p = img_px(img, (size_t)xi, (size_t)yj);
#pragma GCC unroll 16
			for (size_t c = 0; c < nc; c++)
				out[c] += w * p[c0 + c];
		}
}

#endif
