/*
 * check — the unit-test harness: a test is a void function run by RUN(fn).
 *
 * Each test prints one line, "ok <binary>/<test>", "FAIL <binary>/<test>" or
 * "skip <binary>/<test>: why", which tests/run-tests.sh counts. A failed CHECK
 * prints file:line and the expression (and values for CHECK_NEAR) and marks the
 * running test failed; the test goes on so one run shows every failure.
 * Tests that need scratch space get a fresh folder from check_tmpdir().
 */
#ifndef VT_CHECK_H
#define VT_CHECK_H

#include <ftw.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int check_failed_;
static int check_skipped_;
static int check_total_failed_;
static char check_skip_why_[256];
static const char *check_prog_ = "test";

#define CHECK(cond)                                                                  \
	do {                                                                         \
		if (!(cond)) {                                                       \
			fprintf(stdout, "  %s:%d: CHECK failed: %s\n", __FILE__,     \
				__LINE__, #cond);                                    \
			check_failed_ = 1;                                           \
		}                                                                    \
	} while (0)

#define CHECK_NEAR(a, b, tol)                                                        \
	do {                                                                         \
		double a_ = (double)(a), b_ = (double)(b), t_ = (double)(tol);       \
		if (!(fabs(a_ - b_) <= t_)) {                                        \
			fprintf(stdout,                                              \
				"  %s:%d: CHECK_NEAR failed: %s = %.12g, %s = %.12g, " \
				"|diff| %.3g > %.3g\n",                               \
				__FILE__, __LINE__, #a, a_, #b, b_, fabs(a_ - b_), t_); \
			check_failed_ = 1;                                           \
		}                                                                    \
	} while (0)

/* CHECK that an int-returning call succeeded; prints the code on failure. */
#define CHECK_OK(expr)                                                               \
	do {                                                                         \
		int rc_ = (expr);                                                    \
		if (rc_ != 0) {                                                      \
			fprintf(stdout, "  %s:%d: %s returned %d\n", __FILE__,        \
				__LINE__, #expr, rc_);                               \
			check_failed_ = 1;                                           \
		}                                                                    \
	} while (0)

/* Mark the running test skipped (it still ran up to here). */
#define SKIP(...)                                                                    \
	do {                                                                         \
		snprintf(check_skip_why_, sizeof(check_skip_why_), __VA_ARGS__);     \
		check_skipped_ = 1;                                                  \
	} while (0)

static inline void check_run_(const char *name, void (*fn)(void))
{
	check_failed_ = 0;
	check_skipped_ = 0;
	fflush(stdout);
	fn();
	if (check_failed_) {
		printf("FAIL %s/%s\n", check_prog_, name);
		check_total_failed_ = 1;
	} else if (check_skipped_) {
		printf("skip %s/%s: %s\n", check_prog_, name, check_skip_why_);
	} else {
		printf("ok %s/%s\n", check_prog_, name);
	}
	fflush(stdout);
}

#define RUN(fn) check_run_(#fn, fn)

static inline void check_init(int argc, char **argv)
{
	(void)argc;
	const char *s = strrchr(argv[0], '/');
	check_prog_ = s ? s + 1 : argv[0];
}

static char check_dirs_[64][256];
static int check_n_dirs_;

static inline int check_rm_(const char *path, const struct stat *st, int flag, struct FTW *f)
{
	(void)st;
	(void)flag;
	(void)f;
	remove(path);
	return 0;
}

/* The exit status; scratch folders are removed when every test passed (kept to debug a failure). */
static inline int check_done(void)
{
	if (!check_total_failed_)
		for (int i = 0; i < check_n_dirs_; i++)
			nftw(check_dirs_[i], check_rm_, 16, FTW_DEPTH | FTW_PHYS);
	return check_total_failed_ ? 1 : 0;
}

/* A fresh scratch folder under $TMPDIR (caller may leave files in it). */
static inline const char *check_tmpdir(void)
{
	static char buf[256];
	const char *t = getenv("TMPDIR");
	snprintf(buf, sizeof(buf), "%s/vt-%s-XXXXXX", t ? t : "/tmp", check_prog_);
	if (!mkdtemp(buf)) {
		perror("mkdtemp");
		exit(2);
	}
	if (check_n_dirs_ < 64)
		snprintf(check_dirs_[check_n_dirs_++], sizeof(check_dirs_[0]), "%s", buf);
	return buf;
}

#endif
