#include "lib/rig.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "lib/json_util.h"

#define DEG (VT_PI / 180.0)

static int load_response(const json_t *o, struct rig_response *r, const char *where,
			 struct vt_err *err)
{
	static const char *const keys[] = { "kind", "gamma", "toe", "table", NULL };
	const char *kind;
	char w[256];
	json_t *t;
	int rc;

	if ((rc = vtj_known_keys(o, keys, where, err)) ||
	    (rc = vtj_str(o, "kind", &kind, where, err)))
		return rc;
	memset(r, 0, sizeof(*r));
	snprintf(r->kind, sizeof(r->kind), "%s", kind);
	if (!strcmp(kind, "linear"))
		return 0;
	if (!strcmp(kind, "gamma")) {
		if ((rc = vtj_num(o, "gamma", 0.2, 5.0, &r->gamma, where, err)) ||
		    (rc = vtj_num_opt(o, "toe", 0, 0.5, 0, &r->toe, where, err)))
			return rc;
		return 0;
	}
	if (!strcmp(kind, "table")) {
		if ((rc = vtj_arr(o, "table", &t, where, err)))
			return rc;
		r->n = json_array_size(t);
		if (r->n < 2 || r->n > RIG_RESPONSE_SAMPLES)
			return vt_errf(err, -VT_ECONFIG, "%s.table: needs 2..%d samples, has %zu",
				       where, RIG_RESPONSE_SAMPLES, r->n);
		for (size_t i = 0; i < r->n; i++) {
			json_t *v = json_array_get(t, i);
			double d = json_number_value(v);
			if (!json_is_number(v) || !isfinite(d) || d < 0 || d > 1 ||
			    (i && d <= r->table[i - 1]))
				return vt_errf(err, -VT_ECONFIG,
					       "%s: must be numbers in [0, 1], strictly increasing",
					       vtj_where_index(w, sizeof(w), where, "table", i));
			r->table[i] = d;
		}
		if (r->table[0] != 0 || r->table[r->n - 1] != 1)
			return vt_errf(err, -VT_ECONFIG, "%s.table: must run from 0 to 1", where);
		return 0;
	}
	return vt_errf(err, -VT_ECONFIG, "%s.kind: \"%s\" is not linear, gamma or table", where,
		       kind);
}

static int look_at(struct rig_camera *c, struct vec3 target, struct vec3 up, const char *where,
		   struct vt_err *err)
{
	struct vec3 f = v3_norm(v3_sub(target, c->center));
	struct vec3 r = v3_cross(f, up);

	if (v3_len(v3_sub(target, c->center)) < 1e-9 || v3_len(r) < 1e-9)
		return vt_errf(err, -VT_ECONFIG, "%s: look_at_mm equals the position or is along up",
			       where);
	r = v3_norm(r);
	struct vec3 d = v3_cross(f, r);
	c->R = (struct mat3){ { { r.x, r.y, r.z }, { d.x, d.y, d.z }, { f.x, f.y, f.z } } };
	return 0;
}

/* The camera's "noise" block, or its sensor fields when there is none (lib/rig.h). */
static int load_noise(const json_t *cam_o, struct rig_camera *c, const char *where,
		      struct vt_err *err)
{
	static const char *const keys[] = { "K_dn_per_e", "read_noise_e", "dark_dn",
					    "saturation_dn", "source", NULL };
	struct rig_noise *n = &c->noise;
	double maxdn = (double)((1u << c->bits) - 1);
	const char *src;
	json_t *o;
	char w[256];
	int rc;

	if (!json_object_get(cam_o, "noise")) {
		n->K_dn_per_e = maxdn / c->full_well_e;
		n->read_noise_e = c->read_noise_e;
		n->dark_dn = 0;
		n->saturation_dn = maxdn;
		snprintf(n->source, sizeof(n->source), "sensor-fields");
		return 0;
	}
	if ((rc = vtj_obj(cam_o, "noise", &o, where, err)))
		return rc;
	vtj_where_key(w, sizeof(w), where, "noise");
	if ((rc = vtj_known_keys(o, keys, w, err)) ||
	    (rc = vtj_num(o, "K_dn_per_e", 1e-6, 1e3, &n->K_dn_per_e, w, err)) ||
	    (rc = vtj_num(o, "read_noise_e", 0, 1e4, &n->read_noise_e, w, err)) ||
	    (rc = vtj_num_opt(o, "dark_dn", 0, maxdn, 0, &n->dark_dn, w, err)) ||
	    (rc = vtj_num_opt(o, "saturation_dn", 1, maxdn, maxdn, &n->saturation_dn, w, err)) ||
	    (rc = vtj_str_opt(o, "source", "rig", &src, w, err)))
		return rc;
	if (!(n->saturation_dn > n->dark_dn + 1))
		return vt_errf(err, -VT_ECONFIG, "%s: saturation_dn %g must exceed dark_dn %g", w,
			       n->saturation_dn, n->dark_dn);
	snprintf(n->source, sizeof(n->source), "%s", src);
	return 0;
}

double rig_noise_full_scale_e(const struct rig_camera *cam, double g)
{
	const struct rig_noise *n = &cam->noise;

	if (!(g > 0))
		g = 1;
	if (!(n->K_dn_per_e > 0)) /* a camera made in code, not loaded: its sensor fields */
		return cam->full_well_e / g;
	return (n->saturation_dn - n->dark_dn) / (n->K_dn_per_e * g);
}

static int load_camera(const json_t *o, struct rig_camera *c, const char *where,
		       struct vt_err *err)
{
	static const char *const keys[] = { "serial", "address", "width", "height", "fx", "fy",
					    "cx", "cy", "distortion", "position_mm", "look_at_mm",
					    "up", "rotation", "response", "bits", "full_well_e",
					    "read_noise_e", "e_per_radiance_ms", "bayer", "envmatte",
					    "uncertainty", "noise", NULL };
	static const double zero5[5] = { 0 }, zup[3] = { 0, 0, 1 };
	const char *s;
	double p[3], up[3], rot[9];
	long w, h, bits;
	char sub[256];
	json_t *resp;
	int rc;

	memset(c, 0, sizeof(*c));
	if ((rc = vtj_known_keys(o, keys, where, err)) ||
	    (rc = vtj_str(o, "serial", &s, where, err)))
		return rc;
	if (!*s || strlen(s) >= sizeof(c->serial))
		return vt_errf(err, -VT_ECONFIG, "%s.serial: must be 1..%zu characters", where,
			       sizeof(c->serial) - 1);
	snprintf(c->serial, sizeof(c->serial), "%s", s);
	if ((rc = vtj_str_opt(o, "address", "", &s, where, err)))
		return rc;
	snprintf(c->address, sizeof(c->address), "%s", s);
	if ((rc = vtj_int(o, "width", 8, 16384, &w, where, err)) ||
	    (rc = vtj_int(o, "height", 8, 16384, &h, where, err)))
		return rc;
	c->width = (size_t)w;
	c->height = (size_t)h;
	if ((rc = vtj_num(o, "fx", 1, 1e6, &c->fx, where, err)) ||
	    (rc = vtj_num(o, "fy", 1, 1e6, &c->fy, where, err)) ||
	    (rc = vtj_num(o, "cx", -1e5, 1e5, &c->cx, where, err)) ||
	    (rc = vtj_num(o, "cy", -1e5, 1e5, &c->cy, where, err)) ||
	    (rc = vtj_vec_opt(o, "distortion", 5, -10, 10, zero5, c->dist, where, err)) ||
	    (rc = vtj_vec(o, "position_mm", 3, -1e5, 1e5, p, where, err)))
		return rc;
	c->center = v3(p[0], p[1], p[2]);
	if (json_object_get(o, "rotation")) {
		if ((rc = vtj_vec(o, "rotation", 9, -1.000001, 1.000001, rot, where, err)))
			return rc;
		for (int i = 0; i < 9; i++)
			c->R.m[i / 3][i % 3] = rot[i];
		struct mat3 t = m3_transpose(&c->R), i3 = m3_mul(&c->R, &t);
		for (int i = 0; i < 3; i++)
			for (int j = 0; j < 3; j++)
				if (fabs(i3.m[i][j] - (i == j)) > 1e-6)
					return vt_errf(err, -VT_ECONFIG,
						       "%s.rotation: not a rotation matrix", where);
	} else {
		double t[3];
		if ((rc = vtj_vec(o, "look_at_mm", 3, -1e5, 1e5, t, where, err)) ||
		    (rc = vtj_vec_opt(o, "up", 3, -1, 1, zup, up, where, err)))
			return rc;
		if ((rc = look_at(c, v3(t[0], t[1], t[2]), v3(up[0], up[1], up[2]), where, err)))
			return rc;
	}
	if (json_object_get(o, "response")) {
		if ((rc = vtj_obj(o, "response", &resp, where, err)) ||
		    (rc = load_response(resp, &c->response,
					vtj_where_key(sub, sizeof(sub), where, "response"), err)))
			return rc;
	} else {
		snprintf(c->response.kind, sizeof(c->response.kind), "linear");
	}
	if ((rc = vtj_int_opt(o, "bits", 8, 16, 12, &bits, where, err)))
		return rc;
	if (bits != 8 && bits != 12 && bits != 16)
		return vt_errf(err, -VT_ECONFIG, "%s.bits: %ld is not 8, 12 or 16", where, bits);
	c->bits = (int)bits;
	if ((rc = vtj_num_opt(o, "full_well_e", 100, 1e7, 20000, &c->full_well_e, where, err)) ||
	    (rc = vtj_num_opt(o, "read_noise_e", 0, 1e4, 4, &c->read_noise_e, where, err)) ||
	    (rc = vtj_num_opt(o, "e_per_radiance_ms", 1e-6, 1e9, 1200, &c->e_per_radiance_ms,
			      where, err)) ||
	    (rc = vtj_bool_opt(o, "bayer", false, &c->bayer, where, err)) ||
	    (rc = vtj_bool_opt(o, "envmatte", false, &c->envmatte, where, err)) ||
	    (rc = load_noise(o, c, where, err)))
		return rc;
	return 0;
}

static int load_monitor(const json_t *o, struct rig_monitor *m, const char *where,
			struct vt_err *err)
{
	static const char *const keys[] = { "name", "width_px", "height_px", "pitch_mm",
					    "origin_mm", "u_axis", "v_axis", "on_turntable",
					    "max_radiance", "refresh_hz", "latency_frames",
					    "uncertainty", NULL };
	const char *name;
	double a[3], u[3], v[3];
	long w, h, lat;
	int rc;

	memset(m, 0, sizeof(*m));
	if ((rc = vtj_known_keys(o, keys, where, err)) ||
	    (rc = vtj_str(o, "name", &name, where, err)))
		return rc;
	if (strcmp(name, "back") && strcmp(name, "bottom"))
		return vt_errf(err, -VT_ECONFIG, "%s.name: \"%s\" is not back or bottom", where,
			       name);
	snprintf(m->name, sizeof(m->name), "%s", name);
	if ((rc = vtj_int(o, "width_px", 1, 16384, &w, where, err)) ||
	    (rc = vtj_int(o, "height_px", 1, 16384, &h, where, err)) ||
	    (rc = vtj_num(o, "pitch_mm", 1e-3, 100, &m->pitch_mm, where, err)) ||
	    (rc = vtj_vec(o, "origin_mm", 3, -1e5, 1e5, a, where, err)) ||
	    (rc = vtj_vec(o, "u_axis", 3, -1, 1, u, where, err)) ||
	    (rc = vtj_vec(o, "v_axis", 3, -1, 1, v, where, err)) ||
	    (rc = vtj_bool_opt(o, "on_turntable", false, &m->on_turntable, where, err)) ||
	    (rc = vtj_num_opt(o, "max_radiance", 1e-6, 1e6, 1.0, &m->max_radiance, where, err)) ||
	    (rc = vtj_num_opt(o, "refresh_hz", 1, 1000, 60, &m->refresh_hz, where, err)) ||
	    (rc = vtj_int_opt(o, "latency_frames", 0, 100, 2, &lat, where, err)))
		return rc;
	m->width_px = (size_t)w;
	m->height_px = (size_t)h;
	m->latency_frames = (int)lat;
	m->origin = v3(a[0], a[1], a[2]);
	m->u_axis = v3(u[0], u[1], u[2]);
	m->v_axis = v3(v[0], v[1], v[2]);
	if (fabs(v3_len(m->u_axis) - 1) > 1e-6 || fabs(v3_len(m->v_axis) - 1) > 1e-6 ||
	    fabs(v3_dot(m->u_axis, m->v_axis)) > 1e-6)
		return vt_errf(err, -VT_ECONFIG, "%s: u_axis and v_axis must be orthonormal", where);
	return 0;
}

static int load_light(const json_t *o, struct rig_light *l, const char *where,
		      struct vt_err *err)
{
	static const char *const keys[] = { "elevation_deg", "azimuth_deg", "distance_mm",
					    "radius_mm", "radiance", "warmup_ms", "channel",
					    "uncertainty", NULL };
	long ch;
	int rc;

	memset(l, 0, sizeof(*l));
	if ((rc = vtj_known_keys(o, keys, where, err)) ||
	    (rc = vtj_num(o, "elevation_deg", -90, 90, &l->elevation_deg, where, err)) ||
	    (rc = vtj_num(o, "azimuth_deg", -360, 360, &l->azimuth_deg, where, err)) ||
	    (rc = vtj_num(o, "distance_mm", 1, 1e5, &l->distance_mm, where, err)) ||
	    (rc = vtj_num(o, "radius_mm", 0.01, 1000, &l->radius_mm, where, err)) ||
	    (rc = vtj_vec(o, "radiance", 3, 0, 1e9, l->radiance, where, err)) ||
	    (rc = vtj_num_opt(o, "warmup_ms", 0, 1e6, 0, &l->warmup_ms, where, err)) ||
	    (rc = vtj_int(o, "channel", 1, 512, &ch, where, err)))
		return rc;
	l->channel = (int)ch;
	return 0;
}

static int load_turntable(const json_t *o, struct rig_turntable *t, const char *where,
			  struct vt_err *err)
{
	static const char *const keys[] = { "protocol", "host", "port", "unit", "max_speed_dps",
					    "accel_dps2", "settle_ms", "position_noise_deg", NULL };
	const char *s;
	long port, unit;
	int rc;

	memset(t, 0, sizeof(*t));
	if ((rc = vtj_known_keys(o, keys, where, err)) ||
	    (rc = vtj_str(o, "protocol", &s, where, err)))
		return rc;
	if (strcmp(s, "modbus-tcp") && strcmp(s, "modbus-rtu"))
		return vt_errf(err, -VT_ECONFIG, "%s.protocol: \"%s\" is not modbus-tcp or modbus-rtu",
			       where, s);
	snprintf(t->protocol, sizeof(t->protocol), "%s", s);
	if ((rc = vtj_str(o, "host", &s, where, err)))
		return rc;
	snprintf(t->host, sizeof(t->host), "%s", s);
	if ((rc = vtj_int_opt(o, "port", 0, 65535, 502, &port, where, err)) ||
	    (rc = vtj_int_opt(o, "unit", 0, 247, 1, &unit, where, err)) ||
	    (rc = vtj_num(o, "max_speed_dps", 0.01, 3600, &t->max_speed_dps, where, err)) ||
	    (rc = vtj_num(o, "accel_dps2", 0.01, 1e5, &t->accel_dps2, where, err)) ||
	    (rc = vtj_num_opt(o, "settle_ms", 0, 1e5, 0, &t->settle_ms, where, err)) ||
	    (rc = vtj_num_opt(o, "position_noise_deg", 0, 10, 0, &t->position_noise_deg, where,
			      err)))
		return rc;
	t->port = (int)port;
	t->unit = (int)unit;
	return 0;
}

static int parse_usb_id(const json_t *o, const char *key, unsigned *out, const char *where,
			struct vt_err *err)
{
	const char *s;
	char *end;
	int rc = vtj_str(o, key, &s, where, err);
	unsigned long v;

	if (rc)
		return rc;
	v = strtoul(s, &end, 16);
	if (!*s || *end || v > 0xffff)
		return vt_errf(err, -VT_ECONFIG, "%s.%s: \"%s\" is not a 4-digit hex USB id", where,
			       key, s);
	*out = (unsigned)v;
	return 0;
}

int rig_load(const char *path, struct rig *rig, struct vt_err *err)
{
	static const char *const keys[] = { "format", "version", "name", "cameras", "monitors",
					    "lights", "light_arc_z0_mm", "turntables",
					    "light_array", "calibration", NULL };
	char where[512], sub[600];
	const char *fmt, *name;
	json_t *doc, *arr, *o;
	long version;
	int rc;

	memset(rig, 0, sizeof(*rig));
	if ((rc = vtj_load(path, &doc, err)))
		return rc;
	snprintf(where, sizeof(where), "rig %s", path);
	if ((rc = vtj_known_keys(doc, keys, where, err)) ||
	    (rc = vtj_str(doc, "format", &fmt, where, err)))
		goto out;
	if (strcmp(fmt, "vitrine-rig")) {
		rc = vt_errf(err, -VT_EFORMAT, "%s.format: \"%s\" is not vitrine-rig", where, fmt);
		goto out;
	}
	if ((rc = vtj_int(doc, "version", 1, 1, &version, where, err)) ||
	    (rc = vtj_str_opt(doc, "name", "", &name, where, err)))
		goto out;
	snprintf(rig->name, sizeof(rig->name), "%s", name);

	if ((rc = vtj_arr(doc, "cameras", &arr, where, err)))
		goto out;
	rig->n_cameras = json_array_size(arr);
	if (rig->n_cameras < 1 || rig->n_cameras > RIG_MAX_CAMERAS) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.cameras: needs 1..%d cameras, has %zu", where,
			     RIG_MAX_CAMERAS, rig->n_cameras);
		goto out;
	}
	for (size_t i = 0; i < rig->n_cameras; i++) {
		vtj_where_index(sub, sizeof(sub), where, "cameras", i);
		o = json_array_get(arr, i);
		if (!json_is_object(o)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: expected an object", sub);
			goto out;
		}
		if ((rc = load_camera(o, &rig->cam[i], sub, err)))
			goto out;
		for (size_t j = 0; j < i; j++)
			if (!strcmp(rig->cam[j].serial, rig->cam[i].serial)) {
				rc = vt_errf(err, -VT_ECONFIG, "%s.serial: \"%s\" repeats cameras[%zu]",
					     sub, rig->cam[i].serial, j);
				goto out;
			}
	}

	if ((rc = vtj_arr(doc, "monitors", &arr, where, err)))
		goto out;
	if (json_array_size(arr) < 1 || json_array_size(arr) > RIG_MAX_MONITORS) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.monitors: needs 1 or 2 monitors", where);
		goto out;
	}
	for (size_t i = 0; i < json_array_size(arr); i++) {
		struct rig_monitor m;
		vtj_where_index(sub, sizeof(sub), where, "monitors", i);
		o = json_array_get(arr, i);
		if (!json_is_object(o)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: expected an object", sub);
			goto out;
		}
		if ((rc = load_monitor(o, &m, sub, err)))
			goto out;
		int id = strcmp(m.name, "back") ? RIG_BOTTOM : RIG_BACK;
		if (rig->mon[id].width_px) {
			rc = vt_errf(err, -VT_ECONFIG, "%s.name: a second \"%s\" monitor", sub, m.name);
			goto out;
		}
		rig->mon[id] = m;
	}
	if (!rig->mon[RIG_BACK].width_px) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.monitors: the back monitor is missing", where);
		goto out;
	}
	rig->n_monitors = rig->mon[RIG_BOTTOM].width_px ? 2 : 1;

	if ((rc = vtj_arr(doc, "lights", &arr, where, err)))
		goto out;
	rig->n_lights = json_array_size(arr);
	if (rig->n_lights > RIG_MAX_LIGHTS) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.lights: at most %d lights", where, RIG_MAX_LIGHTS);
		goto out;
	}
	for (size_t i = 0; i < rig->n_lights; i++) {
		vtj_where_index(sub, sizeof(sub), where, "lights", i);
		o = json_array_get(arr, i);
		if (!json_is_object(o)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: expected an object", sub);
			goto out;
		}
		if ((rc = load_light(o, &rig->light[i], sub, err)))
			goto out;
	}
	if ((rc = vtj_num_opt(doc, "light_arc_z0_mm", -1e5, 1e5, 0, &rig->light_arc_z0_mm, where,
			      err)))
		goto out;

	if ((rc = vtj_obj(doc, "turntables", &o, where, err)))
		goto out;
	{
		static const char *const tkeys[] = { "object", "lights", NULL };
		json_t *t;
		char tw[600];
		vtj_where_key(sub, sizeof(sub), where, "turntables");
		if ((rc = vtj_known_keys(o, tkeys, sub, err)) ||
		    (rc = vtj_obj(o, "object", &t, sub, err)) ||
		    (rc = load_turntable(t, &rig->object_tt, vtj_where_key(tw, sizeof(tw), sub, "object"), err)) ||
		    (rc = vtj_obj(o, "lights", &t, sub, err)) ||
		    (rc = load_turntable(t, &rig->light_tt, vtj_where_key(tw, sizeof(tw), sub, "lights"), err)))
			goto out;
	}
	rig->light_vid = 0x16c0;
	rig->light_pid = 0x05dc;
	if ((o = json_object_get(doc, "light_array"))) {
		static const char *const lkeys[] = { "vid", "pid", NULL };
		vtj_where_key(sub, sizeof(sub), where, "light_array");
		if (!json_is_object(o)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: expected an object", sub);
			goto out;
		}
		if ((rc = vtj_known_keys(o, lkeys, sub, err)) ||
		    (rc = parse_usb_id(o, "vid", &rig->light_vid, sub, err)) ||
		    (rc = parse_usb_id(o, "pid", &rig->light_pid, sub, err)))
			goto out;
	}
	rc = 0;
out:
	json_decref(doc);
	return rc;
}

static void distort(const double *k, double x, double y, double *xd, double *yd)
{
	double r2 = x * x + y * y, rad = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));

	*xd = x * rad + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x);
	*yd = y * rad + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y;
}

void rig_camera_ray(const struct rig_camera *cam, double px, double py, struct vec3 *org,
		    struct vec3 *dir)
{
	double xd = (px - cam->cx) / cam->fx, yd = (py - cam->cy) / cam->fy, x = xd, y = yd;
	const double *k = cam->dist;

	if (k[0] || k[1] || k[2] || k[3] || k[4]) {
		/* Newton on the distortion map; converges in a few steps for lens-like k. */
		for (int it = 0; it < 20; it++) {
			double fx, fy, h = 1e-7, ax, ay, bx, by;
			distort(k, x, y, &fx, &fy);
			distort(k, x + h, y, &ax, &ay);
			distort(k, x, y + h, &bx, &by);
			double j00 = (ax - fx) / h, j10 = (ay - fy) / h, j01 = (bx - fx) / h,
			       j11 = (by - fy) / h, det = j00 * j11 - j01 * j10;
			double ex = fx - xd, ey = fy - yd;
			if (fabs(det) < 1e-12)
				break;
			x -= (j11 * ex - j01 * ey) / det;
			y -= (-j10 * ex + j00 * ey) / det;
			if (ex * ex + ey * ey < 1e-30)
				break;
		}
	}
	*org = cam->center;
	*dir = v3_norm(m3_apply_t(&cam->R, v3(x, y, 1)));
}

bool rig_camera_project(const struct rig_camera *cam, struct vec3 p, double *px, double *py)
{
	struct vec3 c = m3_apply(&cam->R, v3_sub(p, cam->center));
	double xd, yd;

	if (c.z <= 1e-9)
		return false;
	distort(cam->dist, c.x / c.z, c.y / c.z, &xd, &yd);
	*px = cam->fx * xd + cam->cx;
	*py = cam->fy * yd + cam->cy;
	return true;
}

int rig_camera_resize(struct rig_camera *cam, size_t width, size_t height, struct vt_err *err)
{
	double sx = (double)width / (double)cam->width, sy = (double)height / (double)cam->height;

	if (!width || !height || fabs(sx / sy - 1) > 0.03)
		return vt_errf(err, -VT_ERANGE, "camera %s: %zux%zu does not keep the %zux%zu aspect",
			       cam->serial, width, height, cam->width, cam->height);
	cam->fx *= sx;
	cam->cx *= sx;
	cam->fy *= sy;
	cam->cy *= sy;
	cam->width = width;
	cam->height = height;
	return 0;
}

void rig_orbit_camera(double az_deg, double el_deg, double dist_mm, size_t w, size_t h,
		      double fov_deg, struct rig_camera *cam)
{
	double az = az_deg * DEG, el = el_deg * DEG;
	struct vec3 target = v3(0, 0, 70);

	memset(cam, 0, sizeof(*cam));
	snprintf(cam->serial, sizeof(cam->serial), "orbit");
	snprintf(cam->response.kind, sizeof(cam->response.kind), "linear");
	cam->center = v3_add(target, v3(dist_mm * cos(el) * cos(az), dist_mm * cos(el) * sin(az),
					dist_mm * sin(el)));
	struct vec3 f = v3_norm(v3_sub(target, cam->center));
	struct vec3 r = v3_norm(v3_cross(f, fabs(f.z) > 0.999 ? v3(0, 1, 0) : v3(0, 0, 1)));
	struct vec3 dn = v3_cross(f, r);
	cam->R = (struct mat3){ { { r.x, r.y, r.z }, { dn.x, dn.y, dn.z }, { f.x, f.y, f.z } } };
	cam->width = w;
	cam->height = h;
	cam->fy = cam->fx = 0.5 * (double)h / tan(0.5 * fov_deg * DEG);
	cam->cx = 0.5 * (double)w;
	cam->cy = 0.5 * (double)h;
}

void rig_monitor_frame(const struct rig_monitor *m, double tt_deg, struct vec3 *origin,
		       struct vec3 *u_axis, struct vec3 *v_axis)
{
	if (m->on_turntable && tt_deg != 0) {
		struct mat3 r = m3_rot_z(tt_deg * DEG);
		*origin = m3_apply(&r, m->origin);
		*u_axis = m3_apply(&r, m->u_axis);
		*v_axis = m3_apply(&r, m->v_axis);
	} else {
		*origin = m->origin;
		*u_axis = m->u_axis;
		*v_axis = m->v_axis;
	}
}

struct vec3 rig_light_position(const struct rig *rig, size_t light, double arc_deg)
{
	const struct rig_light *l = &rig->light[light];
	double el = l->elevation_deg * DEG, az = (l->azimuth_deg + arc_deg) * DEG;

	return v3(l->distance_mm * cos(el) * cos(az), l->distance_mm * cos(el) * sin(az),
		  rig->light_arc_z0_mm + l->distance_mm * sin(el));
}

void rig_curve_prepare(const struct rig_response *r, struct rig_curve *c)
{
	c->r = r;
	c->g = c->a = c->b = 0;
	if (r->kind[0] == 'g') {
		c->g = 1.0 / r->gamma;
		c->b = pow(r->toe, c->g);
		c->a = pow(1 + r->toe, c->g);
	}
}

double rig_curve_response(const struct rig_curve *c, double x)
{
	const struct rig_response *r = c->r;

	if (x <= 0)
		return 0;
	if (x >= 1)
		return 1;
	if (r->kind[0] == 'g')
		return (pow(x + r->toe, c->g) - c->b) / (c->a - c->b);
	if (r->kind[0] == 't') {
		double f = x * (double)(r->n - 1);
		size_t i = (size_t)f;
		if (i >= r->n - 1)
			return 1;
		return r->table[i] + (f - (double)i) * (r->table[i + 1] - r->table[i]);
	}
	return x;
}

double rig_curve_inverse(const struct rig_curve *c, double y)
{
	const struct rig_response *r = c->r;

	if (y <= 0)
		return 0;
	if (y >= 1)
		return 1;
	if (r->kind[0] == 'g') {
		double x = pow(y * (c->a - c->b) + c->b, r->gamma) - r->toe;
		return x < 0 ? 0 : x;
	}
	if (r->kind[0] == 't') {
		size_t lo = 0, hi = r->n - 1;
		while (hi - lo > 1) {
			size_t mid = (lo + hi) / 2;
			if (r->table[mid] <= y)
				lo = mid;
			else
				hi = mid;
		}
		double f = (y - r->table[lo]) / (r->table[hi] - r->table[lo]);
		return ((double)lo + f) / (double)(r->n - 1);
	}
	return y;
}

double rig_response(const struct rig_response *r, double x)
{
	struct rig_curve c;

	rig_curve_prepare(r, &c);
	return rig_curve_response(&c, x);
}

double rig_response_inverse(const struct rig_response *r, double y)
{
	struct rig_curve c;

	rig_curve_prepare(r, &c);
	return rig_curve_inverse(&c, y);
}
