#include "daemon/commit.h"

#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "daemon/parsync.h"
#include "lib/atomic_file.h"
#include "lib/crashpoint.h"
#include "lib/log.h"
#include "lib/monoclock.h"

#define COMMIT_SYNC_THREADS 8   /* fsyncs issued side by side, at most (daemon/parsync.h) */

struct committer {
	struct journal *jr;     /* borrowed; appended only here while running */
	struct commit_hooks h;
	pthread_t thread;
	pthread_mutex_t mu;
	pthread_cond_t cv;
	/* under mu */
	struct commit_entry *q; /* ring of COMMIT_QUEUE */
	size_t head, n;
	uint64_t bytes;
	bool busy, stop, failed;
	/* the committer thread's own */
	struct commit_entry *batch; /* COMMIT_QUEUE entries: the batch in hand */
	struct parsync *syncers;
};

void commit_entry_free(struct commit_entry *e, bool remove_tmp)
{
	for (size_t i = 0; i < e->n_files; i++) {
		if (remove_tmp) {
			char tmp[PATH_MAX + 8];
			if (!af_tmp_path(e->files[i], tmp, sizeof(tmp)))
				af_abort(tmp);
		}
		free(e->files[i]);
	}
	free(e->files);
	e->files = NULL;
	e->n_files = 0;
}

/* Make the batch's files durable under their names, then journal its steps. */
static int commit_batch(struct committer *c, struct commit_entry *b, size_t n,
			struct vt_err *err)
{
	size_t n_files = 0, n_dirs = 0, renamed = 0, last = n;
	char **tmp = NULL, **dirs = NULL;
	int rc = 0;

	for (size_t i = 0; i < n; i++) {
		n_files += b[i].n_files;
		if (b[i].capture)
			last = i;
	}
	if (n_files) {
		tmp = calloc(n_files, sizeof(*tmp));
		dirs = calloc(n_files, sizeof(*dirs));
		if (!tmp || !dirs) {
			rc = vt_errf(err, -ENOMEM, "committing %zu files: out of memory", n_files);
			goto out;
		}
	}
	for (size_t i = 0, k = 0; i < n; i++)
		for (size_t f = 0; f < b[i].n_files; f++, k++) {
			size_t len = strlen(b[i].files[f]) + 5;
			if (!(tmp[k] = malloc(len))) {
				rc = vt_errf(err, -ENOMEM, "committing %zu files: out of memory", n_files);
				goto out;
			}
			af_tmp_path(b[i].files[f], tmp[k], len);
		}
	if ((rc = psync_sync(c->syncers, tmp, n_files, false, err)))
		goto out;
	crash_point("commit.files_synced");
	for (size_t i = 0; i < n; i++)
		for (size_t f = 0; f < b[i].n_files; f++, renamed++) {
			const char *path = b[i].files[f];
			if (rename(tmp[renamed], path) < 0) {
				rc = vt_errf(err, -errno, "rename %s to %s: %s", tmp[renamed], path,
					     strerror(errno));
				goto out;
			}
			crash_point("commit.renamed");
			/* one fsync per folder (a step's files share theirs, so do a position's) */
			const char *slash = strrchr(path, '/');
			size_t dl = slash ? (size_t)(slash - path) : 0;
			bool seen = false;
			for (size_t d = 0; d < n_dirs && !seen; d++) {
				const char *ds = strrchr(dirs[d], '/');
				seen = (size_t)(ds ? ds - dirs[d] : 0) == dl && !strncmp(dirs[d], path, dl);
			}
			if (!seen)
				dirs[n_dirs++] = (char *)path; /* af_sync_dir syncs the file's folder */
		}
	if ((rc = psync_sync(c->syncers, dirs, n_dirs, true, err)))
		goto out;
	crash_point("commit.dirs_synced");
	for (size_t i = 0; i < n; i++) {
		unsigned char rec[20];
		if (!b[i].capture)
			continue;
		jr_put_u64(rec, b[i].st.id);
		jr_put_u64(rec + 8, b[i].bytes);
		rec[16] = (unsigned char)b[i].images;
		rec[17] = (unsigned char)(b[i].images >> 8);
		/* the bracket entries shot (adaptive exposure, lib/plan.h), 0: all of them */
		rec[18] = (unsigned char)b[i].st.exp_mask;
		rec[19] = 0;
		/* the batch's last record syncs the journal, and with it every record before */
		if ((rc = jr_append(c->jr, JR_STEP_DONE, rec, sizeof(rec), i == last, err)))
			goto out;
		crash_point("commit.journalled");
	}
	for (size_t i = 0; i < n; i++)
		if (b[i].capture && c->h.step_done)
			c->h.step_done(c->h.user, &b[i]);
	for (size_t i = 0; i < n && !rc && c->h.after_step; i++)
		rc = c->h.after_step(c->h.user, &b[i], err);
out:
	if (rc) /* not committed: no temp file stays (a resume redoes the steps) */
		for (size_t k = renamed; k < n_files; k++)
			if (tmp && tmp[k])
				af_abort(tmp[k]);
	for (size_t k = 0; tmp && k < n_files; k++)
		free(tmp[k]);
	free(tmp);
	free(dirs);
	return rc;
}

static void *committer_main(void *arg)
{
	struct committer *c = arg;

	if (c->h.thread_init)
		c->h.thread_init();
	c->syncers = psync_start(COMMIT_SYNC_THREADS - 1, c->h.thread_init);

	for (;;) {
		struct commit_entry *b = c->batch;
		struct vt_err err = {{0}};
		size_t n;
		int rc = 0;
		bool failed;

		pthread_mutex_lock(&c->mu);
		while (!c->n && !c->stop)
			pthread_cond_wait(&c->cv, &c->mu);
		if (!c->n) {
			pthread_mutex_unlock(&c->mu);
			psync_stop(c->syncers);
			c->syncers = NULL;
			return NULL;
		}
		/* take everything queued: the queue is free for the writer at once */
		n = c->n;
		for (size_t i = 0; i < n; i++)
			b[i] = c->q[(c->head + i) % COMMIT_QUEUE];
		c->head = (c->head + n) % COMMIT_QUEUE;
		c->n = 0;
		c->bytes = 0;
		c->busy = true;
		failed = c->failed;
		pthread_cond_broadcast(&c->cv);
		pthread_mutex_unlock(&c->mu);

		uint64_t t0 = mono_ns();
		if (!failed) /* after a failed commit nothing more is journalled */
			rc = commit_batch(c, b, n, &err);
		for (size_t i = 0; i < n; i++)
			commit_entry_free(&b[i], failed || rc);
		if (rc)
			vt_error("sequencer", "committing %zu step(s) from %s of position %zu: %s", n,
				 b[0].st.stem, b[0].st.pos, err.msg[0] ? err.msg : vt_strerror(rc));
		if (c->h.batch_done)
			c->h.batch_done(c->h.user, n, mono_ns() - t0, rc,
					err.msg[0] ? err.msg : vt_strerror(rc));
		pthread_mutex_lock(&c->mu);
		c->busy = false;
		if (rc)
			c->failed = true;
		pthread_cond_broadcast(&c->cv);
		pthread_mutex_unlock(&c->mu);
	}
}

int commit_start(struct journal *jr, const struct commit_hooks *hooks, struct committer **out)
{
	struct committer *c = calloc(1, sizeof(*c));

	*out = NULL;
	if (!c)
		return -ENOMEM;
	c->q = calloc(COMMIT_QUEUE, sizeof(*c->q));
	c->batch = calloc(COMMIT_QUEUE, sizeof(*c->batch));
	if (!c->q || !c->batch) {
		free(c->q);
		free(c->batch);
		free(c);
		return -ENOMEM;
	}
	c->jr = jr;
	c->h = *hooks;
	pthread_mutex_init(&c->mu, NULL);
	pthread_cond_init(&c->cv, NULL);
	if (pthread_create(&c->thread, NULL, committer_main, c)) {
		pthread_mutex_destroy(&c->mu);
		pthread_cond_destroy(&c->cv);
		free(c->q);
		free(c->batch);
		free(c);
		return -EAGAIN;
	}
	*out = c;
	return 0;
}

int commit_push(struct committer *c, struct commit_entry *e)
{
	int rc = 0;

	pthread_mutex_lock(&c->mu);
	/* bounded: so many steps, so many bytes not yet durable (in the page cache) */
	while (!c->failed && (c->n == COMMIT_QUEUE || (c->n && c->bytes + e->bytes > COMMIT_BYTES)))
		pthread_cond_wait(&c->cv, &c->mu);
	if (c->failed) {
		rc = -ECANCELED;
	} else {
		c->q[(c->head + c->n) % COMMIT_QUEUE] = *e;
		c->n++;
		c->bytes += e->bytes;
		memset(e, 0, sizeof(*e));
		pthread_cond_broadcast(&c->cv);
	}
	pthread_mutex_unlock(&c->mu);
	return rc;
}

void commit_flush(struct committer *c)
{
	pthread_mutex_lock(&c->mu);
	while (c->n || c->busy)
		pthread_cond_wait(&c->cv, &c->mu);
	pthread_mutex_unlock(&c->mu);
}

void commit_stop(struct committer *c)
{
	if (!c)
		return;
	commit_flush(c);
	pthread_mutex_lock(&c->mu);
	c->stop = true;
	pthread_cond_broadcast(&c->cv);
	pthread_mutex_unlock(&c->mu);
	pthread_join(c->thread, NULL);
	pthread_mutex_destroy(&c->mu);
	pthread_cond_destroy(&c->cv);
	free(c->q);
	free(c->batch);
	free(c);
}
