#include "workers/fitio.h"

#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <jansson.h>

#include "lib/atomic_file.h"
#include "lib/exrio.h"
#include "lib/json_util.h"
#include "workers/em_run.h"

static const struct exrio_write_opts tiled = { true, 64, 64, false, EXRIO_ZIP };

int fitio_write_alpha(const char *dir, const struct alpha_result *res, struct vt_err *err)
{
	static const char *const as[2] = { "A", "S" }, *const rgb[3] = { "R", "G", "B" };
	char path[PATH_MAX];
	int rc;
	if ((rc = af_mkdirs(dir, err)))
		return rc;
	snprintf(path, sizeof(path), "%s/alpha.exr", dir);
	if ((rc = exrio_write(path, &res->alpha, as, &tiled, err)))
		return rc;
	snprintf(path, sizeof(path), "%s/fg.exr", dir);
	return exrio_write(path, &res->fg, rgb, &tiled, err);
}

int fitio_read_alpha(const char *path, struct vt_image *alpha, struct vt_err *err)
{
	static const char *const as[2] = { "A", "S" };
	return exrio_read(path, as, 2, alpha, err);
}

int fitio_read_alpha_or_a(const char *path, float s_from_a, struct vt_image *alpha,
			  struct vt_err *err)
{
	static const char *const a1[] = { "A" };
	struct vt_image a = { 0 };
	int rc = fitio_read_alpha(path, alpha, err);
	if (rc != -VT_EMISSING)
		return rc;
	if ((rc = exrio_read(path, a1, 1, &a, err)))
		return rc;
	if ((rc = img_alloc(alpha, a.width, a.height, 2, err)) == 0)
		for (size_t i = 0; i < a.width * a.height; i++) {
			alpha->data[2 * i] = a.data[i];
			alpha->data[2 * i + 1] = a.data[i] > s_from_a ? 1.0f : 0.0f;
		}
	img_free(&a);
	return rc;
}

int fitio_write_envmatte(const char *dir, const struct vt_image *em,
			 const struct vt_image *block_used, const struct fitio_em_meta *meta,
			 struct vt_err *err)
{
	return fitio_write_envmatte_as(dir, "envmatte", em, block_used, meta, err);
}

int fitio_write_envmatte_as(const char *dir, const char *name, const struct vt_image *em,
			    const struct vt_image *block_used, const struct fitio_em_meta *meta,
			    struct vt_err *err)
{
	const char *names[EM_CHANNELS + 1];
	struct vt_image out = { 0 };
	char path[PATH_MAX];
	int rc;

	if ((rc = af_mkdirs(dir, err)))
		return rc;
	if ((rc = img_alloc(&out, em->width, em->height, EM_CHANNELS + 1, err)))
		return rc;
	for (size_t i = 0; i < EM_CHANNELS; i++)
		names[i] = em_channel_names[i];
	names[EM_CHANNELS] = "block";
	for (size_t y = 0; y < em->height; y++)
		for (size_t x = 0; x < em->width; x++) {
			float *o = img_px(&out, x, y);
			float b = block_used->data[(y / 8) * block_used->width + x / 8];
			if (b > 0.5f)
				memcpy(o, img_px(em, x, y), EM_CHANNELS * sizeof(float));
			o[EM_CHANNELS] = b;
		}
	snprintf(path, sizeof(path), "%s/%s.exr", dir, name);
	rc = exrio_write(path, &out, names, &tiled, err);
	img_free(&out);
	if (rc || !meta || !meta->opts || !meta->stats)
		return rc;
	const struct em_stats *s = meta->stats;
	json_t *j = json_pack(
		"{s:s, s:i, s:{s:I, s:I}, s:{s:i, s:i, s:I, s:i, s:b}, s:{s:I, s:I, s:I, s:I, s:[I,I,I], s:I, s:b,"
		" s:{s:I, s:I}},"
		" s:{s:f, s:f, s:f}}",
		"format", "vitrine-envmatte", "version", 1, "monitor", "width_px",
		(json_int_t)meta->mon_w, "height_px", (json_int_t)meta->mon_h, "options", "max_iter",
		meta->opts->max_iter, "max_lobes", meta->opts->max_lobes, "sweep_step",
		(json_int_t)meta->opts->sweep_step, "dir_mask", (int)meta->opts->dir_mask, "active_set",
		meta->opts->active_set, "counts", "sweeps", (json_int_t)s->n_sweeps, "object_pixels",
		(json_int_t)s->n_object, "background_pixels", (json_int_t)s->n_background, "blocks",
		(json_int_t)s->n_blocks, "lobes", (json_int_t)s->lobes[0], (json_int_t)s->lobes[1],
		(json_int_t)s->lobes[2], "saturated", (json_int_t)s->n_saturated, "weighted", s->weighted,
		"edge_lobes", "cut", (json_int_t)s->n_lobes_cut, "mostly_off", (json_int_t)s->n_lobes_off,
		"seconds", "total",
		meta->seconds, "read", s->seconds_read, "fit", s->seconds_fit);
	char *text = j ? json_dumps(j, JSON_INDENT(1)) : NULL;
	json_decref(j);
	if (!text)
		return vt_errf(err, -ENOMEM, "%s.json: cannot format", name);
	snprintf(path, sizeof(path), "%s/%s.json", dir, name);
	rc = af_write(path, text, strlen(text), err);
	free(text);
	return rc;
}

/*
 * path's EM_CHANNELS into em; pixels of the blocks the file did not store
 * ("block" 0: all zeros, which would read as a straight-through D = (0, 0))
 * as pixels without data. A file without "block" is read as it is.
 */
static int read_em_blocks(const char *path, struct vt_image *em, struct vt_err *err)
{
	const char *names[EM_CHANNELS + 1];
	struct vt_image all = { 0 };
	int rc;

	/* the header says whether "block" is there: one decode, and a damaged
	 * file's own error rather than a retry's */
	struct exrio_info info;
	bool blocks = false;
	if ((rc = exrio_info(path, &info, err)))
		return rc;
	for (size_t i = 0; i < info.n_channels; i++)
		blocks = blocks || !strcmp(info.channel[i], "block");
	if (!blocks)
		return exrio_read(path, em_channel_names, EM_CHANNELS, em, err);
	for (size_t i = 0; i < EM_CHANNELS; i++)
		names[i] = em_channel_names[i];
	names[EM_CHANNELS] = "block";
	if ((rc = exrio_read(path, names, EM_CHANNELS + 1, &all, err)))
		return rc;
	if ((rc = img_alloc(em, all.width, all.height, EM_CHANNELS, err))) {
		img_free(&all);
		return rc;
	}
	struct em_fit none = { 0 };
	float empty[EM_CHANNELS];
	em_pack(&none, empty);
	for (size_t p = 0; p < all.width * all.height; p++) {
		const float *src = all.data + p * (EM_CHANNELS + 1);
		memcpy(em->data + p * EM_CHANNELS, src[EM_CHANNELS] > 0.5f ? src : empty,
		       sizeof(empty));
	}
	img_free(&all);
	return 0;
}

int fitio_read_envmatte(const char *dir, struct vt_image *em, struct fitio_em_meta *meta,
			struct vt_err *err)
{
	return fitio_read_envmatte_as(dir, "envmatte", em, meta, err);
}

int fitio_read_envmatte_as(const char *dir, const char *name, struct vt_image *em,
			   struct fitio_em_meta *meta, struct vt_err *err)
{
	char path[PATH_MAX];
	json_t *doc = NULL, *mon = NULL;
	int rc;

	if (meta)
		memset(meta, 0, sizeof(*meta));
	snprintf(path, sizeof(path), "%s/%s.exr", dir, name);
	if ((rc = read_em_blocks(path, em, err)))
		return rc;
	snprintf(path, sizeof(path), "%s/%s.json", dir, name);
	if (!meta || access(path, R_OK))
		return 0;
	if ((rc = vtj_load(path, &doc, err)))
		goto fail;
	double w, h;
	if ((rc = vtj_obj(doc, "monitor", &mon, path, err)) ||
	    (rc = vtj_num(mon, "width_px", 1, 65536, &w, path, err)) ||
	    (rc = vtj_num(mon, "height_px", 1, 65536, &h, path, err)))
		goto fail;
	meta->mon_w = (size_t)w;
	meta->mon_h = (size_t)h;
	json_decref(doc);
	return 0;
fail:
	json_decref(doc);
	img_free(em);
	return rc;
}
