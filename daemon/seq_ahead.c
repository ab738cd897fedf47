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
