/*
 * Unit tests of daemon/parsync: many fsyncs side by side, the first failure
 * named, the same pool reused for batch after batch, and no pool at all.
 */
#include "tests/unit/check.h"

#include <stdio.h>

#include "daemon/parsync.h"
#include "lib/atomic_file.h"

#define N_FILES 40

static char *paths[N_FILES];

static void make_files(void)
{
	const char *dir = check_tmpdir();
	struct vt_err err = {{0}};
	for (int i = 0; i < N_FILES; i++) {
		char p[4096], body[32];
		snprintf(p, sizeof(p), "%s/f%02d", dir, i);
		snprintf(body, sizeof(body), "file %d\n", i);
		CHECK_OK(af_write(p, body, strlen(body), &err));
		paths[i] = strdup(p);
	}
}

static void free_files(void)
{
	for (int i = 0; i < N_FILES; i++)
		free(paths[i]);
}

/* Files and folders, batch after batch on one pool, and a pool of none. */
static void test_batches(void)
{
	struct vt_err err = {{0}};
	struct parsync *p = psync_start(4, NULL);
	make_files();
	CHECK(p != NULL);
	for (int round = 0; round < 50; round++) {
		size_t n = (size_t)(round % N_FILES) + 1;
		CHECK_OK(psync_sync(p, paths, n, false, &err));
		CHECK_OK(psync_sync(p, paths, n, true, &err));
	}
	CHECK_OK(psync_sync(p, paths, 0, false, &err));
	psync_stop(p);
	CHECK_OK(psync_sync(NULL, paths, N_FILES, false, &err));
	psync_stop(NULL);
	free_files();
}

/* A missing file among many fails the batch, naming that file. */
static void test_failure_named(void)
{
	struct vt_err err = {{0}};
	struct parsync *p = psync_start(3, NULL);
	make_files();
	char *keep = paths[17];
	paths[17] = strdup("/nonexistent/vitrine-parsync/f17");
	CHECK(psync_sync(p, paths, N_FILES, false, &err) < 0);
	CHECK(strstr(err.msg, "vitrine-parsync/f17") != NULL);
	free(paths[17]);
	paths[17] = keep;
	/* the pool is fine afterwards */
	CHECK_OK(psync_sync(p, paths, N_FILES, false, &err));
	psync_stop(p);
	free_files();
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_batches);
	RUN(test_failure_named);
	return check_done();
}
