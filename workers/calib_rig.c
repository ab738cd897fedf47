/* calib_rig — the rig.json writer of the calibration stages (calib_rig.h). */
#include "workers/calib_rig.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "lib/atomic_file.h"

static json_t *vec(const double *v, size_t n)
{
	json_t *a = json_array();
	for (size_t i = 0; i < n && a; i++)
		json_array_append_new(a, json_real(v[i]));
	return a;
}

static json_t *v3j(struct vec3 v)
{
	double a[3] = { v.x, v.y, v.z };
	return vec(a, 3);
}

static json_t *response_json(const struct rig_response *r)
{
	json_t *o = json_object();
	json_object_set_new(o, "kind", json_string(r->kind));
	if (!strcmp(r->kind, "gamma")) {
		json_object_set_new(o, "gamma", json_real(r->gamma));
		json_object_set_new(o, "toe", json_real(r->toe));
	} else if (!strcmp(r->kind, "table")) {
		json_object_set_new(o, "table", vec(r->table, r->n));
	}
	return o;
}

static json_t *camera_json(const struct rig_camera *c)
{
	json_t *o = json_object();
	double rot[9];

	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			rot[3 * i + j] = c->R.m[i][j];
	json_object_set_new(o, "serial", json_string(c->serial));
	json_object_set_new(o, "address", json_string(c->address));
	json_object_set_new(o, "width", json_integer((json_int_t)c->width));
	json_object_set_new(o, "height", json_integer((json_int_t)c->height));
	json_object_set_new(o, "fx", json_real(c->fx));
	json_object_set_new(o, "fy", json_real(c->fy));
	json_object_set_new(o, "cx", json_real(c->cx));
	json_object_set_new(o, "cy", json_real(c->cy));
	json_object_set_new(o, "distortion", vec(c->dist, 5));
	json_object_set_new(o, "position_mm", v3j(c->center));
	json_object_set_new(o, "rotation", vec(rot, 9));
	json_object_set_new(o, "response", response_json(&c->response));
	json_object_set_new(o, "bits", json_integer(c->bits));
	json_object_set_new(o, "full_well_e", json_real(c->full_well_e));
	json_object_set_new(o, "read_noise_e", json_real(c->read_noise_e));
	json_object_set_new(o, "e_per_radiance_ms", json_real(c->e_per_radiance_ms));
	/* a measured noise block (calib_noise.h) is written; one derived from the
	 * sensor fields, or copied from a simulator's truth, is left to rig_load */
	if (!strcmp(c->noise.source, "emva1288"))
		json_object_set_new(o, "noise",
				    json_pack("{s:f, s:f, s:f, s:f, s:s}", "K_dn_per_e", c->noise.K_dn_per_e,
					      "read_noise_e", c->noise.read_noise_e, "dark_dn",
					      c->noise.dark_dn, "saturation_dn", c->noise.saturation_dn,
					      "source", c->noise.source));
	json_object_set_new(o, "bayer", json_boolean(c->bayer));
	json_object_set_new(o, "envmatte", json_boolean(c->envmatte));
	return o;
}

static json_t *monitor_json(const struct rig_monitor *m)
{
	json_t *o = json_object();
	json_object_set_new(o, "name", json_string(m->name));
	json_object_set_new(o, "width_px", json_integer((json_int_t)m->width_px));
	json_object_set_new(o, "height_px", json_integer((json_int_t)m->height_px));
	json_object_set_new(o, "pitch_mm", json_real(m->pitch_mm));
	json_object_set_new(o, "origin_mm", v3j(m->origin));
	json_object_set_new(o, "u_axis", v3j(m->u_axis));
	json_object_set_new(o, "v_axis", v3j(m->v_axis));
	json_object_set_new(o, "on_turntable", json_boolean(m->on_turntable));
	json_object_set_new(o, "max_radiance", json_real(m->max_radiance));
	json_object_set_new(o, "refresh_hz", json_real(m->refresh_hz));
	json_object_set_new(o, "latency_frames", json_integer(m->latency_frames));
	return o;
}

static json_t *light_json(const struct rig_light *l)
{
	json_t *o = json_object();
	json_object_set_new(o, "elevation_deg", json_real(l->elevation_deg));
	json_object_set_new(o, "azimuth_deg", json_real(l->azimuth_deg));
	json_object_set_new(o, "distance_mm", json_real(l->distance_mm));
	json_object_set_new(o, "radius_mm", json_real(l->radius_mm));
	json_object_set_new(o, "radiance", vec(l->radiance, 3));
	json_object_set_new(o, "warmup_ms", json_real(l->warmup_ms));
	json_object_set_new(o, "channel", json_integer(l->channel));
	return o;
}

static json_t *turntable_json(const struct rig_turntable *t)
{
	json_t *o = json_object();
	json_object_set_new(o, "protocol", json_string(t->protocol));
	json_object_set_new(o, "host", json_string(t->host));
	json_object_set_new(o, "port", json_integer(t->port));
	json_object_set_new(o, "unit", json_integer(t->unit));
	json_object_set_new(o, "max_speed_dps", json_real(t->max_speed_dps));
	json_object_set_new(o, "accel_dps2", json_real(t->accel_dps2));
	json_object_set_new(o, "settle_ms", json_real(t->settle_ms));
	json_object_set_new(o, "position_noise_deg", json_real(t->position_noise_deg));
	return o;
}

json_t *calib_rig_json(const struct rig *rig)
{
	json_t *doc = json_object(), *a, *t, *la;
	char id[8];

	if (!doc)
		return NULL;
	json_object_set_new(doc, "format", json_string("vitrine-rig"));
	json_object_set_new(doc, "version", json_integer(1));
	json_object_set_new(doc, "name", json_string(rig->name));
	a = json_array();
	for (size_t i = 0; i < rig->n_cameras; i++)
		json_array_append_new(a, camera_json(&rig->cam[i]));
	json_object_set_new(doc, "cameras", a);
	a = json_array();
	for (int i = 0; i < RIG_MAX_MONITORS; i++)
		if (rig->mon[i].width_px)
			json_array_append_new(a, monitor_json(&rig->mon[i]));
	json_object_set_new(doc, "monitors", a);
	a = json_array();
	for (size_t i = 0; i < rig->n_lights; i++)
		json_array_append_new(a, light_json(&rig->light[i]));
	json_object_set_new(doc, "lights", a);
	json_object_set_new(doc, "light_arc_z0_mm", json_real(rig->light_arc_z0_mm));
	t = json_object();
	json_object_set_new(t, "object", turntable_json(&rig->object_tt));
	json_object_set_new(t, "lights", turntable_json(&rig->light_tt));
	json_object_set_new(doc, "turntables", t);
	la = json_object();
	snprintf(id, sizeof(id), "%04x", rig->light_vid & 0xffff);
	json_object_set_new(la, "vid", json_string(id));
	snprintf(id, sizeof(id), "%04x", rig->light_pid & 0xffff);
	json_object_set_new(la, "pid", json_string(id));
	json_object_set_new(doc, "light_array", la);
	return doc;
}

int calib_rig_uncertainty(json_t *doc, const char *part, size_t index, const char *key,
			  const double *sd, size_t n, struct vt_err *err)
{
	json_t *arr = json_object_get(doc, part), *o, *u;

	if (!json_is_array(arr) || index >= json_array_size(arr) || !n)
		return vt_errf(err, -VT_ERANGE, "rig.json: no %s[%zu] for the uncertainty of %s", part,
			       index, key);
	o = json_array_get(arr, index);
	if (!(u = json_object_get(o, "uncertainty"))) {
		u = json_object();
		json_object_set_new(o, "uncertainty", u);
	}
	json_object_set_new(u, key, n == 1 ? json_real(sd[0]) : vec(sd, n));
	return 0;
}

int calib_rig_note(json_t *doc, const char *section, const char *key, json_t *value,
		   struct vt_err *err)
{
	json_t *c = json_object_get(doc, "calibration"), *s;

	if (!value)
		return vt_errf(err, -ENOMEM, "rig.json: calibration.%s.%s", section, key);
	if (!c) {
		c = json_object();
		json_object_set_new(doc, "calibration", c);
	}
	if (!(s = json_object_get(c, section))) {
		s = json_object();
		json_object_set_new(c, section, s);
	}
	json_object_set_new(s, key, value);
	return 0;
}

int calib_rig_write(const json_t *doc, const char *path, struct vt_err *err)
{
	char *text = json_dumps(doc, JSON_INDENT(1) | JSON_REAL_PRECISION(17));
	int rc;

	if (!text)
		return vt_errf(err, -ENOMEM, "rig.json %s: cannot encode", path);
	size_t len = strlen(text);
	text[len] = '\n';
	rc = af_write(path, text, len + 1, err);
	free(text);
	return rc;
}
