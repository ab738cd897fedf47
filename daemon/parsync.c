#include "daemon/parsync.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "lib/atomic_file.h"
#include "lib/crashpoint.h"

struct sync_job {
	char **paths;           /* files (as temp names) or folders to fsync */
	size_t n;
	bool dirs;
	atomic_size_t next;     /* the next path to take (any thread) */
	int rc;                 /* the first failure (any thread, under the pool's mu) */
	struct vt_err err;
};

struct parsync {
	pthread_t t[SYNCPOOL_MAX_THREADS];
	int n;                  /* threads started */
	void (*thread_init)(void);
	pthread_mutex_t mu;
	pthread_cond_t cv, done_cv;
	struct sync_job *job;
	int tickets;            /* helpers the current job still wants (each woken by a signal) */
	int active;             /* helpers still on the current job */
	bool stop;
};

static void sync_some(pthread_mutex_t *mu, struct sync_job *j)
{
	size_t i;

	while ((i = atomic_fetch_add(&j->next, 1)) < j->n) {
		struct vt_err e = {{0}};
		int rc = j->dirs ? af_sync_dir(j->paths[i], &e) : af_sync_file(j->paths[i], &e);
		crash_point(j->dirs ? "parsync.dir" : "parsync.file");
		if (rc) {
			if (mu)
				pthread_mutex_lock(mu);
			if (!j->rc) {
				j->rc = rc;
				j->err = e;
			}
			if (mu)
				pthread_mutex_unlock(mu);
		}
	}
}

static void *sync_main(void *arg)
{
	struct parsync *p = arg;

	if (p->thread_init)
		p->thread_init();
	pthread_mutex_lock(&p->mu);
	for (;;) {
		while (!p->tickets && !p->stop)
			pthread_cond_wait(&p->cv, &p->mu);
		if (p->stop)
			break;
		p->tickets--;
		struct sync_job *j = p->job;
		pthread_mutex_unlock(&p->mu);
		sync_some(&p->mu, j);
		pthread_mutex_lock(&p->mu);
		if (--p->active == 0)
			pthread_cond_broadcast(&p->done_cv);
	}
	pthread_mutex_unlock(&p->mu);
	return NULL;
}

struct parsync *psync_start(int threads, void (*thread_init)(void))
{
	struct parsync *p = calloc(1, sizeof(*p));

	if (!p)
		return NULL;
	p->thread_init = thread_init;
	pthread_mutex_init(&p->mu, NULL);
	pthread_cond_init(&p->cv, NULL);
	pthread_cond_init(&p->done_cv, NULL);
	/* fewer threads only means fewer syncs side by side */
	while (p->n < threads && p->n < SYNCPOOL_MAX_THREADS &&
	       !pthread_create(&p->t[p->n], NULL, sync_main, p))
		p->n++;
	return p;
}

void psync_stop(struct parsync *p)
{
	if (!p)
		return;
	pthread_mutex_lock(&p->mu);
	p->stop = true;
	pthread_cond_broadcast(&p->cv);
	pthread_mutex_unlock(&p->mu);
	for (int i = 0; i < p->n; i++)
		pthread_join(p->t[i], NULL);
	pthread_mutex_destroy(&p->mu);
	pthread_cond_destroy(&p->cv);
	pthread_cond_destroy(&p->done_cv);
	free(p);
}

int psync_sync(struct parsync *p, char **paths, size_t n, bool dirs, struct vt_err *err)
{
	struct sync_job j = {.paths = paths, .n = n, .dirs = dirs};
	bool wide = p && n > 1 && p->n;

	if (!n)
		return 0;
	atomic_init(&j.next, 0);
	if (wide) {
		/* only as many helpers as there are paths beyond the caller's own: a
		 * batch of three files wakes two threads, not the whole pool */
		int k = n - 1 < (size_t)p->n ? (int)(n - 1) : p->n;
		pthread_mutex_lock(&p->mu);
		p->job = &j;
		p->tickets = p->active = k;
		for (int i = 0; i < k; i++)
			pthread_cond_signal(&p->cv);
		pthread_mutex_unlock(&p->mu);
	}
	sync_some(p ? &p->mu : NULL, &j);
	if (wide) {
		pthread_mutex_lock(&p->mu);
		while (p->active)
			pthread_cond_wait(&p->done_cv, &p->mu);
		p->job = NULL;
		pthread_mutex_unlock(&p->mu);
	}
	if (j.rc)
		*err = j.err;
	return j.rc;
}
