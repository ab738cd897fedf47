/*
 * Unit tests of workers/joblist: jobs parsed from their words (and bad words
 * refused, naming what is wrong), formatted back; a spool's list in phases
 * from its folders and journals (a viewpoint without captures.json is not
 * complete; a recorded result, done or failed, takes its job off the list;
 * the hull waits for the scan's end); records matched by pPPP/cC whatever
 * the spool's path; the journal appended under its lock by several writers
 * keeps its sequence; a dependent stage is refused before its alpha job.
 */
#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "daemon/journal.h"
#include "lib/spool_layout.h"
#include "tests/unit/check.h"
#include "workers/joblist.h"

static void test_parse(void)
{
	struct vt_err err = {{0}};
	struct jl_job j;
	char buf[96];

	CHECK(jl_parse("alpha p003 c4", &j, &err) == 0);
	CHECK(!strcmp(j.stage, "alpha") && j.position == 3 && j.camera == 4 && j.phase == 0);
	jl_format(&j, buf, sizeof(buf));
	CHECK(!strcmp(buf, "alpha p003 c4"));
	CHECK(jl_parse("pca/p010/c0", &j, &err) == 0 && j.phase == 1 && j.position == 10);
	CHECK(jl_parse("hull", &j, &err) == 0 && j.phase == 2 && j.position == -1);
	jl_format(&j, buf, sizeof(buf));
	CHECK(!strcmp(buf, "hull"));
	CHECK(jl_parse("fit p000 c0", &j, &err) == -VT_EUSAGE && strstr(err.msg, "unknown stage"));
	CHECK(jl_parse("alpha 0 3", &j, &err) == -VT_EUSAGE && strstr(err.msg, "not a position"));
	CHECK(jl_parse("alpha p0 cx", &j, &err) == -VT_EUSAGE && strstr(err.msg, "not a camera"));
	CHECK(jl_parse("alpha p-1 c0", &j, &err) == -VT_EUSAGE);
	CHECK(jl_parse("alpha p000", &j, &err) == -VT_EUSAGE);
	CHECK(jl_parse("", &j, &err) == -VT_EUSAGE);
	CHECK(jl_parse(NULL, &j, &err) == -VT_EUSAGE);
}

static void put(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	CHECK(f != NULL);
	if (f) {
		fputs(text, f);
		fclose(f);
	}
}

/* A viewpoint folder with a captures.json listing images of these kinds. */
static void viewpoint(const char *spool, const char *pd, const char *cd, const char *kinds)
{
	char dir[512], path[600], json[512] = "{\"images\": [";
	snprintf(dir, sizeof(dir), "%s/captures", spool);
	mkdir(dir, 0755);
	snprintf(dir, sizeof(dir), "%s/captures/%s", spool, pd);
	mkdir(dir, 0755);
	snprintf(dir, sizeof(dir), "%s/captures/%s/%s", spool, pd, cd);
	mkdir(dir, 0755);
	if (!kinds)
		return; /* not complete */
	for (const char *k = kinds; *k;) {
		size_t n = strcspn(k, ",");
		snprintf(json + strlen(json), sizeof(json) - strlen(json), "%s{\"kind\": \"%.*s\"}",
			 k == kinds ? "" : ", ", (int)n, k);
		k += n + (k[n] == ',');
	}
	strcat(json, "]}");
	snprintf(path, sizeof(path), "%s/captures.json", dir);
	put(path, json);
}

static void record(const char *spool, const char *input, const char *stage, bool ok)
{
	struct vt_err err = {{0}};
	char s[700];
	snprintf(s, sizeof(s), "{\"stage\": \"%s\", \"input\": \"%s\", \"ok\": %s, \"message\": \"x\"}",
		 stage, input, ok ? "true" : "false");
	CHECK(jl_journal_append(spool, JR_JOB_DONE, s, &err) == 0);
}

static void test_needed(void)
{
	const char *spool = check_tmpdir();
	struct vt_err err = {{0}};
	struct jl_list l;
	struct jl_counts c;
	char buf[96], path[600];
	int res;

	viewpoint(spool, "p000", "c0", "backdrop,sweep,light");
	viewpoint(spool, "p000", "c1", "backdrop,light");   /* no sweeps: no envmatte */
	viewpoint(spool, "p001", "c0", NULL);               /* capturing: not listed */
	viewpoint(spool, "p001", "c2", "light");            /* no alpha references */
	/* a scan journal without its end: no hull yet */
	struct journal *jr;
	snprintf(path, sizeof(path), "%s/journal", spool);
	CHECK(jr_open(path, NULL, NULL, &jr, NULL, &err) == 0);
	CHECK(jr_append(jr, JR_SCAN_BEGIN, "{}", 2, true, &err) == 0);
	CHECK(jl_needed(spool, &l, &c, &err) == 0);
	CHECK(l.n == 6);
	if (l.n == 6) {
		const char *want[] = {"alpha p000 c0", "alpha p000 c1", "envmatte p000 c0",
				      "pca p000 c0", "pca p000 c1", "pca p001 c2"};
		for (size_t i = 0; i < 6; i++) {
			jl_format(&l.job[i], buf, sizeof(buf));
			CHECK(!strcmp(buf, want[i]));
		}
	}
	CHECK(c.queued == 6 && c.running == 0 && c.done == 0 && c.failed == 0);
	jl_list_free(&l);
	/* a run holding a job's lock (flock is per open file: this fd conflicts too) */
	snprintf(path, sizeof(path), "%s/jobs.locks", spool);
	mkdir(path, 0755);
	snprintf(path, sizeof(path), "%s/jobs.locks/pca-p001-c2.lock", spool);
	int lfd = open(path, O_RDWR | O_CREAT, 0644);
	CHECK(lfd >= 0 && flock(lfd, LOCK_EX) == 0);
	CHECK(jl_needed(spool, &l, &c, &err) == 0);
	CHECK(c.queued == 5 && c.running == 1);
	jl_list_free(&l);
	close(lfd);
	CHECK(jl_needed(spool, &l, &c, &err) == 0);
	CHECK(c.queued == 6 && c.running == 0);
	jl_list_free(&l);
	/* results recorded under another mount of the same spool still count */
	record(spool, "/mnt/elsewhere/scan/captures/p000/c0", "alpha", true);
	record(spool, "/mnt/elsewhere/scan/captures/p000/c1", "alpha", false);
	CHECK(jr_append(jr, JR_SCAN_END, "{\"state\": \"done\"}", 17, true, &err) == 0);
	jr_close(jr);
	CHECK(jl_needed(spool, &l, &c, &err) == 0);
	CHECK(l.n == 5 && c.done == 1 && c.failed == 1 && c.queued == 4);
	if (l.n == 5) {
		jl_format(&l.job[4], buf, sizeof(buf));
		CHECK(!strcmp(buf, "hull")); /* the scan ended done: the hull, last */
		jl_format(&l.job[0], buf, sizeof(buf));
		CHECK(!strcmp(buf, "envmatte p000 c0"));
	}
	jl_list_free(&l);
	struct jl_job j;
	jl_parse("alpha p000 c1", &j, &err);
	CHECK(jl_result(spool, &j, &res, buf, sizeof(buf), &err) == 0 && res == 0 && !strcmp(buf, "x"));
	jl_parse("pca p000 c0", &j, &err);
	CHECK(jl_result(spool, &j, &res, NULL, 0, &err) == 0 && res == -1);
	/* pca p001 c2 waits for no alpha job (the set has no backdrops): but this
	 * capture set is no real one, so the stage itself fails, recorded */
	enum jl_outcome how;
	struct jl_run_opts o = {1, 5, "cli", NULL};
	jl_parse("envmatte p001 c0", &j, &err);
	CHECK(jl_run(spool, &j, &o, &how, NULL, 0, &err) == -VT_EMISSING &&
	      strstr(err.msg, "the viewpoint is not complete"));
	jl_parse("alpha p001 c2", &j, &err);
	CHECK(jl_run(spool, &j, &o, &how, NULL, 0, &err) == 0 && how == JL_SKIPPED);
	/* its alpha failed: the dependent job fails too, recorded, naming it */
	jl_parse("pca p000 c1", &j, &err);
	CHECK(jl_run(spool, &j, &o, &how, NULL, 0, &err) == -VT_EMISSING &&
	      strstr(err.msg, "its alpha job failed"));
	CHECK(jl_result(spool, &j, &res, NULL, 0, &err) == 0 && res == 0);
	CHECK(jl_complete(spool, &err) == -EBUSY && strstr(err.msg, "jobs still needed"));
}

/* Four processes appending at once: every record there, sequence unbroken. */
static size_t n_seen;
static uint64_t last_seq;
static bool in_order = true;
static void count_fn(void *user, uint64_t seq, enum jr_type type, const void *payload, size_t len)
{
	(void)user, (void)type, (void)payload, (void)len;
	in_order &= seq == last_seq + 1;
	last_seq = seq;
	n_seen++;
}

static void test_append_concurrent(void)
{
	const char *spool = check_tmpdir();
	struct vt_err err = {{0}};
	char path[600];
	pid_t kids[4];

	for (int k = 0; k < 4; k++) {
		if ((kids[k] = fork()) == 0) {
			int bad = 0;
			for (int i = 0; i < 25; i++)
				bad |= jl_journal_append(spool, JR_NOTE, "{\"event\": \"x\"}", &err);
			_exit(bad ? 1 : 0);
		}
	}
	for (int k = 0; k < 4; k++) {
		int st = 0;
		CHECK(kids[k] > 0 && waitpid(kids[k], &st, 0) == kids[k] && WIFEXITED(st) &&
		      WEXITSTATUS(st) == 0);
	}
	snprintf(path, sizeof(path), "%s/jobs.journal", spool);
	CHECK(jr_scan(path, count_fn, NULL, NULL, &err) == 0);
	CHECK(n_seen == 100 && in_order);
}

/* Nothing left to fit is not a complete model while the scan still runs, or without a hull. */
static void test_complete_needs_end(void)
{
	const char *spool = check_tmpdir();
	struct vt_err err = {{0}};
	struct journal *jr;
	char path[600];

	CHECK(jl_complete(spool, &err) == -EBUSY && strstr(err.msg, "1 jobs still needed (hull"));
	snprintf(path, sizeof(path), "%s/journal", spool);
	CHECK(jr_open(path, NULL, NULL, &jr, NULL, &err) == 0);
	CHECK(jr_append(jr, JR_SCAN_BEGIN, "{}", 2, true, &err) == 0);
	jr_close(jr);
	CHECK(jl_complete(spool, &err) == -EBUSY && strstr(err.msg, "the scan has not ended done"));
	snprintf(path, sizeof(path), "%s/model/complete.json", spool);
	CHECK(access(path, F_OK) != 0);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_parse);
	RUN(test_complete_needs_end);
	RUN(test_needed);
	RUN(test_append_concurrent);
	return check_done();
}
