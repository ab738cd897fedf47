/* calib_set — the calibration set folder (calib_set.h). */
#include "workers/calib_set.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/atomic_file.h"
#include "lib/json_util.h"
#include "lib/parallel.h"
#include "lib/pngio.h"

json_t *calib_set_new(const struct calib_cameras_setup *s)
{
	json_t *d = json_object(), *b = json_object(), *p = json_object();

	json_object_set_new(d, "format", json_string("vitrine-calibration-set"));
	json_object_set_new(d, "version", json_integer(2));
	json_object_set_new(b, "squares_x", json_integer(s->board.squares_x));
	json_object_set_new(b, "squares_y", json_integer(s->board.squares_y));
	json_object_set_new(b, "square_mm", json_real(s->board.square));
	json_object_set_new(b, "marker_mm", json_real(s->board.marker));
	json_object_set_new(b, "dictionary", json_integer(s->board.dictionary));
	json_object_set_new(d, "board", b);
	json_object_set_new(p, "squares_x", json_integer(s->pin.squares_x));
	json_object_set_new(p, "squares_y", json_integer(s->pin.squares_y));
	json_object_set_new(p, "square_px", json_real(s->pin.square));
	json_object_set_new(p, "marker_px", json_real(s->pin.marker));
	json_object_set_new(p, "dictionary", json_integer(s->pin.dictionary));
	json_object_set_new(p, "u0_px", json_real(s->pin_u0));
	json_object_set_new(p, "v0_px", json_real(s->pin_v0));
	json_object_set_new(d, "pin", p);
	json_object_set_new(d, "tilts", json_integer((json_int_t)s->n_tilts));
	json_object_set_new(d, "images", json_array());
	return d;
}

int calib_set_add(json_t *doc, const char *dir, const char *file, int cam, int tilt,
		  double tt_deg, const struct vt_image *dn, double white, struct vt_err *err)
{
	struct vt_image g = { 0 };
	char path[4096];
	int rc;

	if (dn->channels != 1)
		return vt_errf(err, -VT_ERANGE, "calibration set: %s: need 1 channel", file);
	if ((rc = img_alloc(&g, dn->width, dn->height, 1, err)))
		return rc;
	for (size_t i = 0; i < img_count(dn); i++)
		g.data[i] = (float)(dn->data[i] / 65535.0);
	snprintf(path, sizeof(path), "%s/%s", dir, file);
	rc = pngio_write16(path, &g, err);
	img_free(&g);
	if (rc)
		return rc;
	json_t *o = json_object();
	json_object_set_new(o, "camera", json_integer(cam));
	json_object_set_new(o, "tilt", json_integer(tilt));
	json_object_set_new(o, "turntable_deg", json_real(tt_deg));
	json_object_set_new(o, "white", json_real(white));
	json_object_set_new(o, "file", json_string(file));
	json_array_append_new(json_object_get(doc, "images"), o);
	return 0;
}

int calib_set_check_name(const char *file, const char *where, struct vt_err *err)
{
	if (!*file || strstr(file, "..") || strchr(file, '/'))
		return vt_errf(err, -VT_ECONFIG, "%s: \"%s\" must be a plain name in the set", where,
			       file);
	return 0;
}

int calib_set_png(const char *dir, const char *file, const struct vt_image *dn, size_t channel,
		  struct vt_err *err)
{
	struct vt_image g = { 0 };
	char path[4096];
	int rc;

	if (channel >= dn->channels)
		return vt_errf(err, -VT_ERANGE, "calibration set: %s: no channel %zu of %zu", file,
			       channel, dn->channels);
	if ((rc = calib_set_check_name(file, "calibration set", err)) ||
	    (rc = img_alloc(&g, dn->width, dn->height, 1, err)))
		return rc;
	for (size_t i = 0; i < (size_t)dn->width * dn->height; i++)
		g.data[i] = (float)(dn->data[i * dn->channels + channel] / 65535.0);
	snprintf(path, sizeof(path), "%s/%s", dir, file);
	rc = pngio_write16(path, &g, err);
	img_free(&g);
	return rc;
}

int calib_set_section(json_t *doc, const char *section, const json_t *params, struct vt_err *err)
{
	json_t *s = json_object_get(doc, section);

	if (!s) {
		s = json_object();
		if (!s || json_object_set_new(doc, section, s) ||
		    json_object_set_new(s, "shots", json_array()))
			return vt_errf(err, -ENOMEM, "calibration set: section %s", section);
	}
	if (params && json_object_update(s, (json_t *)params))
		return vt_errf(err, -ENOMEM, "calibration set: section %s", section);
	return 0;
}

int calib_set_shot(json_t *doc, const char *section, json_t *shot, struct vt_err *err)
{
	int rc;
	if ((rc = calib_set_section(doc, section, NULL, err))) {
		json_decref(shot);
		return rc;
	}
	if (!shot || json_array_append_new(json_object_get(json_object_get(doc, section), "shots"),
					   shot))
		return vt_errf(err, -ENOMEM, "calibration set: a shot of %s", section);
	return 0;
}

int calib_set_read(const char *dir, const char *file, struct vt_image *dn, struct vt_err *err)
{
	struct vt_image img = { 0 };
	char path[4096];
	int rc;

	memset(dn, 0, sizeof(*dn));
	if ((rc = calib_set_check_name(file, dir, err)))
		return rc;
	snprintf(path, sizeof(path), "%s/%s", dir, file);
	if ((rc = pngio_read(path, true, &img, err)))
		return rc;
	if ((rc = img_alloc(dn, img.width, img.height, 1, err))) {
		img_free(&img);
		return rc;
	}
	for (size_t p = 0; p < (size_t)img.width * img.height; p++)
		dn->data[p] = (float)round(img.data[p * img.channels] * 65535.0);
	img_free(&img);
	return 0;
}

int calib_set_finish(const json_t *doc, const char *dir, struct vt_err *err)
{
	char path[4096], *text = json_dumps(doc, JSON_INDENT(1) | JSON_REAL_PRECISION(17));
	int rc;

	if (!text)
		return vt_errf(err, -ENOMEM, "calibration set %s: cannot encode", dir);
	snprintf(path, sizeof(path), "%s/set.json", dir);
	rc = af_write(path, text, strlen(text), err);
	free(text);
	return rc;
}

int calib_set_board(const json_t *o, const char *unit, struct calib_board *b, const char *where,
		    struct vt_err *err)
{
	long sx, sy, dict;
	char ks[32], km[32];
	int rc;

	snprintf(ks, sizeof(ks), "square_%s", unit);
	snprintf(km, sizeof(km), "marker_%s", unit);
	if ((rc = vtj_int(o, "squares_x", 3, 41, &sx, where, err)) ||
	    (rc = vtj_int(o, "squares_y", 3, 41, &sy, where, err)) ||
	    (rc = vtj_num(o, ks, 1e-3, 1e5, &b->square, where, err)) ||
	    (rc = vtj_num(o, km, 1e-3, 1e5, &b->marker, where, err)) ||
	    (rc = vtj_int(o, "dictionary", 0, 20, &dict, where, err)))
		return rc;
	b->squares_x = (int)sx;
	b->squares_y = (int)sy;
	b->dictionary = (int)dict;
	if ((rc = calib_board_check(b, err)))
		return vt_err_prefix(err, rc, "%s", where);
	return 0;
}

struct detect_ctx {
	const char *dir;
	const json_t *images;
	const struct calib_cameras_setup *setup;
	struct calib_view *views;
	int *rc;
	struct vt_err *errs;
};

static void detect_range(void *ctx, size_t begin, size_t end, int thread)
{
	struct detect_ctx *c = ctx;
	for (size_t i = begin; i < end; i++) {
		const json_t *o = json_array_get(c->images, i);
		struct calib_view *v = &c->views[i];
		struct vt_image img = { 0 }, g = { 0 };
		char path[4096];
		double white = json_number_value(json_object_get(o, "white"));
		snprintf(path, sizeof(path), "%s/%s", c->dir,
			 json_string_value(json_object_get(o, "file")));
		if ((c->rc[i] = pngio_read(path, true, &img, &c->errs[i])))
			continue;
		if ((c->rc[i] = img_alloc(&g, img.width, img.height, 1, &c->errs[i]))) {
			img_free(&img);
			continue;
		}
		for (size_t p = 0; p < img.width * img.height; p++)
			g.data[p] = (float)round(img.data[p * img.channels] * 65535.0);
		img_free(&img);
		c->rc[i] = calib_board_detect(v->tilt < 0 ? &c->setup->pin : &c->setup->board, &g,
					      white, 0, &v->c, &c->errs[i]);
		if (c->rc[i])
			vt_err_prefix(&c->errs[i], c->rc[i], "%s", path);
		img_free(&g);
	}
}

int calib_set_load(const char *dir, size_t n_cameras, int threads,
		   struct calib_cameras_setup *setup, struct calib_view **views, size_t *n,
		   struct vt_err *err)
{
	char path[4096], where[4200], sub[4300];
	json_t *doc, *o, *imgs;
	const char *fmt;
	long version, tilts;
	int rc, *rcs = NULL;
	struct vt_err *errs = NULL;

	*views = NULL;
	*n = 0;
	memset(setup, 0, sizeof(*setup));
	snprintf(path, sizeof(path), "%s/set.json", dir);
	snprintf(where, sizeof(where), "calibration set %s", path);
	if ((rc = vtj_load(path, &doc, err)))
		return rc;
	if ((rc = vtj_str(doc, "format", &fmt, where, err)))
		goto out;
	if (strcmp(fmt, "vitrine-calibration-set")) {
		rc = vt_errf(err, -VT_EFORMAT, "%s.format: \"%s\" is not vitrine-calibration-set",
			     where, fmt);
		goto out;
	}
	if ((rc = vtj_int(doc, "version", 1, 2, &version, where, err)) ||
	    (rc = vtj_obj(doc, "board", &o, where, err)) ||
	    (rc = calib_set_board(o, "mm", &setup->board, vtj_where_key(sub, sizeof(sub), where, "board"),
			     err)) ||
	    (rc = vtj_obj(doc, "pin", &o, where, err)) ||
	    (rc = calib_set_board(o, "px", &setup->pin, vtj_where_key(sub, sizeof(sub), where, "pin"),
			     err)) ||
	    (rc = vtj_num(o, "u0_px", -1e5, 1e5, &setup->pin_u0, sub, err)) ||
	    (rc = vtj_num(o, "v0_px", -1e5, 1e5, &setup->pin_v0, sub, err)) ||
	    (rc = vtj_int(doc, "tilts", 1, CALIB_MAX_TILTS, &tilts, where, err)) ||
	    (rc = vtj_arr(doc, "images", &imgs, where, err)))
		goto out;
	setup->n_tilts = (size_t)tilts;
	size_t ni = json_array_size(imgs);
	if (!ni || ni > 100000) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.images: %zu images", where, ni);
		goto out;
	}
	*views = calloc(ni, sizeof(**views));
	rcs = calloc(ni, sizeof(*rcs));
	errs = calloc(ni, sizeof(*errs));
	if (!*views || !rcs || !errs) {
		rc = vt_errf(err, -ENOMEM, "%s: %zu images", where, ni);
		goto out;
	}
	for (size_t i = 0; i < ni; i++) {
		json_t *im = json_array_get(imgs, i);
		long cam, tilt;
		double tt, white;
		const char *file;
		vtj_where_index(sub, sizeof(sub), where, "images", i);
		if (!json_is_object(im)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: expected an object", sub);
			goto out;
		}
		if ((rc = vtj_int(im, "camera", 0, (long)n_cameras - 1, &cam, sub, err)) ||
		    (rc = vtj_int(im, "tilt", -1, tilts - 1, &tilt, sub, err)) ||
		    (rc = vtj_num(im, "turntable_deg", -720, 720, &tt, sub, err)) ||
		    (rc = vtj_num(im, "white", 1, 65535, &white, sub, err)) ||
		    (rc = vtj_str(im, "file", &file, sub, err)))
			goto out;
		char wf[4400];
		snprintf(wf, sizeof(wf), "%s.file", sub);
		if ((rc = calib_set_check_name(file, wf, err)))
			goto out;
		(*views)[i].cam = (int)cam;
		(*views)[i].tilt = (int)tilt;
		(*views)[i].tt_deg = tt;
	}
	struct detect_ctx dc = { dir, imgs, setup, *views, rcs, errs };
	par_for(ni, 1, threads, detect_range, &dc);
	for (size_t i = 0; i < ni; i++)
		if (rcs[i]) {
			rc = rcs[i];
			vt_errf(err, rc, "%s", errs[i].msg);
			goto out;
		}
	*n = ni;
	rc = 0;
out:
	if (rc) {
		free(*views);
		*views = NULL;
	}
	free(rcs);
	free(errs);
	json_decref(doc);
	return rc;
}
