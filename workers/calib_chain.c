/* calib_chain — the whole calibration of a set (calib_chain.h). */
#include "workers/calib_chain.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/atomic_file.h"
#include "lib/json_util.h"
#include "lib/monoclock.h"
#include "lib/parallel.h"
#include "lib/rig.h"
#include "workers/calib_cameras.h"
#include "workers/calib_graycode.h"
#include "workers/calib_lights.h"
#include "workers/calib_monitor.h"
#include "workers/calib_noise.h"
#include "workers/calib_response.h"
#include "workers/calib_rig.h"
#include "workers/calib_set.h"

#define MAX_STACK 64
#define MAX_GRAY_VIEWS 256
#define RAD2DEG (180.0 / VT_PI)

struct chain {
	const char *dir;
	const struct calib_chain_opts *o;
	json_t *set;
	struct rig rig;                       /* the nominal rig, replaced stage by stage */
	struct calib_cameras_result *cams;
	size_t n_board_images;
	int have_resp[RIG_MAX_CAMERAS], have_noise[RIG_MAX_CAMERAS];
	struct calresp_result resp[RIG_MAX_CAMERAS];
	struct calnoise_result *noise;        /* RIG_MAX_CAMERAS */
	int have_mon[RIG_MAX_MONITORS];
	struct calmon_result mon[RIG_MAX_MONITORS];
	size_t mon_views[RIG_MAX_MONITORS];
	int have_lights;
	struct callight_result lights;
	size_t n_ball_pos, n_highlights, n_ball_shots;
	double t_stage[5];
};

static double now_s(void)
{
	return (double)mono_ns() * 1e-9;
}

static void progress(const struct chain *ch, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));

static void progress(const struct chain *ch, const char *fmt, ...)
{
	va_list ap;
	if (ch->o->quiet)
		return;
	va_start(ap, fmt);
	fprintf(stderr, "calibrate: ");
	vfprintf(stderr, fmt, ap);
	fputc('\n', stderr);
	va_end(ap);
}

/* The camera index, white and a file name array of a shot, checked. */
static int shot_camera(const struct chain *ch, const json_t *shot, const char *where, long *cam,
		       double *white, struct vt_err *err)
{
	int rc;
	if (!json_is_object(shot))
		return vt_errf(err, -VT_ECONFIG, "%s: expected an object", where);
	if ((rc = vtj_int(shot, "camera", 0, (long)ch->rig.n_cameras - 1, cam, where, err)) ||
	    (rc = vtj_num(shot, "white", 1, 65535, white, where, err)))
		return rc;
	double want = (double)((1u << ch->rig.cam[*cam].bits) - 1);
	if (fabs(*white - want) > 0.5)
		return vt_errf(err, -VT_ECONFIG, "%s.white: %g, but camera %ld has %d bits (%g)", where,
			       *white, *cam, ch->rig.cam[*cam].bits, want);
	return 0;
}

/* Read file of the set, linearised through camera cam's (fitted) response. */
static int read_lin(const struct chain *ch, const json_t *name, int cam, const char *where,
		    struct vt_image *lin, struct vt_err *err)
{
	struct vt_image dn = { 0 };
	int rc;

	if (!json_is_string(name))
		return vt_errf(err, -VT_ECONFIG, "%s: a file name must be a string", where);
	if ((rc = calib_set_read(ch->dir, json_string_value(name), &dn, err)))
		return rc;
	const struct rig_camera *c = &ch->rig.cam[cam];
	if (dn.width != c->width || dn.height != c->height) {
		rc = vt_errf(err, -VT_ECONFIG, "%s: %s is %zux%zu, camera %s is %zux%zu", where,
			     json_string_value(name), dn.width, dn.height, c->serial, c->width, c->height);
		img_free(&dn);
		return rc;
	}
	rc = calresp_linearize(&c->response, c->bits, &dn, lin, err);
	img_free(&dn);
	return rc;
}

static int read_raw(const struct chain *ch, const json_t *name, int cam, const char *where,
		    struct vt_image *dn, struct vt_err *err)
{
	int rc;
	if (!json_is_string(name))
		return vt_errf(err, -VT_ECONFIG, "%s: a file name must be a string", where);
	if ((rc = calib_set_read(ch->dir, json_string_value(name), dn, err)))
		return rc;
	const struct rig_camera *c = &ch->rig.cam[cam];
	if (dn->width != c->width || dn->height != c->height) {
		rc = vt_errf(err, -VT_ECONFIG, "%s: %s is %zux%zu, camera %s is %zux%zu", where,
			     json_string_value(name), dn->width, dn->height, c->serial, c->width,
			     c->height);
		img_free(dn);
	}
	return rc;
}

/* Read n files of a shot side by side, linearised (lin) or raw. */
struct read_ctx {
	const struct chain *ch;
	const json_t *files;
	int cam, lin;
	const char *where;
	struct vt_image *out;
	int *rc;
	struct vt_err *errs;
};

static int read_lin(const struct chain *ch, const json_t *name, int cam, const char *where,
		    struct vt_image *lin, struct vt_err *err);
static int read_raw(const struct chain *ch, const json_t *name, int cam, const char *where,
		    struct vt_image *dn, struct vt_err *err);

static void read_range(void *ctx, size_t b, size_t e, int thread)
{
	struct read_ctx *c = ctx;
	(void)thread;
	for (size_t i = b; i < e; i++)
		c->rc[i] = (c->lin ? read_lin : read_raw)(c->ch, json_array_get(c->files, i), c->cam,
							   c->where, &c->out[i], &c->errs[i]);
}

static int read_all(const struct chain *ch, const json_t *files, int cam, int lin,
		    const char *where, struct vt_image *out, struct vt_err *err)
{
	size_t n = json_array_size(files);
	int *rcs = calloc(n ? n : 1, sizeof(int)), rc = 0;
	struct vt_err *errs = calloc(n ? n : 1, sizeof(*errs));
	if (!rcs || !errs) {
		free(rcs);
		free(errs);
		return vt_errf(err, -ENOMEM, "%s", where);
	}
	struct read_ctx c = { ch, files, cam, lin, where, out, rcs, errs };
	par_for(n, 1, ch->o->threads, read_range, &c);
	for (size_t i = 0; i < n && !rc; i++)
		if (rcs[i])
			rc = vt_errf(err, rcs[i], "%s", errs[i].msg);
	free(rcs);
	free(errs);
	return rc;
}

static json_t *section_shots(const struct chain *ch, const char *section)
{
	json_t *s = json_object_get(ch->set, section);
	json_t *shots = s ? json_object_get(s, "shots") : NULL;
	return json_is_array(shots) && json_array_size(shots) ? shots : NULL;
}

/* ---- 1. cameras ---- */
static int stage_cameras(struct chain *ch, const char *nominal, struct vt_err *err)
{
	struct calib_cameras_setup setup;
	struct calib_view *views = NULL;
	size_t n = 0;
	int rc;

	progress(ch, "1/5 cameras: detecting the board and the pin in the set");
	if ((rc = calib_set_load(ch->dir, ch->rig.n_cameras, ch->o->threads, &setup, &views, &n, err)))
		return rc;
	progress(ch, "1/5 cameras: %zu images; bundle adjustment from %s", n, nominal);
	rc = calib_cameras_solve(&ch->rig, &setup, views, n, ch->cams, err);
	free(views);
	if (rc)
		return vt_err_prefix(err, rc, "cameras");
	ch->rig = ch->cams->rig;
	ch->n_board_images = n;
	progress(ch, "1/5 cameras: reprojection RMS %.4f px", ch->cams->rms_px);
	return 0;
}

/* ---- 2. response ---- */
static int stage_response(struct chain *ch, struct vt_err *err)
{
	json_t *shots = section_shots(ch, "response");
	char where[256];
	int rc = 0;

	if (!shots) {
		progress(ch, "2/5 response: no ramp stacks in the set: the nominal response stays");
		return 0;
	}
	for (size_t i = 0; i < json_array_size(shots) && !rc; i++) {
		json_t *shot = json_array_get(shots, i), *exp, *files;
		long cam;
		double white, t[MAX_STACK];
		struct vt_image fr[MAX_STACK];
		size_t n;
		snprintf(where, sizeof(where), "set.json response.shots[%zu]", i);
		struct calresp_opts ro = { 20, 0, 1 };
		if ((rc = shot_camera(ch, shot, where, &cam, &white, err)) ||
		    (rc = vtj_num_opt(shot, "dn_step", 1, 65536, 1, &ro.dn_step, where, err)) ||
		    (rc = vtj_arr(shot, "exposure_ms", &exp, where, err)) ||
		    (rc = vtj_arr(shot, "files", &files, where, err)))
			break;
		n = json_array_size(files);
		if (n != json_array_size(exp) || n < 3 || n > MAX_STACK) {
			rc = vt_errf(err, -VT_ECONFIG, "%s: %zu files for %zu exposures (3..%d)", where, n,
				     json_array_size(exp), MAX_STACK);
			break;
		}
		memset(fr, 0, sizeof(fr));
		for (size_t j = 0; j < n && !rc; j++) {
			t[j] = json_number_value(json_array_get(exp, j));
			if (!(t[j] > 0 && t[j] < 1e6))
				rc = vt_errf(err, -VT_ECONFIG, "%s.exposure_ms[%zu]: not a positive time", where, j);
		}
		if (!rc)
			rc = read_all(ch, files, (int)cam, 0, where, fr, err);
		if (!rc) {
			size_t idx[1000], ns = calresp_pick_samples(fr, n, 1000, idx);
			double *dn = malloc((ns ? ns : 1) * n * sizeof(double));
			if (!dn) {
				rc = vt_errf(err, -ENOMEM, "response");
			} else {
				for (size_t k = 0; k < ns; k++)
					for (size_t j = 0; j < n; j++)
						dn[k * n + j] = fr[j].data[idx[k]];
				rc = calresp_solve(dn, ns, t, n, ch->rig.cam[cam].bits, &ro, &ch->resp[cam],
						   err);
				free(dn);
			}
			if (rc)
				vt_err_prefix(err, rc, "response of camera %s", ch->rig.cam[cam].serial);
		}
		for (size_t j = 0; j < n; j++)
			img_free(&fr[j]);
		if (!rc) {
			ch->have_resp[cam] = 1;
			progress(ch, "2/5 response: camera %s from %zu exposures, residual %.4f",
				 ch->rig.cam[cam].serial, n, ch->resp[cam].rms_residual);
		}
	}
	if (rc)
		return rc;
	/* only now: every response was fitted from raw frames */
	for (size_t c = 0; c < ch->rig.n_cameras; c++)
		if (ch->have_resp[c])
			ch->rig.cam[c].response = ch->resp[c].response;
	return 0;
}

/* ---- 3. monitors ---- */
static int stage_monitors(struct chain *ch, struct vt_err *err)
{
	json_t *shots = section_shots(ch, "graycode"), *sec = json_object_get(ch->set, "graycode");
	struct calmon_view *views[RIG_MAX_MONITORS] = { NULL };
	struct graycode_seq seq[RIG_MAX_MONITORS];
	char where[256];
	long period, steps;
	int rc = 0;

	if (!shots) {
		progress(ch, "3/5 monitors: no Gray codes in the set: the nominal monitors stay");
		return 0;
	}
	if ((rc = vtj_int(sec, "period_px", 4, 1024, &period, "set.json graycode", err)) ||
	    (rc = vtj_int(sec, "steps", 3, 32, &steps, "set.json graycode", err)))
		return rc;
	for (size_t m = 0; m < ch->rig.n_monitors && !rc; m++) {
		rc = graycode_plan(ch->rig.mon[m].width_px, ch->rig.mon[m].height_px, (int)period,
				   (int)steps, &seq[m], err);
		if (!rc && !(views[m] = calloc(MAX_GRAY_VIEWS, sizeof(**views))))
			rc = vt_errf(err, -ENOMEM, "monitors");
	}
	for (size_t i = 0; i < json_array_size(shots) && !rc; i++) {
		json_t *shot = json_array_get(shots, i), *files;
		long cam, mon;
		double white, tt;
		snprintf(where, sizeof(where), "set.json graycode.shots[%zu]", i);
		if ((rc = shot_camera(ch, shot, where, &cam, &white, err)) ||
		    (rc = vtj_int(shot, "monitor", 0, (long)ch->rig.n_monitors - 1, &mon, where, err)) ||
		    (rc = vtj_num(shot, "turntable_deg", -720, 720, &tt, where, err)) ||
		    (rc = vtj_arr(shot, "files", &files, where, err)))
			break;
		if (json_array_size(files) != seq[mon].n_frames) {
			rc = vt_errf(err, -VT_ECONFIG,
				     "%s.files: %zu frames, the sequence of monitor %s (%zux%zu, period %ld, "
				     "%ld steps) has %zu",
				     where, json_array_size(files), ch->rig.mon[mon].name,
				     ch->rig.mon[mon].width_px, ch->rig.mon[mon].height_px, period, steps,
				     seq[mon].n_frames);
			break;
		}
		struct vt_image *fr = calloc(seq[mon].n_frames, sizeof(*fr));
		if (!fr) {
			rc = vt_errf(err, -ENOMEM, "%s", where);
			break;
		}
		rc = read_all(ch, files, (int)cam, 1, where, fr, err);
		struct graycode_map map = { 0 };
		if (!rc && !(rc = graycode_decode(&seq[mon], fr, NULL, &map, err))) {
			/* a camera that hardly sees the monitor adds nothing but its noise */
			if (map.n_decoded >= 500 && ch->mon_views[mon] < MAX_GRAY_VIEWS) {
				rc = calmon_view_from_map(map.u, map.v, map.width, map.height, 2, (int)cam, tt,
							  &views[mon][ch->mon_views[mon]], err);
				if (!rc)
					ch->mon_views[mon]++;
			}
			progress(ch, "3/5 monitors: %s, camera %s, turntable %.0f deg: %zu pixels decoded",
				 ch->rig.mon[mon].name, ch->rig.cam[cam].serial, tt, map.n_decoded);
			graycode_map_free(&map);
		}
		if (rc)
			vt_err_prefix(err, rc, "%s", where);
		for (size_t j = 0; j < seq[mon].n_frames; j++)
			img_free(&fr[j]);
		free(fr);
	}
	for (size_t m = 0; m < ch->rig.n_monitors && !rc; m++) {
		struct calmon_opts mo = { ch->o->monitor_pitch_prior_mm, 0 };
		if (!ch->mon_views[m]) {
			rc = vt_errf(err, -VT_ERANGE,
				     "monitor %s: the set has Gray codes but no camera decoded %s "
				     "(>= 500 pixels): not observable",
				     ch->rig.mon[m].name, ch->rig.mon[m].name);
			break;
		}
		progress(ch, "3/5 monitors: fitting %s from %zu views", ch->rig.mon[m].name,
			 ch->mon_views[m]);
		if ((rc = calmon_fit(ch->rig.cam, ch->rig.n_cameras, &ch->rig.mon[m], views[m],
				     ch->mon_views[m], &mo, &ch->mon[m], err))) {
			vt_err_prefix(err, rc, "monitors");
			break;
		}
		ch->have_mon[m] = 1;
	}
	for (size_t m = 0; m < RIG_MAX_MONITORS; m++) {
		for (size_t i = 0; views[m] && i < ch->mon_views[m]; i++)
			calmon_view_free(&views[m][i]);
		free(views[m]);
	}
	if (rc)
		return rc;
	for (size_t m = 0; m < ch->rig.n_monitors; m++)
		if (ch->have_mon[m])
			ch->rig.mon[m] = ch->mon[m].mon;
	return 0;
}

struct ball_ctx {
	const struct chain *ch;
	const json_t *shots;
	double radius;
	const struct vec3 *centre; /* each place's nominal centre, lab frame */
	struct callight_obs *obs; /* per shot */
	int *found, *rc;
	struct vt_err *errs;
};

static void ball_range(void *ctx, size_t b, size_t e, int thread)
{
	struct ball_ctx *bc = ctx;
	const struct chain *ch = bc->ch;
	(void)thread;
	for (size_t i = b; i < e; i++) {
		json_t *shot = json_array_get(bc->shots, i);
		struct vt_err *err = &bc->errs[i];
		char where[256];
		long cam, p, l;
		double white, arc;
		int rc;
		snprintf(where, sizeof(where), "set.json ball.shots[%zu]", i);
		if ((rc = shot_camera(ch, shot, where, &cam, &white, err)) ||
		    (rc = vtj_int(shot, "position", 0, (long)ch->n_ball_pos - 1, &p, where, err)) ||
		    (rc = vtj_int(shot, "light", 0, (long)ch->rig.n_lights - 1, &l, where, err)) ||
		    (rc = vtj_num(shot, "arc_deg", -720, 720, &arc, where, err))) {
			bc->rc[i] = rc;
			continue;
		}
		struct vt_image lin = { 0 };
		if ((bc->rc[i] = read_lin(ch, json_object_get(shot, "file"), (int)cam, where, &lin, err)))
			continue;
		/* where the ball is, as the calibrated camera sees its nominal place */
		const struct rig_camera *c = &ch->rig.cam[cam];
		double circ[3], px, py, pk;
		struct vec3 ball = bc->centre[p];
		rig_camera_project(c, ball, &circ[0], &circ[1]);
		circ[2] = 1.3 * bc->radius * c->fx / v3_len(v3_sub(ball, c->center));
		if (callight_highlight(&lin, circ, 40, 2, &px, &py, &pk)) {
			bc->obs[i] = (struct callight_obs){ (int)p, (int)cam, (int)l, arc, px, py };
			bc->found[i] = 1;
		}
		img_free(&lin);
	}
}

/* ---- 4. lights ---- */
static int stage_lights(struct chain *ch, struct vt_err *err)
{
	json_t *shots = section_shots(ch, "ball"), *sec = json_object_get(ch->set, "ball"), *pos;
	const char *w = "set.json ball";
	double radius, c0[3];
	struct vec3 centre[CALLIGHT_MAX_POSITIONS];
	struct callight_obs *obs = NULL;
	int rc;

	if (!shots) {
		progress(ch, "4/5 lights: no mirror-ball shots in the set: the nominal lights stay");
		return 0;
	}
	if ((rc = vtj_num(sec, "radius_mm", 1, 1000, &radius, w, err)) ||
	    (rc = vtj_vec(sec, "center_mm", 3, -5000, 5000, c0, w, err)) ||
	    (rc = vtj_arr(sec, "positions_deg", &pos, w, err)))
		return rc;
	ch->n_ball_pos = json_array_size(pos);
	if (ch->n_ball_pos < 1 || ch->n_ball_pos > CALLIGHT_MAX_POSITIONS)
		return vt_errf(err, -VT_ECONFIG, "%s.positions_deg: %zu places (1..%d)", w,
			       ch->n_ball_pos, CALLIGHT_MAX_POSITIONS);
	/* place p: places_mm[p] (scannerd's plans: the ball set down at each place) or
	 * center_mm (calib-set: one place turned), turned by positions_deg[p] */
	json_t *pl = json_object_get(sec, "places_mm");
	if (pl && json_array_size(pl) != ch->n_ball_pos)
		return vt_errf(err, -VT_ECONFIG, "%s.places_mm: %zu places for %zu positions_deg", w,
			       json_array_size(pl), ch->n_ball_pos);
	for (size_t p = 0; p < ch->n_ball_pos; p++) {
		double th = json_number_value(json_array_get(pos, p)) * VT_PI / 180, q[3];
		char w2[64];
		snprintf(w2, sizeof(w2), "%s.places_mm[%zu]", w, p);
		if (!pl)
			memcpy(q, c0, sizeof(q));
		else if (!json_is_array(json_array_get(pl, p)) ||
			 json_array_size(json_array_get(pl, p)) != 3)
			return vt_errf(err, -VT_ECONFIG, "%s: not [x, y, z] mm", w2);
		for (int k = 0; pl && k < 3; k++) {
			const json_t *e = json_array_get(json_array_get(pl, p), (size_t)k);
			if (!json_is_number(e) || fabs(json_number_value(e)) > 5000)
				return vt_errf(err, -VT_ECONFIG, "%s: not [x, y, z] mm", w2);
			q[k] = json_number_value(e);
		}
		centre[p] = v3(q[0] * cos(th) - q[1] * sin(th), q[0] * sin(th) + q[1] * cos(th), q[2]);
	}
	size_t ns = json_array_size(shots);
	if (!(obs = calloc(ns, sizeof(*obs))))
		return vt_errf(err, -ENOMEM, "lights");
	progress(ch, "4/5 lights: finding the highlights of %zu mirror-ball shots", ns);
	struct ball_ctx bc = { ch, shots, radius, centre, obs,
			       calloc(ns, sizeof(int)), calloc(ns, sizeof(int)),
			       calloc(ns, sizeof(struct vt_err)) };
	if (!bc.found || !bc.rc || !bc.errs) {
		rc = vt_errf(err, -ENOMEM, "lights");
	} else {
		par_for(ns, 4, ch->o->threads, ball_range, &bc);
		for (size_t i = 0; i < ns && !rc; i++)
			if (bc.rc[i])
				rc = vt_errf(err, bc.rc[i], "%s", bc.errs[i].msg);
		/* compact, in shot order */
		for (size_t i = 0; i < ns && !rc; i++)
			if (bc.found[i])
				obs[ch->n_highlights++] = obs[i];
	}
	free(bc.found);
	free(bc.rc);
	free(bc.errs);
	ch->n_ball_shots = ns;
	if (!rc) {
		progress(ch, "4/5 lights: %zu highlights in %zu shots; fitting", ch->n_highlights, ns);
		rc = callight_fit(&ch->rig, obs, ch->n_highlights, ch->n_ball_pos, radius, &ch->lights, err);
		if (rc)
			vt_err_prefix(err, rc, "lights");
	}
	free(obs);
	if (rc)
		return rc;
	ch->have_lights = 1;
	callight_apply(&ch->lights, &ch->rig);
	return 0;
}

/* ---- 5. noise ---- */
static int stage_noise(struct chain *ch, struct vt_err *err)
{
	json_t *shots = section_shots(ch, "flat");
	char where[256];
	int rc = 0;

	if (!shots) {
		progress(ch, "5/5 noise: no flat-field pairs in the set: the nominal noise stays");
		return 0;
	}
	for (size_t c = 0; c < ch->rig.n_cameras && !rc; c++) {
		struct calnoise_pair pr[CALNOISE_MAX_PAIRS];
		struct vt_image *img = calloc(2 * CALNOISE_MAX_PAIRS, sizeof(*img));
		size_t n = 0;
		double step = 1;
		if (!img)
			return vt_errf(err, -ENOMEM, "noise");
		for (size_t i = 0; i < json_array_size(shots) && !rc; i++) {
			json_t *shot = json_array_get(shots, i), *files;
			long cam;
			double white, t;
			snprintf(where, sizeof(where), "set.json flat.shots[%zu]", i);
			if ((rc = shot_camera(ch, shot, where, &cam, &white, err)))
				break;
			if ((size_t)cam != c)
				continue;
			double st;
			if ((rc = vtj_num(shot, "exposure_ms", 1e-6, 1e6, &t, where, err)) ||
			    (rc = vtj_num_opt(shot, "dn_step", 1, 65536, 1, &st, where, err)) ||
			    (rc = vtj_arr(shot, "files", &files, where, err)))
				break;
			if (n && st != step) {
				rc = vt_errf(err, -VT_ECONFIG, "%s.dn_step: %g, camera %zu's other pairs %g",
					     where, st, c, step);
				break;
			}
			step = st;
			if (json_array_size(files) != 2) {
				rc = vt_errf(err, -VT_ECONFIG, "%s.files: a pair is 2 frames, not %zu", where,
					     json_array_size(files));
				break;
			}
			if (n >= CALNOISE_MAX_PAIRS) {
				rc = vt_errf(err, -VT_ECONFIG, "%s: more than %d pairs for camera %zu", where,
					     CALNOISE_MAX_PAIRS, c);
				break;
			}
			if ((rc = read_raw(ch, json_array_get(files, 0), (int)c, where, &img[2 * n], err)) ||
			    (rc = read_raw(ch, json_array_get(files, 1), (int)c, where, &img[2 * n + 1], err)))
				break;
			pr[n].exposure_ms = t;
			pr[n].a = &img[2 * n];
			pr[n].b = &img[2 * n + 1];
			n++;
		}
		if (!rc && n) {
			const struct rig_camera *cm = &ch->rig.cam[c];
			if ((rc = calnoise_solve(pr, n, cm->bits, step, &cm->response, NULL, &ch->noise[c], err)))
				vt_err_prefix(err, rc, "noise of camera %s", cm->serial);
			else {
				ch->have_noise[c] = 1;
				progress(ch, "5/5 noise: camera %s from %zu pairs: K %.5f DN/e, read noise %.2f e",
					 cm->serial, n, ch->noise[c].gain_dn_per_e, ch->noise[c].read_noise_e);
			}
		}
		for (size_t i = 0; i < 2 * CALNOISE_MAX_PAIRS; i++)
			img_free(&img[i]);
		free(img);
	}
	if (rc)
		return rc;
	/*
	 * The sensitivity (e_per_radiance_ms: the merged radiance's scale) from the same
	 * pairs: electrons per ms under the flat field over the radiance it shows. Flat
	 * fields of full white on every monitor show the monitors' white radiance; the
	 * mask (calib_noise.h) cannot tell the monitors apart, so they must agree.
	 * Otherwise the nominal value stays, and the progress says so.
	 */
	double white_L = 0, lo = INFINITY, hi = 0;
	json_t *pats = json_object_get(json_object_get(ch->set, "flat"), "patterns");
	for (size_t m = 0; m < json_array_size(pats) && m < ch->rig.n_monitors; m++) {
		const char *pm = json_string_value(json_array_get(pats, m));
		if (!pm || strcmp(pm, "white")) {
			lo = INFINITY;
			break;
		}
		lo = fmin(lo, ch->rig.mon[m].max_radiance);
		hi = fmax(hi, ch->rig.mon[m].max_radiance);
	}
	if (lo > 0 && isfinite(lo) && hi <= 1.01 * lo)
		white_L = 0.5 * (lo + hi);
	else
		progress(ch, "5/5 noise: the flat fields are not full white on monitors of one white "
			     "radiance: the nominal sensitivity (e_per_radiance_ms) stays");
	for (size_t c = 0; c < ch->rig.n_cameras; c++) {
		struct rig_camera *cm = &ch->rig.cam[c];
		if (!ch->have_noise[c])
			continue;
		if (white_L > 0 && ch->noise[c].e_per_ms > 0) {
			cm->e_per_radiance_ms = ch->noise[c].e_per_ms / white_L;
			progress(ch, "5/5 noise: camera %s: %.1f e per ms per unit radiance", cm->serial,
				 cm->e_per_radiance_ms);
		}
		calnoise_to_rig_noise(&ch->noise[c], cm->bits, &cm->noise);
		/* the sensor figures are the same estimates (hdr.c falls back to them) */
		cm->read_noise_e = ch->noise[c].read_noise_e;
		if (ch->noise[c].saturation_e > 0)
			cm->full_well_e = ch->noise[c].saturation_e;
	}
	return 0;
}

/* ---- output ---- */
static double norm3(const double *v)
{
	return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

static json_t *report_json(const struct chain *ch, const char *set_dir, const char *nominal)
{
	const struct calib_cameras_result *r = ch->cams;
	json_t *d = json_object(), *cams = json_array(), *mons = json_array();
	static const char *const stage[5] = { "cameras", "response", "monitors", "lights", "noise" };

	json_object_set_new(d, "format", json_string("vitrine-calibration-report"));
	json_object_set_new(d, "version", json_integer(1));
	json_object_set_new(d, "set", json_string(set_dir));
	json_object_set_new(d, "nominal_rig", json_string(nominal));
	json_object_set_new(d, "board_images", json_integer((json_int_t)ch->n_board_images));
	json_object_set_new(d, "reprojection_rms_px", json_real(r->rms_px));
	json_t *ts = json_object();
	for (int s = 0; s < 5; s++)
		json_object_set_new(ts, stage[s], json_real(ch->t_stage[s]));
	json_object_set_new(d, "stage_seconds", ts);
	for (size_t c = 0; c < r->n_cams; c++) {
		const struct calib_ba_camera *b = &r->cam[c];
		const struct rig_camera *k = &ch->rig.cam[c];
		json_t *o = json_pack("{s:s, s:I, s:I, s:f, s:[f,f], s:[f,f], s:[f,f], s:[f,f], s:[f,f,f], "
				      "s:[f,f,f], s:[f,f,f]}",
				      "serial", k->serial, "board_views", (json_int_t)r->views_used[c],
				      "pin_views", (json_int_t)r->pin_views_used[c], "reprojection_rms_px",
				      b->rms_px, "fx", k->fx, b->sd_intr[0], "fy", k->fy, b->sd_intr[1], "cx",
				      k->cx, b->sd_intr[2], "cy", k->cy, b->sd_intr[3], "center_mm",
				      k->center.x, k->center.y, k->center.z, "sd_center_mm", b->sd_center[0],
				      b->sd_center[1], b->sd_center[2], "sd_rotation_deg", b->sd_rot_deg[0],
				      b->sd_rot_deg[1], b->sd_rot_deg[2]);
		json_t *dist = json_array(), *sdd = json_array();
		for (int i = 0; i < 5; i++) {
			json_array_append_new(dist, json_real(k->dist[i]));
			json_array_append_new(sdd, json_real(b->sd_intr[4 + i]));
		}
		json_object_set_new(o, "distortion", dist);
		json_object_set_new(o, "sd_distortion", sdd);
		json_object_set_new(o, "response", ch->have_resp[c] ? calresp_result_json(&ch->resp[c])
								   : json_string("not calibrated: nominal"));
		json_object_set_new(o, "noise", ch->have_noise[c] ? calnoise_result_json(&ch->noise[c])
								 : json_string("not calibrated: nominal"));
		json_array_append_new(cams, o);
	}
	json_object_set_new(d, "cameras", cams);
	for (size_t m = 0; m < ch->rig.n_monitors; m++) {
		json_t *o = ch->have_mon[m] ? calmon_result_json(&ch->mon[m]) : json_object();
		json_object_set_new(o, "name", json_string(ch->rig.mon[m].name));
		json_object_set_new(o, "views", json_integer((json_int_t)ch->mon_views[m]));
		if (!ch->have_mon[m])
			json_object_set_new(o, "status", json_string("not calibrated: nominal"));
		json_array_append_new(mons, o);
	}
	json_object_set_new(d, "monitors", mons);
	if (ch->have_lights) {
		json_t *l = callight_result_json(&ch->lights, ch->rig.n_lights, ch->n_ball_pos);
		json_object_set_new(l, "highlights", json_integer((json_int_t)ch->n_highlights));
		json_object_set_new(l, "shots", json_integer((json_int_t)ch->n_ball_shots));
		json_object_set_new(d, "lights", l);
	} else {
		json_object_set_new(d, "lights", json_string("not calibrated: nominal"));
	}
	return d;
}

static void report_md(FILE *f, const struct chain *ch, const char *set_dir, const char *nominal)
{
	const struct calib_cameras_result *r = ch->cams;

	fprintf(f, "# Calibration report\n\nSet `%s`, from the nominal rig `%s`. Stage times: cameras "
		   "%.1f s, response %.1f s, monitors %.1f s, lights %.1f s, noise %.1f s.\n\n",
		set_dir, nominal, ch->t_stage[0], ch->t_stage[1], ch->t_stage[2], ch->t_stage[3],
		ch->t_stage[4]);
	fprintf(f, "## Cameras (bundle adjustment: %zu images, reprojection RMS %.4f px, %d iterations)\n\n",
		ch->n_board_images, r->rms_px, r->iterations);
	fprintf(f, "| camera | views | pin views | reprojection RMS px | fx | fy | cx | cy | k1 | k2 | "
		   "centre mm (x, y, z) | centre sd mm | rotation sd deg |\n");
	fprintf(f, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---:|\n");
	for (size_t c = 0; c < r->n_cams; c++) {
		const struct calib_ba_camera *b = &r->cam[c];
		const struct rig_camera *k = &ch->rig.cam[c];
		fprintf(f, "| %s | %zu | %zu | %.4f | %.3f ± %.3f | %.3f ± %.3f | %.3f ± %.3f | %.3f ± %.3f "
			   "| %.5f ± %.5f | %.5f ± %.5f | %.2f, %.2f, %.2f | %.3f, %.3f, %.3f | %.4f |\n",
			k->serial, r->views_used[c], r->pin_views_used[c], b->rms_px, k->fx, b->sd_intr[0],
			k->fy, b->sd_intr[1], k->cx, b->sd_intr[2], k->cy, b->sd_intr[3], k->dist[0],
			b->sd_intr[4], k->dist[1], b->sd_intr[5], k->center.x, k->center.y, k->center.z,
			b->sd_center[0], b->sd_center[1], b->sd_center[2], norm3(b->sd_rot_deg));
	}
	fprintf(f, "\n## Monitors (Gray codes + phase shifts, calibrated cameras held fixed)\n\n");
	fprintf(f, "| monitor | views | points | origin mm | sd mm | normal | sd deg | pitch mm | sd mm | "
		   "reprojection RMS px | RMS px per camera |\n");
	fprintf(f, "|---|---:|---:|---|---|---|---:|---:|---:|---:|---|\n");
	for (size_t m = 0; m < ch->rig.n_monitors; m++) {
		const struct rig_monitor *mo = &ch->rig.mon[m];
		if (!ch->have_mon[m]) {
			fprintf(f, "| %s | | | not calibrated: nominal | | | | | | | |\n", mo->name);
			continue;
		}
		const struct calmon_result *q = &ch->mon[m];
		struct vec3 nrm = v3_norm(v3_cross(mo->u_axis, mo->v_axis));
		char per[512] = "";
		for (size_t c = 0; c < ch->rig.n_cameras; c++)
			if (q->cam_n[c]) {
				size_t l = strlen(per);
				snprintf(per + l, sizeof(per) - l, "%s%s %.3f", l ? ", " : "", ch->rig.cam[c].serial,
					 q->cam_rms_px[c]);
			}
		fprintf(f, "| %s | %zu | %zu | %.3f, %.3f, %.3f | %.3f, %.3f, %.3f | %.5f, %.5f, %.5f | "
			   "%.4f | %.6f%s | %.6f | %.3f | %s |\n",
			mo->name, ch->mon_views[m], q->n_used, mo->origin.x, mo->origin.y, mo->origin.z,
			q->sigma_origin_mm[0], q->sigma_origin_mm[1], q->sigma_origin_mm[2], nrm.x, nrm.y,
			nrm.z, q->sigma_normal_deg, mo->pitch_mm, q->pitch_fixed ? " (prior, held)" : "",
			q->sigma_pitch_mm, q->rms_px, per);
	}
	fprintf(f, "\n## Lights (mirror ball)\n\n");
	if (!ch->have_lights) {
		fprintf(f, "Not calibrated: the nominal lights.\n");
	} else {
		const struct callight_result *L = &ch->lights;
		fprintf(f, "%zu ball places, %zu highlights of %zu shots (%zu used, %zu rejected), RMS %.3f mrad. "
			   "Light turntable axis: direction (%.5f, %.5f, %.5f) ± %.4f deg, through (%.2f, %.2f, "
			   "%.2f) mm ± %.2f mm.\n\n",
			ch->n_ball_pos, ch->n_highlights, ch->n_ball_shots, L->n_used, L->n_rejected,
			L->rms_mrad, L->axis_dir.x, L->axis_dir.y, L->axis_dir.z, L->sigma_axis_deg,
			L->axis_point.x, L->axis_point.y, L->axis_point.z, L->sigma_axis_mm);
		fprintf(f, "| light | position mm at arc 0 (x, y, z) | sd mm |\n|---:|---|---|\n");
		for (size_t l = 0; l < ch->rig.n_lights; l++)
			fprintf(f, "| %zu | %.2f, %.2f, %.2f | %.2f, %.2f, %.2f |\n", l, L->light[l].x,
				L->light[l].y, L->light[l].z, L->sigma_light_mm[l][0], L->sigma_light_mm[l][1],
				L->sigma_light_mm[l][2]);
	}
	fprintf(f, "\n## Response and noise (per camera)\n\n");
	fprintf(f, "| camera | response residual (ln) | knot sd 5-95 %% | samples | K DN/e | read noise e | "
		   "saturation e | dark DN | e/ms, flat field | e/ms/radiance | pairs (saturated) |\n");
	fprintf(f, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
	for (size_t c = 0; c < ch->rig.n_cameras; c++) {
		fprintf(f, "| %s |", ch->rig.cam[c].serial);
		if (ch->have_resp[c])
			fprintf(f, " %.4f | %.3f %% | %zu |", ch->resp[c].rms_residual,
				100 * ch->resp[c].sigma_rel, ch->resp[c].n_samples);
		else
			fprintf(f, " nominal | | |");
		if (ch->have_noise[c]) {
			const struct calnoise_result *n = &ch->noise[c];
			fprintf(f, " %.5f ± %.5f | %.3f ± %.3f | %.0f ± %.0f | %.3f ± %.3f | %.1f ± %.1f | %.1f | "
				   "%zu (%zu) |\n",
				n->gain_dn_per_e, n->sigma_gain, n->read_noise_e, n->sigma_read_noise,
				n->saturation_e, n->sigma_saturation, n->dark_dn, n->sigma_dark, n->e_per_ms,
				n->sigma_e_per_ms, ch->rig.cam[c].e_per_radiance_ms, n->n_pairs, n->n_saturated);
		} else {
			fprintf(f, " nominal | | | | | | |\n");
		}
	}
}

static int write_outputs(struct chain *ch, const char *set_dir, const char *nominal,
			 const char *out_dir, struct vt_err *err)
{
	char path[4096];
	int rc;

	if ((rc = af_mkdirs(out_dir, err)))
		return rc;
	char name[sizeof(ch->rig.name)];
	snprintf(name, sizeof(name), "calibrated: %s", ch->rig.name);
	memcpy(ch->rig.name, name, sizeof(name));
	ch->cams->rig = ch->rig;
	json_t *doc = calib_cameras_rig_json(ch->cams);
	if (!doc)
		return vt_errf(err, -ENOMEM, "rig.json");
	for (size_t m = 0; m < ch->rig.n_monitors; m++) {
		if (!ch->have_mon[m])
			continue;
		const struct calmon_result *q = &ch->mon[m];
		calib_rig_uncertainty(doc, "monitors", m, "origin_mm", q->sigma_origin_mm, 3, NULL);
		calib_rig_uncertainty(doc, "monitors", m, "normal_deg", &q->sigma_normal_deg, 1, NULL);
		calib_rig_uncertainty(doc, "monitors", m, "inplane_deg", &q->sigma_inplane_deg, 1, NULL);
		calib_rig_uncertainty(doc, "monitors", m, "pitch_mm", &q->sigma_pitch_mm, 1, NULL);
		calib_rig_uncertainty(doc, "monitors", m, "reprojection_rms_px", &q->rms_px, 1, NULL);
		calib_rig_note(doc, "monitors", ch->rig.mon[m].name, calmon_result_json(q), NULL);
	}
	if (ch->have_lights) {
		for (size_t l = 0; l < ch->rig.n_lights; l++)
			calib_rig_uncertainty(doc, "lights", l, "position_mm", ch->lights.sigma_light_mm[l], 3,
					      NULL);
		calib_rig_note(doc, "lights", "fit",
			       callight_result_json(&ch->lights, ch->rig.n_lights, ch->n_ball_pos), NULL);
	}
	for (size_t c = 0; c < ch->rig.n_cameras; c++) {
		if (ch->have_resp[c])
			calib_rig_note(doc, "response", ch->rig.cam[c].serial, calresp_result_json(&ch->resp[c]),
				       NULL);
		if (ch->have_noise[c])
			calib_rig_note(doc, "noise", ch->rig.cam[c].serial, calnoise_result_json(&ch->noise[c]),
				       NULL);
	}
	snprintf(path, sizeof(path), "%s/rig.json", out_dir);
	rc = calib_rig_write(doc, path, err);
	json_decref(doc);
	if (rc)
		return rc;
	json_t *rep = report_json(ch, set_dir, nominal);
	char *text = rep ? json_dumps(rep, JSON_INDENT(1) | JSON_REAL_PRECISION(10)) : NULL;
	json_decref(rep);
	if (!text)
		return vt_errf(err, -ENOMEM, "calibration-report.json");
	snprintf(path, sizeof(path), "%s/calibration-report.json", out_dir);
	rc = af_write(path, text, strlen(text), err);
	free(text);
	if (rc)
		return rc;
	char *md = NULL;
	size_t mdlen = 0;
	FILE *f = open_memstream(&md, &mdlen);
	if (!f)
		return vt_errf(err, -ENOMEM, "calibration-report.md");
	report_md(f, ch, set_dir, nominal);
	fclose(f);
	snprintf(path, sizeof(path), "%s/calibration-report.md", out_dir);
	rc = md ? af_write(path, md, mdlen, err) : vt_errf(err, -ENOMEM, "calibration-report.md");
	free(md);
	return rc;
}

static void summary(const struct chain *ch, const char *set_dir, const char *out_dir, FILE *f)
{
	const struct calib_cameras_result *res = ch->cams;
	fprintf(f, "calibrate %s: %zu images, %d iterations, reprojection RMS %.4f px -> %s/rig.json\n",
		set_dir, ch->n_board_images, res->iterations, res->rms_px, out_dir);
	fprintf(f, "%-8s %5s %5s %8s %16s %16s %16s %22s %10s\n", "camera", "views", "pin", "rms_px",
		"fx +- sd", "cx +- sd", "cy +- sd", "centre sd mm (x,y,z)", "rot sd deg");
	for (size_t c = 0; c < res->n_cams; c++) {
		const struct calib_ba_camera *b = &res->cam[c];
		fprintf(f, "%-8s %5zu %5zu %8.4f %9.3f +- %4.3f %9.3f +- %4.3f %9.3f +- %4.3f "
			   "%6.3f,%6.3f,%6.3f %10.4f\n",
			ch->rig.cam[c].serial, res->views_used[c], res->pin_views_used[c], b->rms_px,
			b->intr[0], b->sd_intr[0], b->intr[2], b->sd_intr[2], b->intr[3], b->sd_intr[3],
			b->sd_center[0], b->sd_center[1], b->sd_center[2], norm3(b->sd_rot_deg));
	}
	for (size_t m = 0; m < ch->rig.n_monitors; m++)
		if (ch->have_mon[m])
			fprintf(f, "monitor %s: %zu views, RMS %.3f px, pitch %.6f +- %.6f mm\n",
				ch->rig.mon[m].name, ch->mon_views[m], ch->mon[m].rms_px,
				ch->rig.mon[m].pitch_mm, ch->mon[m].sigma_pitch_mm);
	if (ch->have_lights)
		fprintf(f, "lights: %zu highlights, RMS %.3f mrad\n", ch->n_highlights,
			ch->lights.rms_mrad);
	for (size_t c = 0; c < ch->rig.n_cameras; c++)
		if (ch->have_noise[c])
			fprintf(f, "noise %s: K %.5f DN/e, read noise %.3f e\n", ch->rig.cam[c].serial,
				ch->noise[c].gain_dn_per_e, ch->noise[c].read_noise_e);
}

int calib_chain_run(const char *set_dir, const char *nominal_rig, const char *out_dir,
		    const struct calib_chain_opts *o, struct vt_err *err)
{
	struct chain *ch = calloc(1, sizeof(*ch));
	char path[4096];
	double t0;
	int rc;

	if (!ch)
		return vt_errf(err, -ENOMEM, "calibration");
	ch->dir = set_dir;
	ch->o = o;
	ch->cams = calloc(1, sizeof(*ch->cams));
	ch->noise = calloc(RIG_MAX_CAMERAS, sizeof(*ch->noise));
	if (!ch->cams || !ch->noise) {
		rc = vt_errf(err, -ENOMEM, "calibration");
		goto out;
	}
	snprintf(path, sizeof(path), "%s/set.json", set_dir);
	if ((rc = rig_load(nominal_rig, &ch->rig, err)) || (rc = vtj_load(path, &ch->set, err)))
		goto out;
	t0 = now_s();
	if ((rc = stage_cameras(ch, nominal_rig, err)))
		goto out;
	ch->t_stage[0] = now_s() - t0;
	t0 = now_s();
	if ((rc = stage_response(ch, err)))
		goto out;
	ch->t_stage[1] = now_s() - t0;
	t0 = now_s();
	if ((rc = stage_monitors(ch, err)))
		goto out;
	ch->t_stage[2] = now_s() - t0;
	t0 = now_s();
	if ((rc = stage_lights(ch, err)))
		goto out;
	ch->t_stage[3] = now_s() - t0;
	t0 = now_s();
	if ((rc = stage_noise(ch, err)))
		goto out;
	ch->t_stage[4] = now_s() - t0;
	if ((rc = write_outputs(ch, set_dir, nominal_rig, out_dir, err)))
		goto out;
	if (o->summary)
		summary(ch, set_dir, out_dir, o->summary);
out:
	json_decref(ch->set);
	free(ch->cams);
	free(ch->noise);
	free(ch);
	return rc;
}
