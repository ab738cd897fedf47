#include "daemon/seq_ahead.h"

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

/*
 * Publish ahead (armed by seq_capture_step): once every camera of the step
 * has triggered its last exposure, the next step's patterns are published so
 * that they light up no earlier than that exposure can close: the latest
 * trigger + the exposure + the margin (a camera's trigger-to-exposure delay),
 * less the panel's latency. The scan thread checks the frames' timestamps
 * against when they lit up (seq_rig.c).
 */
#define PA_WAIT_S 10
static void publish_ahead(struct sequencer *s, const struct plan_step *nx)
{
	struct vt_err err;
	struct timespec dl;

	pthread_mutex_lock(&s->pa_mu);
	if (!s->pa_armed) {
		pthread_mutex_unlock(&s->pa_mu);
		return;
	}
	clock_gettime(CLOCK_REALTIME, &dl);
	dl.tv_sec += PA_WAIT_S; /* bounded: a capture that ends without us cancels */
	while (!s->pa_cancel && s->pa_done < s->pa_n)
		if (pthread_cond_timedwait(&s->pa_cv, &s->pa_mu, &dl) == ETIMEDOUT)
			break;
	bool go = !s->pa_cancel && s->pa_done >= s->pa_n;
	uint64_t close_ns = s->pa_trig_ns + (uint64_t)(s->pa_last_us * 1e3 * s->cfg.time_scale) +
			    (uint64_t)s->cfg.publish_ahead_margin_us * 1000u;
	pthread_mutex_unlock(&s->pa_mu);
	if (!go)
		return;
	uint64_t lat = UINT64_MAX;
	for (size_t m = 0; m < s->rig.n_monitors && m < 2; m++)
		if (bd_latency_ns(s->bd, (int)m) < lat)
			lat = bd_latency_ns(s->bd, (int)m);
	if (lat == UINT64_MAX)
		return;
	if (close_ns > lat)
		seq_sleep_until_ns(close_ns - lat);
	pthread_mutex_lock(&s->pa_mu);
	go = !s->pa_cancel;
	pthread_mutex_unlock(&s->pa_mu);
	if (!go)
		return;
	unsigned long f0 = bd_frames(s->bd);
	uint64_t lit = UINT64_MAX;
	for (int m = 0; m < 2 && (size_t)m < s->rig.n_monitors; m++) {
		unsigned long f = bd_frames(s->bd);
		/* a failure here only means the step's own show publishes it (and reports) */
		if (bd_show(s->bd, m, m == RIG_BACK ? &nx->back : &nx->bottom, &err) == 0 &&
		    bd_frames(s->bd) != f && bd_lit_at_ns(s->bd, m) < lit)
			lit = bd_lit_at_ns(s->bd, m);
	}
	pthread_mutex_lock(&s->pa_mu);
	s->pa_published = bd_frames(s->bd) != f0;
	s->pa_lit_ns = lit;
	pthread_mutex_unlock(&s->pa_mu);
}

static void render_ahead(struct sequencer *s, uint64_t id)
{
	struct plan_step nx;
	struct vt_err err;
	uint64_t t0 = mono_ns();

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
	s->t_ahead_ns += mono_ns() - t0;
	pthread_mutex_unlock(&s->mu);
	publish_ahead(s, &nx);
}

static void *ahead_main(void *arg)
{
	struct sequencer *s = arg;

	seq_background_thread();

	pthread_mutex_lock(&s->ahead_mu);
	for (;;) {
		while (!s->ahead_busy && !s->seq_ahead_stop)
			pthread_cond_wait(&s->ahead_cv, &s->ahead_mu);
		if (!s->ahead_busy)
			break;
		uint64_t id = s->ahead_id;
		pthread_mutex_unlock(&s->ahead_mu);
		render_ahead(s, id);
		pthread_mutex_lock(&s->ahead_mu);
		s->ahead_busy = false;
		pthread_cond_broadcast(&s->ahead_cv);
	}
	pthread_mutex_unlock(&s->ahead_mu);
	return NULL;
}

/* Wait until the renderer is idle (it has the backdrop while busy). */
void seq_ahead_wait(struct sequencer *s)
{
	if (!s->ahead_started)
		return;
	pthread_mutex_lock(&s->ahead_mu);
	while (s->ahead_busy)
		pthread_cond_wait(&s->ahead_cv, &s->ahead_mu);
	pthread_mutex_unlock(&s->ahead_mu);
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
	pthread_mutex_lock(&s->ahead_mu);
	while (s->ahead_busy)
		pthread_cond_wait(&s->ahead_cv, &s->ahead_mu);
	s->ahead_id = id;
	s->ahead_busy = true;
	pthread_cond_broadcast(&s->ahead_cv);
	pthread_mutex_unlock(&s->ahead_mu);
}

void seq_ahead_start(struct sequencer *s)
{
	s->ahead_busy = s->seq_ahead_stop = false;
	s->ahead_started = pthread_create(&s->ahead, NULL, ahead_main, s) == 0;
	if (!s->ahead_started) /* then the captures render ahead themselves */
		vt_warn("sequencer", "cannot start the backdrop renderer thread");
}

void seq_ahead_stop(struct sequencer *s)
{
	if (!s->ahead_started)
		return;
	pthread_mutex_lock(&s->ahead_mu);
	s->seq_ahead_stop = true;
	pthread_cond_broadcast(&s->ahead_cv);
	pthread_mutex_unlock(&s->ahead_mu);
	pthread_join(s->ahead, NULL);
	s->ahead_started = false;
}

/* Shoot the step's exposures on all its cameras into frame set `set`; then check the disk. */
void seq_ahead_kick_at(void *arg, size_t j)
{
	struct ahead_job *a = arg;

	if (j == a->at)
		ahead_kick(a);
}
