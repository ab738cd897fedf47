/* calib_session — the simulated non-board calibration shots (calib_session.h). */
#include "tests/sim/calib_session.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/parallel.h"
#include "lib/pattern.h"
#include "lib/rng.h"
#include "tests/sim/scene.h"
#include "tests/sim/sim_calib.h"
#include "tests/sim/transport.h"
#include "workers/calib_graycode.h"
#include "workers/calib_shots.h"
#include "workers/calib_set.h"

void calib_session_default(struct calib_session_opts *o)
{
	memset(o, 0, sizeof(*o));
	o->sections = CALSESS_ALL;
	o->bottom_angles = 4;
	o->period_px = 32;
	o->steps = 8;
	o->gray_ms = 12;
	o->ramp_exposures = 17;
	o->flat_pairs = 18;
	o->ball_positions = 4;
	o->ball_radius_mm = 40;
	o->ball_offset_mm = 150;
	o->n_arc = 11;
	o->arc_span_deg = 240;
	o->ball_ms = 0.01;
	o->spp = 16;
	o->noise = 1;
	o->seed = 1;
}

int calib_session_parse_sections(const char *spec, unsigned *bits, struct vt_err *err)
{
	static const char *const names[] = { "board", "graycode", "response", "flat", "ball" };
	char buf[256], *save = NULL;

	*bits = 0;
	snprintf(buf, sizeof(buf), "%s", spec);
	for (char *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
		size_t i = 0;
		if (!strcmp(t, "all")) {
			*bits = CALSESS_ALL;
			continue;
		}
		while (i < 5 && strcmp(t, names[i]))
			i++;
		if (i == 5)
			return vt_errf(err, -VT_EUSAGE,
				       "--sections: unknown \"%s\" (board, graycode, response, flat, ball, all)", t);
		*bits |= 1u << i;
	}
	return 0;
}

/* What the sink needs: the set, the rig, counters. */
struct shoot {
	const struct rig *rig;
	const struct calib_session_opts *o;
	json_t *doc;
	const char *dir;
	size_t n;
};

/* One frame to render and write. */
struct job {
	struct pattern pat[2];
	int has[2];
	int light_slot;
	double t_ms;
	uint64_t seed;
	char file[96];
	int rc;
	struct vt_err err;
};

struct run_ctx {
	struct shoot *s;
	const struct transport *tr;
	struct job *jobs;
};

static void run_range(void *ctx, size_t b, size_t e, int thread)
{
	struct run_ctx *c = ctx;
	(void)thread;
	for (size_t i = b; i < e; i++) {
		struct job *j = &c->jobs[i];
		struct simcal_shot sh = { { j->has[0] ? &j->pat[0] : NULL, j->has[1] ? &j->pat[1] : NULL },
					  j->light_slot, j->t_ms, c->s->o->noise != 0, j->seed };
		struct vt_image dn = { 0 };
		if ((j->rc = simcal_frame(c->s->rig, c->tr, &sh, &dn, &j->err)))
			continue;
		j->rc = calib_set_png(c->s->dir, j->file, &dn, dn.channels >= 3 ? 1 : 0, &j->err);
		img_free(&dn);
	}
}

/* Render and write n frames side by side (frames are independent: each has its seed). */
static int run_frames(struct shoot *s, const struct transport *tr, struct job *jobs, size_t n,
		      struct vt_err *err)
{
	struct run_ctx c = { s, tr, jobs };
	par_for(n, 1, 0, run_range, &c);
	for (size_t i = 0; i < n; i++)
		if (jobs[i].rc) {
			vt_errf(err, jobs[i].rc, "%s", jobs[i].err.msg);
			return jobs[i].rc;
		}
	s->n += n;
	return 0;
}

static double white_dn(const struct rig_camera *c)
{
	return (double)((1u << c->bits) - 1);
}

static int shoot_graycode(struct shoot *s, const struct transport *tr, int cam, int mon,
			  double tt, size_t ti, const struct graycode_seq *seq, struct vt_err *err)
{
	struct job *jobs = calloc(seq->n_frames, sizeof(*jobs));
	json_t *files;
	int rc = 0;

	if (!jobs)
		return vt_errf(err, -ENOMEM, "calibration session");
	for (size_t i = 0; i < seq->n_frames && !rc; i++) {
		struct job *j = &jobs[i];
		calib_shots_gray_file(j->file, sizeof(j->file), cam, mon, ti, i);
		j->seed = rng_hash(rng_hash(rng_hash(rng_hash(s->o->seed, 0x67a7), (uint64_t)cam),
					    (uint64_t)mon * 64 + ti), i);
		j->has[mon] = 1;
		j->light_slot = -1;
		j->t_ms = s->o->gray_ms;
		rc = graycode_pattern(seq, i, &j->pat[mon], err);
	}
	if (!rc)
		rc = run_frames(s, tr, jobs, seq->n_frames, err);
	if (rc) {
		free(jobs);
		return rc;
	}
	files = json_array();
	for (size_t i = 0; i < seq->n_frames; i++)
		json_array_append_new(files, json_string(jobs[i].file));
	free(jobs);
	return calib_set_shot(s->doc, "graycode",
			      json_pack("{s:i, s:i, s:f, s:f, s:f, s:o}", "camera", cam, "monitor", mon,
					"turntable_deg", tt, "exposure_ms", s->o->gray_ms, "white",
					white_dn(&s->rig->cam[cam]), "files", files),
			      err);
}

static int shoot_stack(struct shoot *s, const struct transport *tr, int cam,
		       const struct pattern *pat, int flat, struct vt_err *err)
{
	const struct calib_session_opts *o = s->o;
	size_t n = flat ? o->flat_pairs : o->ramp_exposures, nf = flat ? 2 : 1;
	struct job *jobs = calloc(n * nf, sizeof(*jobs));
	double white = white_dn(&s->rig->cam[cam]);
	int rc;

	if (!jobs)
		return vt_errf(err, -ENOMEM, "calibration session");
	for (size_t k = 0; k < n; k++)
		for (size_t f = 0; f < nf; f++) {
			struct job *j = &jobs[k * nf + f];
			j->t_ms = flat ? calib_shots_flat_ms(k, n) : calib_shots_ramp_ms(k, n);
			calib_shots_stack_file(j->file, sizeof(j->file), cam, flat, k, f);
			j->seed = rng_hash(rng_hash(rng_hash(rng_hash(o->seed, flat ? 0xf1a7 : 0x7a3b),
							     (uint64_t)cam), k), (uint64_t)f);
			j->pat[0] = pat[0];
			j->pat[1] = pat[1];
			j->has[0] = j->has[1] = 1;
			j->light_slot = -1;
		}
	if ((rc = run_frames(s, tr, jobs, n * nf, err))) {
		free(jobs);
		return rc;
	}
	if (flat) {
		rc = calib_shots_flat_entries(s->doc, cam, white, 1, n, err);
	} else {
		json_t *t = json_array(), *files = json_array();
		for (size_t k = 0; k < n; k++) {
			json_array_append_new(t, json_real(jobs[k].t_ms));
			json_array_append_new(files, json_string(jobs[k].file));
		}
		rc = calib_set_shot(s->doc, "response",
				    json_pack("{s:i, s:f, s:f, s:o, s:o}", "camera", cam, "turntable_deg",
					      0.0, "white", white, "exposure_ms", t, "files", files),
				    err);
	}
	free(jobs);
	return rc;
}

static int shoot_empty(struct shoot *s, struct vt_err *err)
{
	const struct calib_session_opts *o = s->o;
	const struct rig *rig = s->rig;
	struct graycode_seq seq[2];
	struct pattern ramp[2], white[2];
	json_t *rs = NULL, *fs = NULL;
	int rc = 0;

	if (rig->n_monitors < 2)
		return vt_errf(err, -VT_ERANGE, "calibration session: the rig has %zu monitors, needs 2",
			       rig->n_monitors);
	for (int m = 0; m < 2 && !rc; m++)
		rc = graycode_plan(rig->mon[m].width_px, rig->mon[m].height_px, o->period_px, o->steps,
				   &seq[m], err);
	if (!rc)
		rc = calib_shots_patterns(rig, 0, ramp, &rs, err);
	if (!rc)
		rc = calib_shots_patterns(rig, 1, white, &fs, err);
	if (!rc && (o->sections & CALSESS_GRAYCODE)) {
		json_t *p = json_pack("{s:i, s:i}", "period_px", o->period_px, "steps", o->steps);
		rc = calib_set_section(s->doc, "graycode", p, err);
		json_decref(p);
	}
	if (!rc && (o->sections & CALSESS_RESPONSE)) {
		json_t *p = json_pack("{s:O}", "patterns", rs);
		rc = calib_set_section(s->doc, "response", p, err);
		json_decref(p);
	}
	if (!rc && (o->sections & CALSESS_FLAT)) {
		json_t *p = json_pack("{s:O}", "patterns", fs);
		rc = calib_set_section(s->doc, "flat", p, err);
		json_decref(p);
	}
	json_decref(rs);
	json_decref(fs);
	size_t na = (o->sections & CALSESS_GRAYCODE) ? (o->bottom_angles ? o->bottom_angles : 1) : 1;
	for (size_t c = 0; c < rig->n_cameras && !rc; c++) {
		if (o->camera_mask && !(o->camera_mask & (1u << c)))
			continue;
		for (size_t a = 0; a < na && !rc; a++) {
			double tt = 360.0 * (double)a / (double)na;
			struct transport tr;
			if (o->progress)
				fprintf(stderr, "calib-set: camera %zu, empty rig at turntable %.0f deg\n", c, tt);
			if ((rc = simcal_empty_transport(o->cache_dir, rig, (int)c, tt, o->spp, &tr, err)))
				break;
			if (o->sections & CALSESS_GRAYCODE) {
				if (a == 0)
					rc = shoot_graycode(s, &tr, (int)c, RIG_BACK, tt, a, &seq[RIG_BACK], err);
				if (!rc && o->bottom_angles)
					rc = shoot_graycode(s, &tr, (int)c, RIG_BOTTOM, tt, a, &seq[RIG_BOTTOM],
							    err);
			}
			if (!rc && a == 0 && (o->sections & CALSESS_RESPONSE))
				rc = shoot_stack(s, &tr, (int)c, ramp, 0, err);
			if (!rc && a == 0 && (o->sections & CALSESS_FLAT))
				rc = shoot_stack(s, &tr, (int)c, white, 1, err);
			tr_free(&tr);
		}
	}
	return rc;
}

static int shoot_ball(struct shoot *s, struct vt_err *err)
{
	const struct calib_session_opts *o = s->o;
	const struct rig *rig = s->rig;
	double arc[64];
	struct scene *sc = NULL;
	json_t *pos = json_array();
	int rc;

	if (o->n_arc < 1 || o->n_arc > 64 || o->ball_positions < 1 || o->ball_positions > 32)
		return vt_errf(err, -VT_ERANGE, "calibration session: %zu arc angles, %zu ball places",
			       o->n_arc, o->ball_positions);
	for (size_t a = 0; a < o->n_arc; a++)
		arc[a] = o->n_arc > 1 ? o->arc_span_deg * (double)a / (double)(o->n_arc - 1) : 0;
	for (size_t p = 0; p < o->ball_positions; p++)
		json_array_append_new(pos, json_real(360.0 * (double)p / (double)o->ball_positions));
	struct vec3 c0 = v3(o->ball_offset_mm, 0, o->ball_radius_mm);
	json_t *params = json_pack("{s:f, s:[f,f,f], s:o}", "radius_mm", o->ball_radius_mm,
				   "center_mm", c0.x, c0.y, c0.z, "positions_deg", pos);
	rc = calib_set_section(s->doc, "ball", params, err);
	json_decref(params);
	if (rc || (rc = simcal_ball_scene(c0, o->ball_radius_mm, 0.9, &sc, err)))
		return rc;
	uint64_t id = rng_hash(rng_hash(0xba11, (uint64_t)llround(o->ball_offset_mm * 1000)),
			       (uint64_t)llround(o->ball_radius_mm * 1000));
	for (size_t p = 0; p < o->ball_positions && !rc; p++)
		for (size_t c = 0; c < rig->n_cameras && !rc; c++) {
			double tt = 360.0 * (double)p / (double)o->ball_positions;
			struct transport tr;
			if (o->camera_mask && !(o->camera_mask & (1u << c)))
				continue;
			if (o->progress)
				fprintf(stderr, "calib-set: camera %zu, mirror ball at place %zu\n", c, p);
			if ((rc = simcal_scene_transport(o->cache_dir, rig, sc, id, (int)c, tt, o->spp,
							 (int)o->n_arc, arc, &tr, err)))
				break;
			size_t nj = o->n_arc * rig->n_lights;
			struct job *jobs = calloc(nj, sizeof(*jobs));
			if (!jobs) {
				tr_free(&tr);
				rc = vt_errf(err, -ENOMEM, "calibration session");
				break;
			}
			for (size_t a = 0; a < o->n_arc; a++)
				for (size_t l = 0; l < rig->n_lights; l++) {
					struct job *j = &jobs[a * rig->n_lights + l];
					snprintf(j->file, sizeof(j->file), "c%zu-ball-p%zu-a%02zu-l%zu.png", c, p, a, l);
					j->seed = rng_hash(rng_hash(rng_hash(rng_hash(o->seed, 0xba11), c),
								    p * 4096 + a), l);
					j->light_slot = (int)(a * rig->n_lights + l);
					j->t_ms = o->ball_ms;
				}
			rc = run_frames(s, &tr, jobs, nj, err);
			for (size_t i = 0; i < nj && !rc; i++)
				rc = calib_set_shot(s->doc, "ball",
						    json_pack("{s:i, s:i, s:i, s:f, s:f, s:f, s:s}", "camera", (int)c,
							      "position", (int)p, "light",
							      (int)(i % rig->n_lights), "arc_deg",
							      arc[i / rig->n_lights], "exposure_ms", o->ball_ms,
							      "white", white_dn(&rig->cam[c]), "file", jobs[i].file),
						    err);
			free(jobs);
			tr_free(&tr);
		}
	scene_free(sc);
	return rc;
}

int calib_session_shoot(const struct rig *truth, const struct calib_session_opts *o, json_t *doc,
			const char *dir, size_t *n_images, struct vt_err *err)
{
	struct shoot s = { truth, o, doc, dir, 0 };
	int rc = 0;

	if (o->sections & (CALSESS_GRAYCODE | CALSESS_RESPONSE | CALSESS_FLAT))
		rc = shoot_empty(&s, err);
	if (!rc && (o->sections & CALSESS_BALL))
		rc = shoot_ball(&s, err);
	*n_images = s.n;
	return rc;
}
