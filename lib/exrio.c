/*
 * exrio — OpenEXR files through OpenEXRCore (see exrio.h for the contract).
 *
 * All file access goes through our own read/size/write callbacks on a file
 * descriptor we own, so that (1) the library's error callback can find our
 * per-call state through exr_get_user_data() and turn its messages into a
 * struct vt_err naming the file, instead of printing to stderr; (2) writes go
 * to "<path>.tmp" and are committed with af_commit() (temp, fsync, rename,
 * fsync folder); (3) a truncated or empty file is caught by our own checks.
 *
 * Pixels are decoded chunk by chunk (a scanline block or a tile) into a
 * scratch buffer of interleaved floats (the library converts half/uint to
 * float in its unpack step: user_data_type EXR_PIXEL_FLOAT) and the part of
 * the chunk inside the requested region is copied out. Only chunks that
 * overlap the region are looked up and decoded.
 *
 * OpenEXRCore 3.1.5 (Debian 12) parses DWAA/DWAB files but does not decode
 * their pixels (EXR_ERR_FEATURE_NOT_IMPLEMENTED); for any compression Core
 * reports that way, the region is decoded through the OpenEXR C++ library
 * instead (lib/exrcpp.cpp), again chunk by chunk.
 */
#include "lib/exrio.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <openexr.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "lib/atomic_file.h"
#include "lib/exrcpp.h"

/* Per-call state handed to OpenEXRCore as the context's user data. */
struct exr_io {
	int fd;
	const char *path;   /* the user's path (messages name it) */
	int64_t size;       /* file size, reads only */
	char msg[512];      /* first message the library reported */
	/* writes only: consecutive writes gathered here (NULL: each written at once) */
	uint8_t *wbuf;
	size_t wlen;        /* bytes gathered */
	uint64_t woff;      /* file offset of wbuf[0] */
};

/*
 * The library writes a file in many small pieces (header attributes, the
 * chunk table, each chunk: about 60 writes for a small capture). They are
 * gathered into one buffer while they follow each other and written with one
 * pwrite when one does not (the chunk table, rewritten at the end) or the
 * buffer is full, so the file's bytes are the same, in far fewer calls.
 */
#define WBUF_BYTES ((size_t)256 << 10)

static void io_error_cb(exr_const_context_t ctxt, exr_result_t code, const char *msg)
{
	void *ud = NULL;
	struct exr_io *io;

	(void)code;
	if (exr_get_user_data(ctxt, &ud) != EXR_ERR_SUCCESS || !ud)
		return;
	io = ud;
	if (!io->msg[0] && msg)
		snprintf(io->msg, sizeof(io->msg), "%s", msg);
}

static int64_t io_read(exr_const_context_t ctxt, void *userdata, void *buffer, uint64_t sz,
		       uint64_t offset, exr_stream_error_func_ptr_t error_cb)
{
	struct exr_io *io = userdata;
	uint8_t *p = buffer;
	uint64_t done = 0;

	(void)ctxt;
	(void)error_cb;
	if (offset > (uint64_t)INT64_MAX || sz > (uint64_t)INT64_MAX - offset)
		return -1;
	while (done < sz) {
		ssize_t r = pread(io->fd, p + done, (size_t)(sz - done), (off_t)(offset + done));
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return -1;
		if (r == 0)
			break; /* end of file: the library reports the short read */
		done += (uint64_t)r;
	}
	return (int64_t)done;
}

static int64_t io_size(exr_const_context_t ctxt, void *userdata)
{
	(void)ctxt;
	return ((struct exr_io *)userdata)->size;
}

static int pwrite_all(struct exr_io *io, const uint8_t *p, uint64_t sz, uint64_t offset)
{
	uint64_t done = 0;

	while (done < sz) {
		ssize_t w = pwrite(io->fd, p + done, (size_t)(sz - done), (off_t)(offset + done));
		if (w < 0 && errno == EINTR)
			continue;
		if (w <= 0) {
			if (!io->msg[0])
				snprintf(io->msg, sizeof(io->msg), "write: %s",
					 w < 0 ? strerror(errno) : "no progress");
			return -1;
		}
		done += (uint64_t)w;
	}
	return 0;
}

/* Write what is gathered: 0, or -1 with io->msg set. */
static int io_flush(struct exr_io *io)
{
	int rc = io->wlen ? pwrite_all(io, io->wbuf, io->wlen, io->woff) : 0;

	io->wlen = 0;
	return rc;
}

static int64_t io_write(exr_const_context_t ctxt, void *userdata, const void *buffer, uint64_t sz,
			uint64_t offset, exr_stream_error_func_ptr_t error_cb)
{
	struct exr_io *io = userdata;

	(void)ctxt;
	(void)error_cb;
	if (offset > (uint64_t)INT64_MAX || sz > (uint64_t)INT64_MAX - offset)
		return -1;
	if (io->wbuf && io->wlen && (offset != io->woff + io->wlen || io->wlen + sz > WBUF_BYTES) &&
	    io_flush(io))
		return -1;
	if (!io->wbuf || sz > WBUF_BYTES)
		return pwrite_all(io, buffer, sz, offset) ? -1 : (int64_t)sz;
	if (!io->wlen)
		io->woff = offset;
	memcpy(io->wbuf + io->wlen, buffer, (size_t)sz);
	io->wlen += (size_t)sz;
	return (int64_t)sz;
}

/* "exr PATH: WHAT: <library message>" with code; says "truncated" when the library ran out of file. */
static int lib_fail(struct vt_err *err, const struct exr_io *io, exr_result_t rc, int code,
		    const char *what)
{
	const char *m = io->msg[0] ? io->msg : exr_get_default_error_message(rc);
	bool eof = strstr(m, "End of file") || strstr(m, "past end of file") ||
		   strstr(m, "file size");

	return vt_errf(err, code, "exr %s: %s: %s%s", io->path, what,
		       eof ? "truncated or corrupt (data past the end of the file): " : "", m);
}

const char *exrio_compression_name(int compression)
{
	static const char *const names[] = { "none",  "rle", "zips", "zip",  "piz",
					     "pxr24", "b44", "b44a", "dwaa", "dwab" };

	if (compression < 0 || compression >= (int)(sizeof(names) / sizeof(names[0])))
		return "unknown";
	return names[compression];
}

/* A read context on path; on success the caller calls close_read(). */
static int open_read(const char *path, struct exr_io *io, exr_context_t *ctx, struct vt_err *err)
{
	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	static const uint8_t magic[4] = { 0x76, 0x2f, 0x31, 0x01 };
	uint8_t head[4];
	struct stat st;
	exr_result_t rc;
	ssize_t r;

	memset(io, 0, sizeof(*io));
	io->path = path;
	*ctx = NULL;
	io->fd = open(path, O_RDONLY | O_CLOEXEC);
	if (io->fd < 0)
		return vt_errf(err, errno == ENOENT ? -VT_EMISSING : -errno, "exr %s: open: %s",
			       path, strerror(errno));
	if (fstat(io->fd, &st) < 0) {
		int e = errno;
		close(io->fd);
		return vt_errf(err, -e, "exr %s: stat: %s", path, strerror(e));
	}
	if (!S_ISREG(st.st_mode)) {
		close(io->fd);
		return vt_errf(err, -VT_EFORMAT, "exr %s: not a regular file", path);
	}
	if (st.st_size == 0) {
		close(io->fd);
		return vt_errf(err, -VT_EFORMAT, "exr %s: empty file", path);
	}
	io->size = st.st_size;
	do
		r = pread(io->fd, head, sizeof(head), 0);
	while (r < 0 && errno == EINTR);
	if (r != (ssize_t)sizeof(head) || memcmp(head, magic, sizeof(magic)) != 0) {
		close(io->fd);
		return vt_errf(err, -VT_EFORMAT,
			       "exr %s: not an OpenEXR file (no 76 2f 31 01 magic number)", path);
	}

	init.error_handler_fn = io_error_cb;
	init.user_data = io;
	init.read_fn = io_read;
	init.size_fn = io_size;
	init.flags = EXR_CONTEXT_FLAG_DISABLE_CHUNK_RECONSTRUCTION;
	rc = exr_start_read(ctx, path, &init);
	if (rc != EXR_ERR_SUCCESS) {
		if (*ctx)
			exr_finish(ctx);
		close(io->fd);
		return lib_fail(err, io, rc, -VT_EFORMAT, "bad header");
	}
	return 0;
}

static void close_read(struct exr_io *io, exr_context_t *ctx)
{
	if (*ctx)
		exr_finish(ctx);
	if (io->fd >= 0)
		close(io->fd);
	io->fd = -1;
}

/* Header facts of part 0 (the only part we read), validated for our use. */
static int get_info(exr_context_t ctx, struct exr_io *io, struct exrio_info *info,
		    struct vt_err *err)
{
	const exr_attr_chlist_t *chl = NULL;
	exr_attr_box2i_t dw;
	exr_storage_t storage;
	exr_compression_t comp;
	exr_result_t rc;
	int parts = 0;

	memset(info, 0, sizeof(*info));
	rc = exr_get_count(ctx, &parts);
	if (rc != EXR_ERR_SUCCESS || parts < 1)
		return lib_fail(err, io, rc, -VT_EFORMAT, "no image part");
	rc = exr_get_storage(ctx, 0, &storage);
	if (rc != EXR_ERR_SUCCESS)
		return lib_fail(err, io, rc, -VT_EFORMAT, "storage type");
	if (storage != EXR_STORAGE_SCANLINE && storage != EXR_STORAGE_TILED)
		return vt_errf(err, -VT_EFORMAT, "exr %s: deep images are not supported",
			       io->path);
	info->tiled = storage == EXR_STORAGE_TILED;
	rc = exr_get_data_window(ctx, 0, &dw);
	if (rc != EXR_ERR_SUCCESS)
		return lib_fail(err, io, rc, -VT_EFORMAT, "dataWindow");
	if ((int64_t)dw.max.x < (int64_t)dw.min.x || (int64_t)dw.max.y < (int64_t)dw.min.y)
		return vt_errf(err, -VT_EFORMAT, "exr %s: empty dataWindow (%d %d) - (%d %d)",
			       io->path, dw.min.x, dw.min.y, dw.max.x, dw.max.y);
	info->width = (size_t)((int64_t)dw.max.x - dw.min.x + 1);
	info->height = (size_t)((int64_t)dw.max.y - dw.min.y + 1);
	info->x0 = dw.min.x;
	info->y0 = dw.min.y;
	rc = exr_get_compression(ctx, 0, &comp);
	if (rc != EXR_ERR_SUCCESS)
		return lib_fail(err, io, rc, -VT_EFORMAT, "compression");
	info->compression = (int)comp;
	if (info->tiled) {
		int32_t tw = 0, th = 0;

		rc = exr_get_tile_sizes(ctx, 0, 0, 0, &tw, &th);
		if (rc != EXR_ERR_SUCCESS || tw <= 0 || th <= 0)
			return lib_fail(err, io, rc, -VT_EFORMAT, "tile description");
		info->tile_w = (size_t)tw;
		info->tile_h = (size_t)th;
	}
	rc = exr_get_channels(ctx, 0, &chl);
	if (rc != EXR_ERR_SUCCESS || !chl)
		return lib_fail(err, io, rc, -VT_EFORMAT, "channels");
	if (chl->num_channels < 1)
		return vt_errf(err, -VT_EFORMAT, "exr %s: no channels", io->path);
	if (chl->num_channels > EXRIO_MAX_CHANNELS)
		return vt_errf(err, -VT_ERANGE, "exr %s: %d channels, at most %d supported",
			       io->path, chl->num_channels, EXRIO_MAX_CHANNELS);
	info->n_channels = (size_t)chl->num_channels;
	for (int i = 0; i < chl->num_channels; i++) {
		const exr_attr_chlist_entry_t *e = &chl->entries[i];

		if (e->name.length < 1 || (size_t)e->name.length >= sizeof(info->channel[i]))
			return vt_errf(err, -VT_EFORMAT,
				       "exr %s: channel %d name of %d bytes (1..%zu supported)",
				       io->path, i, e->name.length, sizeof(info->channel[i]) - 1);
		memcpy(info->channel[i], e->name.str, (size_t)e->name.length);
		info->channel[i][e->name.length] = 0;
		info->channel_type[i] = (int)e->pixel_type;
		if (e->x_sampling != 1 || e->y_sampling != 1)
			return vt_errf(err, -VT_EFORMAT,
				       "exr %s: channel %s is subsampled (%d x %d), not supported",
				       io->path, info->channel[i], e->x_sampling, e->y_sampling);
		if (e->pixel_type != EXR_PIXEL_UINT && e->pixel_type != EXR_PIXEL_HALF &&
		    e->pixel_type != EXR_PIXEL_FLOAT)
			return vt_errf(err, -VT_EFORMAT, "exr %s: channel %s has pixel type %d",
				       io->path, info->channel[i], (int)e->pixel_type);
	}
	return 0;
}

int exrio_info(const char *path, struct exrio_info *info, struct vt_err *err)
{
	struct exr_io io;
	exr_context_t ctx;
	int rc = open_read(path, &io, &ctx, err);

	if (rc)
		return rc;
	rc = get_info(ctx, &io, info, err);
	close_read(&io, &ctx);
	return rc;
}

/* Which file channel each output channel comes from; -VT_EMISSING names the missing one. */
static int map_channels(const struct exr_io *io, const struct exrio_info *info,
			const char *const *names, size_t n, int *src, struct vt_err *err)
{
	for (size_t k = 0; k < n; k++) {
		size_t i;

		if (!names[k])
			return vt_errf(err, -EINVAL, "exr %s: channel name %zu is NULL", io->path, k);
		for (i = 0; i < info->n_channels; i++)
			if (strcmp(names[k], info->channel[i]) == 0)
				break;
		if (i == info->n_channels) {
			char have[EXRIO_MAX_CHANNELS * 66] = "";
			size_t len = 0;

			for (size_t j = 0; j < info->n_channels && len < sizeof(have); j++)
				len += (size_t)snprintf(have + len, sizeof(have) - len, "%s%s",
							j ? "," : "", info->channel[j]);
			return vt_errf(err, -VT_EMISSING,
				       "exr %s: channel \"%s\" missing (file has %s)", io->path,
				       names[k], have);
		}
		src[k] = (int)i;
	}
	return 0;
}

struct region {
	size_t x, y, w, h; /* data-window relative */
};

/*
 * Decode one chunk into scratch (slot-interleaved floats, line stride
 * ci->width) and copy its overlap with r into img. first says whether the
 * pipeline still needs initializing.
 */
static int decode_chunk(exr_context_t ctx, struct exr_io *io, const exr_chunk_info_t *ci,
			exr_decode_pipeline_t *dec, bool *first, float *scratch,
			const int *slot, size_t stride, size_t cx0, size_t cy0,
			const struct region *r, const int *src, struct vt_image *img,
			struct vt_err *err)
{
	exr_result_t rc;
	char what[96];

	snprintf(what, sizeof(what), "decode chunk %d", ci->idx);
	if (ci->width <= 0 || ci->height <= 0)
		return vt_errf(err, -VT_ECORRUPT, "exr %s: %s: empty chunk", io->path, what);
	rc = *first ? exr_decoding_initialize(ctx, 0, ci, dec)
		    : exr_decoding_update(ctx, 0, ci, dec);
	if (rc != EXR_ERR_SUCCESS)
		return lib_fail(err, io, rc, -VT_ECORRUPT, what);
	for (int c = 0; c < dec->channel_count; c++) {
		exr_coding_channel_info_t *ch = &dec->channels[c];

		if (slot[c] < 0) {
			ch->decode_to_ptr = NULL;
			continue;
		}
		ch->decode_to_ptr = (uint8_t *)(scratch + slot[c]);
		ch->user_data_type = EXR_PIXEL_FLOAT;
		ch->user_bytes_per_element = 4;
		ch->user_pixel_stride = (int32_t)(stride * sizeof(float));
		ch->user_line_stride = (int32_t)((size_t)ci->width * stride * sizeof(float));
	}
	if (*first) {
		rc = exr_decoding_choose_default_routines(ctx, 0, dec);
		if (rc != EXR_ERR_SUCCESS)
			return lib_fail(err, io, rc, -VT_ELIBRARY, what);
		*first = false;
	}
	rc = exr_decoding_run(ctx, 0, dec);
	if (rc == EXR_ERR_FEATURE_NOT_IMPLEMENTED)
		return -ENOTSUP; /* e.g. DWAA/DWAB in OpenEXRCore 3.1: caller falls back */
	if (rc != EXR_ERR_SUCCESS)
		return lib_fail(err, io, rc, -VT_ECORRUPT, what);

	/* copy the overlap of [cx0, cx0+width) x [cy0, cy0+height) with r */
	size_t cw = (size_t)ci->width, chh = (size_t)ci->height;
	size_t ox0 = cx0 > r->x ? cx0 : r->x, oy0 = cy0 > r->y ? cy0 : r->y;
	size_t ox1 = cx0 + cw < r->x + r->w ? cx0 + cw : r->x + r->w;
	size_t oy1 = cy0 + chh < r->y + r->h ? cy0 + chh : r->y + r->h;

	for (size_t yy = oy0; yy < oy1; yy++) {
		for (size_t xx = ox0; xx < ox1; xx++) {
			const float *s = scratch + ((yy - cy0) * cw + (xx - cx0)) * stride;
			float *d = img_px(img, xx - r->x, yy - r->y);

			for (size_t k = 0; k < img->channels; k++)
				d[k] = s[slot[src[k]]];
		}
	}
	return 0;
}

/*
 * Every value exrio hands out is finite (exrio.h): the first NaN or infinity
 * of img, in row-major order, is named by file, pixel (file coordinates, from
 * the data window's origin) and channel. Bit test on the exponent, so the scan
 * vectorises and costs little next to the decode; only a bad image pays for
 * the second pass that finds the sample.
 */
static int check_finite(const char *path, const char *const *names, const struct region *r,
			const struct vt_image *img, struct vt_err *err)
{
	size_t n = img_count(img);
	uint32_t bad = 0;

	for (size_t i = 0; i < n; i++) {
		uint32_t u;
		memcpy(&u, &img->data[i], sizeof(u));
		bad |= (u & 0x7f800000u) == 0x7f800000u;
	}
	if (!bad)
		return 0;
	for (size_t i = 0; i < n; i++) {
		float v = img->data[i];
		if (isfinite(v))
			continue;
		size_t px = i / img->channels, c = i % img->channels;
		return vt_errf(err, -VT_ERANGE,
			       "exr %s: pixel (%zu, %zu) channel %s is %s (not a finite value)", path,
			       r->x + px % img->width, r->y + px / img->width, names[c],
			       isnan(v) ? "NaN" : v > 0 ? "+Inf" : "-Inf");
	}
	return 0;
}

/*
 * A header is only a claim: a 100-byte file may say 30000x30000 pixels. No
 * compression EXR has shrinks pixels by more than about 1:1000 (deflate's
 * bound; RLE and PIZ's run codes less), so pixels that would need over 4096
 * bytes of file per byte of raw data (at 4 bytes a channel) are refused before
 * any image is allocated.
 */
#define EXR_MAX_RATIO 4096.0

static int claims_fit_file(const struct exr_io *io, const struct exrio_info *info,
			   struct vt_err *err)
{
	double raw = (double)info->width * (double)info->height * (double)info->n_channels * 4.0;

	if (raw > (double)io->size * EXR_MAX_RATIO)
		return vt_errf(err, -VT_EFORMAT,
			       "exr %s: its header claims %zux%zu pixels x %zu channels, more than "
			       "its %lld bytes can hold (truncated or corrupt)",
			       io->path, info->width, info->height, info->n_channels,
			       (long long)io->size);
	return 0;
}

static int read_common(const char *path, const char *const *names, size_t n, bool whole,
		       struct region r, struct vt_image *img, size_t *chunks_decoded,
		       struct vt_err *err)
{
	exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
	struct exrio_info info;
	struct exr_io io;
	exr_context_t ctx;
	int src[EXRIO_MAX_CHANNELS], slot[EXRIO_MAX_CHANNELS];
	const char *all[EXRIO_MAX_CHANNELS];
	size_t nslot = 0, stride, count = 0, chunk_w, chunk_h, scratch_n;
	float *scratch = NULL;
	bool first = true;
	int rc;

	if (img)
		memset(img, 0, sizeof(*img));
	if (chunks_decoded)
		*chunks_decoded = 0;
	if (!img)
		return vt_errf(err, -EINVAL, "exr %s: no image to read into", path);
	if (names && (n < 1 || n > EXRIO_MAX_CHANNELS))
		return vt_errf(err, -VT_ERANGE, "exr %s: %zu channels requested (1..%d)", path, n,
			       EXRIO_MAX_CHANNELS);
	rc = open_read(path, &io, &ctx, err);
	if (rc)
		return rc;
	rc = get_info(ctx, &io, &info, err);
	if (rc)
		goto out_close;
	if (!names) {
		for (size_t i = 0; i < info.n_channels; i++)
			all[i] = info.channel[i];
		names = all;
		n = info.n_channels;
	}
	rc = map_channels(&io, &info, names, n, src, err);
	if (rc)
		goto out_close;
	rc = claims_fit_file(&io, &info, err);
	if (rc)
		goto out_close;
	/*
	 * Every file channel gets a slot, asked for or not: OpenEXRCore 3.1.5
	 * decodes wrongly when a channel is skipped (decode_to_ptr NULL) -- an
	 * R, G, B read of a B, G, R, flags file got flags as B.
	 */
	for (size_t i = 0; i < info.n_channels; i++)
		slot[i] = (int)nslot++;
	/*
	 * One float of padding per pixel: OpenEXRCore 3.1.5 picks specialised
	 * unpackers for exactly interleaved 3/4-channel output, and its
	 * reversed 4-channel half-to-float one swaps channels; with padding
	 * it uses generic_unpack, which is right for every layout.
	 */
	stride = nslot + 1;

	if (whole) {
		r.x = r.y = 0;
		r.w = info.width;
		r.h = info.height;
	}
	if (r.w < 1 || r.h < 1 || r.x > info.width || r.w > info.width - r.x ||
	    r.y > info.height || r.h > info.height - r.y) {
		rc = vt_errf(err, -VT_ERANGE,
			     "exr %s: region %zux%zu at (%zu, %zu) outside the %zux%zu image",
			     path, r.w, r.h, r.x, r.y, info.width, info.height);
		goto out_close;
	}
	rc = img_alloc(img, r.w, r.h, n, err);
	if (rc) {
		vt_err_prefix(err, rc, "exr %s", path);
		goto out_close;
	}

	/* scratch: one chunk of the selected channels as floats */
	if (info.tiled) {
		chunk_w = info.tile_w;
		chunk_h = info.tile_h;
	} else {
		int32_t spc = 0;
		exr_result_t xr = exr_get_scanlines_per_chunk(ctx, 0, &spc);

		if (xr != EXR_ERR_SUCCESS || spc < 1) {
			rc = lib_fail(err, &io, xr, -VT_EFORMAT, "scanlines per chunk");
			goto out_free_img;
		}
		chunk_w = info.width;
		chunk_h = (size_t)spc;
	}
	if (!img_mul_ok(chunk_w, chunk_h, stride, &scratch_n) ||
	    scratch_n > IMG_MAX_BYTES / sizeof(float) ||
	    chunk_w * stride * sizeof(float) > INT32_MAX) {
		rc = vt_errf(err, -VT_ERANGE, "exr %s: chunk %zux%zux%zu exceeds the size cap",
			     path, chunk_w, chunk_h, nslot);
		goto out_free_img;
	}
	scratch = malloc(scratch_n * sizeof(float));
	if (!scratch) {
		rc = vt_errf(err, -ENOMEM, "exr %s: out of memory for a %zux%zu chunk", path,
			     chunk_w, chunk_h);
		goto out_free_img;
	}

	if (info.tiled) {
		size_t tx0 = r.x / chunk_w, tx1 = (r.x + r.w - 1) / chunk_w;
		size_t ty0 = r.y / chunk_h, ty1 = (r.y + r.h - 1) / chunk_h;

		for (size_t ty = ty0; ty <= ty1 && !rc; ty++) {
			for (size_t tx = tx0; tx <= tx1 && !rc; tx++) {
				exr_chunk_info_t ci;
				exr_result_t xr;

				if (tx > INT32_MAX || ty > INT32_MAX) {
					rc = vt_errf(err, -VT_ERANGE, "exr %s: tile index overflow",
						     path);
					break;
				}
				xr = exr_read_tile_chunk_info(ctx, 0, (int)tx, (int)ty, 0, 0, &ci);
				if (xr != EXR_ERR_SUCCESS) {
					char what[64];
					snprintf(what, sizeof(what), "tile (%zu, %zu)", tx, ty);
					rc = lib_fail(err, &io, xr, -VT_ECORRUPT, what);
					break;
				}
				rc = decode_chunk(ctx, &io, &ci, &dec, &first, scratch, slot,
						  stride, tx * chunk_w, ty * chunk_h, &r, src, img,
						  err);
				count++;
			}
		}
	} else {
		size_t cy = (r.y / chunk_h) * chunk_h;

		for (; cy < r.y + r.h && !rc; cy += chunk_h) {
			exr_chunk_info_t ci;
			int64_t ay = (int64_t)info.y0 + (int64_t)cy;
			exr_result_t xr;

			if (ay > INT32_MAX) {
				rc = vt_errf(err, -VT_ERANGE, "exr %s: scanline overflow", path);
				break;
			}
			xr = exr_read_scanline_chunk_info(ctx, 0, (int)ay, &ci);
			if (xr != EXR_ERR_SUCCESS) {
				char what[64];
				snprintf(what, sizeof(what), "scanline block at y %lld",
					 (long long)ay);
				rc = lib_fail(err, &io, xr, -VT_ECORRUPT, what);
				break;
			}
			if ((int64_t)ci.start_y != ay || (size_t)ci.width != info.width) {
				rc = vt_errf(err, -VT_ECORRUPT,
					     "exr %s: scanline block at y %lld has start %d width %d",
					     path, (long long)ay, ci.start_y, ci.width);
				break;
			}
			rc = decode_chunk(ctx, &io, &ci, &dec, &first, scratch, slot, stride, 0, cy,
					  &r, src, img, err);
			count++;
		}
	}
	exr_decoding_destroy(ctx, &dec);
	free(scratch);
	if (rc == -ENOTSUP) {
		/* Core cannot decode this compression: the C++ library can */
		rc = exrcpp_read_region(path, info.tiled, chunk_h, names, n, r.x, r.y, r.w, r.h,
					img->data, &count, err);
	}
	if (!rc)
		rc = check_finite(path, names, &r, img, err);
	if (chunks_decoded)
		*chunks_decoded = count;
out_free_img:
	if (rc)
		img_free(img);
out_close:
	close_read(&io, &ctx);
	return rc;
}

int exrio_read(const char *path, const char *const *names, size_t n, struct vt_image *img,
	       struct vt_err *err)
{
	struct region r = { 0, 0, 0, 0 };

	return read_common(path, names, n, true, r, img, NULL, err);
}

int exrio_read_region(const char *path, const char *const *names, size_t n, size_t x,
		      size_t y, size_t w, size_t h, struct vt_image *img,
		      size_t *chunks_decoded, struct vt_err *err)
{
	struct region r = { x, y, w, h };

	return read_common(path, names, n, false, r, img, chunks_decoded, err);
}

int exrio_read_rgb(const char *path, struct vt_image *img, struct vt_err *err)
{
	static const char *const rgb[] = { "R", "G", "B" };

	return exrio_read(path, rgb, 3, img, err);
}

/*
 * OpenEXRCore 3.1.5 (Debian 12) keeps a ZIP/ZIPS chunk whose deflate output
 * is exactly as long as its packed pixels as deflate bytes, but every reader
 * takes a chunk stored at its uncompressed size as raw pixels: that chunk
 * reads back as garbage, NaN and absurd values included (openexr issue 2306,
 * fixed upstream by storing such a chunk raw). The compressor is wrapped so
 * that a chunk which compression did not shrink is stored raw, whatever the
 * method: what readers expect, and what Core already does when it grew.
 */
struct compress_guard {
	exr_result_t (*fn)(exr_encode_pipeline_t *enc); /* the library's compressor */
};

static exr_result_t compress_guarded(exr_encode_pipeline_t *enc)
{
	const struct compress_guard *g = enc->encoding_user_data;
	exr_result_t rc = g->fn(enc);

	if (rc == EXR_ERR_SUCCESS && enc->compressed_buffer && enc->packed_buffer &&
	    enc->compressed_buffer != enc->packed_buffer && enc->compressed_bytes == enc->packed_bytes)
		memcpy(enc->compressed_buffer, enc->packed_buffer, enc->packed_bytes);
	return rc;
}

/* Encode every chunk of img into an open write context (header written). */
static int encode_all(exr_context_t ctx, struct exr_io *io, const struct vt_image *img,
		      const int *src_of_file, bool tiled, size_t tw, size_t th,
		      struct vt_err *err)
{
	exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
	struct compress_guard guard = { NULL };
	size_t n = img->channels, cw, chh, nx, ny;
	int32_t spc = 1;
	bool first = true;
	int rc = 0;

	if (tiled) {
		cw = tw;
		chh = th;
	} else {
		exr_result_t xr = exr_get_scanlines_per_chunk(ctx, 0, &spc);

		if (xr != EXR_ERR_SUCCESS || spc < 1)
			return lib_fail(err, io, xr, -VT_ELIBRARY, "scanlines per chunk");
		cw = img->width;
		chh = (size_t)spc;
	}
	nx = (img->width + cw - 1) / cw;
	ny = (img->height + chh - 1) / chh;
	for (size_t cy = 0; cy < ny && !rc; cy++) {
		for (size_t cx = 0; cx < nx && !rc; cx++) {
			exr_chunk_info_t ci;
			exr_result_t xr;
			char what[64];

			if (tiled) {
				snprintf(what, sizeof(what), "encode tile (%zu, %zu)", cx, cy);
				xr = exr_write_tile_chunk_info(ctx, 0, (int)cx, (int)cy, 0, 0, &ci);
			} else {
				snprintf(what, sizeof(what), "encode scanline block %zu", cy);
				xr = exr_write_scanline_chunk_info(ctx, 0, (int)(cy * chh), &ci);
			}
			if (xr == EXR_ERR_SUCCESS)
				xr = first ? exr_encoding_initialize(ctx, 0, &ci, &enc)
					   : exr_encoding_update(ctx, 0, &ci, &enc);
			if (xr != EXR_ERR_SUCCESS) {
				rc = lib_fail(err, io, xr, -VT_ELIBRARY, what);
				break;
			}
			for (int c = 0; c < enc.channel_count; c++) {
				exr_coding_channel_info_t *ch = &enc.channels[c];
				const float *p = img->data +
						 ((cy * chh) * img->width + cx * cw) * n +
						 (size_t)src_of_file[c];

				ch->encode_from_ptr = (const uint8_t *)p;
				ch->user_data_type = EXR_PIXEL_FLOAT;
				ch->user_bytes_per_element = 4;
				ch->user_pixel_stride = (int32_t)(n * sizeof(float));
				ch->user_line_stride = (int32_t)(img->width * n * sizeof(float));
			}
			if (first) {
				xr = exr_encoding_choose_default_routines(ctx, 0, &enc);
				if (xr != EXR_ERR_SUCCESS) {
					rc = lib_fail(err, io, xr, -VT_ELIBRARY, what);
					break;
				}
				first = false;
			}
			if (enc.compress_fn && enc.compress_fn != compress_guarded) {
				guard.fn = enc.compress_fn;
				enc.compress_fn = compress_guarded;
			}
			enc.encoding_user_data = &guard;
			xr = exr_encoding_run(ctx, 0, &enc);
			if (xr != EXR_ERR_SUCCESS)
				rc = lib_fail(err, io, xr, -VT_ELIBRARY, what);
		}
	}
	exr_encoding_destroy(ctx, &enc);
	return rc;
}

static int write_file(const char *path, const struct vt_image *img, const char *const *names,
		      const struct exrio_write_opts *opts, uint32_t float_mask, bool commit,
		      struct vt_err *err)
{
	static const struct exrio_write_opts defaults = { false, 64, 64, false, EXRIO_ZIP };
	exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
	int src_of_file[EXRIO_MAX_CHANNELS];
	char tmp[PATH_MAX];
	exr_compression_t comp;
	exr_context_t ctx = NULL;
	struct exr_io io;
	exr_result_t xr;
	size_t n, tw, th, bytes;
	int part = 0, rc = 0;

	if (!opts)
		opts = &defaults;
	if (!img || !img->data || !names)
		return vt_errf(err, -EINVAL, "exr %s: no image or channel names to write", path);
	n = img->channels;
	if (n < 1 || n > EXRIO_MAX_CHANNELS)
		return vt_errf(err, -VT_ERANGE, "exr %s: %zu channels (1..%d supported)", path, n,
			       EXRIO_MAX_CHANNELS);
	if (img->width < 1 || img->height < 1 || img->width > INT32_MAX ||
	    img->height > INT32_MAX || !img_mul_ok(img->width, img->height, n, &bytes) ||
	    bytes > IMG_MAX_BYTES / sizeof(float) ||
	    img->width * n * sizeof(float) > INT32_MAX)
		return vt_errf(err, -VT_ERANGE, "exr %s: image size %zux%zux%zu not writable",
			       path, img->width, img->height, n);
	for (size_t k = 0; k < n; k++) {
		size_t len = names[k] ? strlen(names[k]) : 0;

		if (len < 1 || len > 255)
			return vt_errf(err, -EINVAL, "exr %s: channel %zu name must be 1..255 bytes",
				       path, k);
		for (size_t j = 0; j < k; j++)
			if (strcmp(names[j], names[k]) == 0)
				return vt_errf(err, -EINVAL, "exr %s: channel \"%s\" given twice",
					       path, names[k]);
	}
	switch (opts->compression) {
	case EXRIO_NONE: comp = EXR_COMPRESSION_NONE; break;
	case EXRIO_ZIP: comp = EXR_COMPRESSION_ZIP; break;
	case EXRIO_PIZ: comp = EXR_COMPRESSION_PIZ; break;
	default:
		return vt_errf(err, -EINVAL, "exr %s: unknown compression %d", path,
			       (int)opts->compression);
	}
	tw = opts->tile_w ? opts->tile_w : 64;
	th = opts->tile_h ? opts->tile_h : 64;
	if (opts->tiled && (tw > 65536 || th > 65536))
		return vt_errf(err, -VT_ERANGE, "exr %s: tile %zux%zu too large", path, tw, th);
	if (af_tmp_path(path, tmp, sizeof(tmp)))
		return vt_errf(err, -ENAMETOOLONG, "exr %s: path too long", path);

	memset(&io, 0, sizeof(io));
	io.path = path;
	io.fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
	if (io.fd < 0)
		return vt_errf(err, -errno, "exr %s: create %s: %s", path, tmp, strerror(errno));
	io.wbuf = malloc(WBUF_BYTES); /* without it every piece is written at once */
	init.error_handler_fn = io_error_cb;
	init.user_data = &io;
	init.write_fn = io_write;
	xr = exr_start_write(&ctx, path, EXR_WRITE_FILE_DIRECTLY, &init);
	if (xr != EXR_ERR_SUCCESS) {
		ctx = NULL;
		rc = lib_fail(err, &io, xr, -VT_ELIBRARY, "start write");
		goto out_abort;
	}
	xr = exr_add_part(ctx, NULL, opts->tiled ? EXR_STORAGE_TILED : EXR_STORAGE_SCANLINE,
			  &part);
	if (xr == EXR_ERR_SUCCESS)
		xr = exr_initialize_required_attr_simple(ctx, part, (int32_t)img->width,
							 (int32_t)img->height, comp);
	if (xr == EXR_ERR_SUCCESS && opts->tiled)
		xr = exr_set_tile_descriptor(ctx, part, (uint32_t)tw, (uint32_t)th,
					     EXR_TILE_ONE_LEVEL, EXR_TILE_ROUND_DOWN);
	for (size_t k = 0; k < n && xr == EXR_ERR_SUCCESS; k++) {
		if (strlen(names[k]) > 31)
			xr = exr_set_longname_support(ctx, 1);
		if (xr == EXR_ERR_SUCCESS)
			xr = exr_add_channel(ctx, part, names[k],
					     opts->half && !(float_mask >> k & 1)
						     ? EXR_PIXEL_HALF
						     : EXR_PIXEL_FLOAT,
					     EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
	}
	if (xr == EXR_ERR_SUCCESS)
		xr = exr_write_header(ctx);
	if (xr != EXR_ERR_SUCCESS) {
		rc = lib_fail(err, &io, xr, -VT_ELIBRARY, "header");
		goto out_finish;
	}
	/* the library keeps channels sorted by name: map file order to image channels */
	{
		const exr_attr_chlist_t *chl = NULL;

		xr = exr_get_channels(ctx, part, &chl);
		if (xr != EXR_ERR_SUCCESS || !chl || (size_t)chl->num_channels != n) {
			rc = lib_fail(err, &io, xr, -VT_ELIBRARY, "channel list");
			goto out_finish;
		}
		for (int c = 0; c < chl->num_channels; c++) {
			src_of_file[c] = -1;
			for (size_t k = 0; k < n; k++)
				if (strcmp(chl->entries[c].name.str, names[k]) == 0)
					src_of_file[c] = (int)k;
			if (src_of_file[c] < 0) {
				rc = vt_errf(err, -VT_ELIBRARY, "exr %s: channel %s lost", path,
					     chl->entries[c].name.str);
				goto out_finish;
			}
		}
	}
	rc = encode_all(ctx, &io, img, src_of_file, opts->tiled, tw, th, err);
out_finish:
	xr = exr_finish(&ctx);
	if (!rc && xr != EXR_ERR_SUCCESS)
		rc = lib_fail(err, &io, xr, -VT_ELIBRARY, "finish");
	if (!rc && io_flush(&io))
		rc = vt_errf(err, -EIO, "exr %s: %s", path, io.msg);
	free(io.wbuf);
	io.wbuf = NULL;
	if (rc)
		goto out_abort;
	if (close(io.fd) < 0) {
		io.fd = -1;
		rc = vt_errf(err, -errno, "exr %s: close %s: %s", path, tmp, strerror(errno));
		goto out_abort;
	}
	io.fd = -1;
	if (!commit)
		return 0;
	rc = af_commit(tmp, path, err);
	if (rc) {
		vt_err_prefix(err, rc, "exr %s", path);
		goto out_abort;
	}
	return 0;
out_abort:
	free(io.wbuf);
	if (io.fd >= 0)
		close(io.fd);
	af_abort(tmp);
	return rc;
}

int exrio_write(const char *path, const struct vt_image *img, const char *const *names,
		const struct exrio_write_opts *opts, struct vt_err *err)
{
	return write_file(path, img, names, opts, 0, true, err);
}

int exrio_write_uncommitted(const char *path, const struct vt_image *img,
			    const char *const *names, const struct exrio_write_opts *opts,
			    struct vt_err *err)
{
	return write_file(path, img, names, opts, 0, false, err);
}

int exrio_write_mixed(const char *path, const struct vt_image *img, const char *const *names,
		      const struct exrio_write_opts *opts, uint32_t float_mask, bool commit,
		      struct vt_err *err)
{
	return write_file(path, img, names, opts, float_mask, commit, err);
}

int exrio_write_rgb(const char *path, const struct vt_image *img,
		    const struct exrio_write_opts *opts, struct vt_err *err)
{
	static const char *const rgb[] = { "R", "G", "B" };

	if (!img || img->channels != 3)
		return vt_errf(err, -EINVAL, "exr %s: RGB write needs a 3-channel image", path);
	return exrio_write(path, img, rgb, opts, err);
}
