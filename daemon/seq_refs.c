#include "daemon/seq_refs.h"

#include <errno.h>
#include <fcntl.h>
#include <malloc.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include "daemon/seq_rig.h"
#include "daemon/seq_ahead.h"
#include "daemon/seq_writer.h"
#include "daemon/seq_refs.h"
#include "daemon/seq_start.h"
#include "daemon/seq_manual.h"

/* ---- alpha references (scan.calibrate) ---- */

/*
 * What a calibration's references depend on: the plan's positions, alpha
 * cameras, monitor, exposure and backdrops, and the rig's camera and monitor
 * sizes. references.json holds this (plus its own fields); a scan compares it
 * member by member with its own plan and rig.
 */
static json_t *refs_expected(const struct plan *p, const struct rig *r)
{
	const struct plan_stage_cfg *a = &p->stage[PLAN_ALPHA];
	bool hdr = p->hdr && a->hdr;
	json_t *cams = json_array(), *bds = json_array(), *models = json_array(),
	       *mons = json_array(), *exp = json_array();

	for (size_t i = 0; i < a->n_cameras; i++) {
		const struct rig_camera *c = &r->cam[a->camera[i]];
		json_array_append_new(cams, json_integer(a->camera[i]));
		json_array_append_new(models, json_pack("{s:i, s:s, s:I, s:I}", "index",
							a->camera[i], "serial", c->serial, "width",
							(json_int_t)c->width, "height",
							(json_int_t)c->height));
	}
	for (size_t k = 0; k < p->n_backdrops; k++) {
		const struct plan_backdrop *b = &p->backdrop[k];
		json_array_append_new(
			bds, json_pack("{s:f, s:[f,f], s:f, s:[[f,f,f],[f,f,f]]}", "wavelength_px",
				       b->wavelength_px, "direction", b->dir[0], b->dir[1], "phase",
				       b->phase, "colors", b->c0[0], b->c0[1], b->c0[2], b->c1[0],
				       b->c1[1], b->c1[2]));
	}
	for (size_t m = 0; m < r->n_monitors; m++)
		json_array_append_new(mons, json_pack("{s:s, s:I, s:I}", "name", r->mon[m].name,
						      "width_px", (json_int_t)r->mon[m].width_px,
						      "height_px", (json_int_t)r->mon[m].height_px));
	if (hdr)
		for (size_t j = 0; j < p->n_bracket; j++)
			json_array_append_new(exp, json_real(p->bracket_us[j]));
	else
		json_array_append_new(exp, json_real(p->single_us));
	return json_pack("{s:s, s:{s:I, s:f, s:f}, s:o, s:i, s:b, s:o, s:f, s:o, s:o, s:o}", "plan",
			 p->name, "turntable", "positions", (json_int_t)p->positions, "start_deg",
			 p->start_deg, "step_deg", p->step_deg, "cameras", cams, "monitor",
			 p->alpha_monitor, "hdr", hdr, "exposure_us", exp, "gain_db", p->gain_db,
			 "backdrops", bds, "camera_models", models, "monitors", mons);
}

/* <scan dir>/references.json of a finished calibration, atomically. */
int seq_write_refs_index(struct sequencer *s, struct vt_err *err)
{
	char path[PATH_MAX + 32], *js;
	json_t *o = refs_expected(&s->plan, &s->rig);
	int rc;

	if (!o)
		return vt_errf(err, -ENOMEM, "references.json: out of memory");
	json_object_set_new(o, "format", json_string("vitrine-references"));
	json_object_set_new(o, "version", json_integer(1));
	json_object_set_new(o, "calibration_id", json_string(s->scan_id));
	json_object_set_new(o, "files",
			    json_integer((json_int_t)(s->plan.positions * s->plan.n_backdrops *
						      s->plan.stage[PLAN_ALPHA].n_cameras)));
	js = json_dumps(o, JSON_INDENT(2) | JSON_SORT_KEYS);
	json_decref(o);
	if (!js)
		return vt_errf(err, -ENOMEM, "references.json: out of memory");
	snprintf(path, sizeof(path), "%s/references.json", s->scan_dir);
	crash_point("refs.index"); /* a calibration's captures all durable, no index yet */
	rc = af_write(path, js, strlen(js), err);
	free(js);
	if (!rc)
		vt_info("sequencer", "calibration %s: references of plan %s in %s", s->scan_id,
			s->plan.name, s->scan_dir);
	return rc;
}

/*
 * Whether the calibration in s->ref_dir is complete and matches s->plan and
 * s->rig: 0 yes; -VT_EMISSING none (or a file missing), -VT_ECORRUPT the
 * index is damaged, -VT_ECONFIG it belongs to other backdrops, positions,
 * cameras or exposures. The message says what and what to run.
 */
int seq_check_refs(struct sequencer *s, struct vt_err *err)
{
	char path[PATH_MAX + 32];
	json_error_t je;
	json_t *got, *want, *v;
	const char *key;
	int rc = 0;

	snprintf(path, sizeof(path), "%s/references.json", s->ref_dir);
	if (access(path, F_OK))
		return vt_errf(err, -VT_EMISSING,
			       "no reference images for plan %s: run `%s` with the turntable empty",
			       s->plan.name, s->ref_hint);
	if (!(got = json_load_file(path, JSON_REJECT_DUPLICATES, &je)))
		return vt_errf(err, -VT_ECORRUPT,
			       "reference index %s is damaged (line %d: %s): run `%s` again with "
			       "the turntable empty", path, je.line, je.text, s->ref_hint);
	if (!json_is_object(got) ||
	    !json_is_string(json_object_get(got, "format")) ||
	    strcmp(json_string_value(json_object_get(got, "format")), "vitrine-references") ||
	    json_integer_value(json_object_get(got, "version")) != 1) {
		json_decref(got);
		return vt_errf(err, -VT_ECORRUPT,
			       "reference index %s is damaged (not a vitrine-references version 1 "
			       "file): run `%s` again with the turntable empty", path, s->ref_hint);
	}
	want = refs_expected(&s->plan, &s->rig);
	json_object_foreach(want, key, v)
	{
		json_t *g = json_object_get(got, key);
		if (!g) {
			rc = vt_errf(err, -VT_ECORRUPT,
				     "reference index %s is damaged (no \"%s\"): run `%s` again with "
				     "the turntable empty", path, key, s->ref_hint);
			break;
		}
		if (!json_equal(g, v)) {
			char *a = json_dumps(g, JSON_COMPACT), *b = json_dumps(v, JSON_COMPACT);
			rc = vt_errf(err, -VT_ECONFIG,
				     "reference images for plan %s do not match it (%s: calibrated "
				     "%.120s, plan and rig %.120s): run `%s` again with the turntable "
				     "empty", s->plan.name, key, a ? a : "?", b ? b : "?", s->ref_hint);
			free(a);
			free(b);
			break;
		}
	}
	json_decref(want);
	json_decref(got);
	if (rc)
		return rc;
	for (size_t p = 0; p < s->plan.positions; p++)
		for (size_t i = 0; i < s->plan.stage[PLAN_ALPHA].n_cameras; i++)
			for (size_t k = 0; k < s->plan.n_backdrops; k++) {
				snprintf(path, sizeof(path), "%s/p%03zu/c%d/backdrop-%zu-ref.exr",
					 s->ref_dir, p, s->plan.stage[PLAN_ALPHA].camera[i], k);
				if (access(path, R_OK))
					return vt_errf(err, -VT_EMISSING,
						       "reference image %s is missing: run `%s` again "
						       "with the turntable empty", path, s->ref_hint);
			}
	return 0;
}
/* Whether two JSON files hold the same document. */
static bool same_json_file(const char *a, const char *b)
{
	json_t *x = json_load_file(a, 0, NULL), *y = json_load_file(b, 0, NULL);
	bool same = x && y && json_equal(x, y);

	json_decref(x);
	json_decref(y);
	return same;
}

/*
 * An unfinished calibration in s->ref_dir (a journal that has not ended)
 * of the same plan and rig files: resumable, like a scan, rather than
 * taken again from scratch. Its id into id.
 */
bool seq_calib_resumable(struct sequencer *s, const char *plan_path, const char *rig_path,
			    char *id, size_t id_size)
{
	struct spool_scan cal[16];
	char p[PATH_MAX + 32];
	size_t n = spool_list_calibrations(s->cfg.spool_dir, cal, 16);

	for (size_t i = 0; i < n; i++) {
		if (strcmp(cal[i].plan, s->plan.name) || strcmp(cal[i].state, "unfinished"))
			continue;
		sl_path(s->ref_dir, SL_PLAN, p, sizeof(p));
		if (!same_json_file(p, plan_path))
			return false;
		sl_path(s->ref_dir, SL_RIG, p, sizeof(p));
		if (!same_json_file(p, rig_path))
			return false;
		snprintf(id, id_size, "%s", cal[i].id);
		return true;
	}
	return false;
}
