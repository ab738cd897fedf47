/*
 * Unit tests of daemon/commit: queued steps end up renamed under their names
 * and journalled in order (one JR_STEP_DONE per captured step, none for a
 * finish-only entry), the hooks see every step; a failed batch removes its
 * temp files, journals nothing, is reported once, and every later push is
 * refused.
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <sys/stat.h>

#include "daemon/commit.h"
#include "lib/atomic_file.h"

struct seen {
	pthread_mutex_t mu;
	size_t steps_done, after, batches, batch_steps, fails;
	uint64_t last_id;
	bool in_order;
	int fail_rc;
	char fail_msg[512];
};

static void step_done(void *user, const struct commit_entry *e)
{
	struct seen *s = user;

	pthread_mutex_lock(&s->mu);
	if (s->steps_done && e->st.id <= s->last_id)
		s->in_order = false;
	s->last_id = e->st.id;
	s->steps_done++;
	pthread_mutex_unlock(&s->mu);
}

static int after_step(void *user, const struct commit_entry *e, struct vt_err *err)
{
	struct seen *s = user;

	(void)e;
	(void)err;
	pthread_mutex_lock(&s->mu);
	s->after++;
	pthread_mutex_unlock(&s->mu);
	return 0;
}

static void batch_done(void *user, size_t n, uint64_t ns, int rc, const char *msg)
{
	struct seen *s = user;

	(void)ns;
	pthread_mutex_lock(&s->mu);
	s->batches++;
	s->batch_steps += n;
	if (rc) {
		s->fails++;
		s->fail_rc = rc;
		snprintf(s->fail_msg, sizeof(s->fail_msg), "%s", msg);
	}
	pthread_mutex_unlock(&s->mu);
}

/* A step with n files "<dir>/s<id>-<k>.exr", written at their temp names. */
static void make_entry(const char *dir, uint64_t id, size_t n, bool capture,
		       struct commit_entry *e)
{
	memset(e, 0, sizeof(*e));
	e->st.id = id;
	e->st.pos = 0;
	e->st.k = (size_t)id;
	snprintf(e->st.stem, sizeof(e->st.stem), "s%03llu", (unsigned long long)id);
	e->capture = capture;
	e->files = calloc(n ? n : 1, sizeof(*e->files));
	for (size_t k = 0; k < n; k++) {
		char path[4096], tmp[4200];
		snprintf(path, sizeof(path), "%s/s%03llu-%zu.exr", dir, (unsigned long long)id, k);
		CHECK_OK(af_tmp_path(path, tmp, sizeof(tmp)));
		FILE *f = fopen(tmp, "wb");
		CHECK(f != NULL);
		if (f) {
			fputc('x', f);
			fclose(f);
		}
		e->files[e->n_files++] = strdup(path);
	}
	e->bytes = n;
	e->images = n;
}

static bool exists(const char *dir, uint64_t id, size_t k, bool tmp)
{
	char p[4096];
	struct stat sb;

	snprintf(p, sizeof(p), "%s/s%03llu-%zu.exr%s", dir, (unsigned long long)id, k,
		 tmp ? ".tmp" : "");
	return stat(p, &sb) == 0;
}

struct replay {
	size_t steps;
	uint64_t ids[256];
};

static void replay_cb(void *user, uint64_t seq, enum jr_type type, const void *p, size_t len)
{
	struct replay *r = user;

	(void)seq;
	if (type == JR_STEP_DONE && len >= 20 && r->steps < 256)
		r->ids[r->steps++] = jr_get_u64(p);
}

static void test_batches_journalled(void)
{
	const char *dir = check_tmpdir();
	char jpath[4096];
	struct vt_err err = {{0}};
	struct journal *jr = NULL;
	struct committer *c = NULL;
	struct seen s = {.mu = PTHREAD_MUTEX_INITIALIZER, .in_order = true};
	struct commit_hooks h = {&s, NULL, step_done, after_step, batch_done};
	struct replay r = {0};
	const size_t N = 150; /* more than COMMIT_QUEUE: the producer waits for room */

	snprintf(jpath, sizeof(jpath), "%s/journal", dir);
	CHECK_OK(jr_open(jpath, NULL, NULL, &jr, NULL, &err));
	CHECK_OK(commit_start(jr, &h, &c));
	for (uint64_t id = 0; id < N; id++) {
		struct commit_entry e;
		make_entry(dir, id, id % 3, id % 10 != 9, &e);
		CHECK_OK(commit_push(c, &e));
		CHECK(e.files == NULL && e.n_files == 0); /* moved */
	}
	commit_flush(c);
	pthread_mutex_lock(&s.mu);
	CHECK(s.batch_steps == N);
	CHECK(s.after == N);
	CHECK(s.steps_done == N - N / 10);
	CHECK(s.in_order);
	CHECK(s.fails == 0);
	CHECK(s.batches >= 1 && s.batches <= N);
	pthread_mutex_unlock(&s.mu);
	commit_stop(c);
	for (uint64_t id = 0; id < N; id++)
		for (size_t k = 0; k < id % 3; k++) {
			CHECK(exists(dir, id, k, false));
			CHECK(!exists(dir, id, k, true));
		}
	jr_close(jr);
	jr = NULL;
	CHECK_OK(jr_open(jpath, replay_cb, &r, &jr, NULL, &err));
	CHECK(r.steps == N - N / 10);
	for (size_t i = 0, id = 0; i < r.steps; i++, id++) {
		if (id % 10 == 9)
			id++;
		CHECK(r.ids[i] == id);
	}
	jr_close(jr);
	commit_stop(NULL);
}

/* A file whose temp name is missing fails the batch: nothing journalled, no temp left. */
static void test_failure(void)
{
	const char *dir = check_tmpdir();
	char jpath[4096];
	struct vt_err err = {{0}};
	struct journal *jr = NULL;
	struct committer *c = NULL;
	struct seen s = {.mu = PTHREAD_MUTEX_INITIALIZER, .in_order = true};
	struct commit_hooks h = {&s, NULL, step_done, after_step, batch_done};
	struct replay r = {0};
	struct commit_entry e;

	snprintf(jpath, sizeof(jpath), "%s/journal", dir);
	CHECK_OK(jr_open(jpath, NULL, NULL, &jr, NULL, &err));
	CHECK_OK(commit_start(jr, &h, &c));
	make_entry(dir, 0, 2, true, &e);
	free(e.files[1]);
	e.files[1] = strdup("/nonexistent/vitrine-commit/s000-1.exr");
	CHECK_OK(commit_push(c, &e));
	commit_flush(c);
	pthread_mutex_lock(&s.mu);
	CHECK(s.fails == 1);
	CHECK(s.fail_rc < 0);
	CHECK(strstr(s.fail_msg, "vitrine-commit") != NULL);
	CHECK(s.steps_done == 0 && s.after == 0);
	pthread_mutex_unlock(&s.mu);
	CHECK(!exists(dir, 0, 0, true));
	CHECK(!exists(dir, 0, 0, false));
	/* refused from now on, the entry left to the caller */
	make_entry(dir, 1, 1, true, &e);
	CHECK(commit_push(c, &e) == -ECANCELED);
	CHECK(e.n_files == 1);
	commit_entry_free(&e, true);
	CHECK(!exists(dir, 1, 0, true));
	commit_stop(c);
	jr_close(jr);
	jr = NULL;
	CHECK_OK(jr_open(jpath, replay_cb, &r, &jr, NULL, &err));
	CHECK(r.steps == 0);
	jr_close(jr);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_batches_journalled);
	RUN(test_failure);
	return check_done();
}
