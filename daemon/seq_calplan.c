/* seq_calplan — a calibration plan's rig steps and its solve (seq_calplan.h). */
#include "daemon/seq_calplan.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "daemon/seq_private.h"
#include "daemon/seq_rig.h"
#include "daemon/seq_writer.h"
#include "lib/pngio.h"
#include "workers/calib_lights.h"
#include "workers/calib_set.h"
#include "workers/calib_shots.h"

_Static_assert(CALPLAN_MAX_PLACES == CALLIGHT_MAX_POSITIONS, "the plan's places are the fit's");

extern char **environ;

#define SOLVE_TIMEOUT_MS (3600 * 1000L)

static int add_step(struct calplan *cp, enum calstep_kind kind, int tilt, int k, double tt,
		    const char *where, struct vt_err *err)
{
	if (cp->n >= CALPLAN_MAX_STEPS)
		return vt_errf(err, -VT_ERANGE, "%s: more than %d calibration steps", where,
			       CALPLAN_MAX_STEPS);
	cp->step[cp->n].kind = kind;
	cp->step[cp->n].tilt = tilt;
	cp->step[cp->n].k = k;
	cp->step[cp->n].tt_deg = tt;
	cp->step[cp->n].mon = cp->step[cp->n].a = 0;
	cp->n++;
	return 0;
}

/* A section of one count, {"KEY": lo .. 64}: "response", "flat". */
static int count_section(const json_t *o, const char *where, const char *name, const char *key,
			 long lo, size_t *n, struct vt_err *err)
{
	const char *keys[] = {key, NULL};
	char w2[PATH_MAX + 96];
	long v;
	int rc;

	vtj_where_key(w2, sizeof(w2), where, name);
	if (!json_is_object(o))
		return vt_errf(err, -VT_ECONFIG, "%s: not an object", w2);
	if ((rc = vtj_known_keys(o, keys, w2, err)) || (rc = vtj_int(o, key, lo, 64, &v, w2, err)))
		return rc;
	*n = (size_t)v;
	return 0;
}

/*
 * The optional empty-rig sections: "graycode", "response", "flat" (the pairs'
 * frames carry their own shot tags: seq_calplan.h).
 */
static int load_empty_rig(const json_t *c, const struct rig *rig, struct calplan *cp,
			  const char *where, struct vt_err *err)
{
	static const char *const gkeys[] = {"period_px", "steps", "exposure_us", "bottom_angles", NULL};
	const json_t *g = json_object_get(c, "graycode"), *r = json_object_get(c, "response"),
		     *f = json_object_get(c, "flat");
	char w2[PATH_MAX + 96];
	long v;
	int rc;

	if ((g || r || f) && rig->n_monitors < 2)
		return vt_errf(err, -VT_ECONFIG, "%s: the empty-rig shots need both monitors", where);
	if (g) {
		vtj_where_key(w2, sizeof(w2), where, "graycode");
		if (!json_is_object(g))
			return vt_errf(err, -VT_ECONFIG, "%s: not an object", w2);
		if ((rc = vtj_known_keys(g, gkeys, w2, err)) ||
		    (rc = vtj_int(g, "period_px", 4, 1024, &v, w2, err)))
			return rc;
		cp->period_px = (int)v;
		if ((rc = vtj_int(g, "steps", 3, 32, &v, w2, err)))
			return rc;
		cp->gray_steps = (int)v;
		if ((rc = vtj_num(g, "exposure_us", 1, 1e8, &cp->gray_us, w2, err)) ||
		    (rc = vtj_int(g, "bottom_angles", 0, 36, &v, w2, err)))
			return rc;
		cp->bottom_angles = (size_t)v;
		for (int m = 0; m < 2; m++)
			if ((rc = graycode_plan(rig->mon[m].width_px, rig->mon[m].height_px, cp->period_px,
						cp->gray_steps, &cp->seq[m], err)))
				return vt_err_prefix(err, rc, "%s", w2);
		cp->gray = true;
	}
	if (r && (rc = count_section(r, where, "response", "exposures", 2, &cp->ramp_n, err)))
		return rc;
	if (f && (rc = count_section(f, where, "flat", "pairs", 3, &cp->flat_pairs, err)))
		return rc;
	cp->ramp = r != NULL;
	cp->flat = f != NULL;
	return 0;
}

/* The empty-rig steps, after the pin: Gray codes per angle, then the ramp stack. */
static int add_empty_rig_steps(struct calplan *cp, const char *where, struct vt_err *err)
{
	size_t na = cp->bottom_angles ? cp->bottom_angles : 1;
	int rc = 0;

	for (size_t a = 0; cp->gray && a < na && !rc; a++) {
		double tt = 360.0 * (double)a / (double)na;
		for (int m = 0; m < 2 && !rc; m++) {
			if ((m == RIG_BACK && a) || (m == RIG_BOTTOM && !cp->bottom_angles))
				continue;
			for (size_t i = 0; i < cp->seq[m].n_frames && !rc; i++) {
				if (!(rc = add_step(cp, CALSTEP_GRAY, -1, (int)i, tt, where, err))) {
					cp->step[cp->n - 1].mon = m;
					cp->step[cp->n - 1].a = (int)a;
				}
			}
		}
	}
	for (size_t k = 0; cp->ramp && k < cp->ramp_n && !rc; k++)
		rc = add_step(cp, CALSTEP_RAMP, -1, (int)k, 0, where, err);
	for (size_t k = 0; cp->flat && k < cp->flat_pairs && !rc; k++)
		for (int f = 0; f < 2 && !rc; f++)
			if (!(rc = add_step(cp, CALSTEP_FLAT, -1, (int)k, 0, where, err)))
				cp->step[cp->n - 1].a = f;
	return rc;
}

/*
 * "ball": the mirror ball's places and the arc angles (seq_calplan.h). Too few
 * places, or too short a path between them, is refused here, naming the
 * numbers, not left to the solve after the captures.
 */
static int load_ball(const json_t *b, const struct rig *rig, struct calplan *cp,
		     const char *where, struct vt_err *err)
{
	static const char *const keys[] = {"radius_mm", "places_mm", "arcs_deg", "exposure_us", NULL};
	char w2[PATH_MAX + 96];
	json_t *pl, *ar;
	int rc;

	vtj_where_key(w2, sizeof(w2), where, "ball");
	if (!json_is_object(b))
		return vt_errf(err, -VT_ECONFIG, "%s: not an object", w2);
	if ((rc = vtj_known_keys(b, keys, w2, err)) ||
	    (rc = vtj_num(b, "radius_mm", 5, 300, &cp->ball_r, w2, err)) ||
	    (rc = vtj_num(b, "exposure_us", 1, 1e8, &cp->ball_us, w2, err)) ||
	    (rc = vtj_arr(b, "places_mm", &pl, w2, err)) || (rc = vtj_arr(b, "arcs_deg", &ar, w2, err)))
		return rc;
	if (!rig->n_lights)
		return vt_errf(err, -VT_ECONFIG, "%s: the rig has no lights to find", w2);
	if (json_array_size(pl) < CALLIGHT_MIN_POSITIONS || json_array_size(pl) > CALPLAN_MAX_PLACES)
		return vt_errf(err, -VT_ECONFIG,
			       "%s.places_mm: %zu mirror-ball places; the light fit needs %d to %d "
			       "(from one place the ball shows the lights' directions, not their "
			       "distances)",
			       w2, json_array_size(pl), CALLIGHT_MIN_POSITIONS, CALPLAN_MAX_PLACES);
	double path = 0;
	for (size_t i = 0; i < json_array_size(pl); i++) {
		const json_t *e = json_array_get(pl, i);
		const json_t *x = json_array_get(e, 0), *y = json_array_get(e, 1);
		if (!json_is_array(e) || json_array_size(e) != 2 || !json_is_number(x) ||
		    !json_is_number(y) || fabs(json_number_value(x)) > 1000 ||
		    fabs(json_number_value(y)) > 1000)
			return vt_errf(err, -VT_ECONFIG,
				       "%s.places_mm[%zu]: not [x, y] mm on the turntable (|x|, |y| <= 1000)",
				       w2, i);
		cp->place[i][0] = json_number_value(x);
		cp->place[i][1] = json_number_value(y);
		if (i)
			path += hypot(cp->place[i][0] - cp->place[i - 1][0],
				      cp->place[i][1] - cp->place[i - 1][1]);
	}
	cp->n_places = json_array_size(pl);
	if (path < CALLIGHT_MIN_PATH_MM)
		return vt_errf(err, -VT_ECONFIG,
			       "%s.places_mm: the %zu places are %.0f mm apart in total (each to the "
			       "next); the light fit needs at least %.0f mm",
			       w2, cp->n_places, path, CALLIGHT_MIN_PATH_MM);
	if (!json_array_size(ar) || json_array_size(ar) > CALPLAN_MAX_ARCS)
		return vt_errf(err, -VT_ECONFIG, "%s.arcs_deg: 1 to %d light-arc angles", w2,
			       CALPLAN_MAX_ARCS);
	for (size_t i = 0; i < json_array_size(ar); i++) {
		const json_t *e = json_array_get(ar, i);
		if (!json_is_number(e) || fabs(json_number_value(e)) > 360)
			return vt_errf(err, -VT_ECONFIG, "%s.arcs_deg[%zu]: an angle in [-360, 360]", w2, i);
		cp->arc_deg[i] = json_number_value(e);
	}
	cp->n_arcs = json_array_size(ar);
	cp->ball = true;
	return 0;
}

/*
 * The ball's steps: per place its operator step, then per arc angle each light
 * alone; the arc angles there and back on alternate places (no turn back over
 * the whole arc between two places: 53 s at real time for the demo's 240 deg).
 */
static int add_ball_steps(struct calplan *cp, const struct rig *rig, const char *where,
			  struct vt_err *err)
{
	int rc = 0;

	for (size_t p = 0; cp->ball && p < cp->n_places && !rc; p++) {
		rc = add_step(cp, CALSTEP_BALLPOS, -1, (int)p, 0, where, err);
		for (size_t j = 0; j < cp->n_arcs && !rc; j++) {
			size_t a = p % 2 ? cp->n_arcs - 1 - j : j;
			for (size_t l = 0; l < rig->n_lights && !rc; l++)
				if (!(rc = add_step(cp, CALSTEP_BALL, -1, (int)p, 0, where, err))) {
					cp->step[cp->n - 1].a = (int)a;
					cp->step[cp->n - 1].mon = (int)l;
				}
		}
	}
	return rc;
}

int seq_calplan_load(const char *plan_path, const struct rig *rig, struct calplan *cp,
		     struct vt_err *err)
{
	static const char *const keys[] = {"cameras", "board", "pin",     "graycode", "response",
					   "flat",    "ball",  "solve",   "comment",  NULL};
	static const char *const bkeys[] = {"squares_x", "squares_y", "square_mm", "marker_mm",
					    "dictionary", "tilts_deg", "steps", "max_step_deg",
					    "exposure_us", NULL};
	static const char *const pkeys[] = {"squares_x", "squares_y", "square_px", "marker_px",
					    "dictionary", "shots", "exposure_us", NULL};
	char where[PATH_MAX + 64], w2[PATH_MAX + 96];
	json_t *doc, *c, *b, *p, *a;
	long v;
	int rc;

	memset(cp, 0, sizeof(*cp));
	if ((rc = vtj_load(plan_path, &doc, err)))
		return rc;
	if (!(c = json_object_get(doc, "calibration"))) {
		json_decref(doc);
		return 0;
	}
	vtj_where_key(where, sizeof(where), plan_path, "calibration");
	cp->enabled = true;
	if (!json_is_object(c)) {
		rc = vt_errf(err, -VT_ECONFIG, "%s: not an object", where);
		goto out;
	}
	if ((rc = vtj_known_keys(c, keys, where, err)) ||
	    (rc = vtj_bool_opt(c, "solve", true, &cp->solve, where, err)) ||
	    (rc = vtj_arr(c, "cameras", &a, where, err)) ||
	    (rc = vtj_obj(c, "board", &b, where, err)) || (rc = vtj_obj(c, "pin", &p, where, err)))
		goto out;
	if (!json_array_size(a) || json_array_size(a) > rig->n_cameras) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.cameras: 1 to %zu camera indices", where,
			     rig->n_cameras);
		goto out;
	}
	for (size_t i = 0; i < json_array_size(a); i++) {
		json_t *e = json_array_get(a, i);
		if (!json_is_integer(e) || json_integer_value(e) < 0 ||
		    (size_t)json_integer_value(e) >= rig->n_cameras) {
			rc = vt_errf(err, -VT_ECONFIG, "%s.cameras[%zu]: not a camera of the rig (0..%zu)",
				     where, i, rig->n_cameras - 1);
			goto out;
		}
		cp->camera[cp->n_cameras++] = (int)json_integer_value(e);
	}
	vtj_where_key(w2, sizeof(w2), where, "board");
	if ((rc = vtj_known_keys(b, bkeys, w2, err)) || (rc = calib_set_board(b, "mm", &cp->board, w2, err)) ||
	    (rc = vtj_int(b, "steps", 1, 360, &v, w2, err)))
		goto out;
	cp->steps = (size_t)v;
	if ((rc = vtj_num_opt(b, "max_step_deg", 0, 180, 0, &cp->max_step_deg, w2, err)) ||
	    (rc = vtj_num(b, "exposure_us", 1, 1e8, &cp->board_us, w2, err)) ||
	    (rc = vtj_arr(b, "tilts_deg", &a, w2, err)))
		goto out;
	if (!json_array_size(a) || json_array_size(a) > CALPLAN_MAX_TILTS) {
		rc = vt_errf(err, -VT_ECONFIG, "%s.tilts_deg: 1 to %d tilts", w2, CALPLAN_MAX_TILTS);
		goto out;
	}
	for (size_t i = 0; i < json_array_size(a); i++) {
		json_t *e = json_array_get(a, i);
		if (!json_is_number(e) || !(json_number_value(e) > 0) || json_number_value(e) > 90) {
			rc = vt_errf(err, -VT_ECONFIG, "%s.tilts_deg[%zu]: a tilt in (0, 90] degrees", w2, i);
			goto out;
		}
		cp->tilt_deg[cp->n_tilts++] = json_number_value(e);
	}
	vtj_where_key(w2, sizeof(w2), where, "pin");
	if ((rc = vtj_known_keys(p, pkeys, w2, err)) || (rc = calib_set_board(p, "px", &cp->pin, w2, err)) ||
	    (rc = vtj_int(p, "shots", 1, 360, &v, w2, err)) ||
	    (rc = vtj_num(p, "exposure_us", 1, 1e8, &cp->pin_us, w2, err)))
		goto out;
	cp->pin_shots = (size_t)v;
	if (rig->n_monitors <= RIG_BOTTOM) {
		rc = vt_errf(err, -VT_ECONFIG, "%s: the rig has no bottom monitor for the pin", where);
		goto out;
	}
	/* the steps, in the order the operator meets them */
	for (size_t t = 0; t < cp->n_tilts && !rc; t++) {
		rc = add_step(cp, CALSTEP_WEDGE, (int)t, 0, 0, where, err);
		for (size_t k = 0; k < cp->steps && !rc; k++) {
			double tt = 360.0 * (double)k / (double)cp->steps;
			if (cp->max_step_deg > 0 && fmin(tt, 360 - tt) > cp->max_step_deg + 1e-9)
				continue;
			rc = add_step(cp, CALSTEP_BOARD, (int)t, (int)k, tt, where, err);
		}
	}
	if (!rc && json_object_get(c, "ball") &&
	    !(rc = load_ball(json_object_get(c, "ball"), rig, cp, where, err)))
		rc = add_ball_steps(cp, rig, where, err);
	if (!rc)
		rc = add_step(cp, CALSTEP_CLEAR, -1, 0, 0, where, err);
	for (size_t k = 0; k < cp->pin_shots && !rc; k++)
		rc = add_step(cp, CALSTEP_PIN, -1, (int)k, 360.0 * (double)k / (double)cp->pin_shots,
			      where, err);
	if (!rc && !(rc = load_empty_rig(c, rig, cp, where, err)))
		rc = add_empty_rig_steps(cp, where, err);
out:
	json_decref(doc);
	return rc;
}

void seq_calplan_replay(struct sequencer *s, const json_t *note)
{
	const char *what = json_string_value(json_object_get(note, "calib"));
	json_t *st = json_object_get(note, "step");

	if (!what)
		return;
	if (!strcmp(what, "solved")) {
		s->cal_solved = true;
		return;
	}
	if ((!strcmp(what, "confirmed") || !strcmp(what, "captured")) && json_is_integer(st) &&
	    json_integer_value(st) >= 0 && (size_t)json_integer_value(st) < s->cal.n)
		s->cal_done[json_integer_value(st)] = 1;
}

static int note(struct sequencer *s, json_t *o, struct vt_err *err)
{
	char *js = o ? json_dumps(o, JSON_COMPACT) : NULL;
	int rc = js ? jr_append(s->jr, JR_NOTE, js, strlen(js), true, err)
		    : vt_errf(err, -ENOMEM, "journal: out of memory");

	free(js);
	json_decref(o);
	return rc;
}

static void set_dir(const struct sequencer *s, char *buf, size_t size)
{
	snprintf(buf, size, "%s/set", s->scan_dir);
}

static void image_name(const struct calstep *st, int cam, char *buf, size_t size)
{
	if (st->kind == CALSTEP_GRAY)
		calib_shots_gray_file(buf, size, cam, st->mon, (size_t)st->a, (size_t)st->k);
	else if (st->kind == CALSTEP_RAMP)
		calib_shots_stack_file(buf, size, cam, 0, (size_t)st->k, 0);
	else if (st->kind == CALSTEP_FLAT)
		calib_shots_stack_file(buf, size, cam, 1, (size_t)st->k, (size_t)st->a);
	else if (st->kind == CALSTEP_PIN)
		snprintf(buf, size, "pin-s%03d-c%d.png", st->k, cam);
	else if (st->kind == CALSTEP_BALL) /* calib-set's names */
		snprintf(buf, size, "c%d-ball-p%d-a%02d-l%d.png", cam, st->k, st->a, st->mon);
	else
		snprintf(buf, size, "board-t%d-s%03d-c%d.png", st->tilt, st->k, cam);
}

/* The pin picture the bottom monitor shows, and where its board origin sits. */
static int pin_picture(struct sequencer *s, const char *path, double *u0, double *v0,
		       struct vt_err *err)
{
	const struct rig_monitor *mon = &s->rig.mon[RIG_BOTTOM];
	struct vt_image board = {0}, pic = {0};
	const struct rig_monitor *m0 = &s->rig.mon[RIG_BOTTOM];
	/* the quiet zone round the board: half a square, less if the monitor is tight */
	double fit = fmin(((double)m0->width_px - s->cal.pin.squares_x * s->cal.pin.square) / 2,
			  ((double)m0->height_px - s->cal.pin.squares_y * s->cal.pin.square) / 2);
	int margin = (int)fmax(0, fmin(floor(fit), lround(s->cal.pin.square / 2))), rc;

	if ((rc = calib_board_draw(&s->cal.pin, 1, margin, &board, err)))
		return vt_err_prefix(err, rc, "pin picture");
	if (board.width > mon->width_px || board.height > mon->height_px) {
		rc = vt_errf(err, -VT_ECONFIG, "pin picture: %zux%zu does not fit the %zux%zu bottom "
			     "monitor", board.width, board.height, mon->width_px, mon->height_px);
		goto out;
	}
	size_t ou = (mon->width_px - board.width) / 2, ov = (mon->height_px - board.height) / 2;
	*u0 = (double)ou + margin;
	*v0 = (double)ov + margin;
	if (!path)
		goto out;
	if ((rc = img_alloc(&pic, mon->width_px, mon->height_px, 1, err)))
		goto out;
	/* the monitor's black is not zero light: 1 % of full, as the simulator's felt */
	for (size_t i = 0; i < img_count(&pic); i++)
		pic.data[i] = 0.01f;
	for (size_t y = 0; y < board.height; y++)
		for (size_t x = 0; x < board.width; x++)
			*img_px(&pic, ou + x, ov + y) = 0.01f + 0.99f * *img_px(&board, x, y);
	rc = pngio_write16(path, &pic, err);
out:
	img_free(&board);
	img_free(&pic);
	return rc;
}

/*
 * The exposure (ms) camera cam applied for ms, read back from it: a ramp's or
 * flat pair's frame is exposed that long, not as long as asked (the simulated
 * cameras truncate to whole µs: through scannerd the read noise came out
 * +5.2..5.7 % with the asked times, +2.5..3.3 % with the applied ones). The
 * same camera gives the same answer, so set.json is the same bytes on a
 * resume; a camera away keeps the asked time, named.
 */
static double applied_ms(struct sequencer *s, int cam, double ms)
{
	struct vt_err e = { "" };
	double us;

	if (!s->cam[cam] || cam_applied_exposure(s->cam[cam], ms * 1000, &us, &e)) {
		vt_warn("sequencer", "calibration %s: camera %d: the exposure it applies for %g ms "
			"is not known (%s); set.json has the time asked", s->scan_id, cam, ms,
			e.msg[0] ? e.msg : "not open");
		return ms;
	}
	return us / 1000;
}

/* set.json's graycode and response sections, as calib_session writes them. */
static int add_empty_rig_sections(struct sequencer *s, json_t *doc, struct vt_err *err)
{
	const struct calplan *cp = &s->cal;
	size_t na = cp->bottom_angles ? cp->bottom_angles : 1;
	char file[64];
	json_t *specs, *p;
	int rc = 0;

	if (cp->gray) {
		p = json_pack("{s:i, s:i}", "period_px", cp->period_px, "steps", cp->gray_steps);
		rc = calib_set_section(doc, "graycode", p, err);
		json_decref(p);
	}
	for (size_t c = 0; cp->gray && c < cp->n_cameras && !rc; c++) {
		int cam = cp->camera[c];
		for (size_t a = 0; a < na && !rc; a++)
			for (int m = 0; m < 2 && !rc; m++) {
				if ((m == RIG_BACK && a) || (m == RIG_BOTTOM && !cp->bottom_angles))
					continue;
				json_t *files = json_array();
				for (size_t i = 0; i < cp->seq[m].n_frames; i++) {
					calib_shots_gray_file(file, sizeof(file), cam, m, a, i);
					json_array_append_new(files, json_string(file));
				}
				rc = calib_set_shot(doc, "graycode",
						    json_pack("{s:i, s:i, s:f, s:f, s:f, s:o}", "camera", cam,
							      "monitor", m, "turntable_deg",
							      360.0 * (double)a / (double)na, "exposure_ms",
							      cp->gray_us / 1000, "white",
							      (double)((1u << s->rig.cam[cam].bits) - 1), "files",
							      files),
						    err);
			}
	}
	if (cp->ramp && !rc) {
		struct pattern pat[2];
		size_t n = cp->ramp_n;
		if ((rc = calib_shots_patterns(&s->rig, 0, pat, &specs, err)))
			return rc;
		p = json_pack("{s:o}", "patterns", specs);
		rc = calib_set_section(doc, "response", p, err);
		json_decref(p);
		for (size_t c = 0; c < cp->n_cameras && !rc; c++) {
			int cam = cp->camera[c];
			json_t *t = json_array(), *files = json_array();
			for (size_t k = 0; k < n; k++) {
				calib_shots_stack_file(file, sizeof(file), cam, 0, k, 0);
				double ms = applied_ms(s, cam, calib_shots_ramp_ms(k, n));
				json_array_append_new(t, json_real(ms));
				json_array_append_new(files, json_string(file));
			}
			json_t *shot = json_pack("{s:i, s:f, s:f, s:o, s:o}", "camera", cam,
						 "turntable_deg", 0.0, "white",
						 (double)((1u << s->rig.cam[cam].bits) - 1),
						 "exposure_ms", t, "files", files);
			double step = s->cam[cam] ? cam_dn_step(s->cam[cam]) : 1;
			if (shot && step > 1) /* the response's hat weights end at the codes */
				json_object_set_new(shot, "dn_step", json_real(step));
			rc = calib_set_shot(doc, "response", shot, err);
		}
	}
	if (cp->flat && !rc) {
		struct pattern pat[2];
		if ((rc = calib_shots_patterns(&s->rig, 1, pat, &specs, err)))
			return rc;
		p = json_pack("{s:o}", "patterns", specs);
		rc = calib_set_section(doc, "flat", p, err);
		json_decref(p);
		for (size_t c = 0; c < cp->n_cameras && !rc; c++)
			rc = calib_shots_flat_entries(doc, cp->camera[c],
						      (double)((1u << s->rig.cam[cp->camera[c]].bits) - 1),
						      s->cam[cp->camera[c]] ? cam_dn_step(s->cam[cp->camera[c]]) : 1,
						      cp->flat_pairs, err);
		/* each pair at the exposure its camera applied */
		json_t *shots = json_object_get(json_object_get(doc, "flat"), "shots"), *shot;
		size_t i;
		json_array_foreach(shots, i, shot) {
			json_t *t = json_object_get(shot, "exposure_ms");
			int cam = (int)json_integer_value(json_object_get(shot, "camera"));
			if (!rc && json_is_number(t) && cam >= 0 && (size_t)cam < s->rig.n_cameras) {
				double ms = applied_ms(s, cam, json_number_value(t));
				json_object_set_new(shot, "exposure_ms", json_real(ms));
			}
		}
	}
	return rc;
}

/* set.json's ball section, as calib_session writes it, with the places (seq_calplan.h). */
static int add_ball_section(struct sequencer *s, json_t *doc, struct vt_err *err)
{
	const struct calplan *cp = &s->cal;
	json_t *pos = json_array(), *places = json_array(), *p;
	char file[64];
	int rc;

	if (!cp->ball) {
		json_decref(pos);
		json_decref(places);
		return 0;
	}
	for (size_t k = 0; k < cp->n_places; k++) {
		json_array_append_new(pos, json_real(0));
		json_array_append_new(places, json_pack("[f, f, f]", cp->place[k][0], cp->place[k][1],
							cp->ball_r));
	}
	p = json_pack("{s:f, s:[f, f, f], s:o, s:o}", "radius_mm", cp->ball_r, "center_mm",
		      cp->place[0][0], cp->place[0][1], cp->ball_r, "positions_deg", pos, "places_mm",
		      places);
	rc = calib_set_section(doc, "ball", p, err);
	json_decref(p);
	for (size_t i = 0; i < cp->n && !rc; i++) {
		const struct calstep *st = &cp->step[i];
		if (st->kind != CALSTEP_BALL)
			continue;
		for (size_t c = 0; c < cp->n_cameras && !rc; c++) {
			int cam = cp->camera[c];
			image_name(st, cam, file, sizeof(file));
			rc = calib_set_shot(doc, "ball",
					    json_pack("{s:i, s:i, s:i, s:f, s:f, s:f, s:s}", "camera", cam,
						      "position", st->k, "light", st->mon, "arc_deg",
						      cp->arc_deg[st->a], "exposure_ms", cp->ball_us / 1000,
						      "white", (double)((1u << s->rig.cam[cam].bits) - 1),
						      "file", file),
					    err);
		}
	}
	return rc;
}

/* SET/set.json: every capture of the plan, in step order (the same bytes on a resume). */
static int write_set_json(struct sequencer *s, struct vt_err *err)
{
	struct calib_cameras_setup setup;
	char dir[PATH_MAX], file[64];
	json_t *doc, *imgs;
	int rc;

	memset(&setup, 0, sizeof(setup));
	setup.board = s->cal.board;
	setup.pin = s->cal.pin;
	setup.n_tilts = s->cal.n_tilts;
	if ((rc = pin_picture(s, NULL, &setup.pin_u0, &setup.pin_v0, err)))
		return rc;
	if (!(doc = calib_set_new(&setup)))
		return vt_errf(err, -ENOMEM, "set.json: out of memory");
	imgs = json_object_get(doc, "images");
	for (size_t i = 0; i < s->cal.n; i++) {
		const struct calstep *st = &s->cal.step[i];
		if (st->kind != CALSTEP_BOARD && st->kind != CALSTEP_PIN)
			continue;
		for (size_t c = 0; c < s->cal.n_cameras; c++) {
			int cam = s->cal.camera[c];
			image_name(st, cam, file, sizeof(file));
			json_array_append_new(
				imgs, json_pack("{s:i, s:i, s:f, s:f, s:s}", "camera", cam, "tilt",
						st->kind == CALSTEP_PIN ? -1 : st->tilt, "turntable_deg",
						st->tt_deg, "white",
						(double)((1u << s->rig.cam[cam].bits) - 1), "file", file));
		}
	}
	set_dir(s, dir, sizeof(dir));
	if (!(rc = add_empty_rig_sections(s, doc, err)) && !(rc = add_ball_section(s, doc, err)))
		rc = calib_set_finish(doc, dir, err);
	json_decref(doc);
	return rc;
}

/* An operator step: pause with its prompt until the operator resumes. */
static int operator_step(struct sequencer *s, size_t i, struct vt_err *err)
{
	const struct calstep *st = &s->cal.step[i];
	char prompt[256];
	json_t *op;
	int rc;

	if (st->kind == CALSTEP_WEDGE)
		snprintf(prompt, sizeof(prompt),
			 "operator step: set the wedge to tilt %d of %zu (%.4g deg) with the ChArUco "
			 "board on it, face towards the cameras; then `scanctl resume`",
			 st->tilt + 1, s->cal.n_tilts, s->cal.tilt_deg[st->tilt]);
	else if (st->kind == CALSTEP_BALLPOS)
		snprintf(prompt, sizeof(prompt),
			 "operator step: %splace the mirror ball (radius %.4g mm) at position %d of "
			 "%zu (%.4g, %.4g mm on the turntable at 0 deg); then `scanctl resume`",
			 st->k ? "" : "remove the board and the wedge; ", s->cal.ball_r, st->k + 1,
			 s->cal.n_places, s->cal.place[st->k][0], s->cal.place[st->k][1]);
	else
		snprintf(prompt, sizeof(prompt),
			 "operator step: remove the %s (the turntable must be empty "
			 "for the bottom-monitor pin and the alpha references); then `scanctl resume`",
			 s->cal.ball ? "mirror ball" : "board and the wedge");
	op = json_pack("{s:i, s:s, s:s}", "index", (int)i, "action",
		       st->kind == CALSTEP_WEDGE     ? "wedge"
		       : st->kind == CALSTEP_BALLPOS ? "ball"
						     : "clear",
		       "prompt", prompt);
	if (st->kind == CALSTEP_BALLPOS) {
		/* where the ball goes (the simulated operator tells the simulator) */
		json_object_set_new(op, "position", json_integer(st->k));
		json_object_set_new(op, "center_mm",
				    json_pack("[f, f, f]", s->cal.place[st->k][0], s->cal.place[st->k][1],
					      s->cal.ball_r));
		json_object_set_new(op, "radius_mm", json_real(s->cal.ball_r));
	}
	if (st->kind == CALSTEP_WEDGE) {
		json_object_set_new(op, "tilt", json_integer(st->tilt));
		json_object_set_new(op, "tilt_deg", json_real(s->cal.tilt_deg[st->tilt]));
		/* which print goes on the wedge */
		json_object_set_new(op, "board",
				    json_pack("{s:i, s:i, s:f, s:f, s:i}", "squares_x",
					      s->cal.board.squares_x, "squares_y",
					      s->cal.board.squares_y, "square_mm", s->cal.board.square,
					      "marker_mm", s->cal.board.marker, "dictionary",
					      s->cal.board.dictionary));
	}
	if ((rc = note(s, json_pack("{s:s, s:i, s:s}", "calib", "operator", "step", (int)i,
				    "prompt", prompt), err)))
		return rc;
	pthread_mutex_lock(&s->mu);
	json_decref(s->operator_step);
	s->operator_step = op;
	s->want_pause = true;
	snprintf(s->pause_why, sizeof(s->pause_why), "%s", prompt);
	pthread_mutex_unlock(&s->mu);
	vt_info("sequencer", "calibration %s: %s", s->scan_id, prompt);
	rc = seq_checkpoint(s);
	pthread_mutex_lock(&s->mu);
	json_decref(s->operator_step);
	s->operator_step = NULL;
	pthread_mutex_unlock(&s->mu);
	if (rc)
		return rc;
	return note(s, json_pack("{s:s, s:i}", "calib", "confirmed", "step", (int)i), err);
}

/* A capture step's exposure (us). */
static double step_us(const struct calplan *cp, const struct calstep *st)
{
	switch (st->kind) {
	case CALSTEP_PIN: return cp->pin_us;
	case CALSTEP_GRAY: return cp->gray_us;
	case CALSTEP_RAMP: return 1000 * calib_shots_ramp_ms((size_t)st->k, cp->ramp_n);
	case CALSTEP_FLAT: return 1000 * calib_shots_flat_ms((size_t)st->k, cp->flat_pairs);
	case CALSTEP_BALL: return cp->ball_us;
	default: return cp->board_us;
	}
}

/* What both monitors show for an empty-rig step (the other monitor black for a Gray frame). */
static int show_empty_rig(struct sequencer *s, const struct calstep *st, struct vt_err *err)
{
	struct pattern pat[2];
	json_t *specs = NULL;
	int rc = 0;

	memset(pat, 0, sizeof(pat));
	if (st->kind == CALSTEP_GRAY) {
		pat[!st->mon].kind = PAT_BLACK;
		rc = graycode_pattern(&s->cal.seq[st->mon], (size_t)st->k, &pat[st->mon], err);
	} else {
		rc = calib_shots_patterns(&s->rig, st->kind == CALSTEP_FLAT, pat, &specs, err);
		json_decref(specs);
	}
	for (int m = 0; m < 2 && !rc; m++)
		rc = seq_show(s, m, &pat[m]);
	return rc;
}

/* A capture step: every camera, one exposure, one 16-bit PNG each. */
static int capture_step(struct sequencer *s, size_t i, struct vt_err *err)
{
	const struct calstep *st = &s->cal.step[i];
	struct vt_image fr[RIG_MAX_CAMERAS];
	char dir[PATH_MAX], path[PATH_MAX + 80], file[64];
	int rc;

	memset(fr, 0, sizeof(fr));
	if ((rc = seq_move_object(s, st->tt_deg)))
		return rc;
	/* the mirror ball: one light alone at the step's arc angle; else the lamps off and
	 * the arc parked at 0, where homing leaves it: a step re-shot after a restart sees
	 * the rig as it was (the simulator's noise keys on the arc angle too) */
	if (s->cal.ball &&
	    (rc = seq_move_arc(s, st->kind == CALSTEP_BALL ? s->cal.arc_deg[st->a] : 0)))
		return rc;
	if ((rc = seq_set_lights(s, st->kind == CALSTEP_BALL ? st->mon : -1)))
		return rc;
	bd_wait_visible(s->bd);
	if (st->kind == CALSTEP_BALL)
		seq_sleep_until_ns(s->lamp_ready_ns);
	rc = seq_capture_frames(s, s->cal.camera, s->cal.n_cameras, step_us(&s->cal, st), fr);
	if (rc)
		goto out;
	set_dir(s, dir, sizeof(dir));
	for (size_t c = 0; c < s->cal.n_cameras && !rc; c++) {
		struct vt_image g = {0};
		int cam = s->cal.camera[c];
		if ((rc = img_alloc(&g, fr[c].width, fr[c].height, 1, err)))
			break;
		/* the camera's DN (mono frames come replicated in 3 channels), over 65535; a
		 * flat frame one channel, the green (as calib-set's): a mean of three would
		 * divide the temporal variance the noise fit measures */
		bool one = st->kind == CALSTEP_FLAT && fr[c].channels >= 3;
		for (size_t p = 0; p < fr[c].width * fr[c].height; p++) {
			const float *v = fr[c].data + p * fr[c].channels;
			double m = one                  ? v[1]
				   : fr[c].channels >= 3 ? ((double)v[0] + v[1] + v[2]) / 3
							 : v[0];
			g.data[p] = (float)(round(m) / 65535.0);
		}
		image_name(st, cam, file, sizeof(file));
		snprintf(path, sizeof(path), "%s/%s", dir, file);
		rc = pngio_write16(path, &g, err);
		img_free(&g);
	}
	if (!rc && !(rc = af_sync_dir(path, err))) {
		crash_point("calib.capture"); /* a step's images durable, not yet journalled */
		rc = note(s, json_pack("{s:s, s:i}", "calib", "captured", "step", (int)i), err);
	}
	if (!rc) {
		pthread_mutex_lock(&s->mu);
		s->images_captured += s->cal.n_cameras;
		pthread_mutex_unlock(&s->mu);
	}
out:
	for (size_t c = 0; c < RIG_MAX_CAMERAS; c++)
		img_free(&fr[c]);
	return rc;
}

int seq_calplan_run(struct sequencer *s, const char **why)
{
	struct vt_err err = {""};
	char dir[PATH_MAX], pic[PATH_MAX + 32];
	struct pattern black, pin;
	double u0, v0;
	int rc = 0;

	*why = NULL;
	if (!s->cal.enabled)
		return 0;
	set_dir(s, dir, sizeof(dir));
	snprintf(pic, sizeof(pic), "%s/pin-picture.png", dir);
	memset(&black, 0, sizeof(black));
	black.kind = PAT_BLACK;
	memset(&pin, 0, sizeof(pin));
	pin.kind = PAT_IMAGE;
	if (strlen(pic) >= sizeof(pin.file)) {
		*why = "the calibration folder's path is too long for the pin picture";
		return -ENAMETOOLONG;
	}
	snprintf(pin.file, sizeof(pin.file), "%s", pic);
	if ((rc = af_mkdirs(dir, &err)) || (rc = pin_picture(s, pic, &u0, &v0, &err))) {
		vt_error("sequencer", "calibration %s: %s", s->scan_id, err.msg);
		*why = "cannot write the calibration set's folder";
		return rc;
	}
	if ((rc = seq_set_lights(s, -1)) || (rc = seq_show(s, RIG_BACK, &black)))
		return rc == -ECANCELED ? rc : (*why = "the rig did not answer", rc);
	bool pin_shown = false, bottom_black = false;
	for (size_t i = 0; i < s->cal.n; i++) {
		const struct calstep *st = &s->cal.step[i];
		if ((rc = seq_checkpoint(s)))
			return rc;
		pthread_mutex_lock(&s->mu);
		s->cal_step = i;
		snprintf(s->step, sizeof(s->step), "calibration");
		snprintf(s->substep, sizeof(s->substep), "%s %zu/%zu",
			 st->kind == CALSTEP_BOARD  ? "board"
			 : st->kind == CALSTEP_PIN  ? "pin"
			 : st->kind == CALSTEP_GRAY ? "graycode"
			 : st->kind == CALSTEP_RAMP ? "ramp"
			 : st->kind == CALSTEP_FLAT ? "flat"
			 : st->kind == CALSTEP_BALL ? "ball"
						    : "operator",
			 i + 1, s->cal.n);
		pthread_mutex_unlock(&s->mu);
		seq_progress(s, false);
		if (s->cal_done[i])
			continue;
		if (st->kind == CALSTEP_PIN && !pin_shown) {
			if ((rc = seq_show(s, RIG_BOTTOM, &pin)))
				return rc == -ECANCELED ? rc : (*why = "the backdrop did not answer", rc);
			pin_shown = true;
		} else if ((st->kind == CALSTEP_BOARD || st->kind == CALSTEP_BALL) && !bottom_black) {
			if ((rc = seq_show(s, RIG_BOTTOM, &black)))
				return rc == -ECANCELED ? rc : (*why = "the backdrop did not answer", rc);
			bottom_black = true;
		}
		/* a flat frame's own shot tag (seq_calplan.h); none for every other capture */
		bd_set_shot(s->bd, st->kind == CALSTEP_FLAT
					   ? ((uint64_t)(st->k + 1) << 1 | (uint64_t)st->a)
					   : 0);
		if ((st->kind == CALSTEP_GRAY || st->kind == CALSTEP_RAMP || st->kind == CALSTEP_FLAT) &&
		    (rc = show_empty_rig(s, st, &err))) {
			if (rc == -ECANCELED)
				return rc;
			vt_error("sequencer", "calibration %s: step %zu: %s", s->scan_id, i, err.msg);
			return *why = "the backdrop did not answer", rc;
		}
		bool op = st->kind == CALSTEP_WEDGE || st->kind == CALSTEP_CLEAR ||
			  st->kind == CALSTEP_BALLPOS;
		if (op)
			rc = operator_step(s, i, &err);
		else
			rc = capture_step(s, i, &err);
		if (rc == -ECANCELED)
			return rc;
		if (rc) {
			vt_error("sequencer", "calibration %s: step %zu: %s", s->scan_id, i, err.msg);
			*why = op ? "cannot journal an operator step"
				       : "a calibration capture failed";
			return rc;
		}
		s->cal_done[i] = 1;
		pthread_mutex_lock(&s->mu);
		s->cal_steps_done++;
		pthread_mutex_unlock(&s->mu);
	}
	bd_set_shot(s->bd, 0);
	if ((rc = seq_set_lights(s, -1)) || (s->cal.ball && (rc = seq_move_arc(s, 0))) ||
	    (rc = seq_show(s, RIG_BOTTOM, &black)) ||
	    (rc = seq_show(s, RIG_BACK, &black)))
		return rc == -ECANCELED ? rc : (*why = "the backdrop did not answer", rc);
	if ((rc = write_set_json(s, &err))) {
		vt_error("sequencer", "calibration %s: %s", s->scan_id, err.msg);
		*why = "cannot write the calibration set's set.json";
	}
	return rc;
}

/* Where scanfit is: next to this scannerd. */
static void scanfit_path(char *buf, size_t size)
{
	char self[PATH_MAX];
	ssize_t n = readlink("/proc/self/exe", self, sizeof(self) - 1);
	char *slash;

	if (n <= 0) {
		snprintf(buf, size, "scanfit");
		return;
	}
	self[n] = 0;
	slash = strrchr(self, '/');
	if (slash)
		*slash = 0;
	snprintf(buf, size, "%s/scanfit", self);
}

int seq_calplan_solve(struct sequencer *s, struct vt_err *err)
{
	char set[PATH_MAX], out[PATH_MAX + 16], rig[PATH_MAX + 16], exe[PATH_MAX + 16];
	char log[PATH_MAX + 32], result[PATH_MAX + 32], threads[16];
	posix_spawn_file_actions_t fa;
	pid_t pid;
	int fd, rc, status = -1;
	bool exited = false;

	if (!s->cal.enabled || !s->cal.solve || s->cal_solved)
		return 0;
	set_dir(s, set, sizeof(set));
	snprintf(out, sizeof(out), "%s/solved", s->scan_dir);
	sl_path(s->scan_dir, SL_RIG, rig, sizeof(rig));
	snprintf(log, sizeof(log), "%s/scanfit.log", out);
	snprintf(result, sizeof(result), "%s/rig.json", out);
	scanfit_path(exe, sizeof(exe));
	/* every core: the solve is the same bytes at any thread count (calib_ba.cpp's covariance) */
	snprintf(threads, sizeof(threads), "0");
	if ((rc = af_mkdirs(out, err)))
		return rc;
	unlink(result); /* success is a fresh rig.json (the daemon's loop may reap the child) */
	pthread_mutex_lock(&s->mu);
	snprintf(s->step, sizeof(s->step), "calibration");
	snprintf(s->substep, sizeof(s->substep), "solve");
	pthread_mutex_unlock(&s->mu);
	seq_progress(s, true);
	if ((fd = open(log, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644)) < 0)
		return vt_errf(err, -errno, "solve: %s: %s", log, strerror(errno));
	char *argv[] = {exe, "calibrate", set, "--out", out, "--rig", rig, "--threads", threads, NULL};
	posix_spawn_file_actions_init(&fa);
	posix_spawn_file_actions_adddup2(&fa, fd, 1);
	posix_spawn_file_actions_adddup2(&fa, fd, 2);
	posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
	rc = posix_spawn(&pid, exe, &fa, NULL, argv, environ);
	posix_spawn_file_actions_destroy(&fa);
	close(fd);
	if (rc)
		return vt_errf(err, -rc, "solve: cannot start %s: %s", exe, strerror(rc));
	vt_info("sequencer", "calibration %s: solving (%s calibrate %s)", s->scan_id, exe, set);
	for (long waited = 0; waited < SOLVE_TIMEOUT_MS; waited += 100) {
		pid_t r = waitpid(pid, &status, WNOHANG);
		if (r == pid || (r < 0 && errno == ECHILD) || kill(pid, 0)) {
			exited = r == pid;
			break;
		}
		if (seq_nap_ms(s, 100)) {
			kill(pid, SIGTERM);
			waitpid(pid, NULL, 0);
			return -ECANCELED;
		}
		pthread_mutex_lock(&s->mu);
		s->want_resume = false; /* a resume asked while solving is not an abort */
		pthread_mutex_unlock(&s->mu);
	}
	if (!exited && !kill(pid, 0)) {
		kill(pid, SIGKILL);
		waitpid(pid, NULL, 0);
		return vt_errf(err, -ETIMEDOUT, "solve: %s ran over %ld s; see %s", exe,
			       SOLVE_TIMEOUT_MS / 1000, log);
	}
	if ((exited && !(WIFEXITED(status) && WEXITSTATUS(status) == 0)) || access(result, R_OK))
		return vt_errf(err, -VT_ENUMERIC, "solve: %s calibrate failed; see %s", exe, log);
	if ((rc = af_sync_dir(result, err)))
		return rc;
	if ((rc = note(s, json_pack("{s:s}", "calib", "solved"), err)))
		return rc;
	s->cal_solved = true;
	vt_info("sequencer", "calibration %s: rig in %s", s->scan_id, result);
	return 0;
}

json_t *seq_calplan_status_locked(struct sequencer *s)
{
	char set[PATH_MAX], out[PATH_MAX + 16];

	if (!s->calib || !s->cal.enabled)
		return json_null();
	set_dir(s, set, sizeof(set));
	snprintf(out, sizeof(out), "%s/solved", s->scan_dir);
	return json_pack("{s:I, s:I, s:I, s:b, s:s, s:s}", "steps", (json_int_t)s->cal.n,
			 "steps_done", (json_int_t)s->cal_steps_done, "step", (json_int_t)s->cal_step,
			 "solved", s->cal_solved, "set", set, "solved_dir", out);
}
