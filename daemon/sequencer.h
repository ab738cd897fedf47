/*
 * sequencer — runs one scan plan on the rig (DESIGN §1, §7): a thread that
 * moves the turntables, shows the backdrops, switches the lights, triggers
 * every camera of a step together, merges each exposure bracket to HDR
 * (workers/hdr.h), writes the captures to the spool, journals each finished
 * step (fsynced) and writes each viewpoint's captures.json.
 *
 * Faults: every device call is retried with exponential backoff
 * (retry_max, retry_backoff_ms .. retry_backoff_max_ms); a device that stays
 * away pauses the scan with the reason and what to do; while paused on a
 * fault the sequencer probes the device every reconnect_poll_ms and resumes
 * by itself when it is back (auto_resume), or on seq_resume(). Free spool
 * space below min_free_mb pauses the scan before any write can fail.
 *
 * Restart: seq_start() on a scan id whose journal exists resumes it: the
 * journal says which steps are done, stale temp files are removed, the
 * turntables are re-homed, and only unfinished steps run.
 *
 * Pipelining: a writer thread merges and writes step k while the sequencer
 * already moves the rig and shoots step k+1; frames live in two buffer sets
 * (2 x cameras x bracket frames of W x H x 3 floats). The committer
 * (daemon/commit.h) then makes written steps durable in batches, journals
 * them and writes captures.json after a position's last step. A step counts
 * as finished only once journalled, so a crash loses at most the steps not
 * yet journalled (up to COMMIT_QUEUE), which are shot again.
 *
 * Thread model: the control side (main loop) calls seq_* from one thread;
 * the scan runs on the sequencer's own thread; status and rig counters are
 * shared under a mutex; events (progress, viewpoint done, faults, state
 * changes) are queued and signalled on wake_fd (an eventfd the main loop
 * polls), then drained with seq_drain_events(). Devices are opened on the
 * sequencer thread at the first scan (so after the workers are forked).
 */
#ifndef VT_SEQUENCER_H
#define VT_SEQUENCER_H

#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "daemon/config.h"
#include "lib/error.h"

enum seq_state {
	SEQ_IDLE,
	SEQ_HOMING,
	SEQ_RUNNING,
	SEQ_PAUSED,
	SEQ_FAULTED,
	SEQ_DONE,
	SEQ_ABORTED,
};

const char *seq_state_name(enum seq_state s);

struct sequencer;

/* cfg is copied. wake_fd: an eventfd written once per batch of new events. */
int seq_create(const struct scannerd_config *cfg, int wake_fd, struct sequencer **out,
	       struct vt_err *err);
/* Abort a running scan, join the thread, close devices. NULL is fine. */
void seq_destroy(struct sequencer *s);

/*
 * Start plan (a name in plan_dir or a path) as a new scan, or, with
 * resume_id, resume that scan from its journal (plan taken from its spool
 * folder). *scan_id_out (if not NULL, 128 bytes) gets the id.
 * -EBUSY if a scan is running or paused.
 */
int seq_start(struct sequencer *s, const char *plan, const char *resume_id, char *scan_id_out,
	      struct vt_err *err);
/*
 * A calibration run (scan.calibrate): the plan's alpha stage alone, on the
 * empty turntable, every backdrop at every position on every alpha camera,
 * shot exactly as a scan shoots it, written as
 * <spool_dir>/references/<plan>/p<pos>/c<cam>/backdrop-<k>-ref.exr (atomic,
 * journalled in that folder), closed by references.json (plan, positions,
 * cameras, exposure, backdrops, camera and monitor sizes) once all are
 * there; the old index is removed when the run starts. Status and events
 * as for a scan (status "kind": "calibration"). dir_out gets the folder.
 *
 * seq_start() of a plan with an alpha stage checks that index against the
 * plan and rig (missing: -VT_EMISSING; damaged: -VT_ECORRUPT; another
 * plan's: -VT_ECONFIG; the message says to run `scanctl calibrate PLAN`)
 * unless allow_no_references, and links each viewpoint's references into its
 * folder before writing its captures.json (without references the backdrops
 * are left out of captures.json, so the alpha fit is skipped).
 */
int seq_calibrate(struct sequencer *s, const char *plan, char *id_out, char *dir_out,
		  size_t dir_size, struct vt_err *err);
/* Resume the newest unfinished scan in the spool, if any: 1 started, 0 none, <0 error. */
int seq_resume_unfinished(struct sequencer *s, struct vt_err *err);
/* Pause at the next step boundary / resume / abort. -VT_ERANGE (wrong state) with a message. */
int seq_pause(struct sequencer *s, const char *why, struct vt_err *err);
int seq_resume(struct sequencer *s, struct vt_err *err);
int seq_abort(struct sequencer *s, struct vt_err *err);

/*
 * Move a turntable by hand (rig.move; 0 object, 1 light arc) to deg
 * (unwrapped), or home one (rig.home; -1 both). Allowed when no scan runs
 * or while one is paused by the operator (not by a fault: the sequencer is
 * probing the devices then); the scan's next step drives every turntable
 * back to its own angle. Asynchronous: returns once the move has started on
 * its own thread; its end is the event "rig.move_done" (CTRL_EV_RIG, params
 * action, turntable, ok, message, object_deg / lights_deg). -EBUSY while a
 * scan runs or another move is in progress, -VT_ERANGE for a bad argument.
 * A scan cannot start, and a pause cannot be resumed, until the move is done.
 */
int seq_rig_move(struct sequencer *s, int turntable, double deg, struct vt_err *err);
int seq_rig_home(struct sequencer *s, int turntable, struct vt_err *err);

enum seq_state seq_get_state(struct sequencer *s);
/* The scan's status (proto/schema.md "scan.status"); caller owns. */
json_t *seq_status_json(struct sequencer *s);
/* Every device: connected, position, counters ("rig.status"); caller owns. */
json_t *seq_rig_json(struct sequencer *s);
/* One line for sd_notify STATUS=. */
void seq_status_line(struct sequencer *s, char *buf, size_t size);

/*
 * Call fn for every queued event (topic: enum ctrl_topic bits; params owned
 * by fn) in order; returns how many.
 */
size_t seq_drain_events(struct sequencer *s,
			void (*fn)(void *user, unsigned topic, const char *method,
				   json_t *params),
			void *user);

#endif
