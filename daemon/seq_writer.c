#include "daemon/seq_writer.h"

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
	struct vt_image rad = {0}, var = {0}, flags = {0};
	struct vt_err *err = &w->err[i];
	char dir[PATH_MAX], path[PATH_MAX + 64];
	uint64_t b = 0;
	double gain = pow(10.0, s->plan.gain_db / 20.0);
	int rc;

	size_t n_ex = 0, ent[PLAN_MAX_BRACKET];
	for (size_t j = 0; j < w->n_exp; j++) {
		if (st->hdr && st->exp_mask && !(st->exp_mask >> j & 1))
			continue; /* adaptive: not shot at this step */
		ent[n_ex] = j;
		ex[n_ex].dn = &s->frames[w->set][cam][j];
		ex[n_ex].exposure_ms = (st->hdr ? s->plan.bracket_us[j] : s->plan.single_us) / 1000;
		ex[n_ex++].gain = gain;
	}
	run_viewpoint_dir(s, st->pos, cam, dir, sizeof(dir));
	if ((rc = hdr_merge_var(&s->rig.cam[cam], ex, n_ex, NULL, &rad, &var, &flags, err)))
		return rc;
	seq_expo_store(s, st, cam, &rad, &var, &flags); /* the next position's metering */
	/* a calibration writes the object-free reference of the same backdrop */
	snprintf(path, sizeof(path), "%s/%s", dir, s->calib ? st->image.reference : st->image.file);
	/* R, G, B, the merge's saturation flags and its variance (daemon/spool.h),
	 * committed with the batch */
	rc = spool_write_capture_uncommitted(path, &rad, &var, &flags, s->plan.tile_px, &b, err);
	img_free(&rad);
	img_free(&var);
	img_free(&flags);
	if (rc || (rc = job_file(w, i, path, err)))
		return rc;
	w->bytes[i] += b;
	if (s->plan.keep_raw && !s->calib)
		for (size_t q = 0; q < n_ex; q++) {
			size_t j = ent[q];
			snprintf(path, sizeof(path), "%s/%s.e%zu.exr", dir, st->stem, j);
			if ((rc = spool_write_exr_uncommitted(path, &s->frames[w->set][cam][j],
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
	return seq_copy_file(from, to, err);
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
				seq_emit(s, CTRL_EV_VIEWPOINT, "scan.viewpoint_done",
				     json_pack("{s:s, s:i, s:i, s:s}", "scan_id", s->scan_id, "position",
					       (int)pos, "camera", (int)c, "dir", cs.dir));
		}
		cs_free(&cs);
		if (rc)
			return rc;
	}
	crash_point("position.captures_json"); /* every viewpoint's index, the position unjournalled */
	jr_put_u64(rec, pos);
	if ((rc = jr_append(s->jr, JR_POSITION_DONE, rec, sizeof(rec), true, &err)))
		vt_error("sequencer", "%s", err.msg);
	mark(s->pos_done, pos);
	return rc;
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
		seq_progress(s, end);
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

	seq_background_thread();

	for (;;) {
		struct plan_step st;
		struct vt_err err = {{0}};
		struct commit_entry e;
		bool capture;
		int set, rc = 0;
		uint64_t t0;

		pthread_mutex_lock(&s->mu);
		while (!s->wq_busy && !s->wq_stop)
			pthread_cond_wait(&s->writer_cv, &s->mu);
		if (!s->wq_busy) {
			pthread_mutex_unlock(&s->mu);
			return NULL;
		}
		st = s->wq_step;
		capture = s->wq_capture;
		set = s->wq_set;
		pthread_mutex_unlock(&s->mu);

		t0 = mono_ns();
		memset(&e, 0, sizeof(e));
		e.st = st;
		e.capture = capture;
		if (capture && (rc = write_step(s, &st, set, &e, &err)))
			vt_error("sequencer", "writing step %s of position %zu: %s", st.stem, st.pos,
				 err.msg[0] ? err.msg : vt_strerror(rc));
		if (capture) {
			pthread_mutex_lock(&s->mu);
			s->t_write_ns += mono_ns() - t0;
			pthread_mutex_unlock(&s->mu);
		}
		/* waits while the queue is full; refused after a failed commit (reported there) */
		if (!rc) {
			crash_point("writer.written"); /* the step's files whole, uncommitted */
			commit_push(s->commit, &e);
		}
		pthread_mutex_lock(&s->mu);
		s->wq_busy = false;
		if (rc && !s->write_rc) {
			s->write_rc = rc;
			snprintf(s->write_msg, sizeof(s->write_msg), "%s",
				 err.msg[0] ? err.msg : vt_strerror(rc));
		}
		pthread_cond_broadcast(&s->writer_cv);
		pthread_mutex_unlock(&s->mu);
		commit_entry_free(&e, true); /* not queued (a failure): its files go */
	}
}

/* Hand a step to the writer (waiting for the previous one); its error, if any, first. */
int seq_writer_submit(struct sequencer *s, const struct plan_step *st, bool capture, int set)
{
	int rc;

	pthread_mutex_lock(&s->mu);
	while (s->wq_busy)
		pthread_cond_wait(&s->writer_cv, &s->mu);
	rc = s->write_rc;
	if (!rc) {
		s->wq_step = *st;
		s->wq_capture = capture;
		s->wq_set = set;
		s->wq_busy = true;
		pthread_cond_broadcast(&s->writer_cv);
	}
	pthread_mutex_unlock(&s->mu);
	return rc;
}

/* Wait until every step handed over is written, committed and journalled; returns the error. */
int seq_writer_flush(struct sequencer *s)
{
	int rc;

	pthread_mutex_lock(&s->mu);
	while (s->wq_busy)
		pthread_cond_wait(&s->writer_cv, &s->mu);
	pthread_mutex_unlock(&s->mu);
	commit_flush(s->commit);
	pthread_mutex_lock(&s->mu);
	rc = s->write_rc;
	pthread_mutex_unlock(&s->mu);
	return rc;
}

int seq_writer_start(struct sequencer *s)
{
	struct commit_hooks h = {
		.user = s,
		.thread_init = seq_background_thread,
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

void seq_writer_stop(struct sequencer *s)
{
	if (!s->writer_started)
		return;
	seq_writer_flush(s);
	pthread_mutex_lock(&s->mu);
	s->wq_stop = true;
	pthread_cond_broadcast(&s->writer_cv);
	pthread_mutex_unlock(&s->mu);
	pthread_join(s->writer, NULL);
	commit_stop(s->commit);
	s->commit = NULL;
	s->writer_started = false;
}

/* Honour pause / abort requests at a step boundary. Returns -ECANCELED on abort. */
int seq_checkpoint(struct sequencer *s)
{
	pthread_mutex_lock(&s->mu);
	if (s->want_pause && !s->want_abort) {
		seq_set_state_locked(s, SEQ_PAUSED, s->pause_why);
		snprintf(s->pause_reason, sizeof(s->pause_reason), "%s", s->pause_why);
		s->want_resume = false;
		pthread_mutex_unlock(&s->mu);
		seq_wake(s);
		pthread_mutex_lock(&s->mu);
		while (!s->want_abort && !s->want_resume)
			pthread_cond_wait(&s->cv, &s->mu);
		s->want_pause = s->want_resume = false;
		s->pause_reason[0] = 0;
		if (s->rig_moved) {
			/* moved by hand while paused: every turntable goes back to its step's angle */
			s->table_known = s->arc_known = false;
			s->arc_turning = false;
			s->rig_moved = false;
		}
		if (!s->want_abort)
			seq_set_state_locked(s, SEQ_RUNNING, "resumed by the operator");
	}
	bool a = s->want_abort;
	pthread_mutex_unlock(&s->mu);
	seq_wake(s);
	return a ? -ECANCELED : 0;
}
