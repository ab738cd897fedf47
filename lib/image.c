#include "lib/image.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

bool img_mul_ok(size_t a, size_t b, size_t c, size_t *out)
{
	size_t ab;

	if (__builtin_mul_overflow(a, b, &ab) || __builtin_mul_overflow(ab, c, out))
		return false;
	return true;
}

int img_alloc(struct vt_image *img, size_t width, size_t height, size_t channels,
	      struct vt_err *err)
{
	size_t n, bytes;

	memset(img, 0, sizeof(*img));
	if (!width || !height || !channels)
		return vt_errf(err, -VT_ERANGE, "image size %zux%zux%zu is empty",
			       width, height, channels);
	if (!img_mul_ok(width, height, channels, &n) ||
	    __builtin_mul_overflow(n, sizeof(float), &bytes) || bytes > IMG_MAX_BYTES)
		return vt_errf(err, -VT_ERANGE,
			       "image size %zux%zux%zu exceeds the %zu MiB cap",
			       width, height, channels, IMG_MAX_BYTES >> 20);
	img->data = calloc(n, sizeof(float));
	if (!img->data)
		return vt_errf(err, -ENOMEM, "out of memory for a %zux%zux%zu image",
			       width, height, channels);
	img->width = width;
	img->height = height;
	img->channels = channels;
	return 0;
}

void img_free(struct vt_image *img)
{
	if (!img)
		return;
	free(img->data);
	memset(img, 0, sizeof(*img));
}

int img_copy(struct vt_image *dst, const struct vt_image *src, struct vt_err *err)
{
	int rc = img_alloc(dst, src->width, src->height, src->channels, err);

	if (rc)
		return rc;
	memcpy(dst->data, src->data, img_count(src) * sizeof(float));
	return 0;
}
