#include "lib/capture_set.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "lib/atomic_file.h"
#include "lib/exrio.h"
#include "lib/json_util.h"
#include "lib/pngio.h"
#include "lib/rig.h"

static const char *const kind_names[] = { "sweep", "black", "white", "backdrop", "light" };

static int parse_monitor(const json_t *o, int *out, const char *where, struct vt_err *err)
{
	const char *s;
	int rc = vtj_str_opt(o, "monitor", "back", &s, where, err);

	if (rc)
		return rc;
	if (!strcmp(s, "back"))
		*out = RIG_BACK;
	else if (!strcmp(s, "bottom"))
		*out = RIG_BOTTOM;
	else if (!strcmp(s, "all"))
		*out = CS_MONITOR_ALL;
	else
		return vt_errf(err, -VT_ECONFIG, "%s.monitor: \"%s\" is not back, bottom or all",
			       where, s);
	return 0;
}

static int parse_dir(const json_t *o, double *dir, const char *where, struct vt_err *err)
{
	int rc = vtj_vec(o, "direction", 2, -1e6, 1e6, dir, where, err);
	double l;

	if (rc)
		return rc;
	l = hypot(dir[0], dir[1]);
	if (l < 1e-9)
		return vt_errf(err, -VT_ECONFIG, "%s.direction: must not be zero", where);
	dir[0] /= l;
	dir[1] /= l;
	return 0;
}

static int file_exists(const struct capture_set *cs, const char *file, const char *where,
		       const char *key, struct vt_err *err)
{
	char path[PATH_MAX + 200];
	struct stat st;

	if (!*file || strstr(file, "..") || file[0] == '/')
		return vt_errf(err, -VT_ECONFIG, "%s.%s: \"%s\" must be a plain relative name", where,
			       key, file);
	cs_path(cs, file, path, sizeof(path));
	if (stat(path, &st) < 0 || !S_ISREG(st.st_mode))
		return vt_errf(err, -VT_EMISSING, "%s.%s: %s is missing", where, key, path);
	return 0;
}

static int parse_image(struct capture_set *cs, const json_t *o, struct cs_image *im,
		       const char *where, struct vt_err *err)
{
	static const char *const keys[] = { "file", "kind", "monitor", "direction", "offset_px",
					    "sigma_px", "color", "wavelength_px", "phase", "colors",
					    "reference", "light", "rotation_deg", "linear", NULL };
	static const double white[3] = { 1, 1, 1 };
	const char *file, *kind, *ref;
	long light;
	json_t *colors;
	int rc, k;

	memset(im, 0, sizeof(*im));
	if (!json_is_object(o))
		return vt_errf(err, -VT_ECONFIG, "%s: expected an object", where);
	if ((rc = vtj_known_keys(o, keys, where, err)) ||
	    (rc = vtj_str(o, "file", &file, where, err)) ||
	    (rc = vtj_str(o, "kind", &kind, where, err)))
		return rc;
	if (strlen(file) >= sizeof(im->file))
		return vt_errf(err, -VT_ECONFIG, "%s.file: name too long", where);
	snprintf(im->file, sizeof(im->file), "%s", file);
	for (k = 0; k < 5; k++)
		if (!strcmp(kind, kind_names[k]))
			break;
	if (k == 5)
		return vt_errf(err, -VT_ECONFIG,
			       "%s.kind: \"%s\" is not sweep, black, white, backdrop or light", where,
			       kind);
	im->kind = (enum cs_kind)k;
	if ((rc = parse_monitor(o, &im->monitor, where, err)) ||
	    (rc = vtj_bool_opt(o, "linear", false, &im->linear_png, where, err)))
		return rc;
	im->pat.dir[0] = 1;
	switch (im->kind) {
	case CS_SWEEP:
		im->pat.kind = PAT_SWEEP;
		if ((rc = parse_dir(o, im->pat.dir, where, err)) ||
		    (rc = vtj_num(o, "offset_px", -1e6, 1e6, &im->pat.offset_px, where, err)) ||
		    (rc = vtj_num(o, "sigma_px", 1e-3, 1e6, &im->pat.sigma_px, where, err)) ||
		    (rc = vtj_vec_opt(o, "color", 3, 0, 1e6, white, im->pat.c1, where, err)))
			return rc;
		break;
	case CS_BLACK:
		im->pat.kind = PAT_BLACK;
		break;
	case CS_WHITE:
		im->pat.kind = PAT_WHITE;
		memcpy(im->pat.c1, white, sizeof(white));
		break;
	case CS_BACKDROP:
		im->pat.kind = PAT_SINUSOID;
		if ((rc = parse_dir(o, im->pat.dir, where, err)) ||
		    (rc = vtj_num(o, "wavelength_px", 1e-3, 1e6, &im->pat.wavelength_px, where, err)) ||
		    (rc = vtj_num_opt(o, "phase", -1e3, 1e3, 0, &im->pat.phase, where, err)) ||
		    (rc = vtj_arr(o, "colors", &colors, where, err)) ||
		    (rc = vtj_str(o, "reference", &ref, where, err)))
			return rc;
		if (json_array_size(colors) != 2)
			return vt_errf(err, -VT_ECONFIG, "%s.colors: expected two RGB colours", where);
		for (int c = 0; c < 2; c++) {
			json_t *col = json_array_get(colors, (size_t)c);
			double *dst = c ? im->pat.c1 : im->pat.c0;
			for (int j = 0; j < 3; j++) {
				json_t *v = json_array_get(col, (size_t)j);
				if (!json_is_array(col) || json_array_size(col) != 3 || !json_is_number(v) ||
				    !isfinite(json_number_value(v)) || json_number_value(v) < 0)
					return vt_errf(err, -VT_ECONFIG,
						       "%s.colors[%d]: expected 3 non-negative numbers",
						       where, c);
				dst[j] = json_number_value(v);
			}
		}
		if (strlen(ref) >= sizeof(im->reference))
			return vt_errf(err, -VT_ECONFIG, "%s.reference: name too long", where);
		snprintf(im->reference, sizeof(im->reference), "%s", ref);
		if ((rc = file_exists(cs, im->reference, where, "reference", err)))
			return rc;
		break;
	case CS_LIGHT:
		if ((rc = vtj_int(o, "light", 0, 63, &light, where, err)) ||
		    (rc = vtj_num(o, "rotation_deg", -3600, 3600, &im->rotation_deg, where, err)))
			return rc;
		im->light = (int)light;
		break;
	}
	return file_exists(cs, im->file, where, "file", err);
}

int cs_load(const char *dir, struct capture_set *cs, struct vt_err *err)
{
	static const char *const keys[] = { "format", "version", "camera", "turntable_deg",
					    "monitors", "noiseless", "images", NULL };
	static const char *const ckeys[] = { "index", "serial", "width", "height", NULL };
	char path[PATH_MAX + 32], where[PATH_MAX + 64], sub[PATH_MAX + 128];
	const char *fmt, *serial;
	json_t *doc, *cam, *mons, *imgs;
	long v, idx, w, h;
	int rc;

	memset(cs, 0, sizeof(*cs));
	if (strlen(dir) >= sizeof(cs->dir))
		return vt_errf(err, -ENAMETOOLONG, "capture set path too long");
	snprintf(cs->dir, sizeof(cs->dir), "%s", dir);
	snprintf(path, sizeof(path), "%s/captures.json", dir);
	if ((rc = vtj_load(path, &doc, err)))
		return rc;
	snprintf(where, sizeof(where), "%s", path);
	if ((rc = vtj_known_keys(doc, keys, where, err)) ||
	    (rc = vtj_str(doc, "format", &fmt, where, err)))
		goto out;
	if (strcmp(fmt, "vitrine-capture-set")) {
		rc = vt_errf(err, -VT_EFORMAT, "%s.format: \"%s\" is not vitrine-capture-set", where,
			     fmt);
		goto out;
	}
	if ((rc = vtj_int(doc, "version", 1, 1, &v, where, err)) ||
	    (rc = vtj_obj(doc, "camera", &cam, where, err)))
		goto out;
	vtj_where_key(sub, sizeof(sub), where, "camera");
	if ((rc = vtj_known_keys(cam, ckeys, sub, err)) ||
	    (rc = vtj_int_opt(cam, "index", 0, 63, 0, &idx, sub, err)) ||
	    (rc = vtj_str_opt(cam, "serial", "", &serial, sub, err)) ||
	    (rc = vtj_int(cam, "width", 1, 16384, &w, sub, err)) ||
	    (rc = vtj_int(cam, "height", 1, 16384, &h, sub, err)))
		goto out;
	cs->camera = (int)idx;
	snprintf(cs->serial, sizeof(cs->serial), "%s", serial);
	cs->width = (size_t)w;
	cs->height = (size_t)h;
	if ((rc = vtj_num_opt(doc, "turntable_deg", -3600, 3600, 0, &cs->turntable_deg, where,
			      err)) ||
	    (rc = vtj_bool_opt(doc, "noiseless", false, &cs->noiseless, where, err)) ||
	    (rc = vtj_arr(doc, "monitors", &mons, where, err)) ||
	    (rc = vtj_arr(doc, "images", &imgs, where, err)))
		goto out;
	for (size_t i = 0; i < json_array_size(mons) && i < 2; i++) {
		json_t *m = json_array_get(mons, i);
		const char *name;
		long mw, mh;
		vtj_where_index(sub, sizeof(sub), where, "monitors", i);
		if (!json_is_object(m)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: expected an object", sub);
			goto out;
		}
		if ((rc = vtj_str(m, "name", &name, sub, err)) ||
		    (rc = vtj_int(m, "width_px", 1, 16384, &mw, sub, err)) ||
		    (rc = vtj_int(m, "height_px", 1, 16384, &mh, sub, err)))
			goto out;
		int id = !strcmp(name, "bottom") ? RIG_BOTTOM : !strcmp(name, "back") ? RIG_BACK : -1;
		if (id < 0) {
			rc = vt_errf(err, -VT_ECONFIG, "%s.name: \"%s\" is not back or bottom", sub, name);
			goto out;
		}
		snprintf(cs->monitor[id].name, sizeof(cs->monitor[id].name), "%s", name);
		cs->monitor[id].width_px = (size_t)mw;
		cs->monitor[id].height_px = (size_t)mh;
		cs->n_monitors++;
	}
	if (!cs->monitor[RIG_BACK].width_px) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.monitors: the back monitor is missing", where);
		goto out;
	}
	for (size_t i = 0; i < json_array_size(imgs); i++) {
		struct cs_image im;
		vtj_where_index(sub, sizeof(sub), where, "images", i);
		if ((rc = parse_image(cs, json_array_get(imgs, i), &im, sub, err)))
			goto out;
		if (im.monitor >= 0 && !cs->monitor[im.monitor].width_px &&
		    (im.kind == CS_SWEEP || im.kind == CS_WHITE)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s.monitor: the set has no such monitor", sub);
			goto out;
		}
		for (size_t j = 0; j < cs->n_images; j++) {
			const struct cs_image *o = &cs->image[j];
			if (!strcmp(o->file, im.file)) {
				rc = vt_errf(err, -VT_ECONFIG, "%s.file: \"%s\" is listed twice", sub,
					     im.file);
				goto out;
			}
			if (im.kind == CS_SWEEP && o->kind == CS_SWEEP && o->monitor == im.monitor &&
			    fabs(o->pat.dir[0] - im.pat.dir[0]) < 1e-9 &&
			    fabs(o->pat.dir[1] - im.pat.dir[1]) < 1e-9 &&
			    fabs(o->pat.offset_px - im.pat.offset_px) < 1e-9) {
				rc = vt_errf(err, -VT_ECONFIG,
					     "%s.offset_px: duplicates the sweep of %s (same direction and offset)",
					     sub, o->file);
				goto out;
			}
		}
		if ((rc = cs_add(cs, &im)))
			goto out;
	}
	rc = 0;
out:
	json_decref(doc);
	if (rc)
		cs_free(cs);
	return rc;
}

int cs_add(struct capture_set *cs, const struct cs_image *img)
{
	if (cs->n_images == cs->cap_images) {
		size_t cap = cs->cap_images ? cs->cap_images * 2 : 16;
		struct cs_image *p = realloc(cs->image, cap * sizeof(*p));
		if (!p)
			return -ENOMEM;
		cs->image = p;
		cs->cap_images = cap;
	}
	cs->image[cs->n_images++] = *img;
	return 0;
}

void cs_free(struct capture_set *cs)
{
	if (!cs)
		return;
	free(cs->image);
	cs->image = NULL;
	cs->n_images = 0;
	cs->cap_images = 0;
}

const char *cs_path(const struct capture_set *cs, const char *file, char *buf, size_t size)
{
	snprintf(buf, size, "%s/%s", cs->dir, file);
	return buf;
}

static json_t *rgb(const double *c)
{
	return json_pack("[f,f,f]", c[0], c[1], c[2]);
}

int cs_save(const struct capture_set *cs, struct vt_err *err)
{
	json_t *doc, *mons = json_array(), *imgs = json_array();
	char path[PATH_MAX + 32], *text;
	int rc;

	for (int m = 0; m < 2; m++)
		if (cs->monitor[m].width_px)
			json_array_append_new(mons, json_pack("{s:s,s:I,s:I}", "name", m ? "bottom" : "back",
							      "width_px", (json_int_t)cs->monitor[m].width_px,
							      "height_px", (json_int_t)cs->monitor[m].height_px));
	for (size_t i = 0; i < cs->n_images; i++) {
		const struct cs_image *im = &cs->image[i];
		json_t *o = json_pack("{s:s,s:s}", "file", im->file, "kind", kind_names[im->kind]);
		const char *mon = im->monitor == CS_MONITOR_ALL ? "all" : im->monitor ? "bottom" : "back";
		if (im->kind != CS_LIGHT && im->kind != CS_BLACK)
			json_object_set_new(o, "monitor", json_string(mon));
		if (im->linear_png)
			json_object_set_new(o, "linear", json_true());
		switch (im->kind) {
		case CS_SWEEP:
			json_object_set_new(o, "direction", json_pack("[f,f]", im->pat.dir[0], im->pat.dir[1]));
			json_object_set_new(o, "offset_px", json_real(im->pat.offset_px));
			json_object_set_new(o, "sigma_px", json_real(im->pat.sigma_px));
			json_object_set_new(o, "color", rgb(im->pat.c1));
			break;
		case CS_BACKDROP:
			json_object_set_new(o, "direction", json_pack("[f,f]", im->pat.dir[0], im->pat.dir[1]));
			json_object_set_new(o, "wavelength_px", json_real(im->pat.wavelength_px));
			json_object_set_new(o, "phase", json_real(im->pat.phase));
			json_object_set_new(o, "colors", json_pack("[o,o]", rgb(im->pat.c0), rgb(im->pat.c1)));
			json_object_set_new(o, "reference", json_string(im->reference));
			break;
		case CS_LIGHT:
			json_object_set_new(o, "light", json_integer(im->light));
			json_object_set_new(o, "rotation_deg", json_real(im->rotation_deg));
			break;
		default:
			break;
		}
		json_array_append_new(imgs, o);
	}
	doc = json_pack("{s:s,s:i,s:{s:i,s:s,s:I,s:I},s:f,s:o,s:b,s:o}", "format",
			"vitrine-capture-set", "version", 1, "camera", "index", cs->camera, "serial",
			cs->serial, "width", (json_int_t)cs->width, "height", (json_int_t)cs->height,
			"turntable_deg", cs->turntable_deg, "monitors", mons, "noiseless",
			cs->noiseless, "images", imgs);
	if (!doc)
		return vt_errf(err, -ENOMEM, "capture set %s: cannot build captures.json", cs->dir);
	text = json_dumps(doc, JSON_INDENT(1) | JSON_REAL_PRECISION(17));
	json_decref(doc);
	if (!text)
		return vt_errf(err, -ENOMEM, "capture set %s: cannot format captures.json", cs->dir);
	snprintf(path, sizeof(path), "%s/captures.json", cs->dir);
	rc = af_write(path, text, strlen(text), err);
	free(text);
	return rc;
}

int cs_read_image(const struct capture_set *cs, const struct cs_image *im,
		  struct vt_image *img, struct vt_err *err)
{
	char path[PATH_MAX + 200];
	int rc;

	cs_path(cs, im->file, path, sizeof(path));
	if (im->linear_png)
		rc = pngio_read(path, true, img, err);
	else
		rc = exrio_read_rgb(path, img, err);
	if (rc)
		return rc;
	if (img->width != cs->width || img->height != cs->height) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: %zux%zu, but the capture set is %zux%zu", path,
			     img->width, img->height, cs->width, cs->height);
		img_free(img);
		return rc;
	}
	return 0;
}

size_t cs_select(const struct capture_set *cs, enum cs_kind kind, size_t **idx)
{
	size_t n = 0;

	*idx = malloc((cs->n_images + 1) * sizeof(size_t));
	if (!*idx)
		return 0;
	for (size_t i = 0; i < cs->n_images; i++)
		if (cs->image[i].kind == kind)
			(*idx)[n++] = i;
	return n;
}
