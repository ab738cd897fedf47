#include "daemon/sequencer.h"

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
#include "daemon/seq_expo.h"

const char *seq_state_name(enum seq_state st)
{
	static const char *const n[] = {"idle", "homing", "running", "paused",
					"faulted", "done", "aborted"};
	return (unsigned)st < sizeof(n) / sizeof(n[0]) ? n[st] : "?";
}

/*
 * The scan's background threads (merge and write, rendering ahead) yield the
 * CPU to the threads that wait on the rig: a frame collected late is wall
 * time, a file written a little later is not. Raising one's own nice value
 * needs no privilege; par_for threads inherit it.
 */
#define BACKGROUND_NICE 5
void seq_background_thread(void)
{
	id_t tid = (id_t)syscall(SYS_gettid);
	int cur;

	errno = 0;
	cur = getpriority(PRIO_PROCESS, tid);
	if (errno == 0 && setpriority(PRIO_PROCESS, tid, cur + BACKGROUND_NICE) != 0)
		vt_debug("sequencer", "cannot lower a background thread's priority: %s",
			 strerror(errno));
}

void seq_wake(struct sequencer *s)
{
	uint64_t one = 1;

	if (s->wake_fd >= 0 && write(s->wake_fd, &one, sizeof(one)) < 0) {
		/* eventfd full or closed: the main loop polls periodically anyway */
	}
}

/* Queue an event (params stolen). Call with mu held. */
void seq_emit_locked(struct sequencer *s, unsigned topic, const char *method, json_t *params)
{
	if (s->n_ev >= MAX_EVENTS) { /* nobody drains: drop the oldest */
		json_decref(s->ev[0].params);
		memmove(s->ev, s->ev + 1, (s->n_ev - 1) * sizeof(*s->ev));
		s->n_ev--;
	}
	s->ev[s->n_ev].topic = topic;
	snprintf(s->ev[s->n_ev].method, sizeof(s->ev[s->n_ev].method), "%s", method);
	s->ev[s->n_ev].params = params ? params : json_object();
	s->n_ev++;
}

void seq_emit(struct sequencer *s, unsigned topic, const char *method, json_t *params)
{
	pthread_mutex_lock(&s->mu);
	seq_emit_locked(s, topic, method, params);
	pthread_mutex_unlock(&s->mu);
	seq_wake(s);
}

void seq_set_state_locked(struct sequencer *s, enum seq_state st, const char *why)
{
	if (s->state == st)
		return;
	/* elapsed_s stops when the run ends (done, aborted, faulted, stopped) */
	if (active_state(st))
		s->t_end_ns = 0;
	else if (active_state(s->state))
		s->t_end_ns = mono_ns();
	vt_info("sequencer", "%s%s%s: %s -> %s%s%s", s->scan_id[0] ? "scan " : "", s->scan_id,
		s->scan_id[0] ? "" : "idle", seq_state_name(s->state), seq_state_name(st),
		why && *why ? ": " : "", why ? why : "");
	seq_emit_locked(s, CTRL_EV_STATE, "scan.state_changed",
		    json_pack("{s:s, s:s, s:s, s:s}", "scan_id", s->scan_id, "from",
			      seq_state_name(s->state), "to", seq_state_name(st), "reason",
			      why ? why : ""));
	s->state = st;
}

static void set_state(struct sequencer *s, enum seq_state st, const char *why)
{
	pthread_mutex_lock(&s->mu);
	seq_set_state_locked(s, st, why);
	pthread_mutex_unlock(&s->mu);
	seq_wake(s);
}

bool seq_abort_requested(struct sequencer *s)
{
	bool a;

	pthread_mutex_lock(&s->mu);
	a = s->want_abort;
	pthread_mutex_unlock(&s->mu);
	return a;
}

/* Sleep up to ms, returning early (true) on abort. */
bool seq_nap_ms(struct sequencer *s, long ms)
{
	struct timespec ts;
	bool a;

	clock_gettime(CLOCK_REALTIME, &ts);
	ts.tv_sec += ms / 1000;
	ts.tv_nsec += (ms % 1000) * 1000000L;
	if (ts.tv_nsec >= 1000000000L) {
		ts.tv_sec++;
		ts.tv_nsec -= 1000000000L;
	}
	pthread_mutex_lock(&s->mu);
	while (!s->want_abort && !s->want_resume &&
	       pthread_cond_timedwait(&s->cv, &s->mu, &ts) != ETIMEDOUT)
		;
	a = s->want_abort;
	pthread_mutex_unlock(&s->mu);
	return a;
}

void seq_sleep_until_ns(uint64_t t)
{
	uint64_t n = mono_ns();

	while (n < t) {
		struct timespec ts = {(time_t)((t - n) / 1000000000u), (long)((t - n) % 1000000000u)};
		nanosleep(&ts, NULL);
		n = mono_ns();
	}
}

void seq_snapshot(struct sequencer *s)
{
	pthread_mutex_lock(&s->mu);
	for (int i = 0; i < 2; i++) {
		s->snap.have_tt[i] = s->tt[i] != NULL;
		if (s->tt[i])
			s->snap.tt[i] = *tt_get_status(s->tt[i]);
	}
	s->snap.have_lights = s->lights != NULL;
	if (s->lights)
		s->snap.lights = *lights_get_status(s->lights);
	memcpy(s->snap.level, s->level, sizeof(s->level));
	s->snap.have_bd = s->bd != NULL;
	s->snap.bd_frames = s->bd ? bd_frames(s->bd) : 0;
	s->snap.n_cams = s->rig.n_cameras;
	for (size_t c = 0; c < s->rig.n_cameras; c++) {
		s->snap.have_cam[c] = s->cam[c] != NULL;
		if (s->cam[c])
			s->snap.cam[c] = *cam_get_status(s->cam[c]);
		snprintf(s->snap.serial[c], sizeof(s->snap.serial[c]), "%s", s->rig.cam[c].serial);
	}
	s->snap.arc_deg = s->arc_deg;
	s->snap.table_deg = s->table_deg;
	pthread_mutex_unlock(&s->mu);
}

static json_t *progress_params_locked(struct sequencer *s);

void seq_progress(struct sequencer *s, bool force)
{
	uint64_t t = mono_ns();

	if (!force && t - s->last_progress_ns < PROGRESS_MIN_NS)
		return;
	s->last_progress_ns = t;
	pthread_mutex_lock(&s->mu);
	seq_emit_locked(s, CTRL_EV_PROGRESS, "scan.progress", progress_params_locked(s));
	pthread_mutex_unlock(&s->mu);
	seq_wake(s);
}

static void end_scan(struct sequencer *s, enum seq_state st, const char *why)
{
	char *js;
	struct vt_err err;

	bool stopping;

	seq_writer_stop(s); /* every step handed over is written and journalled first */
	seq_ahead_stop(s);
	pthread_mutex_lock(&s->mu);
	stopping = s->shutdown;
	pthread_mutex_unlock(&s->mu);
	if (stopping && st == SEQ_ABORTED) {
		/* the daemon is stopping, not the operator: the scan stays resumable */
		set_state(s, SEQ_IDLE, "scannerd is stopping; the scan resumes on restart");
		return;
	}
	if (st == SEQ_DONE && s->calib) {
		int src = seq_calplan_solve(s, &err);
		if (src == -ECANCELED) {
			pthread_mutex_lock(&s->mu);
			stopping = s->shutdown;
			pthread_mutex_unlock(&s->mu);
			if (stopping) {
				set_state(s, SEQ_IDLE, "scannerd is stopping; the calibration resumes on restart");
				return;
			}
			st = SEQ_ABORTED;
			why = "aborted by the operator";
		} else if (src) {
			vt_error("sequencer", "%s", err.msg);
			st = SEQ_FAULTED;
			why = "the calibration's solve failed (see solved/scanfit.log)";
		}
	}
	if (st == SEQ_DONE && s->calib && seq_write_refs_index(s, &err)) {
		vt_error("sequencer", "%s", err.msg);
		st = SEQ_FAULTED;
		why = "cannot write references.json";
	}
	{
		json_t *o = json_pack("{s:s, s:s}", "state", seq_state_name(st), "reason",
				      why ? why : "");
		js = o ? json_dumps(o, JSON_COMPACT) : NULL;
		json_decref(o);
	}
	if (s->jr && st != SEQ_FAULTED && js &&
	    jr_append(s->jr, JR_SCAN_END, js, strlen(js), true, &err))
		vt_error("sequencer", "%s", err.msg);
	free(js);
	set_state(s, st, why);
	seq_progress(s, true);
	/*
	 * The writer and render-ahead threads are gone: hand what their arenas
	 * keep (up to M_TRIM_THRESHOLD each, above) back to the system, so a
	 * daemon running scan after scan returns to the same size between them
	 * (a 20-minute soak saw RSS creep about 2 MB per 6 minutes while
	 * malloc_stats' in-use bytes did not grow).
	 */
	malloc_trim(0);
}

void *seq_scan_thread(void *arg)
{
	struct sequencer *s = arg;
	struct vt_err err;
	uint64_t total = plan_total_steps(&s->plan);
	int rc;

	/* the waits for display latency and lamp warm-up end when due, not up to 50 us later */
	prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
	set_state(s, SEQ_HOMING, "opening devices and homing");
	if ((rc = seq_open_devices(s, &err)) == -ECANCELED) {
		end_scan(s, SEQ_ABORTED, "aborted by the operator");
		return NULL;
	}
	if (rc) {
		pthread_mutex_lock(&s->mu);
		json_decref(s->last_fault);
		s->last_fault = json_pack("{s:s, s:s, s:s, s:b}", "device", "rig", "message",
					  err.msg, "hint", "fix the rig file or scannerd.conf",
					  "active", 1);
		pthread_mutex_unlock(&s->mu);
		end_scan(s, SEQ_FAULTED, err.msg);
		return NULL;
	}
	{
		struct dev_call c = {0};
		c.device = "backdrop";
		c.hint = "start the backdrop output (scansim serve / displays)";
		c.op = seq_op_open_bd;
		c.probe = seq_op_open_bd;
		if (seq_device_call(s, &c)) {
			end_scan(s, SEQ_ABORTED, "aborted by the operator");
			return NULL;
		}
	}
	if ((rc = seq_home_all(s)) || (rc = seq_set_lights(s, -1))) {
		end_scan(s, SEQ_ABORTED, "aborted by the operator");
		return NULL;
	}
	if (seq_writer_start(s)) {
		end_scan(s, SEQ_FAULTED, "cannot start the writer threads");
		return NULL;
	}
	seq_ahead_start(s);
	set_state(s, SEQ_RUNNING, NULL);
	if (s->calib && s->cal.enabled) {
		/* a calibration plan: the operator steps, board and pin first (seq_calplan.h) */
		const char *why;
		if ((rc = seq_calplan_run(s, &why))) {
			end_scan(s, rc == -ECANCELED ? SEQ_ABORTED : SEQ_FAULTED,
				 rc == -ECANCELED ? "aborted by the operator" : why);
			return NULL;
		}
	}
	for (uint64_t id = 0; id < total; id++) {
		struct plan_step st;
		uint64_t t0;
		if (seq_checkpoint(s)) {
			end_scan(s, SEQ_ABORTED, "aborted by the operator");
			return NULL;
		}
		plan_step(&s->plan, id, s->rig.mon[RIG_BACK].width_px, s->rig.mon[RIG_BACK].height_px,
			  s->rig.mon[RIG_BOTTOM].width_px, s->rig.mon[RIG_BOTTOM].height_px, &st);
		pthread_mutex_lock(&s->mu);
		s->position = st.pos;
		s->step_id = id;
		snprintf(s->step, sizeof(s->step), "%s", plan_stage_name(st.stage));
		snprintf(s->substep, sizeof(s->substep), "%s", st.stem);
		pthread_mutex_unlock(&s->mu);
		if (!is_marked(s->done, id)) {
			t0 = mono_ns();
			st.exp_mask = seq_expo_choose(s, &st); /* adaptive: the bracket entries to shoot */
			rc = seq_apply_step(s, &st);
			pthread_mutex_lock(&s->mu);
			s->t_apply_ns += mono_ns() - t0;
			pthread_mutex_unlock(&s->mu);
			if (rc || (rc = seq_capture_step(s, &st, s->cur_set))) {
				end_scan(s, rc == -ECANCELED ? SEQ_ABORTED : SEQ_FAULTED,
					 rc == -ECANCELED ? "aborted by the operator" : "capture failed");
				return NULL;
			}
			/* the writer merges this set while the cameras fill the other */
			if ((rc = seq_writer_submit(s, &st, true, s->cur_set))) {
				end_scan(s, SEQ_FAULTED, s->write_msg);
				return NULL;
			}
			s->cur_set ^= 1;
			pthread_mutex_lock(&s->mu);
			s->t_steps_ns += mono_ns() - t0;
			s->steps_timed++;
			pthread_mutex_unlock(&s->mu);
		} else if (st.k + 1 == s->plan.steps_per_position && !is_marked(s->pos_done, st.pos)) {
			if ((rc = seq_writer_submit(s, &st, false, 0))) {
				end_scan(s, SEQ_FAULTED, s->write_msg);
				return NULL;
			}
		}
	}
	if ((rc = seq_writer_flush(s))) {
		end_scan(s, SEQ_FAULTED, s->write_msg);
		return NULL;
	}
	seq_set_lights(s, -1);
	{
		struct pattern black;
		memset(&black, 0, sizeof(black));
		black.kind = PAT_BLACK;
		seq_show(s, RIG_BACK, &black);
		seq_show(s, RIG_BOTTOM, &black);
	}
	end_scan(s, SEQ_DONE, NULL);
	return NULL;
}

/* ---- control side ---- */

int seq_create(const struct scannerd_config *cfg, int wake_fd, struct sequencer **out,
	       struct vt_err *err)
{
	struct sequencer *s = calloc(1, sizeof(*s));

	*out = NULL;
	if (!s)
		return vt_errf(err, -ENOMEM, "sequencer: out of memory");
	s->ev = calloc(MAX_EVENTS, sizeof(*s->ev));
	if (!s->ev) {
		free(s);
		return vt_errf(err, -ENOMEM, "sequencer: out of memory");
	}
	s->cfg = *cfg;
	s->wake_fd = wake_fd;
	/*
	 * Every step allocates and frees the same buffers (the merge's images,
	 * zlib's ~270 KB state per EXR tile) on the writer thread. glibc's
	 * defaults hand the freed top of that thread's arena back at once
	 * (madvise, and with it a TLB shootdown across CPUs: a tenth of the
	 * daemon's CPU time at small images). Keep up to 64 MB; blocks above
	 * 32 MB (the dynamic threshold's own ceiling) are still mapped apart.
	 */
	mallopt(M_MMAP_THRESHOLD, 32 << 20);
	mallopt(M_TRIM_THRESHOLD, 64 << 20);
	pthread_mutex_init(&s->mu, NULL);
	pthread_cond_init(&s->cv, NULL);
	pthread_cond_init(&s->writer_cv, NULL);
	pthread_mutex_init(&s->ahead_mu, NULL);
	pthread_mutex_init(&s->pa_mu, NULL);
	pthread_cond_init(&s->pa_cv, NULL);
	pthread_mutex_init(&s->meter_mu, NULL);
	pthread_cond_init(&s->ahead_cv, NULL);
	s->state = SEQ_IDLE;
	*out = s;
	return 0;
}

void seq_join_finished(struct sequencer *s)
{
	if (s->thread_started) {
		pthread_join(s->thread, NULL);
		s->thread_started = false;
	}
	jr_close(s->jr);
	s->jr = NULL;
	free(s->done);
	free(s->pos_done);
	s->done = s->pos_done = NULL;
	seq_expo_free(s);
}

void seq_destroy(struct sequencer *s)
{
	if (!s)
		return;
	pthread_mutex_lock(&s->mu);
	s->want_abort = true;
	s->shutdown = true;
	pthread_cond_broadcast(&s->cv);
	pthread_mutex_unlock(&s->mu);
	if (s->manual_started) {
		pthread_join(s->manual, NULL);
		s->manual_started = false;
	}
	seq_join_finished(s);
	seq_close_devices(s);
	for (size_t i = 0; i < s->n_ev; i++)
		json_decref(s->ev[i].params);
	free(s->ev);
	json_decref(s->last_fault);
	json_decref(s->operator_step);
	pthread_mutex_destroy(&s->mu);
	pthread_cond_destroy(&s->cv);
	pthread_cond_destroy(&s->writer_cv);
	pthread_mutex_destroy(&s->ahead_mu);
	pthread_mutex_destroy(&s->meter_mu);
	pthread_cond_destroy(&s->ahead_cv);
	free(s);
}

int seq_pause(struct sequencer *s, const char *why, struct vt_err *err)
{
	int rc = 0;

	pthread_mutex_lock(&s->mu);
	/* in a fault pause the request waits: the scan pauses again once the device is back */
	if (!active_state(s->state))
		rc = vt_errf(err, -VT_ERANGE, "no scan is running (state %s)",
			     seq_state_name(s->state));
	else {
		s->want_pause = true;
		snprintf(s->pause_why, sizeof(s->pause_why), "%s", why && *why ? why : "paused by the operator");
	}
	pthread_mutex_unlock(&s->mu);
	return rc;
}

int seq_resume(struct sequencer *s, struct vt_err *err)
{
	int rc = 0;

	pthread_mutex_lock(&s->mu);
	if (s->state != SEQ_PAUSED && !(s->want_pause && s->state == SEQ_RUNNING))
		rc = vt_errf(err, -VT_ERANGE, "the scan is not paused (state %s)",
			     seq_state_name(s->state));
	else if (s->manual_busy)
		rc = vt_errf(err, -EBUSY, "a manual move is in progress; resume when it is done");
	else {
		s->want_resume = true;
		if (!s->fault_active)
			s->want_pause = false;
		pthread_cond_broadcast(&s->cv);
	}
	pthread_mutex_unlock(&s->mu);
	return rc;
}

int seq_abort(struct sequencer *s, struct vt_err *err)
{
	int rc = 0;

	pthread_mutex_lock(&s->mu);
	if (!active_state(s->state))
		rc = vt_errf(err, -VT_ERANGE, "no scan to abort (state %s)", seq_state_name(s->state));
	else {
		s->want_abort = true;
		pthread_cond_broadcast(&s->cv);
	}
	pthread_mutex_unlock(&s->mu);
	return rc;
}

enum seq_state seq_get_state(struct sequencer *s)
{
	enum seq_state st;

	pthread_mutex_lock(&s->mu);
	st = s->state;
	pthread_mutex_unlock(&s->mu);
	return st;
}

static double elapsed_s_locked(const struct sequencer *s)
{
	uint64_t end = s->t_end_ns ? s->t_end_ns : mono_ns();

	return s->t_start_ns ? (double)(end - s->t_start_ns) / 1e9 : 0;
}

static double eta_s_locked(const struct sequencer *s)
{
	uint64_t left = s->steps_total - s->steps_done;

	if (!s->steps_timed)
		return -1;
	return (double)s->t_steps_ns / 1e9 / (double)s->steps_timed * (double)left;
}

static json_t *progress_params_locked(struct sequencer *s)
{
	return json_pack("{s:s, s:s, s:i, s:i, s:s, s:s, s:I, s:I, s:I, s:I, s:f, s:f}", "scan_id",
			 s->scan_id, "state", seq_state_name(s->state), "position", (int)s->position,
			 "positions", (int)s->positions, "step", s->step, "substep", s->substep,
			 "steps_done", (json_int_t)s->steps_done, "steps_total",
			 (json_int_t)s->steps_total, "images_captured",
			 (json_int_t)s->images_captured, "images_expected",
			 (json_int_t)s->images_expected, "elapsed_s", elapsed_s_locked(s), "eta_s",
			 eta_s_locked(s));
}

json_t *seq_status_json(struct sequencer *s)
{
	json_t *o;

	pthread_mutex_lock(&s->mu);
	o = progress_params_locked(s);
	json_object_set_new(o, "plan", json_string(s->plan_name));
	json_object_set_new(o, "kind", json_string(s->calib ? "calibration" : "scan"));
	json_object_set_new(o, "alpha_references",
			    json_string(s->calib ? "taking"
				       : !s->plan.stage[PLAN_ALPHA].enabled ? "not needed"
				       : s->no_refs ? "none" : "linked"));
	json_object_set_new(o, "scan_dir", json_string(s->scan_dir));
	json_object_set_new(o, "operator_step",
			    s->operator_step ? json_deep_copy(s->operator_step) : json_null());
	json_object_set_new(o, "calibration", seq_calplan_status_locked(s));
	json_object_set_new(o, "rig_source", json_string(s->rig_source));
	json_object_set_new(o, "step_index", json_integer((json_int_t)s->step_id));
	json_object_set_new(o, "bytes_written", json_integer((json_int_t)s->bytes_written));
	json_object_set_new(o, "pause_reason",
			    s->pause_reason[0] ? json_string(s->pause_reason) : json_null());
	json_object_set_new(o, "jobs", json_pack("{s:i, s:i, s:i, s:i}", "queued", 0, "running",
						 0, "done", 0, "failed", 0));
	json_object_set_new(o, "last_fault", s->last_fault ? json_deep_copy(s->last_fault)
							   : json_null());
	json_object_set_new(o, "time_s",
			    json_pack("{s:f, s:f, s:f, s:f, s:{s:f, s:f, s:f, s:f}, s:f, s:f, s:I}",
				      "steps", s->t_steps_ns / 1e9, "rig_state", s->t_apply_ns / 1e9,
				      "capture", s->t_capture_ns / 1e9, "merge_write",
				      s->t_write_ns / 1e9, "rig_state_parts", "motion",
				      s->t_move_ns / 1e9, "backdrop", s->t_show_ns / 1e9, "lights",
				      s->t_lights_ns / 1e9, "display_and_warmup",
				      s->t_settle_ns / 1e9, "backdrop_ahead", s->t_ahead_ns / 1e9,
				      "commit", s->t_commit_ns / 1e9, "commit_batches",
				      (json_int_t)s->commit_batches));
	/* steps whose next patterns were published during their last exposure; of them shot again */
	json_object_set_new(o, "publish_ahead",
			    json_pack("{s:I, s:I}", "steps", (json_int_t)s->pa_steps, "overlaps",
				      (json_int_t)s->pa_overlaps));
	/* arc turns started at a step with every lamp off; the light steps' waits for them */
	json_object_set_new(o, "arc_ahead",
			    json_pack("{s:I, s:f}", "turns", (json_int_t)s->arc_turns_ahead,
				      "wait_s", s->t_arc_wait_ns / 1e9));
	pthread_mutex_unlock(&s->mu);
	return o;
}

json_t *seq_rig_json(struct sequencer *s)
{
	json_t *o = json_object(), *tts = json_array(), *cams = json_array();

	pthread_mutex_lock(&s->mu);
	for (int i = 0; i < 2; i++) {
		const struct tt_status *t = &s->snap.tt[i];
		json_array_append_new(
			tts, json_pack("{s:s, s:b, s:b, s:b, s:f, s:I, s:I, s:I, s:I}", "name",
				       i ? "lights" : "object", "connected",
				       s->snap.have_tt[i] && t->connected, "homed", t->homed, "fault",
				       t->fault, "position_deg", t->position_deg, "moves",
				       (json_int_t)t->moves, "timeouts", (json_int_t)t->timeouts,
				       "reconnects", (json_int_t)t->reconnects, "errors",
				       (json_int_t)t->errors));
	}
	json_object_set_new(o, "turntables", tts);
	{
		json_t *lv = json_array();
		for (size_t l = 0; l < RIG_MAX_LIGHTS && l < s->rig.n_lights; l++)
			json_array_append_new(lv, json_integer(s->snap.level[l]));
		json_object_set_new(
			o, "lights",
			json_pack("{s:b, s:I, s:I, s:I, s:o}", "connected",
				  s->snap.have_lights && s->snap.lights.connected, "transfers",
				  (json_int_t)s->snap.lights.transfers, "errors",
				  (json_int_t)s->snap.lights.errors, "reopens",
				  (json_int_t)s->snap.lights.reopens, "levels", lv));
	}
	json_object_set_new(o, "backdrop",
			    json_pack("{s:s, s:b, s:I}", "backend", s->cfg.backdrop, "connected",
				      s->snap.have_bd, "frames", (json_int_t)s->snap.bd_frames));
	for (size_t c = 0; c < s->snap.n_cams; c++) {
		const struct cam_status *cs = &s->snap.cam[c];
		json_array_append_new(
			cams, json_pack("{s:i, s:s, s:b, s:I, s:I, s:I, s:I, s:I, s:{s:f, s:f, s:f}}",
					"index", (int)c, "serial", s->snap.serial[c], "connected",
					s->snap.have_cam[c] && cs->connected, "frames",
					(json_int_t)cs->frames, "retries", (json_int_t)cs->retries,
					"timeouts", (json_int_t)cs->timeouts, "bad_buffers",
					(json_int_t)cs->bad_buffers, "reconnects",
					(json_int_t)cs->reconnects, "time_s", "set_exposure",
					cs->t_set_s, "trigger", cs->t_trigger_s, "wait", cs->t_wait_s));
	}
	json_object_set_new(o, "cameras", cams);
	pthread_mutex_unlock(&s->mu);
	return o;
}

void seq_status_line(struct sequencer *s, char *buf, size_t size)
{
	pthread_mutex_lock(&s->mu);
	if (s->state == SEQ_IDLE)
		snprintf(buf, size, "idle");
	else
		snprintf(buf, size, "%s%s %s: position %zu/%zu, %s %s, %llu/%llu images%s%s",
			 s->calib ? "calibration " : "", seq_state_name(s->state), s->scan_id, s->position + 1, s->positions,
			 s->step, s->substep, (unsigned long long)s->images_captured,
			 (unsigned long long)s->images_expected, s->pause_reason[0] ? " — " : "",
			 s->pause_reason);
	pthread_mutex_unlock(&s->mu);
}

size_t seq_drain_events(struct sequencer *s,
			void (*fn)(void *user, unsigned topic, const char *method, json_t *params),
			void *user)
{
	struct event local[256];
	size_t total = 0;

	for (;;) {
		size_t n;
		pthread_mutex_lock(&s->mu);
		n = s->n_ev < 256 ? s->n_ev : 256;
		memcpy(local, s->ev, n * sizeof(*local));
		memmove(s->ev, s->ev + n, (s->n_ev - n) * sizeof(*s->ev));
		s->n_ev -= n;
		pthread_mutex_unlock(&s->mu);
		if (!n)
			return total;
		for (size_t i = 0; i < n; i++)
			fn(user, local[i].topic, local[i].method, local[i].params);
		total += n;
	}
}
