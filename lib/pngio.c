/*
 * pngio — PNG previews and linear 16-bit PNGs through libpng (see pngio.h).
 *
 * libpng reports errors by longjmp from its error callback. Everything that
 * must be released on that path lives in a struct png_job (not in automatic
 * variables changed after setjmp, whose values longjmp would leave
 * indeterminate), and one cleanup function frees it on both paths. Warnings
 * are dropped: libpng never prints.
 *
 * Channel layouts written: previews are always 8-bit RGB (1 channel as grey,
 * 3 as RGB, any other count shows channel 0). pngio_write16 writes 1 channel
 * as 16-bit grey, 2 as grey+alpha, 3 as RGB, 4 as RGBA (more is -VT_ERANGE),
 * with a gAMA chunk of 1.0 (linear). pngio_read returns 1 (grey), 2 (grey +
 * alpha), 3 (RGB) or 4 (RGBA) channels; palette images become RGB(A); alpha
 * is never sRGB-decoded.
 */
#include "lib/pngio.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <png.h>
#include <setjmp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "lib/atomic_file.h"

struct png_job {
	const char *path;
	char msg[256];       /* libpng's error message */
	FILE *f;
	png_structp png;
	png_infop info;
	bool writing;
	unsigned char *buf;  /* pixel bytes, all rows */
	png_bytep *rows;
	char tmp[PATH_MAX];  /* writes: the temp file */
};

static void job_error(png_structp png, png_const_charp msg)
{
	struct png_job *job = png_get_error_ptr(png);

	snprintf(job->msg, sizeof(job->msg), "%s", msg ? msg : "libpng error");
	png_longjmp(png, 1);
}

static void job_warning(png_structp png, png_const_charp msg)
{
	(void)png;
	(void)msg;
}

static void job_cleanup(struct png_job *job)
{
	if (job->png) {
		if (job->writing)
			png_destroy_write_struct(&job->png, job->info ? &job->info : NULL);
		else
			png_destroy_read_struct(&job->png, job->info ? &job->info : NULL, NULL);
	}
	job->png = NULL;
	job->info = NULL;
	if (job->f)
		fclose(job->f);
	job->f = NULL;
	free(job->buf);
	free(job->rows);
	job->buf = NULL;
	job->rows = NULL;
}

static double srgb_encode(double v)
{
	return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}

static double srgb_decode(double v)
{
	return v <= 0.04045 ? v / 12.92 : pow((v + 0.055) / 1.055, 2.4);
}

static double clamp01(double v)
{
	if (isnan(v) || v <= 0)
		return 0;
	return v >= 1 ? 1 : v;
}

/* Allocate job->buf and job->rows for height rows of rowbytes. */
static int alloc_rows(struct png_job *job, size_t rowbytes, size_t height, struct vt_err *err)
{
	size_t total;

	if (!img_mul_ok(rowbytes, height, 1, &total) || total > IMG_MAX_BYTES)
		return vt_errf(err, -VT_ERANGE, "png %s: %zu rows of %zu bytes exceed the cap",
			       job->path, height, rowbytes);
	job->buf = malloc(total ? total : 1);
	job->rows = malloc(height * sizeof(*job->rows));
	if (!job->buf || !job->rows)
		return vt_errf(err, -ENOMEM, "png %s: out of memory", job->path);
	for (size_t y = 0; y < height; y++)
		job->rows[y] = job->buf + y * rowbytes;
	return 0;
}

/* Write the rows in job->buf as a PNG, atomically. Consumes job. */
static int write_png(struct png_job *job, size_t width, size_t height, int color_type,
		     int bit_depth, bool linear, struct vt_err *err)
{
	int rc;

	if (af_tmp_path(job->path, job->tmp, sizeof(job->tmp))) {
		job_cleanup(job);
		return vt_errf(err, -ENAMETOOLONG, "png %s: path too long", job->path);
	}
	job->writing = true;
	job->f = fopen(job->tmp, "wbe");
	if (!job->f) {
		rc = vt_errf(err, -errno, "png %s: create %s: %s", job->path, job->tmp,
			     strerror(errno));
		job_cleanup(job);
		return rc;
	}
	job->png = png_create_write_struct(PNG_LIBPNG_VER_STRING, job, job_error, job_warning);
	if (job->png)
		job->info = png_create_info_struct(job->png);
	if (!job->png || !job->info) {
		job_cleanup(job);
		af_abort(job->tmp);
		return vt_errf(err, -ENOMEM, "png %s: out of memory", job->path);
	}
	if (setjmp(png_jmpbuf(job->png))) {
		job_cleanup(job);
		af_abort(job->tmp);
		return vt_errf(err, -EIO, "png %s: write: %s", job->path, job->msg);
	}
	png_init_io(job->png, job->f);
	/* 16-bit images are raw sensor data (noise does not compress): deflate's
	 * fastest level is within a few % of its size at a third of the time */
	if (bit_depth == 16)
		png_set_compression_level(job->png, 1);
	png_set_IHDR(job->png, job->info, (png_uint_32)width, (png_uint_32)height, bit_depth,
		     color_type, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
		     PNG_FILTER_TYPE_DEFAULT);
	if (linear)
		png_set_gAMA(job->png, job->info, 1.0);
	else
		png_set_sRGB_gAMA_and_cHRM(job->png, job->info, PNG_sRGB_INTENT_PERCEPTUAL);
	png_write_info(job->png, job->info);
	png_write_image(job->png, job->rows);
	png_write_end(job->png, job->info);
	png_destroy_write_struct(&job->png, &job->info);
	job->png = NULL;
	job->info = NULL;
	rc = fclose(job->f);
	job->f = NULL;
	if (rc) {
		rc = vt_errf(err, -errno, "png %s: write %s: %s", job->path, job->tmp,
			     strerror(errno));
		job_cleanup(job);
		af_abort(job->tmp);
		return rc;
	}
	job_cleanup(job);
	rc = af_commit(job->tmp, job->path, err);
	if (rc) {
		af_abort(job->tmp);
		return vt_err_prefix(err, rc, "png %s", job->path);
	}
	return 0;
}

static int check_image(const char *path, const struct vt_image *img, struct vt_err *err)
{
	if (!img || !img->data || img->channels < 1)
		return vt_errf(err, -EINVAL, "png %s: no image to write", path);
	if (img->width < 1 || img->height < 1 || img->width > PNG_USER_WIDTH_MAX ||
	    img->height > PNG_USER_HEIGHT_MAX)
		return vt_errf(err, -VT_ERANGE, "png %s: image size %zux%zu not writable", path,
			       img->width, img->height);
	return 0;
}

int pngio_write_preview(const char *path, const struct vt_image *img, double exposure_stops,
			struct vt_err *err)
{
	struct png_job job = { .path = path };
	double scale = exp2(exposure_stops);
	int rc = check_image(path, img, err);

	if (rc)
		return rc;
	if (!isfinite(scale))
		return vt_errf(err, -VT_ERANGE, "png %s: exposure %g stops", path, exposure_stops);
	rc = alloc_rows(&job, img->width * 3, img->height, err);
	if (rc) {
		job_cleanup(&job);
		return rc;
	}
	for (size_t y = 0; y < img->height; y++) {
		unsigned char *row = job.rows[y];

		for (size_t x = 0; x < img->width; x++) {
			const float *p = img_px(img, x, y);

			for (int c = 0; c < 3; c++) {
				double v = p[img->channels == 3 ? c : 0];

				if (isinf(v) && v > 0)
					v = 1;
				v = clamp01(v * scale);
				row[x * 3 + (size_t)c] =
					(unsigned char)lround(255.0 * srgb_encode(v));
			}
		}
	}
	return write_png(&job, img->width, img->height, PNG_COLOR_TYPE_RGB, 8, false, err);
}

int pngio_write16(const char *path, const struct vt_image *img, struct vt_err *err)
{
	static const int types[] = { 0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA,
				     PNG_COLOR_TYPE_RGB, PNG_COLOR_TYPE_RGB_ALPHA };
	struct png_job job = { .path = path };
	size_t n;
	int rc = check_image(path, img, err);

	if (rc)
		return rc;
	n = img->channels;
	if (n > 4)
		return vt_errf(err, -VT_ERANGE, "png %s: %zu channels (1..4 supported)", path, n);
	rc = alloc_rows(&job, img->width * n * 2, img->height, err);
	if (rc) {
		job_cleanup(&job);
		return rc;
	}
	for (size_t y = 0; y < img->height; y++) {
		unsigned char *row = job.rows[y];
		const float *p = img_px(img, 0, y);

		for (size_t i = 0; i < img->width * n; i++) {
			double v = p[i];
			unsigned q;

			if (isinf(v) && v > 0)
				v = 1;
			q = (unsigned)lround(65535.0 * clamp01(v));
			row[2 * i] = (unsigned char)(q >> 8); /* PNG is big-endian */
			row[2 * i + 1] = (unsigned char)(q & 0xff);
		}
	}
	return write_png(&job, img->width, img->height, types[n], 16, true, err);
}

int pngio_read(const char *path, bool linear, struct vt_image *img, struct vt_err *err)
{
	struct png_job job = { .path = path };
	unsigned char sig[8];
	struct stat st;
	png_uint_32 w, h;
	int depth, ctype, rc;
	size_t n, rowbytes;
	float lut8[256];

	if (!img)
		return vt_errf(err, -EINVAL, "png %s: no image to read into", path);
	memset(img, 0, sizeof(*img));
	job.f = fopen(path, "rbe");
	if (!job.f)
		return vt_errf(err, errno == ENOENT ? -VT_EMISSING : -errno, "png %s: open: %s",
			       path, strerror(errno));
	if (fstat(fileno(job.f), &st) == 0 && st.st_size == 0) {
		job_cleanup(&job);
		return vt_errf(err, -VT_EFORMAT, "png %s: empty file", path);
	}
	if (fread(sig, 1, sizeof(sig), job.f) != sizeof(sig) || png_sig_cmp(sig, 0, sizeof(sig))) {
		job_cleanup(&job);
		return vt_errf(err, -VT_EFORMAT, "png %s: not a PNG file (bad signature)", path);
	}
	job.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &job, job_error, job_warning);
	if (job.png)
		job.info = png_create_info_struct(job.png);
	if (!job.png || !job.info) {
		job_cleanup(&job);
		return vt_errf(err, -ENOMEM, "png %s: out of memory", path);
	}
	if (setjmp(png_jmpbuf(job.png))) {
		bool eof = feof(job.f);

		job_cleanup(&job);
		img_free(img);
		return vt_errf(err, -VT_ECORRUPT, "png %s: %s%s", path,
			       eof ? "truncated (end of file): " : "", job.msg);
	}
	png_init_io(job.png, job.f);
	png_set_sig_bytes(job.png, sizeof(sig));
	png_read_info(job.png, job.info);
	png_get_IHDR(job.png, job.info, &w, &h, &depth, &ctype, NULL, NULL, NULL);
	if (ctype == PNG_COLOR_TYPE_PALETTE)
		png_set_palette_to_rgb(job.png);
	if (ctype == PNG_COLOR_TYPE_GRAY && depth < 8)
		png_set_expand_gray_1_2_4_to_8(job.png);
	if (png_get_valid(job.png, job.info, PNG_INFO_tRNS))
		png_set_tRNS_to_alpha(job.png);
	png_set_interlace_handling(job.png);
	png_read_update_info(job.png, job.info);
	n = png_get_channels(job.png, job.info);
	depth = png_get_bit_depth(job.png, job.info);
	rowbytes = png_get_rowbytes(job.png, job.info);
	if (n < 1 || n > 4 || (depth != 8 && depth != 16) ||
	    rowbytes != (size_t)w * n * (size_t)(depth / 8)) {
		job_cleanup(&job);
		return vt_errf(err, -VT_EFORMAT, "png %s: unsupported layout (%zu channels, %d bits)",
			       path, n, depth);
	}
	rc = img_alloc(img, w, h, n, err);
	if (rc == 0)
		rc = alloc_rows(&job, rowbytes, h, err);
	if (rc) {
		job_cleanup(&job);
		img_free(img);
		return vt_err_prefix(err, rc, "png %s", path);
	}
	png_read_image(job.png, job.rows);
	png_read_end(job.png, NULL);

	for (int i = 0; i < 256; i++)
		lut8[i] = (float)(linear ? i / 255.0 : srgb_decode(i / 255.0));
	size_t colour = (n == 2 || n == 4) ? n - 1 : n; /* the rest is alpha */
	for (size_t y = 0; y < h; y++) {
		const unsigned char *row = job.rows[y];
		float *d = img_px(img, 0, y);

		for (size_t x = 0; x < w; x++) {
			for (size_t c = 0; c < n; c++) {
				size_t i = x * n + c;
				bool is_colour = c < colour;

				if (depth == 8) {
					d[i] = is_colour ? lut8[row[i]] : (float)(row[i] / 255.0);
				} else {
					double v = ((unsigned)row[2 * i] << 8 | row[2 * i + 1]) /
						   65535.0;
					d[i] = (float)(is_colour && !linear ? srgb_decode(v) : v);
				}
			}
		}
	}
	job_cleanup(&job);
	return 0;
}
