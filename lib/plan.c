#include "lib/plan.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "lib/json_util.h"
#include "lib/rig.h"

const char *plan_stage_name(enum plan_stage s)
{
	switch (s) {
	case PLAN_ALPHA: return "alpha";
	case PLAN_ENVMATTE: return "envmatte";
	case PLAN_REFLECTANCE: return "reflectance";
	default: return "?";
	}
}

static int parse_dir(const json_t *obj, const char *key, double d[2], const char *where,
		     struct vt_err *err)
{
	double n;
	int rc = vtj_vec(obj, key, 2, -1e6, 1e6, d, where, err);

	if (rc)
		return rc;
	n = hypot(d[0], d[1]);
	if (!(n > 1e-9))
		return vt_errf(err, -VT_ECONFIG, "%s.%s: must be a non-zero vector", where, key);
	if (fabs(n - 1) > 1e-6)
		return vt_errf(err, -VT_ECONFIG, "%s.%s: must be a unit vector (length %g)",
			       where, key, n);
	d[0] /= n;
	d[1] /= n;
	return 0;
}

static int parse_index_list(const json_t *obj, const char *key, int *out, size_t max,
			    long hi, size_t *n_out, const char *where, struct vt_err *err)
{
	json_t *arr;
	size_t i, j;
	int rc = vtj_arr(obj, key, &arr, where, err);

	if (rc)
		return rc;
	if (json_array_size(arr) == 0 || json_array_size(arr) > max)
		return vt_errf(err, -VT_ECONFIG, "%s.%s: needs 1 to %zu entries, has %zu", where,
			       key, max, json_array_size(arr));
	for (i = 0; i < json_array_size(arr); i++) {
		json_t *v = json_array_get(arr, i);
		if (!json_is_integer(v) || json_integer_value(v) < 0 ||
		    json_integer_value(v) > hi)
			return vt_errf(err, -VT_ECONFIG,
				       "%s.%s[%zu]: must be an integer in [0, %ld]", where, key,
				       i, hi);
		out[i] = (int)json_integer_value(v);
		for (j = 0; j < i; j++)
			if (out[j] == out[i])
				return vt_errf(err, -VT_ECONFIG, "%s.%s[%zu]: %d is listed twice",
					       where, key, i, out[i]);
	}
	*n_out = i;
	return 0;
}

static int parse_stage_common(const json_t *st, struct plan_stage_cfg *cfg, bool dflt_hdr,
			      const char *where, struct vt_err *err)
{
	int rc;

	cfg->enabled = true;
	rc = parse_index_list(st, "cameras", cfg->camera, PLAN_MAX_CAMERAS,
			      RIG_MAX_CAMERAS - 1, &cfg->n_cameras, where, err);
	if (!rc)
		rc = vtj_bool_opt(st, "hdr", dflt_hdr, &cfg->hdr, where, err);
	return rc;
}

static int parse_monitor(const json_t *st, const char *dflt, int *out, const char *where,
			 struct vt_err *err)
{
	const char *s;
	int rc = vtj_str_opt(st, "monitor", dflt, &s, where, err);

	if (rc)
		return rc;
	if (!strcmp(s, "back"))
		*out = RIG_BACK;
	else if (!strcmp(s, "bottom"))
		*out = RIG_BOTTOM;
	else if (!strcmp(s, "all"))
		*out = CS_MONITOR_ALL;
	else
		return vt_errf(err, -VT_ECONFIG,
			       "%s.monitor: \"%s\" is not one of back, bottom, all", where, s);
	return 0;
}

static int parse_alpha(const json_t *doc, struct plan *p, const char *file,
		       struct vt_err *err)
{
	static const char *const keys[] = {"cameras", "monitor", "hdr", "backdrops", NULL};
	static const char *const bkeys[] = {"wavelength_px", "direction", "phase", "colors",
					    NULL};
	char where[256], w2[256];
	json_t *st = json_object_get(doc, "alpha"), *arr;
	size_t i;
	int rc;

	if (!st)
		return 0;
	vtj_where_key(where, sizeof(where), file, "alpha");
	if (!json_is_object(st))
		return vt_errf(err, -VT_ECONFIG, "%s: must be an object", where);
	if ((rc = vtj_known_keys(st, keys, where, err)) ||
	    (rc = parse_stage_common(st, &p->stage[PLAN_ALPHA], false, where, err)) ||
	    (rc = parse_monitor(st, "all", &p->alpha_monitor, where, err)) ||
	    (rc = vtj_arr(st, "backdrops", &arr, where, err)))
		return rc;
	if (json_array_size(arr) == 0 || json_array_size(arr) > PLAN_MAX_BACKDROPS)
		return vt_errf(err, -VT_ECONFIG, "%s.backdrops: needs 1 to %d entries", where,
			       PLAN_MAX_BACKDROPS);
	p->n_backdrops = json_array_size(arr);
	for (i = 0; i < p->n_backdrops; i++) {
		struct plan_backdrop *b = &p->backdrop[i];
		json_t *bd = json_array_get(arr, i), *cols;
		vtj_where_index(w2, sizeof(w2), where, "backdrops", i);
		if (!json_is_object(bd))
			return vt_errf(err, -VT_ECONFIG, "%s: must be an object", w2);
		if ((rc = vtj_known_keys(bd, bkeys, w2, err)) ||
		    (rc = vtj_num(bd, "wavelength_px", 1e-3, 1e6, &b->wavelength_px, w2, err)) ||
		    (rc = parse_dir(bd, "direction", b->dir, w2, err)) ||
		    (rc = vtj_num_opt(bd, "phase", -1e3, 1e3, 0, &b->phase, w2, err)))
			return rc;
		b->c0[0] = b->c0[1] = b->c0[2] = 0;
		b->c1[0] = b->c1[1] = b->c1[2] = 1;
		cols = json_object_get(bd, "colors");
		if (cols) {
			char w3[256];
			vtj_where_key(w3, sizeof(w3), w2, "colors");
			if (!json_is_array(cols) || json_array_size(cols) != 2)
				return vt_errf(err, -VT_ECONFIG,
					       "%s: must be two RGB colours [[r,g,b],[r,g,b]]", w3);
			for (size_t c = 0; c < 2; c++) {
				json_t *col = json_array_get(cols, c);
				double *dst = c ? b->c1 : b->c0;
				if (!json_is_array(col) || json_array_size(col) != 3)
					return vt_errf(err, -VT_ECONFIG,
						       "%s[%zu]: must be an RGB triple", w3, c);
				for (size_t k = 0; k < 3; k++) {
					json_t *v = json_array_get(col, k);
					double d = json_is_number(v) ? json_number_value(v) : NAN;
					if (!(d >= 0 && d <= 1))
						return vt_errf(err, -VT_ECONFIG,
							       "%s[%zu][%zu]: must be a number in [0, 1]",
							       w3, c, k);
					dst[k] = d;
				}
			}
		}
	}
	return 0;
}

/*
 * envmatte.monitors: {"back": [cams], "bottom": [cams]} (plan.h), or every
 * envmatte camera on the back monitor when absent.
 */
static int parse_env_monitors(const json_t *st, struct plan *p, const char *where,
			      struct vt_err *err)
{
	static const char *const mkeys[] = {"back", "bottom", NULL};
	static const char *const names[2] = {"back", "bottom"};
	const struct plan_stage_cfg *cfg = &p->stage[PLAN_ENVMATTE];
	json_t *mons = json_object_get(st, "monitors");
	char w2[256];
	int rc;

	if (!mons) {
		p->n_env_cameras[RIG_BACK] = cfg->n_cameras;
		memcpy(p->env_camera[RIG_BACK], cfg->camera, sizeof(cfg->camera));
		p->n_env_cameras[RIG_BOTTOM] = 0;
		return 0;
	}
	vtj_where_key(w2, sizeof(w2), where, "monitors");
	if (json_object_get(st, "monitor"))
		return vt_errf(err, -VT_ECONFIG,
			       "%s: give either \"monitor\" or \"monitors\", not both", where);
	if (!json_is_object(mons))
		return vt_errf(err, -VT_ECONFIG,
			       "%s: must be an object {\"back\": [cameras], \"bottom\": [cameras]}",
			       w2);
	if ((rc = vtj_known_keys(mons, mkeys, w2, err)))
		return rc;
	for (int m = 0; m < 2; m++) {
		p->n_env_cameras[m] = 0;
		if (!json_object_get(mons, names[m]))
			continue;
		if ((rc = parse_index_list(mons, names[m], p->env_camera[m], PLAN_MAX_CAMERAS,
					   RIG_MAX_CAMERAS - 1, &p->n_env_cameras[m], w2, err)))
			return rc;
		for (size_t i = 0; i < p->n_env_cameras[m]; i++) {
			bool in = false;
			for (size_t j = 0; j < cfg->n_cameras; j++)
				in |= cfg->camera[j] == p->env_camera[m][i];
			if (!in)
				return vt_errf(err, -VT_ECONFIG,
					       "%s.%s[%zu]: camera %d is not one of envmatte.cameras",
					       w2, names[m], i, p->env_camera[m][i]);
		}
	}
	for (size_t j = 0; j < cfg->n_cameras; j++) {
		bool in = false;
		for (int m = 0; m < 2; m++)
			for (size_t i = 0; i < p->n_env_cameras[m]; i++)
				in |= p->env_camera[m][i] == cfg->camera[j];
		if (!in)
			return vt_errf(err, -VT_ECONFIG,
				       "%s: envmatte camera %d sweeps no monitor (list it under "
				       "\"back\" or \"bottom\")", w2, cfg->camera[j]);
	}
	return 0;
}

static int parse_envmatte(const json_t *doc, struct plan *p, const char *file,
			  struct vt_err *err)
{
	static const char *const keys[] = {"cameras", "monitor", "monitors", "hdr",  "black",
					   "white",   "sweeps",  NULL};
	static const char *const skeys[] = {"name", "direction", "count", "sigma_px", NULL};
	char where[256], w2[256];
	json_t *st = json_object_get(doc, "envmatte"), *arr;
	int mon, rc;
	size_t i;

	if (!st)
		return 0;
	vtj_where_key(where, sizeof(where), file, "envmatte");
	if (!json_is_object(st))
		return vt_errf(err, -VT_ECONFIG, "%s: must be an object", where);
	if ((rc = vtj_known_keys(st, keys, where, err)) ||
	    (rc = parse_stage_common(st, &p->stage[PLAN_ENVMATTE], true, where, err)) ||
	    (rc = parse_monitor(st, "back", &mon, where, err)) ||
	    (rc = vtj_bool_opt(st, "black", false, &p->env_black, where, err)) ||
	    (rc = vtj_bool_opt(st, "white", false, &p->env_white, where, err)) ||
	    (rc = vtj_arr(st, "sweeps", &arr, where, err)))
		return rc;
	if (mon != RIG_BACK)
		return vt_errf(err, -VT_ECONFIG,
			       "%s.monitor: must be \"back\" (per-camera monitors: \"monitors\")",
			       where);
	if ((rc = parse_env_monitors(st, p, where, err)))
		return rc;
	if (json_array_size(arr) == 0 || json_array_size(arr) > PLAN_MAX_SWEEPS)
		return vt_errf(err, -VT_ECONFIG, "%s.sweeps: needs 1 to %d entries", where,
			       PLAN_MAX_SWEEPS);
	p->n_sweeps = json_array_size(arr);
	for (i = 0; i < p->n_sweeps; i++) {
		struct plan_sweep *s = &p->sweep[i];
		json_t *sw = json_array_get(arr, i);
		const char *name;
		long count;
		vtj_where_index(w2, sizeof(w2), where, "sweeps", i);
		if (!json_is_object(sw))
			return vt_errf(err, -VT_ECONFIG, "%s: must be an object", w2);
		if ((rc = vtj_known_keys(sw, skeys, w2, err)) ||
		    (rc = vtj_str(sw, "name", &name, w2, err)) ||
		    (rc = parse_dir(sw, "direction", s->dir, w2, err)) ||
		    (rc = vtj_int(sw, "count", 1, PLAN_MAX_SWEEP_COUNT, &count, w2, err)) ||
		    (rc = vtj_num(sw, "sigma_px", 1e-3, 1e5, &s->sigma_px, w2, err)))
			return rc;
		if (!name[0] || strlen(name) >= sizeof(s->name) ||
		    strspn(name, "abcdefghijklmnopqrstuvwxyz0123456789") != strlen(name))
			return vt_errf(err, -VT_ECONFIG,
				       "%s.name: must be 1 to %zu characters of [a-z0-9]", w2,
				       sizeof(s->name) - 1);
		for (size_t j = 0; j < i; j++)
			if (!strcmp(p->sweep[j].name, name))
				return vt_errf(err, -VT_ECONFIG, "%s.name: \"%s\" is used twice",
					       w2, name);
		snprintf(s->name, sizeof(s->name), "%s", name);
		s->count = (size_t)count;
	}
	return 0;
}

static int parse_reflectance(const json_t *doc, struct plan *p, const char *file,
			     struct vt_err *err)
{
	static const char *const keys[] = {"cameras", "hdr", "rotations", "rotation_step_deg",
					   "lights", "between_sweeps", NULL};
	char where[256];
	json_t *st = json_object_get(doc, "reflectance");
	long rot;
	int rc;

	if (!st)
		return 0;
	vtj_where_key(where, sizeof(where), file, "reflectance");
	if (!json_is_object(st))
		return vt_errf(err, -VT_ECONFIG, "%s: must be an object", where);
	if ((rc = vtj_known_keys(st, keys, where, err)) ||
	    (rc = parse_stage_common(st, &p->stage[PLAN_REFLECTANCE], true, where, err)) ||
	    (rc = vtj_int(st, "rotations", 1, PLAN_MAX_ROTATIONS, &rot, where, err)) ||
	    (rc = vtj_num(st, "rotation_step_deg", 0, 360, &p->rotation_step_deg, where,
			  err)) ||
	    (rc = parse_index_list(st, "lights", p->light, PLAN_MAX_LIGHTS, RIG_MAX_LIGHTS - 1,
				   &p->n_lights, where, err)) ||
	    (rc = vtj_bool_opt(st, "between_sweeps", false, &p->between_sweeps, where, err)))
		return rc;
	p->rotations = (size_t)rot;
	if (p->rotations > 1 && p->rotation_step_deg * (double)(p->rotations - 1) > 360)
		return vt_errf(err, -VT_ECONFIG,
			       "%s: %zu rotations of %g degrees pass a full turn", where,
			       p->rotations, p->rotation_step_deg);
	return 0;
}

static uint64_t stage_steps(const struct plan *p, enum plan_stage st);

int plan_parse(json_t *doc, const char *file, struct plan *p, struct vt_err *err)
{
	static const char *const keys[] = {"format", "version",  "name",        "turntable",
					   "exposure", "alpha",  "envmatte",    "reflectance",
					   "keep",   "output",  "comment",     "calibration", NULL};
	static const char *const tkeys[] = {"positions", "start_deg", "step_deg", NULL};
	static const char *const ekeys[] = {"bracket_us", "single_us", "hdr", "gain_db", "mode",
					    "target_rel_sd", "floor_frac", "headroom", "vs_fixed",
					    "mask_frac", "mask_min", NULL};
	const char *mode;
	char where[256];
	const char *s;
	json_t *o, *arr;
	long n;
	int rc;

	memset(p, 0, sizeof(*p));
	p->alpha_monitor = CS_MONITOR_ALL;
	if (!json_is_object(doc))
		return vt_errf(err, -VT_EFORMAT, "%s: a plan must be a JSON object", file);
	if ((rc = vtj_known_keys(doc, keys, file, err)) ||
	    (rc = vtj_str(doc, "format", &s, file, err)))
		return rc;
	if (strcmp(s, "vitrine-scan-plan"))
		return vt_errf(err, -VT_EFORMAT, "%s.format: \"%s\" is not vitrine-scan-plan",
			       file, s);
	if ((rc = vtj_int(doc, "version", 1, 1, &n, file, err)) ||
	    (rc = vtj_str(doc, "name", &s, file, err)))
		return rc;
	if (!s[0] || strlen(s) >= sizeof(p->name) || strchr(s, '/'))
		return vt_errf(err, -VT_ECONFIG, "%s.name: must be 1 to %zu characters, no '/'",
			       file, sizeof(p->name) - 1);
	snprintf(p->name, sizeof(p->name), "%s", s);

	vtj_where_key(where, sizeof(where), file, "turntable");
	if ((rc = vtj_obj(doc, "turntable", &o, file, err)) ||
	    (rc = vtj_known_keys(o, tkeys, where, err)) ||
	    (rc = vtj_int(o, "positions", 1, PLAN_MAX_POSITIONS, &n, where, err)) ||
	    (rc = vtj_num_opt(o, "start_deg", -360, 360, 0, &p->start_deg, where, err)) ||
	    (rc = vtj_num(o, "step_deg", -360, 360, &p->step_deg, where, err)))
		return rc;
	p->positions = (size_t)n;

	vtj_where_key(where, sizeof(where), file, "exposure");
	if ((rc = vtj_obj(doc, "exposure", &o, file, err)) ||
	    (rc = vtj_known_keys(o, ekeys, where, err)) ||
	    (rc = vtj_arr(o, "bracket_us", &arr, where, err)))
		return rc;
	if (json_array_size(arr) == 0 || json_array_size(arr) > PLAN_MAX_BRACKET)
		return vt_errf(err, -VT_ECONFIG, "%s.bracket_us: needs 1 to %d exposures", where,
			       PLAN_MAX_BRACKET);
	p->n_bracket = json_array_size(arr);
	for (size_t i = 0; i < p->n_bracket; i++) {
		json_t *v = json_array_get(arr, i);
		double d = json_is_number(v) ? json_number_value(v) : NAN;
		if (!(d >= 1 && d <= 60e6))
			return vt_errf(err, -VT_ECONFIG,
				       "%s.bracket_us[%zu]: must be a time in [1, 6e7] µs", where, i);
		if (i && !(d > p->bracket_us[i - 1]))
			return vt_errf(err, -VT_ECONFIG,
				       "%s.bracket_us[%zu]: exposures must be ascending", where, i);
		p->bracket_us[i] = d;
	}
	if ((rc = vtj_num_opt(o, "single_us", 1, 60e6, p->bracket_us[p->n_bracket / 2],
			      &p->single_us, where, err)) ||
	    (rc = vtj_bool_opt(o, "hdr", true, &p->hdr, where, err)) ||
	    (rc = vtj_num_opt(o, "gain_db", 0, 48, 0, &p->gain_db, where, err)) ||
	    (rc = vtj_str_opt(o, "mode", "fixed", &mode, where, err)) ||
	    (rc = vtj_num_opt(o, "target_rel_sd", 1e-4, 1, 0.01, &p->target_rel_sd, where, err)) ||
	    (rc = vtj_num_opt(o, "floor_frac", 0, 100, 1, &p->floor_frac, where, err)) ||
	    (rc = vtj_num_opt(o, "headroom", 1, 100, 2, &p->headroom, where, err)) ||
	    (rc = vtj_num_opt(o, "vs_fixed", 0, 100, 0, &p->vs_fixed, where, err)) ||
	    (rc = vtj_num_opt(o, "mask_frac", 0, 1, 0, &p->mask_frac, where, err)) ||
	    (rc = vtj_num_opt(o, "mask_min", 0, 1e6, 0, &p->mask_min, where, err)))
		return rc;
	if (strcmp(mode, "fixed") && strcmp(mode, "adaptive"))
		return vt_errf(err, -VT_ECONFIG, "%s.mode: \"%s\" is not fixed or adaptive", where,
			       mode);
	p->adaptive = !strcmp(mode, "adaptive");

	if ((rc = parse_alpha(doc, p, file, err)) || (rc = parse_envmatte(doc, p, file, err)) ||
	    (rc = parse_reflectance(doc, p, file, err)))
		return rc;
	if (!p->hdr)
		for (int st = 0; st < PLAN_N_STAGES; st++)
			p->stage[st].hdr = false;

	o = json_object_get(doc, "keep");
	if (o) {
		static const char *const kkeys[] = {"raw_exposures", NULL};
		vtj_where_key(where, sizeof(where), file, "keep");
		if (!json_is_object(o))
			return vt_errf(err, -VT_ECONFIG, "%s: must be an object", where);
		if ((rc = vtj_known_keys(o, kkeys, where, err)) ||
		    (rc = vtj_bool_opt(o, "raw_exposures", false, &p->keep_raw, where, err)))
			return rc;
	}
	p->tile_px = 64;
	o = json_object_get(doc, "output");
	if (o) {
		static const char *const okeys[] = {"tile_px", NULL};
		vtj_where_key(where, sizeof(where), file, "output");
		if (!json_is_object(o))
			return vt_errf(err, -VT_ECONFIG, "%s: must be an object", where);
		if ((rc = vtj_known_keys(o, okeys, where, err)) ||
		    (rc = vtj_int_opt(o, "tile_px", 16, 1024, 64, &n, where, err)))
			return rc;
		p->tile_px = (size_t)n;
	}

	p->steps_per_position = 0;
	for (int st = 0; st < PLAN_N_STAGES; st++)
		p->steps_per_position += (size_t)stage_steps(p, (enum plan_stage)st);
	if (p->steps_per_position == 0)
		return vt_errf(err, -VT_ECONFIG, "%s: the plan has no stage (alpha, envmatte, "
			       "reflectance)", file);
	return 0;
}

int plan_load(const char *path, struct plan *plan, struct vt_err *err)
{
	json_t *doc;
	int rc = vtj_load(path, &doc, err);

	if (rc)
		return rc;
	rc = plan_parse(doc, path, plan, err);
	json_decref(doc);
	return rc;
}

uint64_t plan_total_steps(const struct plan *p)
{
	return (uint64_t)p->positions * p->steps_per_position;
}

/* Stripe positions of one monitor's sweeps (all sweeps, each `count`). */
static uint64_t sweep_steps(const struct plan *p)
{
	uint64_t n = 0;

	for (size_t i = 0; i < p->n_sweeps; i++)
		n += p->sweep[i].count;
	return n;
}

/* Steps of a stage per position; with images, the camera images they take. */
static uint64_t stage_steps_images(const struct plan *p, enum plan_stage st, uint64_t *images)
{
	uint64_t n = 0, im = 0;

	if (p->stage[st].enabled) {
		switch (st) {
		case PLAN_ALPHA:
			n = p->n_backdrops;
			im = n * p->stage[st].n_cameras;
			break;
		case PLAN_ENVMATTE:
			n = (uint64_t)p->env_black + p->env_white;
			im = n * p->stage[st].n_cameras;
			for (int m = 0; m < 2; m++)
				if (p->n_env_cameras[m]) {
					n += sweep_steps(p);
					im += sweep_steps(p) * p->n_env_cameras[m];
				}
			break;
		case PLAN_REFLECTANCE:
			n = (uint64_t)p->rotations * p->n_lights;
			im = n * p->stage[st].n_cameras;
			break;
		default:
			break;
		}
	}
	if (images)
		*images = im;
	return n;
}

static uint64_t stage_steps(const struct plan *p, enum plan_stage st)
{
	return stage_steps_images(p, st, NULL);
}

uint64_t plan_total_images(const struct plan *p)
{
	uint64_t n = 0, im;

	for (int st = 0; st < PLAN_N_STAGES; st++) {
		stage_steps_images(p, (enum plan_stage)st, &im);
		n += im;
	}
	return n * p->positions;
}

uint64_t plan_total_exposures(const struct plan *p)
{
	uint64_t n = 0, im;

	for (int st = 0; st < PLAN_N_STAGES; st++) {
		stage_steps_images(p, (enum plan_stage)st, &im);
		n += im * (p->stage[st].hdr ? p->n_bracket : 1);
	}
	return n * p->positions;
}

double plan_sweep_offset(const struct plan_sweep *s, size_t i, double w, double h)
{
	double c[4] = {0, w * s->dir[0], h * s->dir[1], w * s->dir[0] + h * s->dir[1]};
	double lo = c[0], hi = c[0];

	for (int k = 1; k < 4; k++) {
		lo = fmin(lo, c[k]);
		hi = fmax(hi, c[k]);
	}
	return lo + ((double)i + 0.5) * (hi - lo) / (double)s->count;
}

bool plan_step_has_camera(const struct plan *p, const struct plan_step *step, int cam)
{
	(void)p;
	for (size_t i = 0; i < step->n_cameras; i++)
		if (step->camera[i] == cam)
			return true;
	return false;
}

static void black_pattern(struct pattern *pat)
{
	memset(pat, 0, sizeof(*pat));
	pat->kind = PAT_BLACK;
}

/*
 * Reflectance between the sweeps (plan.h): the index, in the order without
 * it (alpha, envmatte, reflectance), of the step at k of a position.
 */
static uint64_t order_without_interleave(const struct plan *p, uint64_t k)
{
	uint64_t na = stage_steps(p, PLAN_ALPHA), ne = stage_steps(p, PLAN_ENVMATTE);
	uint64_t nbw = p->stage[PLAN_ENVMATTE].enabled ? (uint64_t)p->env_black + p->env_white : 0;
	uint64_t nsw = ne - nbw, nl = p->n_lights, rot = p->rotations;

	if (!p->between_sweeps || !stage_steps(p, PLAN_REFLECTANCE) || rot < 2 || !nsw ||
	    k < na + nbw)
		return k;
	k -= na + nbw;
	for (uint64_t r = 0; r < rot; r++) {
		if (k < nl)
			return na + ne + r * nl + k;
		k -= nl;
		if (r + 1 < rot) {
			uint64_t c0 = r * nsw / (rot - 1), c1 = (r + 1) * nsw / (rot - 1);
			if (k < c1 - c0)
				return na + nbw + c0 + k;
			k -= c1 - c0;
		}
	}
	return na + ne + rot * nl; /* unreachable: k < steps_per_position */
}

int plan_step(const struct plan *p, uint64_t id, size_t back_w, size_t back_h,
	      size_t bottom_w, size_t bottom_h, struct plan_step *s)
{
	uint64_t k;
	size_t n;

	if (p->steps_per_position == 0 || id >= plan_total_steps(p))
		return -VT_ERANGE;
	memset(s, 0, sizeof(*s));
	s->id = id;
	s->pos = (size_t)(id / p->steps_per_position);
	s->k = (size_t)(id % p->steps_per_position);
	s->turntable_deg = p->start_deg + p->step_deg * (double)s->pos;
	s->light = -1;
	black_pattern(&s->back);
	black_pattern(&s->bottom);
	s->image.monitor = RIG_BACK;
	s->image.light = -1;
	k = order_without_interleave(p, s->k);

	n = p->stage[PLAN_ALPHA].enabled ? p->n_backdrops : 0;
	if (k < n) {
		const struct plan_backdrop *b = &p->backdrop[k];
		struct pattern pat;
		memset(&pat, 0, sizeof(pat));
		pat.kind = PAT_SINUSOID;
		pat.dir[0] = b->dir[0];
		pat.dir[1] = b->dir[1];
		pat.wavelength_px = b->wavelength_px;
		pat.phase = b->phase;
		memcpy(pat.c0, b->c0, sizeof(pat.c0));
		memcpy(pat.c1, b->c1, sizeof(pat.c1));
		s->stage = PLAN_ALPHA;
		if (p->alpha_monitor != RIG_BOTTOM)
			s->back = pat;
		if (p->alpha_monitor != RIG_BACK)
			s->bottom = pat;
		snprintf(s->stem, sizeof(s->stem), "backdrop-%u", (unsigned)k);
		s->image.kind = CS_BACKDROP;
		s->image.monitor = p->alpha_monitor;
		s->image.pat = pat;
		snprintf(s->image.reference, sizeof(s->image.reference), "%s-ref.exr", s->stem);
		goto out_name;
	}
	k -= n;

	n = (size_t)stage_steps(p, PLAN_ENVMATTE);
	if (k < n) {
		s->stage = PLAN_ENVMATTE;
		if (p->env_black) {
			if (k == 0) {
				snprintf(s->stem, sizeof(s->stem), "black");
				s->image.kind = CS_BLACK;
				s->image.monitor = CS_MONITOR_ALL;
				s->image.pat = s->back;
				goto out_name;
			}
			k--;
		}
		if (p->env_white) {
			if (k == 0) {
				s->back.kind = PAT_WHITE;
				for (int c = 0; c < 3; c++)
					s->back.c1[c] = 1;
				snprintf(s->stem, sizeof(s->stem), "white");
				s->image.kind = CS_WHITE;
				s->image.pat = s->back;
				goto out_name;
			}
			k--;
		}
		/* the sweeps on the back monitor, then on the bottom one (plan.h) */
		for (int m = 0; m < 2; m++) {
			if (!p->n_env_cameras[m])
				continue;
			for (size_t i = 0; i < p->n_sweeps; i++) {
				const struct plan_sweep *sw = &p->sweep[i];
				struct pattern *pat = m == RIG_BACK ? &s->back : &s->bottom;
				if (k >= sw->count) {
					k -= sw->count;
					continue;
				}
				pat->kind = PAT_SWEEP;
				pat->dir[0] = sw->dir[0];
				pat->dir[1] = sw->dir[1];
				pat->sigma_px = sw->sigma_px;
				pat->offset_px = m == RIG_BACK
							 ? plan_sweep_offset(sw, (size_t)k, (double)back_w,
									     (double)back_h)
							 : plan_sweep_offset(sw, (size_t)k, (double)bottom_w,
									     (double)bottom_h);
				for (int c = 0; c < 3; c++)
					pat->c1[c] = 1;
				snprintf(s->stem, sizeof(s->stem), "%ssweep-%s-%03u",
					 m == RIG_BACK ? "" : "bottom-", sw->name, (unsigned)k);
				s->image.kind = CS_SWEEP;
				s->image.monitor = m;
				s->image.pat = *pat;
				s->n_cameras = p->n_env_cameras[m];
				memcpy(s->camera, p->env_camera[m], sizeof(s->camera));
				goto out_name;
			}
		}
		return -VT_ERANGE; /* unreachable: n counts the sweeps */
	}
	k -= n;

	/* reflectance: rotations ascending at even positions, descending at odd ones */
	{
		size_t r = (size_t)(k / p->n_lights), l = (size_t)(k % p->n_lights);
		if (s->pos % 2)
			r = p->rotations - 1 - r;
		s->stage = PLAN_REFLECTANCE;
		s->rotation = r;
		s->arc_deg = (double)r * p->rotation_step_deg;
		s->light = p->light[l];
		snprintf(s->stem, sizeof(s->stem), "light-%02u-%d", (unsigned)r, s->light);
		s->image.kind = CS_LIGHT;
		s->image.monitor = CS_MONITOR_ALL;
		s->image.pat = s->back;
		s->image.light = s->light;
		s->image.rotation_deg = s->arc_deg;
	}
out_name:
	if (!s->n_cameras) {
		s->n_cameras = p->stage[s->stage].n_cameras;
		memcpy(s->camera, p->stage[s->stage].camera, sizeof(s->camera));
	}
	s->hdr = p->stage[s->stage].hdr;
	snprintf(s->image.file, sizeof(s->image.file), "%s.exr", s->stem);
	return 0;
}
