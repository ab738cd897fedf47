#include "daemon/seq_start.h"

#include <dirent.h>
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

struct replay_ctx {
	struct sequencer *s;
	bool ended;
	uint64_t steps, images, bytes;
	char plan_sha256[SHA256_HEX_BYTES], rig_sha256[SHA256_HEX_BYTES]; /* "" if not recorded */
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
	} else if (type == JR_NOTE && r->s->calib) {
		json_t *doc = json_loadb(p, len, 0, NULL);
		if (json_is_object(doc))
			seq_calplan_replay(r->s, doc);
		json_decref(doc);
	} else if (type == JR_SCAN_BEGIN) {
		json_t *doc = json_loadb(p, len, 0, NULL);
		const char *ps = json_string_value(json_object_get(doc, "plan_sha256"));
		const char *rs = json_string_value(json_object_get(doc, "rig_sha256"));
		snprintf(r->plan_sha256, sizeof(r->plan_sha256), "%s", ps ? ps : "");
		snprintf(r->rig_sha256, sizeof(r->rig_sha256), "%s", rs ? rs : "");
		json_decref(doc);
	}
}

int seq_copy_file(const char *from, const char *to, struct vt_err *err)
{
	char *buf;
	size_t n;
	int rc;

	/* a regular file only, read without blocking (a client may name a FIFO) */
	if ((rc = vtj_read_file(from, VTJ_MAX_FILE_BYTES, &buf, &n, err)))
		return rc;
	rc = af_write(to, buf, n, err);
	free(buf);
	return rc;
}

/* SHA-256 of a file of the scan's folder (plan.json, rig.json) into hex. */
static int file_sha256(const char *path, char hex[SHA256_HEX_BYTES], struct vt_err *err)
{
	char *buf;
	size_t n;
	int rc;

	if ((rc = vtj_read_file(path, VTJ_MAX_FILE_BYTES, &buf, &n, err)))
		return rc;
	sha256_hex(buf, n, hex);
	free(buf);
	return 0;
}

/*
 * On resume: the plan.json and rig.json in the scan's folder must be the
 * files the scan began with (their digests in its JR_SCAN_BEGIN record).
 * A swapped file would resume under another plan and mark the scan done
 * half-way; refuse it. Journals from before the digests are accepted.
 */
static int check_bound_files(const struct sequencer *s, const struct replay_ctx *r,
			     struct vt_err *err)
{
	static const enum sl_file files[2] = {SL_PLAN, SL_RIG};
	static const char *const names[2] = {"plan.json", "rig.json"};
	const char *want[2] = {r->plan_sha256, r->rig_sha256};

	for (int k = 0; k < 2; k++) {
		char path[PATH_MAX + 16], got[SHA256_HEX_BYTES];
		int rc;
		if (!want[k][0]) {
			vt_warn("sequencer", "scan %s: its journal predates file digests; %s is not "
				"checked", s->scan_id, names[k]);
			continue;
		}
		sl_path(s->scan_dir, files[k], path, sizeof(path));
		if ((rc = file_sha256(path, got, err)))
			return rc;
		if (strcmp(got, want[k]))
			return vt_errf(err, -VT_ECORRUPT,
				       "scan %s: %s is not the file the scan began with (sha256 %.12s..., "
				       "journal says %.12s...): restore it; the scan is not resumed",
				       s->scan_id, path, got, want[k]);
	}
	return 0;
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

/* Remove the regular files of dir/sub (if it exists), and sync it. */
static int remove_files_in(const char *dir, const char *sub, struct vt_err *err)
{
	char d[PATH_MAX + 16], p[PATH_MAX + 300];
	struct dirent *e;
	DIR *dd;

	snprintf(d, sizeof(d), "%s/%s", dir, sub);
	if (!(dd = opendir(d)))
		return errno == ENOENT ? 0 : vt_errf(err, -errno, "%s: %s", d, strerror(errno));
	while ((e = readdir(dd))) {
		if (e->d_type != DT_REG && e->d_type != DT_UNKNOWN)
			continue;
		snprintf(p, sizeof(p), "%s/%s", d, e->d_name);
		if (e->d_type == DT_UNKNOWN) {
			struct stat st;
			if (lstat(p, &st) || !S_ISREG(st.st_mode))
				continue;
		}
		if (unlink(p) && errno != ENOENT) {
			int rc = vt_errf(err, -errno, "removing %s: %s", p, strerror(errno));
			closedir(dd);
			return rc;
		}
	}
	closedir(dd);
	snprintf(p, sizeof(p), "%s/.", d);
	return af_sync_dir(p, err);
}

/* No run may start while one is active or a manual move holds the rig. */
static int start_check_idle(struct sequencer *s, struct vt_err *err)
{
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
	seq_join_finished(s);
	return 0;
}

/*
 * The rig of the latest finished calibration (references.json written after
 * its solve) that solved one: <spool>/references/<plan>/solved/rig.json with
 * the newest modification time (ties: the last name). False if none.
 */
static bool latest_calibrated_rig(const char *spool, char *out, size_t size)
{
	char dir[PATH_MAX], p[PATH_MAX + 300], q[PATH_MAX + 300];
	struct timespec best = {0, 0};
	bool found = false;
	struct dirent *e;
	DIR *d;

	snprintf(dir, sizeof(dir), "%s/references", spool);
	if (!(d = opendir(dir)))
		return false;
	while ((e = readdir(d))) {
		struct stat st;
		if (e->d_name[0] == '.')
			continue;
		snprintf(p, sizeof(p), "%s/%s/solved/rig.json", dir, e->d_name);
		snprintf(q, sizeof(q), "%s/%s/references.json", dir, e->d_name);
		if (stat(p, &st) || !S_ISREG(st.st_mode) || access(q, F_OK))
			continue;
		if (!found || st.st_mtim.tv_sec > best.tv_sec ||
		    (st.st_mtim.tv_sec == best.tv_sec && st.st_mtim.tv_nsec > best.tv_nsec) ||
		    (st.st_mtim.tv_sec == best.tv_sec && st.st_mtim.tv_nsec == best.tv_nsec &&
		     strcmp(p, out) > 0)) {
			best = st.st_mtim;
			snprintf(out, size, "%s", p);
			found = true;
		}
	}
	closedir(d);
	return found;
}

/*
 * The plan and rig of the run into s: a resumed scan's own copies, else
 * the plan named (in plan_dir, or a path) and the configured rig; checked
 * against each other and, for a scan, against the alpha references.
 */
static int start_load(struct sequencer *s, const char *plan, const char *resume_id, bool calib,
		      char *plan_path, char *rig_path, struct vt_err *err)
{
	int rc;

	if (resume_id) {
		if (!spool_id_ok(resume_id))
			return vt_errf(err, -VT_ECONFIG, "scan id \"%s\" is not a valid name", resume_id);
		snprintf(s->scan_id, sizeof(s->scan_id), "%s", resume_id);
		spool_dir(s->cfg.spool_dir, resume_id, s->scan_dir, sizeof(s->scan_dir));
		sl_path(s->scan_dir, SL_PLAN, plan_path, PATH_MAX);
		sl_path(s->scan_dir, SL_RIG, rig_path, PATH_MAX);
		snprintf(s->rig_source, sizeof(s->rig_source), "scan");
	} else {
		if (strchr(plan, '/'))
			snprintf(plan_path, PATH_MAX, "%s", plan);
		else if (!spool_id_ok(plan))
			return vt_errf(err, -VT_ECONFIG, "plan name \"%s\" is not valid", plan);
		else
			snprintf(plan_path, PATH_MAX, "%s/%s.json", s->cfg.plan_dir, plan);
		snprintf(rig_path, PATH_MAX, "%s", s->cfg.rig);
		if (!calib && latest_calibrated_rig(s->cfg.spool_dir, rig_path, PATH_MAX)) {
			snprintf(s->rig_source, sizeof(s->rig_source), "calibrated");
			vt_info("sequencer", "scan of plan %s: the calibrated rig %s", plan, rig_path);
		} else if (!calib) {
			snprintf(s->rig_source, sizeof(s->rig_source), "configured");
			vt_warn("sequencer", "no finished calibration with a solved rig in %s/references: "
				"scanning with the configured rig %s (run `scanctl calibrate` of a plan "
				"with a \"calibration\" section)", s->cfg.spool_dir, rig_path);
		} else {
			snprintf(s->rig_source, sizeof(s->rig_source), "configured");
		}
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
	memset(&s->cal, 0, sizeof(s->cal));
	memset(s->cal_done, 0, sizeof(s->cal_done));
	s->cal_solved = false;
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
		if ((rc = seq_calplan_load(plan_path, &s->rig, &s->cal, err)))
			return rc;
	} else if (s->plan.stage[PLAN_ALPHA].enabled && (rc = seq_check_refs(s, err))) {
		if (!s->cfg.allow_no_references)
			return rc;
		vt_warn("sequencer", "%s; scanning without them (allow_no_references = yes): the "
			"alpha fits are skipped", err->msg);
		err->msg[0] = 0;
		s->no_refs = true;
	}
	return 0;
}

/*
 * The run's folder: an interrupted calibration's (resumed: *resume_calib),
 * a new calibration's or scan's (with its own copies of the plan and rig),
 * or the resumed scan's (partial files removed).
 */
static int start_folder(struct sequencer *s, const char *resume_id, bool calib,
			const char *plan_path, const char *rig_path, bool *resume_calib,
			struct vt_err *err)
{
	char tmp[PATH_MAX + 16];
	int rc;

	if (calib && seq_calib_resumable(s, plan_path, rig_path, s->scan_id, sizeof(s->scan_id))) {
		/* an interrupted calibration of the same plan and rig: on from its journal */
		size_t n;
		snprintf(s->scan_dir, sizeof(s->scan_dir), "%s", s->ref_dir);
		*resume_calib = true;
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
		sl_path(s->scan_dir, SL_JOURNAL, tmp, sizeof(tmp));
		if ((rc = remove_synced(tmp, err)))
			return rc;
		spool_remove_tmp(s->scan_dir);
		/* a calibration plan's set and solve of an earlier run (seq_calplan.h) */
		if ((rc = remove_files_in(s->scan_dir, "set", err)) ||
		    (rc = remove_files_in(s->scan_dir, "solved", err)))
			return rc;
		sl_path(s->scan_dir, SL_PLAN, tmp, sizeof(tmp));
		if ((rc = seq_copy_file(plan_path, tmp, err)))
			return rc;
		sl_path(s->scan_dir, SL_RIG, tmp, sizeof(tmp));
		if ((rc = seq_copy_file(rig_path, tmp, err)))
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
		sl_path(s->scan_dir, SL_PLAN, tmp, sizeof(tmp));
		if ((rc = seq_copy_file(plan_path, tmp, err)))
			return rc;
		sl_path(s->scan_dir, SL_RIG, tmp, sizeof(tmp));
		if ((rc = seq_copy_file(rig_path, tmp, err)))
			return rc;
	} else {
		size_t n = spool_remove_tmp(s->scan_dir);
		if (n)
			vt_info("sequencer", "scan %s: removed %zu partial files", s->scan_id, n);
	}
	return 0;
}

/*
 * The journal: replayed into the done flags (a resume, whose plan and rig
 * must be the files it began with), or begun with the digests of both.
 */
static int start_journal(struct sequencer *s, bool resuming, struct replay_ctx *rc_ctx,
			 struct vt_err *err)
{
	char jpath[PATH_MAX + 16], tmp[PATH_MAX + 16];
	struct jr_replay_info info;
	uint64_t total;
	int rc;

	total = plan_total_steps(&s->plan);
	s->done = calloc(total ? total : 1, 1);
	s->pos_done = calloc(s->plan.positions, 1);
	if (!s->done || !s->pos_done) {
		seq_join_finished(s);
		return vt_errf(err, -ENOMEM, "out of memory");
	}
	memset(rc_ctx, 0, sizeof(*rc_ctx));
	rc_ctx->s = s;
	sl_path(s->scan_dir, SL_JOURNAL, jpath, sizeof(jpath));
	if (resuming && access(jpath, F_OK) != 0) {
		seq_join_finished(s);
		return vt_errf(err, -VT_EMISSING, "scan %s: no journal at %s", s->scan_id, jpath);
	}
	if ((rc = jr_open(jpath, replay_cb, rc_ctx, &s->jr, &info, err))) {
		seq_join_finished(s);
		return rc;
	}
	if (rc_ctx->ended) {
		seq_join_finished(s);
		return vt_errf(err, -VT_ERANGE, "scan %s has already ended", s->scan_id);
	}
	if (resuming && (rc = check_bound_files(s, rc_ctx, err))) {
		seq_join_finished(s);
		return rc;
	}
	if (!resuming) {
		char plan_sha[SHA256_HEX_BYTES], rig_sha[SHA256_HEX_BYTES];
		json_t *o;
		char *js;
		sl_path(s->scan_dir, SL_PLAN, tmp, sizeof(tmp));
		if (!(rc = file_sha256(tmp, plan_sha, err))) {
			sl_path(s->scan_dir, SL_RIG, tmp, sizeof(tmp));
			rc = file_sha256(tmp, rig_sha, err);
		}
		if (rc) {
			seq_join_finished(s);
			return rc;
		}
		/* the plan and rig bound to the journal: a resume under other files is refused */
		o = json_pack("{s:s, s:s, s:I, s:I, s:s, s:s}", "scan_id", s->scan_id, "plan",
			      s->plan.name, "total_steps", (json_int_t)total, "images",
			      (json_int_t)plan_total_images(&s->plan), "plan_sha256", plan_sha,
			      "rig_sha256", rig_sha);
		js = o ? json_dumps(o, JSON_COMPACT) : NULL;
		json_decref(o);
		rc = js ? jr_append(s->jr, JR_SCAN_BEGIN, js, strlen(js), true, err) : -ENOMEM;
		free(js);
		if (rc) {
			seq_join_finished(s);
			return rc;
		}
	} else {
		vt_info("sequencer", "scan %s: resuming, %llu of %llu steps done", s->scan_id,
			(unsigned long long)rc_ctx->steps, (unsigned long long)total);
	}

	return 0;
}

/* The status of a run about to start (under mu): counts from the replay. */
static void start_reset_status(struct sequencer *s, const struct replay_ctx *rc_ctx)
{
	pthread_mutex_lock(&s->mu);
	s->want_abort = s->want_pause = s->want_resume = false;
	s->rig_moved = false; /* the scan homes the turntables first */
	snprintf(s->plan_name, sizeof(s->plan_name), "%s", s->plan.name);
	s->positions = s->plan.positions;
	s->position = 0;
	s->steps_total = plan_total_steps(&s->plan);
	s->steps_done = rc_ctx->steps;
	s->steps_done_here = 0;
	s->steps_timed = 0;
	s->images_expected = plan_total_images(&s->plan);
	s->images_captured = rc_ctx->images;
	s->cal_step = s->cal_steps_done = 0;
	for (size_t i = 0; i < s->cal.n; i++)
		if (s->cal_done[i]) {
			s->cal_steps_done++;
			if (s->cal.step[i].kind == CALSTEP_BOARD || s->cal.step[i].kind == CALSTEP_PIN)
				s->images_captured += s->cal.n_cameras;
		}
	for (size_t i = 0; i < s->cal.n; i++)
		if (s->cal.step[i].kind == CALSTEP_BOARD || s->cal.step[i].kind == CALSTEP_PIN)
			s->images_expected += s->cal.n_cameras;
	s->bytes_written = rc_ctx->bytes;
	s->t_start_ns = mono_ns();
	s->t_end_ns = 0;
	s->t_steps_ns = s->t_apply_ns = s->t_capture_ns = s->t_write_ns = 0;
	s->t_move_ns = s->t_show_ns = s->t_lights_ns = s->t_settle_ns = s->t_ahead_ns = 0;
	s->pa_steps = s->pa_overlaps = 0;
	s->arc_turns_ahead = s->t_arc_wait_ns = 0;
	s->t_commit_ns = s->commit_batches = 0;
	s->step[0] = s->substep[0] = s->pause_reason[0] = 0;
	s->fault_active = false;
	json_decref(s->last_fault);
	s->last_fault = NULL;
	s->state = SEQ_IDLE;
	/*
	 * homing from here, not from when the new thread first runs: a status
	 * asked right after the start (or a restart's resume) sees the run
	 */
	seq_set_state_locked(s, SEQ_HOMING, "opening devices and homing");
	pthread_mutex_unlock(&s->mu);
	memset(s->level, 0, sizeof(s->level));
	s->lamp_ready_ns = 0;
	s->levels_unknown = true; /* the lamps' state is unknown after a restart */
}

/* seq_start and seq_calibrate: a new scan, a resumed one, or a calibration run. */
static int start_run_unguarded(struct sequencer *s, const char *plan, const char *resume_id,
			       bool calib, char *id_out, struct vt_err *err)
{
	char plan_path[PATH_MAX], rig_path[PATH_MAX];
	struct replay_ctx rc_ctx;
	bool resume_calib = false;
	int rc;

	if ((rc = start_check_idle(s, err)) ||
	    (rc = start_load(s, plan, resume_id, calib, plan_path, rig_path, err)) ||
	    (rc = start_folder(s, resume_id, calib, plan_path, rig_path, &resume_calib, err)) ||
	    (rc = start_journal(s, resume_id || resume_calib, &rc_ctx, err)))
		return rc;
	start_reset_status(s, &rc_ctx);
	if (id_out)
		snprintf(id_out, 128, "%s", s->scan_id);
	if (pthread_create(&s->thread, NULL, seq_scan_thread, s)) {
		seq_join_finished(s);
		pthread_mutex_lock(&s->mu);
		seq_set_state_locked(s, SEQ_IDLE, "cannot start the sequencer thread");
		pthread_mutex_unlock(&s->mu);
		return vt_errf(err, -EAGAIN, "cannot start the sequencer thread");
	}
	s->thread_started = true;
	seq_wake(s);
	return 0;
}

/*
 * A start that fails leaves the sequencer as it was: the status keeps the
 * previous scan's id, plan and rig (a failed scan.resume of an unknown id
 * used to show that id as done).
 */
static int start_run(struct sequencer *s, const char *plan, const char *resume_id, bool calib,
		     char *id_out, struct vt_err *err)
{
	struct start_backup {
		char scan_id[sizeof(s->scan_id)], scan_dir[sizeof(s->scan_dir)];
		char ref_dir[sizeof(s->ref_dir)], ref_hint[sizeof(s->ref_hint)];
		bool calib, no_refs;
		struct plan plan;
		struct rig rig;
	} *b = malloc(sizeof(*b));
	int rc;

	if (!b)
		return vt_errf(err, -ENOMEM, "out of memory");
	memcpy(b->scan_id, s->scan_id, sizeof(b->scan_id));
	memcpy(b->scan_dir, s->scan_dir, sizeof(b->scan_dir));
	memcpy(b->ref_dir, s->ref_dir, sizeof(b->ref_dir));
	memcpy(b->ref_hint, s->ref_hint, sizeof(b->ref_hint));
	b->calib = s->calib;
	b->no_refs = s->no_refs;
	b->plan = s->plan;
	b->rig = s->rig;
	rc = start_run_unguarded(s, plan, resume_id, calib, id_out, err);
	if (rc && !s->thread_started) {
		pthread_mutex_lock(&s->mu);
		memcpy(s->scan_id, b->scan_id, sizeof(b->scan_id));
		memcpy(s->scan_dir, b->scan_dir, sizeof(b->scan_dir));
		memcpy(s->ref_dir, b->ref_dir, sizeof(b->ref_dir));
		memcpy(s->ref_hint, b->ref_hint, sizeof(b->ref_hint));
		s->calib = b->calib;
		s->no_refs = b->no_refs;
		s->plan = b->plan;
		s->rig = b->rig;
		pthread_mutex_unlock(&s->mu);
	}
	free(b);
	return rc;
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
		if (!strcmp(scans[i].state, "damaged"))
			vt_error("sequencer", "%s; not resumed: the operator decides (scanctl list)",
				 scans[i].problem);
	for (size_t i = 0; i < n; i++)
		if (!strcmp(scans[i].state, "unfinished")) {
			int rc = seq_start(s, NULL, scans[i].id, NULL, err);
			return rc ? rc : 1;
		}
	/* an interrupted calibration: its own copy of the plan resumes it */
	n = spool_list_calibrations(s->cfg.spool_dir, scans, 64);
	for (size_t i = 0; i < n; i++)
		if (!strcmp(scans[i].state, "damaged"))
			vt_error("sequencer", "calibration of plan %s: %s; not resumed", scans[i].plan,
				 scans[i].problem);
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
