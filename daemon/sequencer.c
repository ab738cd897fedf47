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

#include "daemon/commit.h"
#include "daemon/control.h"
#include "daemon/journal.h"
#include "lib/plan.h"
#include "daemon/spool.h"
#include "drivers/backdrop.h"
#include "drivers/camera.h"
#include "drivers/lights.h"
#include "drivers/turntable.h"
#include "lib/atomic_file.h"
#include "lib/capture_set.h"
#include "lib/log.h"
#include "lib/parallel.h"
#include "lib/rig.h"
#include "workers/hdr.h"

#define PROGRESS_MIN_NS 200000000ull /* at most 5 progress events per second */
#define HOME_TIMEOUT_MS 600000
#define MOVE_TIMEOUT_MS 600000
#define MAX_EVENTS 10000

struct event {
	unsigned topic;
	char method[40];
	json_t *params;
};

/* Device counters copied for the control thread after every device call. */
struct rig_snapshot {
	bool have_tt[2];
	struct tt_status tt[2];
	bool have_lights;
	struct lights_status lights;
	uint8_t level[RIG_MAX_LIGHTS];
	bool have_bd;
	unsigned long bd_frames;
	size_t n_cams;
	bool have_cam[RIG_MAX_CAMERAS];
	struct cam_status cam[RIG_MAX_CAMERAS];
	char serial[RIG_MAX_CAMERAS][32];
	double arc_deg, table_deg;
};

struct sequencer {
	struct scannerd_config cfg;
	int wake_fd;
	pthread_t thread;
	bool thread_started;
	pthread_mutex_t mu;
	pthread_cond_t cv;

	/* requests from the control side (under mu) */
	bool want_pause, want_resume, want_abort;
	bool shutdown;          /* daemon stopping: leave the scan resumable */
	char pause_why[256];

	/* status (under mu) */
	enum seq_state state;
	char scan_id[128], plan_name[64], scan_dir[PATH_MAX];
	size_t position, positions;
	char step[16], substep[48];
	uint64_t step_id, steps_total, steps_done, steps_done_here;
	uint64_t images_captured, images_expected, bytes_written;
	uint64_t t_start_ns, t_steps_ns;  /* wall start; time spent in timed steps */
	uint64_t t_apply_ns, t_capture_ns, t_write_ns; /* where the step time goes */
	uint64_t t_move_ns, t_show_ns, t_lights_ns, t_settle_ns; /* parts of t_apply_ns */
	uint64_t t_ahead_ns;    /* backdrops rendered ahead during captures (part of capture) */
	uint64_t t_commit_ns, commit_batches; /* syncs and journal, overlapped; batches of steps */
	char pause_reason[512];
	json_t *last_fault;     /* owned */
	bool fault_active;
	struct rig_snapshot snap;
	bool calib;             /* this run takes the alpha references (scan.calibrate) */
	bool no_refs;           /* a scan without alpha references (allow_no_references) */
	char ref_dir[PATH_MAX]; /* <spool>/references/<plan> */
	char ref_hint[PATH_MAX + 64]; /* "scanctl calibrate PLAN" for messages */

	/* manual moves (rig.move / rig.home) on their own thread (flags under mu) */
	pthread_t manual;
	bool manual_started, manual_busy, manual_home, rig_moved;
	int manual_which;       /* 0 object, 1 lights, -1 both (home) */
	double manual_deg;

	struct event *ev;       /* queue (under mu) */
	size_t n_ev;

	/* owned by the scan thread */
	struct rig rig;
	struct plan plan;
	struct journal *jr;
	uint8_t *done;          /* one byte per step (is_marked / mark: atomic) */
	uint8_t *pos_done;      /* one byte per position (the same) */
	struct turntable *tt[2];/* 0 object, 1 light arc */
	struct lights *lights;
	struct backdrop *bd;
	struct camera *cam[RIG_MAX_CAMERAS];
	/* two sets of frame buffers: the writer merges one while the cameras fill the other */
	struct vt_image dn[2][RIG_MAX_CAMERAS][PLAN_MAX_BRACKET];
	int cur_set;
	/* the writer thread: HDR merge, EXR files, journal, captures.json (one job at a time) */
	pthread_t writer;
	bool writer_started, wq_busy, wq_stop, wq_capture;
	pthread_cond_t wcv;
	struct plan_step wq_step;
	int wq_set;
	int write_rc;
	char write_msg[512];
	/* the committer (daemon/commit.h): written steps made durable and journalled in batches */
	struct committer *commit;
	size_t made_pos[RIG_MAX_CAMERAS]; /* 1 + the position whose folder each camera has */
	/* the backdrop renderer: the next step's patterns, rendered during this step's capture */
	pthread_t ahead;
	bool ahead_started, ahead_busy, ahead_stop;
	uint64_t ahead_id;      /* the step to render (under amu) */
	pthread_mutex_t amu;
	pthread_cond_t acv;
	uint64_t steps_timed;
	bool table_known, arc_known;
	double table_deg, arc_deg;
	uint8_t level[RIG_MAX_LIGHTS];
	bool levels_unknown;    /* after a (re)start: send the levels even if unchanged */
	uint64_t lamp_ready_ns;
	uint64_t last_progress_ns;
};

const char *seq_state_name(enum seq_state st)
{
	static const char *const n[] = {"idle", "homing", "running", "paused",
					"faulted", "done", "aborted"};
	return (unsigned)st < sizeof(n) / sizeof(n[0]) ? n[st] : "?";
}

static uint64_t now_ns(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

/*
 * done[] and pos_done[] are marked by the writer thread (and by the journal
 * replay before the scan thread starts) and read by the scan thread: one
 * byte each, accessed atomically (release / acquire).
 */
/*
 * The scan's background threads (merge and write, rendering ahead) yield the
 * CPU to the threads that wait on the rig: a frame collected late is wall
 * time, a file written a little later is not. Raising one's own nice value
 * needs no privilege; par_for threads inherit it.
 */
#define BACKGROUND_NICE 5
static void background_thread(void)
{
	id_t tid = (id_t)syscall(SYS_gettid);
	int cur;

	errno = 0;
	cur = getpriority(PRIO_PROCESS, tid);
	if (errno == 0 && setpriority(PRIO_PROCESS, tid, cur + BACKGROUND_NICE) != 0)
		vt_debug("sequencer", "cannot lower a background thread's priority: %s",
			 strerror(errno));
}

static bool is_marked(const uint8_t *flags, uint64_t i)
{
	return __atomic_load_n(&flags[i], __ATOMIC_ACQUIRE) != 0;
}

static void mark(uint8_t *flags, uint64_t i)
{
	__atomic_store_n(&flags[i], 1, __ATOMIC_RELEASE);
}

static void wake(struct sequencer *s)
{
	uint64_t one = 1;

	if (s->wake_fd >= 0 && write(s->wake_fd, &one, sizeof(one)) < 0) {
		/* eventfd full or closed: the main loop polls periodically anyway */
	}
}

/* Queue an event (params stolen). Call with mu held. */
static void emit_locked(struct sequencer *s, unsigned topic, const char *method, json_t *params)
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

static void emit(struct sequencer *s, unsigned topic, const char *method, json_t *params)
{
	pthread_mutex_lock(&s->mu);
	emit_locked(s, topic, method, params);
	pthread_mutex_unlock(&s->mu);
	wake(s);
}

static void set_state_locked(struct sequencer *s, enum seq_state st, const char *why)
{
	if (s->state == st)
		return;
	vt_info("sequencer", "%s%s%s: %s -> %s%s%s", s->scan_id[0] ? "scan " : "", s->scan_id,
		s->scan_id[0] ? "" : "idle", seq_state_name(s->state), seq_state_name(st),
		why && *why ? ": " : "", why ? why : "");
	emit_locked(s, CTRL_EV_STATE, "scan.state_changed",
		    json_pack("{s:s, s:s, s:s, s:s}", "scan_id", s->scan_id, "from",
			      seq_state_name(s->state), "to", seq_state_name(st), "reason",
			      why ? why : ""));
	s->state = st;
}

static void set_state(struct sequencer *s, enum seq_state st, const char *why)
{
	pthread_mutex_lock(&s->mu);
	set_state_locked(s, st, why);
	pthread_mutex_unlock(&s->mu);
	wake(s);
}

static bool abort_requested(struct sequencer *s)
{
	bool a;

	pthread_mutex_lock(&s->mu);
	a = s->want_abort;
	pthread_mutex_unlock(&s->mu);
	return a;
}

/* Sleep up to ms, returning early (true) on abort. */
static bool nap(struct sequencer *s, long ms)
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

static void sleep_until_ns(uint64_t t)
{
	uint64_t n = now_ns();

	while (n < t) {
		struct timespec ts = {(time_t)((t - n) / 1000000000u), (long)((t - n) % 1000000000u)};
		nanosleep(&ts, NULL);
		n = now_ns();
	}
}

static void snapshot(struct sequencer *s)
{
	pthread_mutex_lock(&s->mu);
	for (int i = 0; i < 2; i++) {
		s->snap.have_tt[i] = s->tt[i] != NULL;
		if (s->tt[i])
			s->snap.tt[i] = s->tt[i]->st;
	}
	s->snap.have_lights = s->lights != NULL;
	if (s->lights)
		s->snap.lights = s->lights->st;
	memcpy(s->snap.level, s->level, sizeof(s->level));
	s->snap.have_bd = s->bd != NULL;
	s->snap.bd_frames = s->bd ? s->bd->frames : 0;
	s->snap.n_cams = s->rig.n_cameras;
	for (size_t c = 0; c < s->rig.n_cameras; c++) {
		s->snap.have_cam[c] = s->cam[c] != NULL;
		if (s->cam[c])
			s->snap.cam[c] = s->cam[c]->st;
		snprintf(s->snap.serial[c], sizeof(s->snap.serial[c]), "%s", s->rig.cam[c].serial);
	}
	s->snap.arc_deg = s->arc_deg;
	s->snap.table_deg = s->table_deg;
	pthread_mutex_unlock(&s->mu);
}

/* A viewpoint's folder: captures/p<pos>/c<cam> of a scan, p<pos>/c<cam> of a calibration. */
static const char *run_viewpoint_dir(const struct sequencer *s, size_t pos, int cam, char *buf,
				     size_t size)
{
	if (s->calib) {
		snprintf(buf, size, "%s/p%03zu/c%d", s->scan_dir, pos, cam);
		return buf;
	}
	return spool_viewpoint_dir(s->scan_dir, pos, cam, buf, size);
}

/* ---- faults: retry with backoff, then pause until the device is back ---- */

struct dev_call;
typedef int (*dev_fn)(struct sequencer *s, struct dev_call *c, struct vt_err *err);

struct dev_call {
	const char *device;     /* "turntable object", "camera VT0", "lights", "backdrop", "disk" */
	const char *hint;       /* what the operator can do */
	dev_fn op, probe;
	/* arguments */
	struct turntable *tt;
	double target;
	const int *channels;
	const uint8_t *values;
	size_t n;
	int monitor;
	const struct pattern *pat;
	struct camera *const *cams;
	size_t n_cams;
	const double *exposure_us;  /* op_capture: the bracket, n_exp exposures */
	size_t n_exp;
	struct vt_image *dn;        /* n_cams x n_exp frames, camera-major */
	void (*on_trigger)(void *arg, size_t j); /* op_capture: work overlapping exposure j */
	void *trigger_arg;
};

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
	emit_locked(s, CTRL_EV_FAULT, "scan.fault_raised",
		    json_pack("{s:s, s:s, s:s, s:s}", "scan_id", s->scan_id, "device", c->device,
			      "message", msg, "hint", c->hint));
	set_state_locked(s, SEQ_PAUSED, why);
	pthread_mutex_unlock(&s->mu);
	wake(s);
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
	emit_locked(s, CTRL_EV_FAULT, "scan.fault_cleared",
		    json_pack("{s:s, s:s}", "scan_id", s->scan_id, "device", c->device));
	set_state_locked(s, SEQ_RUNNING, "fault cleared");
	pthread_mutex_unlock(&s->mu);
	wake(s);
}

/* Run c->op with retries; stays away -> pause until c->probe passes. 0, or -ECANCELED (abort). */
static int device_call(struct sequencer *s, struct dev_call *c)
{
	struct vt_err err;
	int rc;

	for (;;) {
		long backoff = s->cfg.retry_backoff_ms;
		for (long attempt = 0; attempt < s->cfg.retry_max; attempt++) {
			if (abort_requested(s))
				return -ECANCELED;
			err.msg[0] = 0;
			rc = c->op(s, c, &err);
			snapshot(s);
			if (rc == 0)
				return 0;
			if (rc == -VT_ECONFIG)
				break; /* retrying a configuration error cannot help */
			if (attempt + 1 < s->cfg.retry_max) {
				vt_warn("sequencer", "%s (attempt %ld of %ld, retrying in %ld ms)",
					err.msg, attempt + 1, s->cfg.retry_max, backoff);
				if (nap(s, backoff))
					return -ECANCELED;
				backoff = backoff * 2 > s->cfg.retry_backoff_max_ms
						  ? s->cfg.retry_backoff_max_ms
						  : backoff * 2;
			}
		}
		raise_fault(s, c, err.msg);
		for (;;) {
			bool by_op;
			if (nap(s, s->cfg.reconnect_poll_ms))
				return -ECANCELED;
			pthread_mutex_lock(&s->mu);
			by_op = s->want_resume;
			s->want_resume = false;
			pthread_mutex_unlock(&s->mu);
			err.msg[0] = 0;
			rc = c->probe ? c->probe(s, c, &err) : 0;
			snapshot(s);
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

/* Answering, and no latched drive fault (a stall waits for the operator). */
static int probe_tt(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	int rc = tt_poll(c->tt, err);

	(void)s;
	if (rc == 0 && c->tt->st.fault)
		return vt_errf(err, -VT_EDEVICE,
			       "turntable %s: drive fault %d latched; clear the cause, then "
			       "scanctl resume", c->tt->name, c->tt->st.fault_code);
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

static int op_open_bd(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	(void)c;
	if (s->bd)
		return 0;
	return bd_open(s->cfg.backdrop, &s->rig, &s->bd, err);
}

static int op_capture(struct sequencer *s, struct dev_call *c, struct vt_err *err)
{
	int rc = cam_capture_bracket(c->cams, c->n_cams, c->exposure_us, c->n_exp, c->dn,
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
		if (!c->cams[i]->st.connected && (rc = cam_reconnect(c->cams[i], err)))
			return rc;
	for (size_t i = 0; i < c->n_cams; i++)
		dn[i] = c->dn[i * c->n_exp]; /* each camera's own first frame buffer */
	rc = cam_capture_all(c->cams, c->n_cams, c->exposure_us[0], dn, (int)s->cfg.retry_max,
			     err);
	for (size_t i = 0; i < c->n_cams; i++)
		c->dn[i * c->n_exp] = dn[i];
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

static int open_devices(struct sequencer *s, struct vt_err *err)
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
		if (abort_requested(s))
			return vt_errf(err, -ECANCELED, "aborted");
		rc = cam_open(s->cfg.camera_driver, &s->rig.cam[c], (int)c, s->plan.gain_db,
			      (int)s->cfg.frame_timeout_ms, &s->cam[c], &e2);
		if (rc && !s->cam[c])
			return vt_errf(err, rc, "%s", e2.msg);
		if (rc)
			vt_warn("sequencer", "%s (will retry)", e2.msg);
	}
	snapshot(s);
	return 0;
}

static void close_devices(struct sequencer *s)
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
				img_free(&s->dn[k][c][j]);
	}
	s->table_known = s->arc_known = false;
}

/* ---- the scan ---- */

static int move_tt(struct sequencer *s, int which, double target)
{
	char dev[32];
	struct dev_call c = {0};

	snprintf(dev, sizeof(dev), "turntable %s", which ? "lights" : "object");
	c.device = dev;
	c.hint = "check the drive's power and cable; after a stall clear the table, then scanctl resume";
	c.op = op_move;
	c.probe = probe_tt;
	c.tt = s->tt[which];
	c.target = target;
	return device_call(s, &c);
}

static int home_all(struct sequencer *s)
{
	for (int i = 0; i < 2; i++) {
		struct dev_call c = {0};
		c.device = i ? "turntable lights" : "turntable object";
		c.hint = "check the drive's power and cable";
		c.op = op_home;
		c.probe = probe_tt;
		c.tt = s->tt[i];
		int rc = device_call(s, &c);
		if (rc)
			return rc;
	}
	s->table_known = s->arc_known = true;
	s->table_deg = s->arc_deg = 0;
	return 0;
}

static int set_lights(struct sequencer *s, int lit)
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
	if (!changed && !s->levels_unknown && s->lights->st.connected)
		return 0;
	c.device = "lights";
	c.hint = "check the USB cable of the light array";
	c.op = op_lights;
	c.probe = probe_lights;
	c.channels = ch;
	c.values = v;
	c.n = n;
	if ((rc = device_call(s, &c)))
		return rc;
	s->levels_unknown = false;
	for (size_t l = 0; l < s->rig.n_lights; l++)
		s->level[l] = v[l];
	if (turned_on) {
		double ms = s->rig.light[lit].warmup_ms * s->cfg.time_scale;
		s->lamp_ready_ns = now_ns() + (uint64_t)(ms * 1e6);
	}
	return 0;
}

static void ahead_wait(struct sequencer *s);

static int show(struct sequencer *s, int m, const struct pattern *pat)
{
	struct dev_call c = {0};

	ahead_wait(s); /* the backdrop has one owner at a time */
	if ((size_t)m >= s->rig.n_monitors)
		return 0;
	c.device = "backdrop";
	c.hint = "check the backdrop output (scansim serve / display cable)";
	c.op = op_show;
	c.monitor = m;
	c.pat = pat;
	return device_call(s, &c);
}

/* Put the rig in the step's state and wait until it is there (DESIGN §1). */
static int apply_step(struct sequencer *s, const struct plan_step *st)
{
	uint64_t t0 = now_ns(), t1, t2, t3;
	int rc;

	if (!s->table_known || s->table_deg != st->turntable_deg) {
		if ((rc = move_tt(s, 0, st->turntable_deg)))
			return rc;
		s->table_deg = st->turntable_deg;
		s->table_known = true;
	}
	if (st->light >= 0 && (!s->arc_known || s->arc_deg != st->arc_deg)) {
		/* lamps off while the arc turns, so no light image sees a moving lamp */
		if ((rc = set_lights(s, -1)) || (rc = move_tt(s, 1, st->arc_deg)))
			return rc;
		s->arc_deg = st->arc_deg;
		s->arc_known = true;
	}
	t1 = now_ns();
	if ((rc = show(s, RIG_BACK, &st->back)) || (rc = show(s, RIG_BOTTOM, &st->bottom)))
		return rc;
	t2 = now_ns();
	if ((rc = set_lights(s, st->light)))
		return rc;
	t3 = now_ns();
	bd_wait_visible(s->bd);
	if (st->light >= 0)
		sleep_until_ns(s->lamp_ready_ns);
	pthread_mutex_lock(&s->mu);
	s->t_move_ns += t1 - t0;
	s->t_show_ns += t2 - t1;
	s->t_lights_ns += t3 - t2;
	s->t_settle_ns += now_ns() - t3;
	pthread_mutex_unlock(&s->mu);
	return 0;
}

/*
 * While the cameras expose a step: render the next step's backdrops ahead
 * (bd_prepare) on the renderer thread, so that showing them costs a
 * publication, not a render. The renderer and the scan thread take turns
 * with the backdrop: show() waits for the renderer first.
 */
struct ahead_job {
	struct sequencer *s;
	uint64_t id;            /* the step after the one being shot */
	size_t at;              /* kick_at: the exposure (in shooting order) it starts at */
};

static void render_ahead(struct sequencer *s, uint64_t id)
{
	struct plan_step nx;
	struct vt_err err;
	uint64_t t0 = now_ns();

	if (!s->bd || id >= plan_total_steps(&s->plan) || is_marked(s->done, id))
		return;
	plan_step(&s->plan, id, s->rig.mon[RIG_BACK].width_px, s->rig.mon[RIG_BACK].height_px,
		  s->rig.mon[RIG_BOTTOM].width_px, s->rig.mon[RIG_BOTTOM].height_px, &nx);
	/* a failure here only means bd_show() renders it itself (and reports) */
	if ((size_t)RIG_BACK < s->rig.n_monitors)
		bd_prepare(s->bd, RIG_BACK, &nx.back, &err);
	if ((size_t)RIG_BOTTOM < s->rig.n_monitors)
		bd_prepare(s->bd, RIG_BOTTOM, &nx.bottom, &err);
	pthread_mutex_lock(&s->mu);
	s->t_ahead_ns += now_ns() - t0;
	pthread_mutex_unlock(&s->mu);
}

static void *ahead_main(void *arg)
{
	struct sequencer *s = arg;

	background_thread();

	pthread_mutex_lock(&s->amu);
	for (;;) {
		while (!s->ahead_busy && !s->ahead_stop)
			pthread_cond_wait(&s->acv, &s->amu);
		if (!s->ahead_busy)
			break;
		uint64_t id = s->ahead_id;
		pthread_mutex_unlock(&s->amu);
		render_ahead(s, id);
		pthread_mutex_lock(&s->amu);
		s->ahead_busy = false;
		pthread_cond_broadcast(&s->acv);
	}
	pthread_mutex_unlock(&s->amu);
	return NULL;
}

/* Wait until the renderer is idle (it has the backdrop while busy). */
static void ahead_wait(struct sequencer *s)
{
	if (!s->ahead_started)
		return;
	pthread_mutex_lock(&s->amu);
	while (s->ahead_busy)
		pthread_cond_wait(&s->acv, &s->amu);
	pthread_mutex_unlock(&s->amu);
}

/* Hand step a->id to the renderer; returns at once (any thread). */
static void ahead_kick(const struct ahead_job *a)
{
	struct sequencer *s = a->s;
	uint64_t id = a->id;

	if (!s->ahead_started) {
		render_ahead(s, id);
		return;
	}
	pthread_mutex_lock(&s->amu);
	while (s->ahead_busy)
		pthread_cond_wait(&s->acv, &s->amu);
	s->ahead_id = id;
	s->ahead_busy = true;
	pthread_cond_broadcast(&s->acv);
	pthread_mutex_unlock(&s->amu);
}

static void ahead_start(struct sequencer *s)
{
	s->ahead_busy = s->ahead_stop = false;
	s->ahead_started = pthread_create(&s->ahead, NULL, ahead_main, s) == 0;
	if (!s->ahead_started) /* then the captures render ahead themselves */
		vt_warn("sequencer", "cannot start the backdrop renderer thread");
}

static void ahead_stop(struct sequencer *s)
{
	if (!s->ahead_started)
		return;
	pthread_mutex_lock(&s->amu);
	s->ahead_stop = true;
	pthread_cond_broadcast(&s->acv);
	pthread_mutex_unlock(&s->amu);
	pthread_join(s->ahead, NULL);
	s->ahead_started = false;
}

/* Shoot the step's exposures on all its cameras into frame set `set`; then check the disk. */
static void kick_at(void *arg, size_t j)
{
	struct ahead_job *a = arg;

	if (j == a->at)
		ahead_kick(a);
}

static int capture_step(struct sequencer *s, const struct plan_step *st, int set)
{
	struct ahead_job ahead = {s, st->id + 1, 0};
	const struct plan_step *sc = st; /* the step's cameras (a sweep: its monitor's) */
	struct camera *cams[PLAN_MAX_CAMERAS];
	struct vt_image dn[PLAN_MAX_CAMERAS * PLAN_MAX_BRACKET];
	double t_us[PLAN_MAX_BRACKET];
	size_t idx[PLAN_MAX_BRACKET];   /* bracket entry of the k-th exposure shot */
	size_t n_exp = st->hdr ? s->plan.n_bracket : 1;
	struct dev_call c = {0};
	uint64_t t0 = now_ns();
	int rc;
	bool down;

	for (size_t i = 0; i < sc->n_cameras; i++)
		cams[i] = s->cam[sc->camera[i]];
	/*
	 * The bracket is shot up or down, starting at the end the cameras are
	 * already set to: one exposure change fewer per step. Frames stay
	 * indexed by bracket entry, so the merge does not see the order.
	 */
	down = n_exp > 1 && sc->n_cameras && cams[0] &&
	       cams[0]->exposure_us == s->plan.bracket_us[n_exp - 1];
	for (size_t k = 0; k < n_exp; k++) {
		idx[k] = down ? n_exp - 1 - k : k;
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
			dn[i * n_exp + k] = s->dn[set][sc->camera[i]][idx[k]];
	/* one bracket for every camera of the step: the rig holds still throughout */
	c.device = "cameras";
	c.hint = "check the camera's power and network link";
	c.op = op_capture;
	c.probe = probe_cams;
	c.cams = cams;
	c.n_cams = sc->n_cameras;
	c.exposure_us = t_us;
	c.n_exp = n_exp;
	c.dn = dn;
	c.on_trigger = kick_at;
	c.trigger_arg = &ahead;
	rc = device_call(s, &c);
	for (size_t i = 0; i < sc->n_cameras; i++)
		for (size_t k = 0; k < n_exp; k++) /* buffers allocated on first use */
			s->dn[set][sc->camera[i]][idx[k]] = dn[i * n_exp + k];
	if (rc)
		return rc;
	pthread_mutex_lock(&s->mu);
	s->t_capture_ns += now_ns() - t0;
	pthread_mutex_unlock(&s->mu);
	{
		/* pause before a write can fail */
		struct dev_call d = {0};
		d.device = "disk";
		d.hint = "free space in the spool";
		d.op = op_disk;
		d.probe = op_disk;
		if ((rc = device_call(s, &d)))
			return rc;
	}
	return 0;
}

/* One camera's share of write_step (on a par_for thread, or the writer itself). */
struct write_job {
	struct sequencer *s;
	const struct plan_step *st;
	int set;
	size_t n_exp;
	int rc[PLAN_MAX_CAMERAS];
	struct vt_err err[PLAN_MAX_CAMERAS];
	uint64_t bytes[PLAN_MAX_CAMERAS];
	size_t n_files[PLAN_MAX_CAMERAS];
	char *files[PLAN_MAX_CAMERAS][1 + PLAN_MAX_BRACKET];
};

/* Remember a file written uncommitted (or, out of memory, remove it). */
static int job_file(struct write_job *w, size_t i, const char *path, struct vt_err *err)
{
	char *p = strdup(path), tmp[PATH_MAX + 72];

	if (!p) {
		if (!af_tmp_path(path, tmp, sizeof(tmp)))
			af_abort(tmp);
		return vt_errf(err, -ENOMEM, "writing %s: out of memory", path);
	}
	w->files[i][w->n_files[i]++] = p;
	return 0;
}

static int write_camera(struct write_job *w, size_t i)
{
	struct sequencer *s = w->s;
	const struct plan_step *st = w->st;
	int cam = st->camera[i];
	struct hdr_exposure ex[PLAN_MAX_BRACKET];
	struct vt_image rad = {0}, flags = {0};
	struct vt_err *err = &w->err[i];
	char dir[PATH_MAX], path[PATH_MAX + 64];
	uint64_t b = 0;
	double gain = pow(10.0, s->plan.gain_db / 20.0);
	int rc;

	for (size_t j = 0; j < w->n_exp; j++) {
		ex[j].dn = &s->dn[w->set][cam][j];
		ex[j].exposure_ms = (st->hdr ? s->plan.bracket_us[j] : s->plan.single_us) / 1000;
		ex[j].gain = gain;
	}
	run_viewpoint_dir(s, st->pos, cam, dir, sizeof(dir));
	if ((rc = hdr_merge(&s->rig.cam[cam], ex, w->n_exp, NULL, &rad, &flags, err)))
		return rc;
	/* a calibration writes the object-free reference of the same backdrop */
	snprintf(path, sizeof(path), "%s/%s", dir, s->calib ? st->image.reference : st->image.file);
	/* R, G, B and the merge's saturation flags (daemon/spool.h), committed with the batch */
	rc = spool_write_capture_uncommitted(path, &rad, &flags, s->plan.tile_px, &b, err);
	img_free(&rad);
	img_free(&flags);
	if (rc || (rc = job_file(w, i, path, err)))
		return rc;
	w->bytes[i] += b;
	if (s->plan.keep_raw && !s->calib)
		for (size_t j = 0; j < w->n_exp; j++) {
			snprintf(path, sizeof(path), "%s/%s.e%zu.exr", dir, st->stem, j);
			if ((rc = spool_write_exr_uncommitted(path, &s->dn[w->set][cam][j],
							      s->plan.tile_px, &b, err)) ||
			    (rc = job_file(w, i, path, err)))
				return rc;
			w->bytes[i] += b;
		}
	return 0;
}

static void write_range(void *ctx, size_t begin, size_t end, int thread)
{
	struct write_job *w = ctx;

	(void)thread;
	for (size_t i = begin; i < end; i++)
		w->rc[i] = write_camera(w, i);
}

/* Below this many pixels a step's cameras are merged one after another: a thread costs more. */
#define WRITE_PAR_MIN_PX ((size_t)256 * 256)

/*
 * Merge the step's captures from frame set `set` and write their files
 * uncommitted into e (writer thread): the step's cameras side by side when
 * the images are large enough to be worth a thread each, the first failure
 * in camera order reported. On failure no file of the step is left.
 */
static int write_step(struct sequencer *s, const struct plan_step *st, int set,
		      struct commit_entry *e, struct vt_err *err)
{
	const struct plan_step *sc = st; /* the step's cameras */
	struct write_job *w = calloc(1, sizeof(*w));
	size_t px = 0, n_files = 0;
	int rc = 0;

	if (!w)
		return vt_errf(err, -ENOMEM, "writing step %s: out of memory", st->stem);
	w->s = s;
	w->st = st;
	w->set = set;
	w->n_exp = st->hdr ? s->plan.n_bracket : 1;
	for (size_t i = 0; i < sc->n_cameras && !rc; i++) { /* folders first, one at a time */
		char dir[PATH_MAX];
		int cam = sc->camera[i];
		if (s->made_pos[cam] == st->pos + 1)
			continue; /* made for an earlier step of this position */
		run_viewpoint_dir(s, st->pos, cam, dir, sizeof(dir));
		if (!(rc = af_mkdirs(dir, err)))
			s->made_pos[cam] = st->pos + 1;
	}
	for (size_t i = 0; i < sc->n_cameras; i++)
		px += s->rig.cam[sc->camera[i]].width * s->rig.cam[sc->camera[i]].height;
	if (!rc) {
		if (sc->n_cameras > 1 && px / sc->n_cameras >= WRITE_PAR_MIN_PX)
			par_for(sc->n_cameras, 1, (int)sc->n_cameras, write_range, w);
		else
			write_range(w, 0, sc->n_cameras, 0);
		for (size_t i = 0; i < sc->n_cameras; i++) {
			if (w->rc[i] && !rc) {
				rc = w->rc[i];
				*err = w->err[i];
			}
			n_files += w->n_files[i];
		}
	}
	e->files = rc ? NULL : calloc(n_files ? n_files : 1, sizeof(*e->files));
	if (!rc && !e->files)
		rc = vt_errf(err, -ENOMEM, "writing step %s: out of memory", st->stem);
	for (size_t i = 0; i < sc->n_cameras; i++) {
		for (size_t k = 0; k < w->n_files[i]; k++) {
			if (!rc) {
				e->files[e->n_files++] = w->files[i][k];
				continue;
			}
			char tmp[PATH_MAX + 8];
			if (!af_tmp_path(w->files[i][k], tmp, sizeof(tmp)))
				af_abort(tmp);
			free(w->files[i][k]);
		}
		if (!rc && !w->rc[i]) {
			e->bytes += w->bytes[i];
			e->images++;
		}
	}
	free(w);
	return rc;
}

static int copy_file(const char *from, const char *to, struct vt_err *err);

/*
 * Put the reference `name` of calibration viewpoint (pos, cam) into the
 * scan's viewpoint folder vdir: a hard link made under a temp name and
 * renamed over (atomic, and idempotent on resume); a copy where the spool
 * cannot link (another file system).
 */
static int link_reference(struct sequencer *s, size_t pos, int cam, const char *vdir,
			  const char *name, struct vt_err *err)
{
	char from[PATH_MAX + 192], to[PATH_MAX + 192], tmp[PATH_MAX + 200];
	int rc;

	snprintf(from, sizeof(from), "%s/p%03zu/c%d/%s", s->ref_dir, pos, cam, name);
	snprintf(to, sizeof(to), "%s/%s", vdir, name);
	if ((rc = af_tmp_path(to, tmp, sizeof(tmp))))
		return vt_errf(err, rc, "%s: path too long", to);
	unlink(tmp);
	if (link(from, tmp) == 0) {
		if (rename(tmp, to)) {
			rc = -errno;
			unlink(tmp);
			return vt_errf(err, rc, "renaming %s to %s: %s", tmp, to, strerror(-rc));
		}
		/* a position finished again after a restart: `to` was already this
		 * link, and rename() of two links to one file does nothing */
		unlink(tmp);
		return af_sync_dir(to, err);
	}
	if (errno == ENOENT && access(from, F_OK))
		return vt_errf(err, -VT_EMISSING,
			       "reference image %s is missing: run `%s` with the turntable empty",
			       from, s->ref_hint);
	return copy_file(from, to, err);
}

/*
 * A viewpoint's captures.json for every camera that took part at position
 * pos, after linking its alpha references in; a calibration only journals
 * the position.
 */
static int finish_position(struct sequencer *s, size_t pos, struct vt_err *errp)
{
	unsigned char rec[8];
	struct vt_err err = {{0}};
	int rc = 0;

	for (size_t c = 0; c < s->rig.n_cameras && !s->calib; c++) {
		struct capture_set cs;
		bool any = false;
		memset(&cs, 0, sizeof(cs));
		for (size_t k = 0; k < s->plan.steps_per_position; k++) {
			struct plan_step st;
			uint64_t id = (uint64_t)pos * s->plan.steps_per_position + k;
			plan_step(&s->plan, id, s->rig.mon[RIG_BACK].width_px,
				  s->rig.mon[RIG_BACK].height_px, s->rig.mon[RIG_BOTTOM].width_px,
				  s->rig.mon[RIG_BOTTOM].height_px, &st);
			if (!plan_step_has_camera(&s->plan, &st, (int)c))
				continue;
			if (!any) {
				run_viewpoint_dir(s, pos, (int)c, cs.dir, sizeof(cs.dir));
				cs.camera = (int)c;
				snprintf(cs.serial, sizeof(cs.serial), "%s", s->rig.cam[c].serial);
				cs.width = s->rig.cam[c].width;
				cs.height = s->rig.cam[c].height;
				cs.turntable_deg = st.turntable_deg;
				cs.n_monitors = s->rig.n_monitors;
				for (size_t m = 0; m < s->rig.n_monitors; m++) {
					snprintf(cs.monitor[m].name, sizeof(cs.monitor[m].name), "%s",
						 s->rig.mon[m].name);
					cs.monitor[m].width_px = s->rig.mon[m].width_px;
					cs.monitor[m].height_px = s->rig.mon[m].height_px;
				}
				any = true;
			}
			if (st.stage == PLAN_ALPHA) {
				if (s->no_refs)
					continue; /* no references: the alpha fit is skipped */
				if ((rc = link_reference(s, pos, (int)c, cs.dir, st.image.reference,
							 &err))) {
					*errp = err;
					cs_free(&cs);
					return rc;
				}
			}
			if (cs_add(&cs, &st.image)) {
				cs_free(&cs);
				return -ENOMEM;
			}
		}
		if (any) {
			rc = cs_save(&cs, &err);
			if (rc)
				vt_error("sequencer", "captures.json of p%zu c%zu: %s", pos, c, err.msg);
			else
				emit(s, CTRL_EV_VIEWPOINT, "scan.viewpoint_done",
				     json_pack("{s:s, s:i, s:i, s:s}", "scan_id", s->scan_id, "position",
					       (int)pos, "camera", (int)c, "dir", cs.dir));
		}
		cs_free(&cs);
		if (rc)
			return rc;
	}
	jr_put_u64(rec, pos);
	if ((rc = jr_append(s->jr, JR_POSITION_DONE, rec, sizeof(rec), true, &err)))
		vt_error("sequencer", "%s", err.msg);
	mark(s->pos_done, pos);
	return rc;
}

static json_t *progress_params_locked(struct sequencer *s);

static void progress(struct sequencer *s, bool force)
{
	uint64_t t = now_ns();

	if (!force && t - s->last_progress_ns < PROGRESS_MIN_NS)
		return;
	s->last_progress_ns = t;
	pthread_mutex_lock(&s->mu);
	emit_locked(s, CTRL_EV_PROGRESS, "scan.progress", progress_params_locked(s));
	pthread_mutex_unlock(&s->mu);
	wake(s);
}

/*
 * The writer thread: for each step the sequencer hands over (one in flight,
 * so the rig and cameras already work on the next step), merge the
 * captures and write their files (uncommitted), give the frame set back,
 * and queue the step for the committer (daemon/commit.h), which makes it
 * durable, journals it and, after a position's last step, calls back for
 * its captures.json (after_committed_step). The journal is appended only by
 * the committer while the scan runs.
 */

/* A committed step counts as done (committer thread). */
static void step_committed(void *user, const struct commit_entry *e)
{
	struct sequencer *s = user;

	mark(s->done, e->st.id);
	pthread_mutex_lock(&s->mu);
	s->steps_done++;
	s->steps_done_here++;
	s->images_captured += e->images;
	s->bytes_written += e->bytes;
	pthread_mutex_unlock(&s->mu);
}

/* After a position's last step: its captures.json; progress (committer thread). */
static int after_committed_step(void *user, const struct commit_entry *e, struct vt_err *err)
{
	struct sequencer *s = user;
	const struct plan_step *st = &e->st;
	bool end = st->k + 1 == s->plan.steps_per_position;
	int rc = 0;

	if (end && !is_marked(s->pos_done, st->pos))
		rc = finish_position(s, st->pos, err);
	if (!rc)
		progress(s, end);
	return rc;
}

static void batch_committed(void *user, size_t n, uint64_t ns, int rc, const char *msg)
{
	struct sequencer *s = user;

	(void)n;
	pthread_mutex_lock(&s->mu);
	s->t_commit_ns += ns;
	s->commit_batches++;
	if (rc && !s->write_rc) {
		s->write_rc = rc;
		snprintf(s->write_msg, sizeof(s->write_msg), "%s", msg);
	}
	pthread_mutex_unlock(&s->mu);
}

static void *writer_main(void *arg)
{
	struct sequencer *s = arg;

	background_thread();

	for (;;) {
		struct plan_step st;
		struct vt_err err = {{0}};
		struct commit_entry e;
		bool capture;
		int set, rc = 0;
		uint64_t t0;

		pthread_mutex_lock(&s->mu);
		while (!s->wq_busy && !s->wq_stop)
			pthread_cond_wait(&s->wcv, &s->mu);
		if (!s->wq_busy) {
			pthread_mutex_unlock(&s->mu);
			return NULL;
		}
		st = s->wq_step;
		capture = s->wq_capture;
		set = s->wq_set;
		pthread_mutex_unlock(&s->mu);

		t0 = now_ns();
		memset(&e, 0, sizeof(e));
		e.st = st;
		e.capture = capture;
		if (capture && (rc = write_step(s, &st, set, &e, &err)))
			vt_error("sequencer", "writing step %s of position %zu: %s", st.stem, st.pos,
				 err.msg[0] ? err.msg : vt_strerror(rc));
		if (capture) {
			pthread_mutex_lock(&s->mu);
			s->t_write_ns += now_ns() - t0;
			pthread_mutex_unlock(&s->mu);
		}
		/* waits while the queue is full; refused after a failed commit (reported there) */
		if (!rc)
			commit_push(s->commit, &e);
		pthread_mutex_lock(&s->mu);
		s->wq_busy = false;
		if (rc && !s->write_rc) {
			s->write_rc = rc;
			snprintf(s->write_msg, sizeof(s->write_msg), "%s",
				 err.msg[0] ? err.msg : vt_strerror(rc));
		}
		pthread_cond_broadcast(&s->wcv);
		pthread_mutex_unlock(&s->mu);
		commit_entry_free(&e, true); /* not queued (a failure): its files go */
	}
}

/* Hand a step to the writer (waiting for the previous one); its error, if any, first. */
static int writer_submit(struct sequencer *s, const struct plan_step *st, bool capture, int set)
{
	int rc;

	pthread_mutex_lock(&s->mu);
	while (s->wq_busy)
		pthread_cond_wait(&s->wcv, &s->mu);
	rc = s->write_rc;
	if (!rc) {
		s->wq_step = *st;
		s->wq_capture = capture;
		s->wq_set = set;
		s->wq_busy = true;
		pthread_cond_broadcast(&s->wcv);
	}
	pthread_mutex_unlock(&s->mu);
	return rc;
}

/* Wait until every step handed over is written, committed and journalled; returns the error. */
static int writer_flush(struct sequencer *s)
{
	int rc;

	pthread_mutex_lock(&s->mu);
	while (s->wq_busy)
		pthread_cond_wait(&s->wcv, &s->mu);
	pthread_mutex_unlock(&s->mu);
	commit_flush(s->commit);
	pthread_mutex_lock(&s->mu);
	rc = s->write_rc;
	pthread_mutex_unlock(&s->mu);
	return rc;
}

static int writer_start(struct sequencer *s)
{
	struct commit_hooks h = {
		.user = s,
		.thread_init = background_thread,
		.step_done = step_committed,
		.after_step = after_committed_step,
		.batch_done = batch_committed,
	};
	int rc;

	s->wq_stop = s->wq_busy = false;
	s->write_rc = 0;
	memset(s->made_pos, 0, sizeof(s->made_pos));
	if ((rc = commit_start(s->jr, &h, &s->commit)))
		return rc;
	if (pthread_create(&s->writer, NULL, writer_main, s)) {
		commit_stop(s->commit);
		s->commit = NULL;
		return -EAGAIN;
	}
	s->writer_started = true;
	return 0;
}

static void writer_stop(struct sequencer *s)
{
	if (!s->writer_started)
		return;
	writer_flush(s);
	pthread_mutex_lock(&s->mu);
	s->wq_stop = true;
	pthread_cond_broadcast(&s->wcv);
	pthread_mutex_unlock(&s->mu);
	pthread_join(s->writer, NULL);
	commit_stop(s->commit);
	s->commit = NULL;
	s->writer_started = false;
}

/* Honour pause / abort requests at a step boundary. Returns -ECANCELED on abort. */
static int checkpoint(struct sequencer *s)
{
	pthread_mutex_lock(&s->mu);
	if (s->want_pause && !s->want_abort) {
		set_state_locked(s, SEQ_PAUSED, s->pause_why);
		snprintf(s->pause_reason, sizeof(s->pause_reason), "%s", s->pause_why);
		s->want_resume = false;
		pthread_mutex_unlock(&s->mu);
		wake(s);
		pthread_mutex_lock(&s->mu);
		while (!s->want_abort && !s->want_resume)
			pthread_cond_wait(&s->cv, &s->mu);
		s->want_pause = s->want_resume = false;
		s->pause_reason[0] = 0;
		if (s->rig_moved) {
			/* moved by hand while paused: every turntable goes back to its step's angle */
			s->table_known = s->arc_known = false;
			s->rig_moved = false;
		}
		if (!s->want_abort)
			set_state_locked(s, SEQ_RUNNING, "resumed by the operator");
	}
	bool a = s->want_abort;
	pthread_mutex_unlock(&s->mu);
	wake(s);
	return a ? -ECANCELED : 0;
}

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
static int write_refs_index(struct sequencer *s, struct vt_err *err)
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
static int check_refs(struct sequencer *s, struct vt_err *err)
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

static void end_scan(struct sequencer *s, enum seq_state st, const char *why)
{
	char *js;
	struct vt_err err;

	bool stopping;

	writer_stop(s); /* every step handed over is written and journalled first */
	ahead_stop(s);
	pthread_mutex_lock(&s->mu);
	stopping = s->shutdown;
	pthread_mutex_unlock(&s->mu);
	if (stopping && st == SEQ_ABORTED) {
		/* the daemon is stopping, not the operator: the scan stays resumable */
		set_state(s, SEQ_IDLE, "scannerd is stopping; the scan resumes on restart");
		return;
	}
	if (st == SEQ_DONE && s->calib && write_refs_index(s, &err)) {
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
	progress(s, true);
}

static void *scan_thread(void *arg)
{
	struct sequencer *s = arg;
	struct vt_err err;
	uint64_t total = plan_total_steps(&s->plan);
	int rc;

	/* the waits for display latency and lamp warm-up end when due, not up to 50 us later */
	prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
	set_state(s, SEQ_HOMING, "opening devices and homing");
	if ((rc = open_devices(s, &err)) == -ECANCELED) {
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
		c.op = op_open_bd;
		c.probe = op_open_bd;
		if (device_call(s, &c)) {
			end_scan(s, SEQ_ABORTED, "aborted by the operator");
			return NULL;
		}
	}
	if ((rc = home_all(s)) || (rc = set_lights(s, -1))) {
		end_scan(s, SEQ_ABORTED, "aborted by the operator");
		return NULL;
	}
	if (writer_start(s)) {
		end_scan(s, SEQ_FAULTED, "cannot start the writer threads");
		return NULL;
	}
	ahead_start(s);
	set_state(s, SEQ_RUNNING, NULL);
	for (uint64_t id = 0; id < total; id++) {
		struct plan_step st;
		uint64_t t0;
		if (checkpoint(s)) {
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
			t0 = now_ns();
			rc = apply_step(s, &st);
			pthread_mutex_lock(&s->mu);
			s->t_apply_ns += now_ns() - t0;
			pthread_mutex_unlock(&s->mu);
			if (rc || (rc = capture_step(s, &st, s->cur_set))) {
				end_scan(s, rc == -ECANCELED ? SEQ_ABORTED : SEQ_FAULTED,
					 rc == -ECANCELED ? "aborted by the operator" : "capture failed");
				return NULL;
			}
			/* the writer merges this set while the cameras fill the other */
			if ((rc = writer_submit(s, &st, true, s->cur_set))) {
				end_scan(s, SEQ_FAULTED, s->write_msg);
				return NULL;
			}
			s->cur_set ^= 1;
			pthread_mutex_lock(&s->mu);
			s->t_steps_ns += now_ns() - t0;
			s->steps_timed++;
			pthread_mutex_unlock(&s->mu);
		} else if (st.k + 1 == s->plan.steps_per_position && !is_marked(s->pos_done, st.pos)) {
			if ((rc = writer_submit(s, &st, false, 0))) {
				end_scan(s, SEQ_FAULTED, s->write_msg);
				return NULL;
			}
		}
	}
	if ((rc = writer_flush(s))) {
		end_scan(s, SEQ_FAULTED, s->write_msg);
		return NULL;
	}
	set_lights(s, -1);
	{
		struct pattern black;
		memset(&black, 0, sizeof(black));
		black.kind = PAT_BLACK;
		show(s, RIG_BACK, &black);
		show(s, RIG_BOTTOM, &black);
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
	pthread_cond_init(&s->wcv, NULL);
	pthread_mutex_init(&s->amu, NULL);
	pthread_cond_init(&s->acv, NULL);
	s->state = SEQ_IDLE;
	*out = s;
	return 0;
}

static void join_finished(struct sequencer *s)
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
	join_finished(s);
	close_devices(s);
	for (size_t i = 0; i < s->n_ev; i++)
		json_decref(s->ev[i].params);
	free(s->ev);
	json_decref(s->last_fault);
	pthread_mutex_destroy(&s->mu);
	pthread_cond_destroy(&s->cv);
	pthread_cond_destroy(&s->wcv);
	pthread_mutex_destroy(&s->amu);
	pthread_cond_destroy(&s->acv);
	free(s);
}

static bool active_state(enum seq_state st)
{
	return st == SEQ_HOMING || st == SEQ_RUNNING || st == SEQ_PAUSED;
}

struct replay_ctx {
	struct sequencer *s;
	bool ended;
	uint64_t steps, images, bytes;
};

static void replay_cb(void *user, uint64_t seq, enum jr_type type, const void *p, size_t len)
{
	struct replay_ctx *r = user;
	const unsigned char *b = p;

	(void)seq;
	if (type == JR_STEP_DONE && len >= 20) {
		uint64_t id = jr_get_u64(b);
		if (id < plan_total_steps(&r->s->plan) && !is_marked(r->s->done, id)) {
			mark(r->s->done, id);
			r->steps++;
			r->bytes += jr_get_u64(b + 8);
			r->images += (uint64_t)b[16] | (uint64_t)b[17] << 8;
		}
	} else if (type == JR_POSITION_DONE && len >= 8) {
		uint64_t pos = jr_get_u64(b);
		if (pos < r->s->plan.positions)
			mark(r->s->pos_done, pos);
	} else if (type == JR_SCAN_END) {
		r->ended = true;
	}
}

static int copy_file(const char *from, const char *to, struct vt_err *err)
{
	FILE *f = fopen(from, "rb");
	char *buf = NULL;
	long n;
	int rc;

	if (!f)
		return vt_errf(err, -errno, "%s: %s", from, strerror(errno));
	if (fseek(f, 0, SEEK_END) || (n = ftell(f)) < 0 || n > (64L << 20) ||
	    fseek(f, 0, SEEK_SET)) {
		fclose(f);
		return vt_errf(err, -EIO, "%s: cannot read", from);
	}
	buf = malloc((size_t)n + 1);
	if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) {
		free(buf);
		fclose(f);
		return vt_errf(err, -EIO, "%s: cannot read", from);
	}
	fclose(f);
	rc = af_write(to, buf, (size_t)n, err);
	free(buf);
	return rc;
}

static int check_plan_rig(const struct plan *p, const struct rig *r, const char *plan_path,
			  struct vt_err *err)
{
	for (int st = 0; st < PLAN_N_STAGES; st++)
		for (size_t i = 0; i < p->stage[st].n_cameras; i++)
			if ((size_t)p->stage[st].camera[i] >= r->n_cameras)
				return vt_errf(err, -VT_ECONFIG,
					       "plan %s: %s camera %d, but the rig has %zu cameras",
					       plan_path, plan_stage_name((enum plan_stage)st),
					       p->stage[st].camera[i], r->n_cameras);
	if (p->stage[PLAN_REFLECTANCE].enabled)
		for (size_t i = 0; i < p->n_lights; i++)
			if ((size_t)p->light[i] >= r->n_lights)
				return vt_errf(err, -VT_ECONFIG,
					       "plan %s: light %d, but the rig has %zu lights",
					       plan_path, p->light[i], r->n_lights);
	if (p->n_bracket > HDR_MAX_EXPOSURES)
		return vt_errf(err, -VT_ECONFIG, "plan %s: bracket longer than %d", plan_path,
			       HDR_MAX_EXPOSURES);
	return 0;
}

/* Remove path if it exists, and sync its folder (a calibration starts afresh). */
static int remove_synced(const char *path, struct vt_err *err)
{
	if (unlink(path) && errno != ENOENT)
		return vt_errf(err, -errno, "removing %s: %s", path, strerror(errno));
	return af_sync_dir(path, err);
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
static bool calib_resumable(struct sequencer *s, const char *plan_path, const char *rig_path,
			    char *id, size_t id_size)
{
	struct spool_scan cal[16];
	char p[PATH_MAX + 32];
	size_t n = spool_list_calibrations(s->cfg.spool_dir, cal, 16);

	for (size_t i = 0; i < n; i++) {
		if (strcmp(cal[i].plan, s->plan.name) || strcmp(cal[i].state, "unfinished"))
			continue;
		snprintf(p, sizeof(p), "%s/plan.json", s->ref_dir);
		if (!same_json_file(p, plan_path))
			return false;
		snprintf(p, sizeof(p), "%s/rig.json", s->ref_dir);
		if (!same_json_file(p, rig_path))
			return false;
		snprintf(id, id_size, "%s", cal[i].id);
		return true;
	}
	return false;
}

/* seq_start and seq_calibrate: a new scan, a resumed one, or a calibration run. */
static int start_run(struct sequencer *s, const char *plan, const char *resume_id, bool calib,
		     char *id_out, struct vt_err *err)
{
	char plan_path[PATH_MAX], rig_path[PATH_MAX], jpath[PATH_MAX + 16], tmp[PATH_MAX + 16];
	struct replay_ctx rc_ctx;
	struct jr_replay_info info;
	uint64_t total;
	bool resume_calib = false;
	int rc;

	pthread_mutex_lock(&s->mu);
	if (active_state(s->state)) {
		pthread_mutex_unlock(&s->mu);
		return vt_errf(err, -EBUSY, "scan %s is %s; abort it first", s->scan_id,
			       seq_state_name(s->state));
	}
	if (s->manual_busy) {
		pthread_mutex_unlock(&s->mu);
		return vt_errf(err, -EBUSY, "a manual move (rig.move / rig.home) is in progress");
	}
	pthread_mutex_unlock(&s->mu);
	if (s->manual_started) {
		pthread_join(s->manual, NULL);
		s->manual_started = false;
	}
	join_finished(s);

	if (resume_id) {
		if (!spool_id_ok(resume_id))
			return vt_errf(err, -VT_ECONFIG, "scan id \"%s\" is not a valid name", resume_id);
		snprintf(s->scan_id, sizeof(s->scan_id), "%s", resume_id);
		spool_dir(s->cfg.spool_dir, resume_id, s->scan_dir, sizeof(s->scan_dir));
		snprintf(plan_path, sizeof(plan_path), "%s/plan.json", s->scan_dir);
		snprintf(rig_path, sizeof(rig_path), "%s/rig.json", s->scan_dir);
	} else {
		if (strchr(plan, '/'))
			snprintf(plan_path, sizeof(plan_path), "%s", plan);
		else if (!spool_id_ok(plan))
			return vt_errf(err, -VT_ECONFIG, "plan name \"%s\" is not valid", plan);
		else
			snprintf(plan_path, sizeof(plan_path), "%s/%s.json", s->cfg.plan_dir, plan);
		snprintf(rig_path, sizeof(rig_path), "%s", s->cfg.rig);
	}
	if ((rc = plan_load(plan_path, &s->plan, err)))
		return rc;
	if ((rc = rig_load(rig_path, &s->rig, err)))
		return rc;
	if ((rc = check_plan_rig(&s->plan, &s->rig, plan_path, err)))
		return rc;
	if (!spool_id_ok(s->plan.name))
		return vt_errf(err, -VT_ECONFIG, "plan %s: name \"%s\" is not a valid folder name",
			       plan_path, s->plan.name);
	s->calib = calib;
	s->no_refs = false;
	snprintf(s->ref_dir, sizeof(s->ref_dir), "%s/references/%s", s->cfg.spool_dir,
		 s->plan.name);
	snprintf(s->ref_hint, sizeof(s->ref_hint), "scanctl calibrate %s",
		 plan ? plan : s->plan.name);
	if (calib) {
		if (!s->plan.stage[PLAN_ALPHA].enabled || !s->plan.n_backdrops)
			return vt_errf(err, -VT_ECONFIG,
				       "plan %s has no alpha stage: it needs no reference images",
				       plan_path);
		/* the alpha stage alone, exactly as the scan shoots it */
		s->plan.stage[PLAN_ENVMATTE].enabled = false;
		s->plan.stage[PLAN_REFLECTANCE].enabled = false;
		s->plan.steps_per_position = s->plan.n_backdrops;
	} else if (s->plan.stage[PLAN_ALPHA].enabled && (rc = check_refs(s, err))) {
		if (!s->cfg.allow_no_references)
			return rc;
		vt_warn("sequencer", "%s; scanning without them (allow_no_references = yes): the "
			"alpha fits are skipped", err->msg);
		err->msg[0] = 0;
		s->no_refs = true;
	}
	if (calib && calib_resumable(s, plan_path, rig_path, s->scan_id, sizeof(s->scan_id))) {
		/* an interrupted calibration of the same plan and rig: on from its journal */
		size_t n;
		snprintf(s->scan_dir, sizeof(s->scan_dir), "%s", s->ref_dir);
		resume_calib = true;
		n = spool_remove_tmp(s->scan_dir);
		vt_info("sequencer", "calibration %s: resuming from its journal%s", s->scan_id,
			n ? " (partial files removed)" : "");
	} else if (calib) {
		char name[96];
		snprintf(name, sizeof(name), "%s-calibration", s->plan.name);
		spool_new_id(name, s->scan_id, sizeof(s->scan_id));
		snprintf(s->scan_dir, sizeof(s->scan_dir), "%s", s->ref_dir);
		if ((rc = af_mkdirs(s->scan_dir, err)))
			return rc;
		/* the old references are invalid from now on, until this run's index is written */
		snprintf(tmp, sizeof(tmp), "%s/references.json", s->scan_dir);
		if ((rc = remove_synced(tmp, err)))
			return rc;
		snprintf(tmp, sizeof(tmp), "%s/journal", s->scan_dir);
		if ((rc = remove_synced(tmp, err)))
			return rc;
		spool_remove_tmp(s->scan_dir);
		snprintf(tmp, sizeof(tmp), "%s/plan.json", s->scan_dir);
		if ((rc = copy_file(plan_path, tmp, err)))
			return rc;
		snprintf(tmp, sizeof(tmp), "%s/rig.json", s->scan_dir);
		if ((rc = copy_file(rig_path, tmp, err)))
			return rc;
	} else if (!resume_id) {
		spool_new_id(s->plan.name, s->scan_id, sizeof(s->scan_id));
		spool_dir(s->cfg.spool_dir, s->scan_id, s->scan_dir, sizeof(s->scan_dir));
		for (int k = 2; access(s->scan_dir, F_OK) == 0 && k < 100; k++) {
			char base[128];
			spool_new_id(s->plan.name, base, sizeof(base));
			snprintf(s->scan_id, sizeof(s->scan_id), "%.100s-%d", base, k);
			spool_dir(s->cfg.spool_dir, s->scan_id, s->scan_dir, sizeof(s->scan_dir));
		}
		if ((rc = af_mkdirs(s->scan_dir, err)))
			return rc;
		snprintf(tmp, sizeof(tmp), "%s/plan.json", s->scan_dir);
		if ((rc = copy_file(plan_path, tmp, err)))
			return rc;
		snprintf(tmp, sizeof(tmp), "%s/rig.json", s->scan_dir);
		if ((rc = copy_file(rig_path, tmp, err)))
			return rc;
	} else {
		size_t n = spool_remove_tmp(s->scan_dir);
		if (n)
			vt_info("sequencer", "scan %s: removed %zu partial files", s->scan_id, n);
	}
	total = plan_total_steps(&s->plan);
	s->done = calloc(total ? total : 1, 1);
	s->pos_done = calloc(s->plan.positions, 1);
	if (!s->done || !s->pos_done) {
		join_finished(s);
		return vt_errf(err, -ENOMEM, "out of memory");
	}
	memset(&rc_ctx, 0, sizeof(rc_ctx));
	rc_ctx.s = s;
	snprintf(jpath, sizeof(jpath), "%s/journal", s->scan_dir);
	if ((resume_id || resume_calib) && access(jpath, F_OK) != 0) {
		join_finished(s);
		return vt_errf(err, -VT_EMISSING, "scan %s: no journal at %s", resume_id, jpath);
	}
	if ((rc = jr_open(jpath, replay_cb, &rc_ctx, &s->jr, &info, err))) {
		join_finished(s);
		return rc;
	}
	if (rc_ctx.ended) {
		join_finished(s);
		return vt_errf(err, -VT_ERANGE, "scan %s has already ended", s->scan_id);
	}
	if (!resume_id && !resume_calib) {
		json_t *o = json_pack("{s:s, s:s, s:I, s:I}", "scan_id", s->scan_id, "plan",
				      s->plan.name, "total_steps", (json_int_t)total, "images",
				      (json_int_t)plan_total_images(&s->plan));
		char *js = o ? json_dumps(o, JSON_COMPACT) : NULL;
		json_decref(o);
		rc = js ? jr_append(s->jr, JR_SCAN_BEGIN, js, strlen(js), true, err) : -ENOMEM;
		free(js);
		if (rc) {
			join_finished(s);
			return rc;
		}
	} else {
		vt_info("sequencer", "scan %s: resuming, %llu of %llu steps done", s->scan_id,
			(unsigned long long)rc_ctx.steps, (unsigned long long)total);
	}

	pthread_mutex_lock(&s->mu);
	s->want_abort = s->want_pause = s->want_resume = false;
	s->rig_moved = false; /* the scan homes the turntables first */
	snprintf(s->plan_name, sizeof(s->plan_name), "%s", s->plan.name);
	s->positions = s->plan.positions;
	s->position = 0;
	s->steps_total = total;
	s->steps_done = rc_ctx.steps;
	s->steps_done_here = 0;
	s->steps_timed = 0;
	s->images_expected = plan_total_images(&s->plan);
	s->images_captured = rc_ctx.images;
	s->bytes_written = rc_ctx.bytes;
	s->t_start_ns = now_ns();
	s->t_steps_ns = s->t_apply_ns = s->t_capture_ns = s->t_write_ns = 0;
	s->t_move_ns = s->t_show_ns = s->t_lights_ns = s->t_settle_ns = s->t_ahead_ns = 0;
	s->t_commit_ns = s->commit_batches = 0;
	s->step[0] = s->substep[0] = s->pause_reason[0] = 0;
	s->fault_active = false;
	json_decref(s->last_fault);
	s->last_fault = NULL;
	s->state = SEQ_IDLE;
	pthread_mutex_unlock(&s->mu);
	memset(s->level, 0, sizeof(s->level));
	s->lamp_ready_ns = 0;
	s->levels_unknown = true; /* the lamps' state is unknown after a restart */
	if (id_out)
		snprintf(id_out, 128, "%s", s->scan_id);
	if (pthread_create(&s->thread, NULL, scan_thread, s)) {
		join_finished(s);
		return vt_errf(err, -EAGAIN, "cannot start the sequencer thread");
	}
	s->thread_started = true;
	return 0;
}

/* ---- manual moves (rig.move, rig.home) ---- */

static void *manual_main(void *arg)
{
	struct sequencer *s = arg;
	struct vt_err err = {{0}};
	bool home;
	int which, rc = 0;
	double deg;

	pthread_mutex_lock(&s->mu);
	home = s->manual_home;
	which = s->manual_which;
	deg = s->manual_deg;
	pthread_mutex_unlock(&s->mu);
	for (int i = 0; i < 2 && !rc; i++) {
		const struct rig_turntable *r = i ? &s->rig.light_tt : &s->rig.object_tt;
		if (which >= 0 && i != which)
			continue;
		if (!s->tt[i]) {
			struct turntable *t = NULL;
			rc = tt_open(i ? "lights" : "object", r, (int)s->cfg.device_timeout_ms, &t,
				     &err);
			pthread_mutex_lock(&s->mu);
			s->tt[i] = t;
			pthread_mutex_unlock(&s->mu);
			if (rc)
				break;
		} else if (!s->tt[i]->st.connected && (rc = tt_poll(s->tt[i], &err))) {
			break;
		}
		rc = home ? tt_home(s->tt[i], HOME_TIMEOUT_MS, &err)
			  : tt_move(s->tt[i], deg, MOVE_TIMEOUT_MS, &err);
	}
	snapshot(s);
	vt_info("sequencer", "manual %s of %s: %s", home ? "homing" : "move",
		which < 0 ? "both turntables" : which ? "the light arc" : "the object turntable",
		rc ? err.msg : "done");
	pthread_mutex_lock(&s->mu);
	{
		json_t *p = json_pack("{s:s, s:s, s:b, s:s}", "action", home ? "home" : "move",
				      "turntable", which < 0 ? "both" : which ? "lights" : "object",
				      "ok", rc == 0, "message", rc ? err.msg : "");
		for (int i = 0; i < 2; i++)
			if (s->tt[i] && (which < 0 || i == which))
				json_object_set_new(p, i ? "lights_deg" : "object_deg",
						    json_real(s->tt[i]->st.position_deg));
		emit_locked(s, CTRL_EV_RIG, "rig.move_done", p);
	}
	s->rig_moved = true;
	s->manual_busy = false;
	pthread_mutex_unlock(&s->mu);
	wake(s);
	return NULL;
}

/* Whether the rig may be moved by hand now (under mu): no scan thread using it. */
static int manual_allowed_locked(struct sequencer *s, struct vt_err *err)
{
	if (s->manual_busy)
		return vt_errf(err, -EBUSY, "a manual move is still in progress");
	if (s->state == SEQ_HOMING || s->state == SEQ_RUNNING)
		return vt_errf(err, -EBUSY, "scan %s is %s: pause it first (scanctl pause)",
			       s->scan_id, seq_state_name(s->state));
	if (s->state == SEQ_PAUSED && s->fault_active)
		return vt_errf(err, -EBUSY,
			       "scan %s is paused by a fault (%s) and probes the devices; "
			       "abort it or wait until the fault clears and pause it",
			       s->scan_id, s->pause_reason);
	return 0;
}

static int manual_start(struct sequencer *s, bool home, int which, double deg,
			struct vt_err *err)
{
	int rc;

	if (which < -1 || which > 1 || (!home && which < 0))
		return vt_errf(err, -VT_ERANGE, "no such turntable");
	if (!home && !(fabs(deg) <= 36000))
		return vt_errf(err, -VT_ERANGE, "target %g deg is out of range (|deg| <= 36000)", deg);
	pthread_mutex_lock(&s->mu);
	rc = manual_allowed_locked(s, err);
	pthread_mutex_unlock(&s->mu);
	if (rc)
		return rc;
	if (s->manual_started) { /* the previous move has finished: reap it */
		pthread_join(s->manual, NULL);
		s->manual_started = false;
	}
	if (!s->thread_started && !active_state(s->state)) {
		/* no scan: the turntables come from the daemon's rig file */
		bool need = (which <= 0 && !s->tt[0]) || (which != 0 && !s->tt[1]);
		if (need && (rc = rig_load(s->cfg.rig, &s->rig, err)))
			return rc;
	}
	pthread_mutex_lock(&s->mu);
	s->manual_home = home;
	s->manual_which = which;
	s->manual_deg = deg;
	s->manual_busy = true;
	pthread_mutex_unlock(&s->mu);
	if (pthread_create(&s->manual, NULL, manual_main, s)) {
		pthread_mutex_lock(&s->mu);
		s->manual_busy = false;
		pthread_mutex_unlock(&s->mu);
		return vt_errf(err, -EAGAIN, "cannot start the move thread");
	}
	s->manual_started = true;
	return 0;
}

int seq_rig_move(struct sequencer *s, int turntable, double deg, struct vt_err *err)
{
	return manual_start(s, false, turntable, deg, err);
}

int seq_rig_home(struct sequencer *s, int turntable, struct vt_err *err)
{
	return manual_start(s, true, turntable, 0, err);
}

int seq_start(struct sequencer *s, const char *plan, const char *resume_id, char *id_out,
	      struct vt_err *err)
{
	return start_run(s, plan, resume_id, false, id_out, err);
}

int seq_calibrate(struct sequencer *s, const char *plan, char *id_out, char *dir_out,
		  size_t dir_size, struct vt_err *err)
{
	int rc = start_run(s, plan, NULL, true, id_out, err);

	if (!rc && dir_out)
		snprintf(dir_out, dir_size, "%s", s->ref_dir);
	return rc;
}

int seq_resume_unfinished(struct sequencer *s, struct vt_err *err)
{
	struct spool_scan scans[64];
	size_t n = spool_list(s->cfg.spool_dir, scans, 64);

	for (size_t i = 0; i < n; i++)
		if (!strcmp(scans[i].state, "unfinished")) {
			int rc = seq_start(s, NULL, scans[i].id, NULL, err);
			return rc ? rc : 1;
		}
	/* an interrupted calibration: its own copy of the plan resumes it */
	n = spool_list_calibrations(s->cfg.spool_dir, scans, 64);
	for (size_t i = 0; i < n; i++)
		if (!strcmp(scans[i].state, "unfinished")) {
			char plan[PATH_MAX + 160];
			snprintf(plan, sizeof(plan), "%s/references/%s/plan.json", s->cfg.spool_dir,
				 scans[i].plan);
			int rc = seq_calibrate(s, plan, NULL, NULL, 0, err);
			return rc ? rc : 1;
		}
	return 0;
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
	return s->t_start_ns ? (double)(now_ns() - s->t_start_ns) / 1e9 : 0;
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
