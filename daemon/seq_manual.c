#include "daemon/seq_manual.h"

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
		} else if (!tt_get_status(s->tt[i])->connected && (rc = tt_poll(s->tt[i], &err))) {
			break;
		}
		rc = home ? tt_home(s->tt[i], HOME_TIMEOUT_MS, &err)
			  : tt_move(s->tt[i], deg, MOVE_TIMEOUT_MS, &err);
	}
	seq_snapshot(s);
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
						    json_real(tt_get_status(s->tt[i])->position_deg));
		seq_emit_locked(s, CTRL_EV_RIG, "rig.move_done", p);
	}
	s->rig_moved = true;
	s->manual_busy = false;
	pthread_mutex_unlock(&s->mu);
	seq_wake(s);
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
