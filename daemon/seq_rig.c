#include "daemon/seq_rig.h"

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

/* ---- faults: retry with backoff, then pause until the device is back ---- */

static void raise_fault(struct sequencer *s, const struct dev_call *c, const char *msg)
{
	char why[512];

	snprintf(why, sizeof(why), "%s: %s", c->device, msg);
	vt_error("sequencer", "fault: %s; pausing (%s)", why, c->hint);
	pthread_mutex_lock(&s->mu);
	json_decref(s->last_fault);
	s->last_fault = json_pack("{s:s, s:s, s:s, s:b}", "device", c->device, "message", msg,
				  "hint", c->hint, "active", 1);
	s->fault_active = true;
	snprintf(s->pause_reason, sizeof(s->pause_reason), "%s", why);
	seq_emit_locked(s, CTRL_EV_FAULT, "scan.fault_raised",
		    json_pack("{s:s, s:s, s:s, s:s}", "scan_id", s->scan_id, "device", c->device,
			      "message", msg, "hint", c->hint));
	seq_set_state_locked(s, SEQ_PAUSED, why);
	pthread_mutex_unlock(&s->mu);
	seq_wake(s);
}

static void clear_fault(struct sequencer *s, const struct dev_call *c, bool by_operator)
{
	vt_info("sequencer", "%s is back; resuming%s", c->device,
		by_operator ? " (operator)" : "");
	pthread_mutex_lock(&s->mu);
	if (s->last_fault)
		json_object_set_new(s->last_fault, "active", json_false());
	s->fault_active = false;
	s->pause_reason[0] = 0;
	seq_emit_locked(s, CTRL_EV_FAULT, "scan.fault_cleared",
		    json_pack("{s:s, s:s}", "scan_id", s->scan_id, "device", c->device));
	seq_set_state_locked(s, SEQ_RUNNING, "fault cleared");
	pthread_mutex_unlock(&s->mu);
	seq_wake(s);
}

/* Run c->op with retries; stays away -> pause until c->probe passes. 0, or -ECANCELED (abort). */
int seq_device_call(struct sequencer *s, struct dev_call *c)
{
	struct vt_err err;
	int rc;

	for (;;) {
		long backoff = s->cfg.retry_backoff_ms;
		for (long attempt = 0; attempt < s->cfg.retry_max; attempt++) {
			if (seq_abort_requested(s))
				return -ECANCELED;
			err.msg[0] = 0;
			rc = c->op(s, c, &err);
			seq_snapshot(s);
			if (rc == 0)
				return 0;
			if (rc == -VT_ECONFIG)
				break; /* retrying a configuration error cannot help */
			if (attempt + 1 < s->cfg.retry_max) {
				vt_warn("sequencer", "%s (attempt %ld of %ld, retrying in %ld ms)",
					err.msg, attempt + 1, s->cfg.retry_max, backoff);
				if (seq_nap_ms(s, backoff))
					return -ECANCELED;
				backoff = backoff * 2 > s->cfg.retry_backoff_max_ms
						  ? s->cfg.retry_backoff_max_ms
						  : backoff * 2;
			}
		}
		raise_fault(s, c, err.msg);
		for (;;) {
			bool by_op;
			if (seq_nap_ms(s, s->cfg.reconnect_poll_ms))
				return -ECANCELED;
			pthread_mutex_lock(&s->mu);
			by_op = s->want_resume;
			s->want_resume = false;
			pthread_mutex_unlock(&s->mu);
			err.msg[0] = 0;
			rc = c->probe ? c->probe(s, c, &err) : 0;
			seq_snapshot(s);
			/*
			 * back by itself: resume when allowed; the operator's resume
			 * retries even a device that reports a latched fault (a stall
			 * only the operator can know is cleared)
			 */
			if ((rc == 0 && s->cfg.auto_resume) || (by_op && rc != -ENODEV &&
								 rc != -VT_ETIMEOUT && rc != -EIO)) {
				clear_fault(s, c, by_op);
				break;
			}
			if (by_op)
				vt_warn("sequencer", "resume asked but %s is still away: %s", c->device,
					err.msg);
		}
	}
}

static int op_home(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	(void)s;
	return tt_home(c->tt, HOME_TIMEOUT_MS, err);
}

static int op_move(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	(void)s;
	return tt_move(c->tt, c->target, MOVE_TIMEOUT_MS, err);
}

/* The arc to c->target: the turn started ahead waited for, else (or on a retry) a whole move. */
static int op_arc(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	if (s->arc_turning && s->arc_turn_deg == c->target) {
		uint64_t t0 = mono_ns();
		int rc;
		s->arc_turning = false;
		rc = tt_move_wait(c->tt, MOVE_TIMEOUT_MS, err);
		pthread_mutex_lock(&s->mu);
		s->t_arc_wait_ns += mono_ns() - t0;
		pthread_mutex_unlock(&s->mu);
		return rc;
	}
	s->arc_turning = false;
	return tt_move(c->tt, c->target, MOVE_TIMEOUT_MS, err);
}

/* Answering, and no latched drive fault (a stall waits for the operator). */
static int probe_tt(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	int rc = tt_poll(c->tt, err);

	(void)s;
	if (rc == 0 && tt_get_status(c->tt)->fault)
		return vt_errf(err, -VT_EDEVICE,
			       "turntable %s: drive fault %d latched; clear the cause, then "
			       "scanctl resume", tt_name(c->tt), tt_get_status(c->tt)->fault_code);
	return rc;
}

static int op_lights(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	return lights_set_many(s->lights, c->channels, c->values, c->n, err);
}

static int probe_lights(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	(void)c;
	return lights_probe(s->lights, err);
}

static int op_show(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	return bd_show(s->bd, c->monitor, c->pat, err);
}

int seq_op_open_bd(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	(void)c;
	if (s->bd)
		return 0;
	return bd_open(s->cfg.backdrop, &s->rig, &s->bd, err);
}

static int op_capture(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	int rc = cam_capture_bracket(c->cams, c->n_cams, c->exposure_us, c->n_exp, c->frames,
				     (int)s->cfg.retry_max, c->on_trigger, c->trigger_arg, err);

	c->on_trigger = NULL; /* once per step, not again on a retry */
	return rc;
}

/*
 * The cameras are back only when frames come through again: each is found
 * (reconnected if it vanished) and the step's cameras take one test shot at
 * the step's exposure (into the step's buffers, shot again after the
 * resume). A camera that answers its control channel but whose frames keep
 * losing packets so stays paused with its reason until the loss ends,
 * instead of resuming and pausing again at every probe.
 */
static int probe_cams(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	struct vt_image dn[PLAN_MAX_CAMERAS];
	int rc;

	for (size_t i = 0; i < c->n_cams; i++)
		if (!cam_get_status(c->cams[i])->connected && (rc = cam_reconnect(c->cams[i], err)))
			return rc;
	for (size_t i = 0; i < c->n_cams; i++)
		dn[i] = c->frames[i * c->n_exp]; /* each camera's own first frame buffer */
	rc = cam_capture_all(c->cams, c->n_cams, c->exposure_us[0], dn, (int)s->cfg.retry_max,
			     err);
	for (size_t i = 0; i < c->n_cams; i++)
		c->frames[i * c->n_exp] = dn[i];
	return rc;
}

static int op_disk(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	long long mb = spool_free_mb(s->scan_dir);

	(void)c;
	if (mb < 0)
		return vt_errf(err, -EIO, "cannot read the free space of %s", s->scan_dir);
	if (mb < s->cfg.min_free_mb)
		return vt_errf(err, -ENOSPC, "%lld MiB free in %s, below min_free_mb = %ld", mb,
			       s->scan_dir, s->cfg.min_free_mb);
	return 0;
}

/* ---- devices ---- */

int seq_open_devices(struct sequencer *s, struct vt_err *err)
{
	struct vt_err e2;
	int rc;

	for (int i = 0; i < 2; i++) {
		const struct rig_turntable *r = i ? &s->rig.light_tt : &s->rig.object_tt;
		if (s->tt[i])
			continue;
		rc = tt_open(i ? "lights" : "object", r, (int)s->cfg.device_timeout_ms, &s->tt[i],
			     &e2);
		if (rc && !s->tt[i])
			return vt_errf(err, rc, "%s", e2.msg);
		if (rc)
			vt_warn("sequencer", "%s (will retry)", e2.msg);
	}
	if (!s->lights) {
		rc = lights_open(s->cfg.lights_driver, s->rig.light_vid, s->rig.light_pid,
				 (int)s->cfg.device_timeout_ms, &s->lights, &e2);
		if (rc && !s->lights)
			return vt_errf(err, rc, "%s", e2.msg);
		if (rc)
			vt_warn("sequencer", "%s (will retry)", e2.msg);
	}
	for (size_t c = 0; c < s->rig.n_cameras; c++) {
		if (s->cam[c])
			continue;
		if (seq_abort_requested(s))
			return vt_errf(err, -ECANCELED, "aborted");
		rc = cam_open(s->cfg.camera_driver, &s->rig.cam[c], (int)c, s->plan.gain_db,
			      (int)s->cfg.frame_timeout_ms, &s->cam[c], &e2);
		if (rc && !s->cam[c])
			return vt_errf(err, rc, "%s", e2.msg);
		if (rc)
			vt_warn("sequencer", "%s (will retry)", e2.msg);
	}
	seq_snapshot(s);
	return 0;
}

void seq_close_devices(struct sequencer *s)
{
	for (int i = 0; i < 2; i++) {
		tt_close(s->tt[i]);
		s->tt[i] = NULL;
	}
	lights_close(s->lights);
	s->lights = NULL;
	bd_close(s->bd);
	s->bd = NULL;
	for (size_t c = 0; c < RIG_MAX_CAMERAS; c++) {
		cam_close(s->cam[c]);
		s->cam[c] = NULL;
		for (size_t j = 0; j < PLAN_MAX_BRACKET; j++)
			for (int k = 0; k < 2; k++)
				img_free(&s->frames[k][c][j]);
	}
	s->table_known = s->arc_known = false;
	s->arc_turning = false;
}

/* ---- the scan ---- */

static int move_tt(struct sequencer *s, int which, double target)
{
	char dev[32];
	struct dev_call c = {0};

	snprintf(dev, sizeof(dev), "turntable %s", which ? "lights" : "object");
	c.device = dev;
	c.hint = "check the drive's power and cable; after a stall clear the table, then scanctl resume";
	c.op = which ? op_arc : op_move;
	c.probe = probe_tt;
	c.tt = s->tt[which];
	c.target = target;
	return seq_device_call(s, &c);
}

int seq_home_all(struct sequencer *s)
{
	for (int i = 0; i < 2; i++) {
		struct dev_call c = {0};
		c.device = i ? "turntable lights" : "turntable object";
		c.hint = "check the drive's power and cable";
		c.op = op_home;
		c.probe = probe_tt;
		c.tt = s->tt[i];
		int rc = seq_device_call(s, &c);
		if (rc)
			return rc;
	}
	s->table_known = s->arc_known = true;
	s->table_deg = s->arc_deg = 0;
	s->arc_turning = false;
	s->arc_next_from = s->arc_next_id = 0;
	return 0;
}

int seq_set_lights(struct sequencer *s, int lit)
{
	int ch[RIG_MAX_LIGHTS];
	uint8_t v[RIG_MAX_LIGHTS];
	size_t n = 0;
	bool changed = false, turned_on = false;
	struct dev_call c = {0};
	int rc;

	for (size_t l = 0; l < s->rig.n_lights; l++) {
		uint8_t want = (int)l == lit ? 255 : 0;
		if (want != s->level[l])
			changed = true;
		if (want && !s->level[l])
			turned_on = true;
		ch[n] = s->rig.light[l].channel;
		v[n++] = want;
	}
	if (!changed && !s->levels_unknown && lights_get_status(s->lights)->connected)
		return 0;
	c.device = "lights";
	c.hint = "check the USB cable of the light array";
	c.op = op_lights;
	c.probe = probe_lights;
	c.channels = ch;
	c.values = v;
	c.n = n;
	if ((rc = seq_device_call(s, &c)))
		return rc;
	s->levels_unknown = false;
	for (size_t l = 0; l < s->rig.n_lights; l++)
		s->level[l] = v[l];
	if (turned_on) {
		double ms = s->rig.light[lit].warmup_ms * s->cfg.time_scale;
		s->lamp_ready_ns = mono_ns() + (uint64_t)(ms * 1e6);
	}
	return 0;
}

int seq_show(struct sequencer *s, int m, const struct pattern *pat)
{
	struct dev_call c = {0};

	seq_ahead_wait(s); /* the backdrop has one owner at a time */
	if ((size_t)m >= s->rig.n_monitors)
		return 0;
	c.device = "backdrop";
	c.hint = "check the backdrop output (scansim serve / display cable)";
	c.op = op_show;
	c.monitor = m;
	c.pat = pat;
	return seq_device_call(s, &c);
}

/*
 * The arc turned ahead: at a step with every lamp off (its lamps already
 * switched off), the arc starts turning to the rotation of the position's
 * next light step still to shoot, and the sequencer goes on; that light step
 * waits for the turn (op_arc). With reflectance between the sweeps (plan.h)
 * the arc so turns while the monitors sweep. No camera sees the turn: every
 * lamp is off until the light step, and the arc holds nothing else. A turn
 * that cannot be started is left to the light step (with its retries).
 */
static void turn_arc_ahead(struct sequencer *s, const struct plan_step *st)
{
	struct vt_err err;

	if (!s->tt[1])
		return;
	if (st->id < s->arc_next_from || st->id >= s->arc_next_id) {
		uint64_t end = (uint64_t)(st->pos + 1) * s->plan.steps_per_position, id;
		s->arc_next_deg = NAN;
		for (id = st->id + 1; id < end; id++) {
			struct plan_step nx;
			if (is_marked(s->done, id) ||
			    plan_step(&s->plan, id, s->rig.mon[RIG_BACK].width_px,
				      s->rig.mon[RIG_BACK].height_px, s->rig.mon[RIG_BOTTOM].width_px,
				      s->rig.mon[RIG_BOTTOM].height_px, &nx) ||
			    nx.light < 0)
				continue;
			s->arc_next_deg = nx.arc_deg;
			break;
		}
		s->arc_next_from = st->id;
		s->arc_next_id = id;
	}
	if (isnan(s->arc_next_deg) ||
	    (s->arc_turning ? s->arc_turn_deg == s->arc_next_deg
			    : s->arc_known && s->arc_deg == s->arc_next_deg))
		return;
	err.msg[0] = 0;
	if (tt_move_start(s->tt[1], s->arc_next_deg, &err)) {
		vt_warn("sequencer", "%s (the light step turns the arc)", err.msg);
		s->arc_turning = false;
		s->arc_known = false;
		return;
	}
	s->arc_turning = true;
	s->arc_turn_deg = s->arc_next_deg;
	s->arc_known = false; /* until the turn is waited for */
	pthread_mutex_lock(&s->mu);
	s->arc_turns_ahead++;
	pthread_mutex_unlock(&s->mu);
	crash_point("arc.turning");
}

/* Put the rig in the step's state and wait until it is there (DESIGN §1). */
int seq_apply_step(struct sequencer *s, const struct plan_step *st)
{
	uint64_t t0 = mono_ns(), t1, t2, t3;
	int rc;

	if (!s->table_known || s->table_deg != st->turntable_deg) {
		if ((rc = move_tt(s, 0, st->turntable_deg)))
			return rc;
		s->table_deg = st->turntable_deg;
		s->table_known = true;
	}
	if (st->light >= 0 && (s->arc_turning || !s->arc_known || s->arc_deg != st->arc_deg)) {
		/*
		 * The step's lamp (only it) is switched on before the arc turns, so
		 * its warm-up runs during the move and settling: no camera exposes
		 * until the arc has settled and the lamp is at full output (the
		 * wait on lamp_ready_ns below), so no light image sees a moving or
		 * a warming lamp, and the frames are those of lamps switched on
		 * after the move. The lamp's filament does not care that it moves.
		 * A turn started ahead (turn_arc_ahead) is waited for here.
		 */
		if ((rc = seq_set_lights(s, st->light)) || (rc = move_tt(s, 1, st->arc_deg)))
			return rc;
		s->arc_deg = st->arc_deg;
		s->arc_known = true;
	}
	t1 = mono_ns();
	if ((rc = seq_show(s, RIG_BACK, &st->back)) || (rc = seq_show(s, RIG_BOTTOM, &st->bottom)))
		return rc;
	t2 = mono_ns();
	if ((rc = seq_set_lights(s, st->light)))
		return rc;
	if (st->light < 0)
		turn_arc_ahead(s, st);
	t3 = mono_ns();
	bd_wait_visible(s->bd);
	if (st->light >= 0)
		seq_sleep_until_ns(s->lamp_ready_ns);
	pthread_mutex_lock(&s->mu);
	s->t_move_ns += t1 - t0;
	s->t_show_ns += t2 - t1;
	s->t_lights_ns += t3 - t2;
	s->t_settle_ns += mono_ns() - t3;
	pthread_mutex_unlock(&s->mu);
	return 0;
}
/* Each exposure's trigger: a crash point (a kill mid-bracket), then the render-ahead's kick. */
static void bracket_trigger(void *arg, size_t j)
{
	crash_point("capture.bracket");
	seq_ahead_kick_at(arg, j);
}

/* A capture by every camera of cams: n_exp exposures each into frames (camera-major). */
static void capture_call(struct dev_call *c, struct camera *const *cams, size_t n,
			 const double *t_us, size_t n_exp, struct vt_image *frames)
{
	c->device = "cameras";
	c->hint = "check the camera's power and network link";
	c->op = op_capture;
	c->probe = probe_cams;
	c->cams = cams;
	c->n_cams = n;
	c->exposure_us = t_us;
	c->n_exp = n_exp;
	c->frames = frames;
}

/* A camera's capture thread has triggered its last exposure of the step (publish ahead). */
static void pa_on_last_trigger(void *arg, size_t i, uint64_t t_ns)
{
	struct sequencer *s = arg;

	(void)i;
	pthread_mutex_lock(&s->pa_mu);
	if (s->pa_armed) {
		if (t_ns > s->pa_trig_ns)
			s->pa_trig_ns = t_ns;
		s->pa_done++;
		pthread_cond_broadcast(&s->pa_cv);
	}
	pthread_mutex_unlock(&s->pa_mu);
}

/*
 * Whether the next step's patterns may be published during this step's last
 * exposure: the rig otherwise stays as it is (the same turntable angle, every
 * lamp off in both), the next step is still to shoot, and every camera of
 * this step stamps its frames with the host's clock (known from its frames
 * so far), so that the overlap can be checked.
 */
static bool publish_ahead_ok(struct sequencer *s, const struct plan_step *st,
			     struct camera *const *cams, size_t n)
{
	struct plan_step nx;

	if (!s->cfg.publish_ahead || !s->bd || !s->ahead_started || st->light >= 0 ||
	    st->id + 1 >= plan_total_steps(&s->plan) || is_marked(s->done, st->id + 1))
		return false;
	for (size_t i = 0; i < n; i++)
		if (!cams[i] || !cam_get_status(cams[i])->last_start_ns)
			return false;
	plan_step(&s->plan, st->id + 1, s->rig.mon[RIG_BACK].width_px,
		  s->rig.mon[RIG_BACK].height_px, s->rig.mon[RIG_BOTTOM].width_px,
		  s->rig.mon[RIG_BOTTOM].height_px, &nx);
	return nx.light < 0 && nx.turntable_deg == st->turntable_deg;
}

static int capture_step(struct sequencer *s, const struct plan_step *st, int set, bool ahead_ok);

int seq_capture_step(struct sequencer *s, const struct plan_step *st, int set)
{
	return capture_step(s, st, set, true);
}

/*
 * After a step published ahead: every camera's last exposure must have
 * closed (its frame's timestamp + the exposure) before the new patterns lit
 * up. One that did not saw them: the step's own patterns are shown again and
 * the step is shot again, not ahead (then 1; 0 all well, or an error).
 */
static int check_ahead(struct sequencer *s, const struct plan_step *st, int set,
		       struct camera *const *cams, size_t n, double last_us)
{
	bool published;
	uint64_t lit;

	seq_ahead_wait(s); /* the renderer is done with the backdrop */
	pthread_mutex_lock(&s->pa_mu);
	published = s->pa_published;
	lit = s->pa_lit_ns;
	s->pa_armed = false;
	pthread_mutex_unlock(&s->pa_mu);
	if (!published)
		return 0;
	/* + 50 us: the stamps' resolution (1 us) and the wall-to-monotonic conversion */
	uint64_t dur = (uint64_t)(last_us * 1e3 * s->cfg.time_scale) + 50000;
	for (size_t i = 0; i < n; i++) {
		uint64_t t0 = cam_get_status(cams[i])->last_start_ns;
		if (t0 && t0 + dur <= lit)
			continue;
		vt_warn("sequencer", "step %llu: camera %s's last exposure %s the next pattern "
			"(closed %.3f ms after it lit up); shooting the step again",
			(unsigned long long)st->id, s->rig.cam[st->camera[i]].serial,
			t0 ? "overlapped" : "cannot be timed against",
			t0 ? ((double)(t0 + dur) - (double)lit) / 1e6 : 0.0);
		pthread_mutex_lock(&s->mu);
		s->pa_overlaps++;
		pthread_mutex_unlock(&s->mu);
		int rc;
		if ((rc = seq_show(s, RIG_BACK, &st->back)) || (rc = seq_show(s, RIG_BOTTOM, &st->bottom)))
			return rc;
		bd_wait_visible(s->bd);
		return (rc = capture_step(s, st, set, false)) ? rc : 1;
	}
	pthread_mutex_lock(&s->mu);
	s->pa_steps++;
	pthread_mutex_unlock(&s->mu);
	return 0;
}

static int capture_step(struct sequencer *s, const struct plan_step *st, int set, bool ahead_ok)
{
	struct ahead_job ahead = {s, st->id + 1, 0};
	const struct plan_step *sc = st; /* the step's cameras (a sweep: its monitor's) */
	struct camera *cams[PLAN_MAX_CAMERAS];
	struct vt_image dn[PLAN_MAX_CAMERAS * PLAN_MAX_BRACKET];
	double t_us[PLAN_MAX_BRACKET];
	size_t idx[PLAN_MAX_BRACKET];   /* bracket entry of the k-th exposure shot */
	size_t n_exp = 0, ent[PLAN_MAX_BRACKET]; /* the bracket entries shot, ascending */
	struct dev_call c = {0};
	uint64_t t0 = mono_ns();
	int rc;
	bool down;

	for (size_t i = 0; i < sc->n_cameras; i++)
		cams[i] = s->cam[sc->camera[i]];
	for (size_t j = 0; j < (st->hdr ? s->plan.n_bracket : 1); j++)
		if (!st->hdr || !st->exp_mask || (st->exp_mask >> j & 1))
			ent[n_exp++] = j;
	/*
	 * The bracket is shot up or down, starting at the end the cameras are
	 * already set to: one exposure change fewer per step. Frames stay
	 * indexed by bracket entry, so the merge does not see the order.
	 */
	/* published ahead: shot up, the longest exposure last hides the most of the latency */
	bool pa = ahead_ok && publish_ahead_ok(s, st, cams, sc->n_cameras);
	down = !pa && n_exp > 1 && sc->n_cameras && cams[0] &&
	       cam_exposure_us(cams[0]) == s->plan.bracket_us[ent[n_exp - 1]];
	for (size_t k = 0; k < n_exp; k++) {
		idx[k] = ent[down ? n_exp - 1 - k : k];
		t_us[k] = st->hdr ? s->plan.bracket_us[idx[k]] : s->plan.single_us;
	}
	/*
	 * The next step's backdrops are rendered from the trigger of the
	 * bracket's longest exposure on (the first one, shot down; the last,
	 * shot up), on the renderer thread below the cameras' priority: the
	 * cameras only wait then, where a render kicked at the first of
	 * several short exposures competes with every camera's round trips
	 * and the simulator's frames for the CPUs.
	 */
	ahead.at = 0;
	for (size_t k = 1; k < n_exp; k++)
		if (t_us[k] > t_us[ahead.at])
			ahead.at = k;
	for (size_t i = 0; i < sc->n_cameras; i++)
		for (size_t k = 0; k < n_exp; k++)
			dn[i * n_exp + k] = s->frames[set][sc->camera[i]][idx[k]];
	if (pa) {
		pthread_mutex_lock(&s->pa_mu);
		s->pa_armed = true;
		s->pa_cancel = s->pa_published = false;
		s->pa_n = sc->n_cameras;
		s->pa_done = 0;
		s->pa_trig_ns = s->pa_lit_ns = 0;
		s->pa_last_us = t_us[n_exp - 1];
		pthread_mutex_unlock(&s->pa_mu);
		for (size_t i = 0; i < sc->n_cameras; i++)
			cam_set_last_trigger_hook(cams[i], pa_on_last_trigger, s, i);
	}
	/* one bracket for every camera of the step: the rig holds still throughout */
	capture_call(&c, cams, sc->n_cameras, t_us, n_exp, dn);
	c.on_trigger = bracket_trigger;
	c.trigger_arg = &ahead;
	rc = seq_device_call(s, &c);
	for (size_t i = 0; i < sc->n_cameras; i++)
		for (size_t k = 0; k < n_exp; k++) /* buffers allocated on first use */
			s->frames[set][sc->camera[i]][idx[k]] = dn[i * n_exp + k];
	if (pa) {
		for (size_t i = 0; i < sc->n_cameras; i++)
			cam_set_last_trigger_hook(cams[i], NULL, NULL, 0);
		if (rc) { /* nothing more is published ahead of a failed capture */
			pthread_mutex_lock(&s->pa_mu);
			s->pa_cancel = true;
			pthread_cond_broadcast(&s->pa_cv);
			pthread_mutex_unlock(&s->pa_mu);
			seq_ahead_wait(s);
			pthread_mutex_lock(&s->pa_mu);
			s->pa_armed = false;
			pthread_mutex_unlock(&s->pa_mu);
		} else if ((rc = check_ahead(s, st, set, cams, sc->n_cameras, t_us[n_exp - 1]))) {
			return rc < 0 ? rc : 0; /* 1: shot again, all done there */
		}
	}
	if (rc)
		return rc;
	pthread_mutex_lock(&s->mu);
	s->t_capture_ns += mono_ns() - t0;
	pthread_mutex_unlock(&s->mu);
	{
		/* pause before a write can fail */
		struct dev_call d = {0};
		d.device = "disk";
		d.hint = "free space in the spool";
		d.op = op_disk;
		d.probe = op_disk;
		if ((rc = seq_device_call(s, &d)))
			return rc;
	}
	return 0;
}

/* ---- calibration steps (daemon/seq_calplan.h) ---- */

int seq_move_object(struct sequencer *s, double deg)
{
	int rc;

	if (s->table_known && s->table_deg == deg)
		return 0;
	if ((rc = move_tt(s, 0, deg)))
		return rc;
	s->table_deg = deg;
	s->table_known = true;
	return 0;
}

int seq_move_arc(struct sequencer *s, double deg)
{
	int rc;

	if (s->arc_known && s->arc_deg == deg)
		return 0;
	/* lamps off while the arc turns (a light step switches its own lamp on first) */
	s->arc_turning = false;
	if ((rc = seq_set_lights(s, -1)) || (rc = move_tt(s, 1, deg)))
		return rc;
	s->arc_deg = deg;
	s->arc_known = true;
	return 0;
}

int seq_capture_frames(struct sequencer *s, const int *cams, size_t n, double exposure_us,
		       struct vt_image *frames)
{
	struct camera *cc[PLAN_MAX_CAMERAS];
	struct dev_call c = {0};

	if (n > PLAN_MAX_CAMERAS)
		return -VT_ERANGE;
	for (size_t i = 0; i < n; i++)
		cc[i] = s->cam[cams[i]];
	capture_call(&c, cc, n, &exposure_us, 1, frames);
	return seq_device_call(s, &c);
}
