#include "tests/sim/scene.h"

#include <errno.h>
#include <float.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/json_util.h"
#include "tests/sim/ply.h"

#define MAX_PROFILE 4096

static int load_material(const json_t *o, struct scene_material *m, const char *where,
			 struct vt_err *err)
{
	static const char *const k_diel[] = { "type", "ior", "absorption", "roughness", NULL };
	static const char *const k_mirror[] = { "type", "reflectance", NULL };
	static const char *const k_diff[] = { "type", "albedo", "coat_ior", "coat_roughness", NULL };
	static const double zero3[3] = { 0, 0, 0 };
	const char *type;
	int rc;

	memset(m, 0, sizeof(*m));
	if ((rc = vtj_str(o, "type", &type, where, err)))
		return rc;
	if (!strcmp(type, "dielectric")) {
		m->kind = SCENE_DIELECTRIC;
		if ((rc = vtj_known_keys(o, k_diel, where, err)) ||
		    (rc = vtj_num(o, "ior", 1.0, 4.0, &m->ior, where, err)) ||
		    (rc = vtj_vec_opt(o, "absorption", 3, 0, 100, zero3, m->absorption, where, err)) ||
		    (rc = vtj_num_opt(o, "roughness", 0, 1, 0, &m->roughness, where, err)))
			return rc;
		if (m->roughness > 0 && m->roughness < 1e-3)
			m->roughness = 1e-3; /* below this GGX sampling is numerically a mirror */
	} else if (!strcmp(type, "mirror")) {
		m->kind = SCENE_MIRROR;
		if ((rc = vtj_known_keys(o, k_mirror, where, err)) ||
		    (rc = vtj_vec(o, "reflectance", 3, 0, 1, m->reflectance, where, err)))
			return rc;
	} else if (!strcmp(type, "diffuse")) {
		m->kind = SCENE_DIFFUSE;
		if ((rc = vtj_known_keys(o, k_diff, where, err)) ||
		    (rc = vtj_vec(o, "albedo", 3, 0, 1, m->albedo, where, err)) ||
		    (rc = vtj_num_opt(o, "coat_ior", 1.0, 4.0, 0, &m->coat_ior, where, err)) ||
		    (rc = vtj_num_opt(o, "coat_roughness", 0, 1, 0, &m->coat_roughness, where, err)))
			return rc;
		if (json_object_get(o, "coat_roughness") && m->coat_ior == 0)
			return vt_errf(err, -VT_ECONFIG, "%s.coat_roughness: set without coat_ior", where);
		if (m->coat_roughness > 0 && m->coat_roughness < 1e-3)
			m->coat_roughness = 1e-3;
	} else {
		return vt_errf(err, -VT_ECONFIG,
			       "%s.type: '%s' is not a material (dielectric, mirror, diffuse)", where,
			       type);
	}
	return 0;
}

static int load_profile(const json_t *o, struct geom_shape *g, const char *where,
			struct vt_err *err)
{
	json_t *arr;
	double smooth, *r = NULL, *z = NULL;
	char w[600];
	int rc;

	if ((rc = vtj_arr(o, "profile", &arr, where, err)) ||
	    (rc = vtj_num_opt(o, "smooth_angle_deg", 0, 90, 30, &smooth, where, err)))
		return rc;
	size_t n = json_array_size(arr);
	snprintf(w, sizeof(w), "%s.profile", where);
	if (n < 3 || n > MAX_PROFILE)
		return vt_errf(err, -VT_ECONFIG, "%s: %zu points (need 3 to %d)", w, n, MAX_PROFILE);
	r = malloc(n * sizeof(double));
	z = malloc(n * sizeof(double));
	if (!r || !z) {
		rc = vt_errf(err, -ENOMEM, "%s: out of memory", w);
		goto out_free;
	}
	for (size_t i = 0; i < n; i++) {
		json_t *p = json_array_get(arr, i);
		if (!json_is_array(p) || json_array_size(p) != 2 ||
		    !json_is_number(json_array_get(p, 0)) || !json_is_number(json_array_get(p, 1))) {
			rc = vt_errf(err, -VT_ECONFIG, "%s[%zu]: expected [r, z] (two numbers)", w, i);
			goto out_free;
		}
		r[i] = json_number_value(json_array_get(p, 0));
		z[i] = json_number_value(json_array_get(p, 1));
		if (!(fabs(r[i]) <= 1e4) || !(fabs(z[i]) <= 1e4)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s[%zu]: coordinates must be within 10 m", w, i);
			goto out_free;
		}
	}
	rc = geom_revolve(g, r, z, n, smooth, w, err);
out_free:
	free(r);
	free(z);
	return rc;
}

static int load_mesh(const json_t *o, const char *scene_path, struct geom_shape *g,
		     const char *where, struct vt_err *err)
{
	static const double zero3[3] = { 0, 0, 0 };
	struct ply_mesh m = { 0 };
	const char *file;
	double tr[3], scale;
	char path[1024], w[600];
	int rc;

	if ((rc = vtj_str(o, "ply", &file, where, err)) ||
	    (rc = vtj_vec_opt(o, "translate", 3, -1e4, 1e4, zero3, tr, where, err)) ||
	    (rc = vtj_num_opt(o, "scale", 1e-6, 1e6, 1, &scale, where, err)))
		return rc;
	const char *slash = strrchr(scene_path, '/');
	if (file[0] == '/' || !slash)
		snprintf(path, sizeof(path), "%s", file);
	else
		snprintf(path, sizeof(path), "%.*s/%s", (int)(slash - scene_path), scene_path, file);
	if ((rc = ply_load(path, &m, err)))
		return vt_err_prefix(err, rc, "%s.ply", where);
	for (size_t i = 0; i < m.n_vert; i++)
		for (int k = 0; k < 3; k++)
			m.v[3 * i + k] = m.v[3 * i + k] * scale + tr[k];
	snprintf(w, sizeof(w), "%s.ply (%s)", where, path);
	rc = geom_mesh(g, m.v, m.n_vert, m.tri, m.n_tri, w, err);
	ply_free(&m);
	return rc;
}

static int load_shape(const json_t *o, const char *scene_path, struct geom_shape *g,
		      const char *where, struct vt_err *err)
{
	static const char *const k_sphere[] = { "type", "center", "radius", NULL };
	static const char *const k_rev[] = { "type", "profile", "smooth_angle_deg", NULL };
	static const char *const k_mesh[] = { "type", "ply", "translate", "scale", NULL };
	const char *type;
	int rc;

	if ((rc = vtj_str(o, "type", &type, where, err)))
		return rc;
	if (!strcmp(type, "sphere")) {
		double c[3], r;
		if ((rc = vtj_known_keys(o, k_sphere, where, err)) ||
		    (rc = vtj_vec(o, "center", 3, -1e4, 1e4, c, where, err)) ||
		    (rc = vtj_num(o, "radius", 1e-3, 1e4, &r, where, err)))
			return rc;
		geom_sphere(g, v3(c[0], c[1], c[2]), r);
		return 0;
	}
	if (!strcmp(type, "revolve")) {
		if ((rc = vtj_known_keys(o, k_rev, where, err)))
			return rc;
		return load_profile(o, g, where, err);
	}
	if (!strcmp(type, "mesh")) {
		if ((rc = vtj_known_keys(o, k_mesh, where, err)))
			return rc;
		return load_mesh(o, scene_path, g, where, err);
	}
	return vt_errf(err, -VT_ECONFIG, "%s.type: '%s' is not a shape (sphere, revolve, mesh)",
		       where, type);
}

int scene_load(const char *path, struct scene **out, struct vt_err *err)
{
	static const char *const k_top[] = { "format", "version", "name", "description",
					     "objects", NULL };
	static const char *const k_obj[] = { "name", "shape", "material", "priority", NULL };
	json_t *doc = NULL, *objs;
	struct scene *s = NULL;
	const char *str;
	char where[600], w[700];
	long ver, prio;
	int rc;

	*out = NULL;
	if ((rc = vtj_load(path, &doc, err)))
		return rc;
	s = calloc(1, sizeof(*s));
	if (!s) {
		rc = vt_errf(err, -ENOMEM, "%s: out of memory", path);
		goto out_fail;
	}
	snprintf(where, sizeof(where), "%s: scene", path);
	if ((rc = vtj_known_keys(doc, k_top, where, err)) ||
	    (rc = vtj_str_opt(doc, "format", "vitrine-scene", &str, where, err)))
		goto out_fail;
	if (strcmp(str, "vitrine-scene")) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.format: '%s' is not 'vitrine-scene'", where, str);
		goto out_fail;
	}
	if ((rc = vtj_int_opt(doc, "version", 1, 1, 1, &ver, where, err)) ||
	    (rc = vtj_str(doc, "name", &str, where, err)) ||
	    (rc = vtj_str_opt(doc, "description", "", &str, where, err)) ||
	    (rc = vtj_arr(doc, "objects", &objs, where, err)))
		goto out_fail;
	vtj_str(doc, "name", &str, where, err);
	if (strlen(str) == 0 || strlen(str) >= sizeof(s->name)) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.name: must be 1 to %zu characters", where,
			     sizeof(s->name) - 1);
		goto out_fail;
	}
	snprintf(s->name, sizeof(s->name), "%s", str);
	size_t n = json_array_size(objs);
	if (n < 1 || n > SCENE_MAX_OBJECTS) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.objects: %zu objects (need 1 to %d)", where, n,
			     SCENE_MAX_OBJECTS);
		goto out_fail;
	}
	s->lo = v3(DBL_MAX, DBL_MAX, DBL_MAX);
	s->hi = v3(-DBL_MAX, -DBL_MAX, -DBL_MAX);
	for (size_t i = 0; i < n; i++) {
		json_t *o = json_array_get(objs, i), *sh, *ma;
		struct scene_object *ob = &s->obj[i];
		vtj_where_index(w, sizeof(w), where, "objects", i);
		if (!json_is_object(o)) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: expected an object", w);
			goto out_fail;
		}
		if ((rc = vtj_known_keys(o, k_obj, w, err)) ||
		    (rc = vtj_str(o, "name", &str, w, err)) ||
		    (rc = vtj_int_opt(o, "priority", 0, 1000, 0, &prio, w, err)) ||
		    (rc = vtj_obj(o, "shape", &sh, w, err)) ||
		    (rc = vtj_obj(o, "material", &ma, w, err)))
			goto out_fail;
		snprintf(ob->name, sizeof(ob->name), "%s", str);
		ob->priority = (int)prio;
		char ws[800];
		snprintf(ws, sizeof(ws), "%s.material", w);
		if ((rc = load_material(ma, &ob->mat, ws, err)))
			goto out_fail;
		snprintf(ws, sizeof(ws), "%s.shape", w);
		if ((rc = load_shape(sh, path, &ob->shape, ws, err)))
			goto out_fail;
		s->n_objects = i + 1;
		s->lo = v3(fmin(s->lo.x, ob->shape.lo.x), fmin(s->lo.y, ob->shape.lo.y),
			   fmin(s->lo.z, ob->shape.lo.z));
		s->hi = v3(fmax(s->hi.x, ob->shape.hi.x), fmax(s->hi.y, ob->shape.hi.y),
			   fmax(s->hi.z, ob->shape.hi.z));
	}
	json_decref(doc);
	*out = s;
	return 0;
out_fail:
	scene_free(s);
	json_decref(doc);
	return rc;
}

void scene_free(struct scene *s)
{
	if (!s)
		return;
	for (size_t i = 0; i < s->n_objects; i++)
		geom_free(&s->obj[i].shape);
	free(s);
}

const char *scene_name(const struct scene *s) { return s->name; }

void scene_bounds(const struct scene *s, struct vec3 *lo, struct vec3 *hi)
{
	*lo = s->lo;
	*hi = s->hi;
}
