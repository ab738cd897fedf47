/*
 * seq_private — the sequencer's state, shared by its modules (daemon/seq_*.c)
 * and by nothing else: daemon/sequencer.h is the interface the rest of
 * scannerd sees. The modules, each with its own header:
 *   sequencer.c   state, events, status, the scan thread, create/destroy
 *   seq_rig.c     device calls with retry and fault handling; one step's
 *                 rig actions (move, lights, backdrop, capture)
 *   seq_ahead.c   the render-ahead thread (next step's backdrops)
 *   seq_writer.c  the writer thread (HDR merge, files, captures.json)
 *   seq_expo.c    adaptive exposure: each step's bracket subset, metered by
 *                 the position before
 *   seq_refs.c    the alpha references of calibration runs
 *   seq_calplan.c a calibration plan's operator steps, board and pin
 *                 captures (the calibration set) and its solve
 *   seq_start.c   start, resume (journal replay) and calibration runs
 *   seq_manual.c  manual moves (rig.move, rig.home)
 * Locking: the fields marked "under mu" are shared with the control thread.
 */
#ifndef VT_SEQ_PRIVATE_H
#define VT_SEQ_PRIVATE_H

#include <limits.h>
#include <pthread.h>
#include <stdbool.h>
#include <stdint.h>
#include <time.h>

#include <jansson.h>

#include "daemon/commit.h"
#include "daemon/seq_calplan.h"
#include "daemon/control.h"
#include "daemon/journal.h"
#include "daemon/spool.h"
#include "drivers/backdrop.h"
#include "drivers/camera.h"
#include "drivers/lights.h"
#include "drivers/turntable.h"
#include "lib/atomic_file.h"
#include "lib/capture_set.h"
#include "lib/crashpoint.h"
#include "lib/json_util.h"
#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/parallel.h"
#include "lib/plan.h"
#include "lib/rig.h"
#include "lib/sha256.h"
#include "lib/spool_layout.h"
#include "workers/hdr.h"
#include "daemon/sequencer.h"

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
	uint64_t t_end_ns;                /* when the run left its active states; 0 while active */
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
	/* a calibration plan's rig steps (daemon/seq_calplan.h) */
	struct calplan cal;     /* loaded with the plan (calibration runs) */
	uint8_t cal_done[CALPLAN_MAX_STEPS]; /* journalled steps (scan thread; replay before) */
	bool cal_solved;
	size_t cal_step, cal_steps_done; /* under mu */
	char rig_source[16];    /* "calibrated", "configured" or "scan" (a resumed scan's own) */
	json_t *operator_step;  /* the operator step waiting for `scanctl resume` (under mu) */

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
	struct vt_image frames[2][RIG_MAX_CAMERAS][PLAN_MAX_BRACKET];
	int cur_set;
	/* the writer thread: HDR merge, EXR files, journal, captures.json (one job at a time) */
	pthread_t writer;
	bool writer_started, wq_busy, wq_stop, wq_capture;
	pthread_cond_t writer_cv;
	struct plan_step wq_step;
	int wq_set;
	int write_rc;
	char write_msg[512];
	/* the committer (daemon/commit.h): written steps made durable and journalled in batches */
	struct committer *commit;
	size_t made_pos[RIG_MAX_CAMERAS]; /* 1 + the position whose folder each camera has */
	/* the backdrop renderer: the next step's patterns, rendered during this step's capture */
	pthread_t ahead;
	bool ahead_started, ahead_busy, seq_ahead_stop;
	uint64_t ahead_id;      /* the step to render (under ahead_mu) */
	pthread_mutex_t ahead_mu;
	pthread_cond_t ahead_cv;
	/*
	 * Publish ahead (seq_rig.c): the next step's patterns published by the
	 * renderer while the cameras expose this step's last exposure, timed to
	 * light up once it has closed; the frames' own timestamps check that
	 * after the fact (under pa_mu; counters under mu).
	 */
	pthread_mutex_t pa_mu;
	pthread_cond_t pa_cv;
	bool pa_armed, pa_cancel, pa_published;
	size_t pa_n, pa_done;           /* cameras of the step; those past their last trigger */
	uint64_t pa_trig_ns;            /* the latest last trigger */
	double pa_last_us;              /* the last exposure's time */
	uint64_t pa_lit_ns;             /* when the published patterns light up */
	uint64_t pa_steps, pa_overlaps; /* steps published ahead; of them, shot again */
	uint64_t steps_timed;
	bool table_known, arc_known;
	double table_deg, arc_deg;
	/*
	 * The arc turned ahead (seq_rig.c): a step with every lamp off starts
	 * the arc's turn to the next light step's rotation and does not wait;
	 * that light step waits for it. arc_next_id: the next light step after
	 * the steps looked at (valid while the step id is below it).
	 */
	bool arc_turning;
	double arc_turn_deg;
	uint64_t arc_next_id, arc_next_from;
	double arc_next_deg;            /* its rotation; NAN: no light step left */
	uint64_t arc_turns_ahead;       /* under mu */
	uint64_t t_arc_wait_ns;         /* the light steps' waits for such a turn (under mu) */
	uint8_t level[RIG_MAX_LIGHTS];
	bool levels_unknown;    /* after a (re)start: send the levels even if unchanged */
	uint64_t lamp_ready_ns;
	uint64_t last_progress_ns;
	/* adaptive exposure (daemon/seq_expo.h): per step of a position and camera, the
	 * last capture's summary; written by the writer, read by the scan thread */
	void *meter;            /* struct seq_meter[steps_per_position * RIG_MAX_CAMERAS] */
	pthread_mutex_t meter_mu;
};

/*
 * done[] and pos_done[] are marked by the writer thread (and by the journal
 * replay before the scan thread starts) and read by the scan thread: one
 * byte each, accessed atomically (release / acquire).
 */

static inline bool is_marked(const uint8_t *flags, uint64_t i)
{
	return __atomic_load_n(&flags[i], __ATOMIC_ACQUIRE) != 0;
}

static inline void mark(uint8_t *flags, uint64_t i)
{
	__atomic_store_n(&flags[i], 1, __ATOMIC_RELEASE);
}

static inline bool active_state(enum seq_state st)
{
	return st == SEQ_HOMING || st == SEQ_RUNNING || st == SEQ_PAUSED;
}


/* sequencer.c */
void seq_background_thread(void);
void seq_wake(struct sequencer *s);
void seq_emit_locked(struct sequencer *s, unsigned topic, const char *method, json_t *params);
void seq_emit(struct sequencer *s, unsigned topic, const char *method, json_t *params);
void seq_set_state_locked(struct sequencer *s, enum seq_state st, const char *why);
bool seq_abort_requested(struct sequencer *s);
bool seq_nap_ms(struct sequencer *s, long ms);
void seq_sleep_until_ns(uint64_t t);
void seq_snapshot(struct sequencer *s);
void seq_progress(struct sequencer *s, bool force);
void *seq_scan_thread(void *arg);
void seq_join_finished(struct sequencer *s);

#endif
