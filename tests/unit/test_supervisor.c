/*
 * Unit tests of proto/jobmsg, workers/job and daemon/supervisor with real fork()
 * and socketpairs: jobs complete; crashing workers (SIGSEGV, SIGKILL, exit)
 * are replaced and their jobs retried twice, then failed naming the signal
 * and the input; a hanging job times out; malformed messages get errors;
 * shutdown leaves no process behind.
 */
#include "tests/unit/check.h"

#include <errno.h>
#include <signal.h>
#include <stdint.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>

#include "daemon/journal.h"
#include "daemon/supervisor.h"
#include "lib/rng.h"
#include "proto/jobmsg.h"
#include "workers/job.h"

#define T_TIMEOUT_MS 30000L

static void put16(unsigned char *p, unsigned v)
{
	p[0] = (unsigned char)v;
	p[1] = (unsigned char)(v >> 8);
}

static size_t good_job(unsigned char *buf, size_t cap)
{
	struct jm_msg m;
	size_t len = 0;

	memset(&m, 0, sizeof(m));
	m.type = JM_JOB;
	m.job_id = 7;
	snprintf(m.stage, sizeof(m.stage), "envmatte");
	snprintf(m.input, sizeof(m.input), "/spool/s/captures/p0/c1");
	snprintf(m.output, sizeof(m.output), "/spool/s/fit/p0/c1");
	m.threads = 2;
	if (jm_encode(&m, buf, cap, &len, NULL))
		return 0;
	return len;
}

static void test_jobmsg_roundtrip(void)
{
	unsigned char buf[JM_MAX_BYTES];
	struct jm_msg m, d;
	struct vt_err err = {{0}};
	size_t len;

	len = good_job(buf, sizeof(buf));
	CHECK(len > JM_HEADER_BYTES);
	CHECK_OK(jm_decode(buf, len, &d, &err));
	CHECK(d.type == JM_JOB && d.job_id == 7 && d.threads == 2);
	CHECK(!strcmp(d.stage, "envmatte") && !strcmp(d.input, "/spool/s/captures/p0/c1") &&
	      !strcmp(d.output, "/spool/s/fit/p0/c1"));

	memset(&m, 0, sizeof(m));
	m.type = JM_RESULT;
	m.job_id = UINT64_MAX - 1;
	m.status = -VT_EFORMAT;
	m.elapsed_us = 123456789012ull;
	snprintf(m.message, sizeof(m.message), "alpha on /x: bad");
	CHECK_OK(jm_encode(&m, buf, sizeof(buf), &len, &err));
	CHECK_OK(jm_decode(buf, len, &d, &err));
	CHECK(d.type == JM_RESULT && d.job_id == UINT64_MAX - 1 && d.status == -VT_EFORMAT);
	CHECK(d.elapsed_us == 123456789012ull && !strcmp(d.message, "alpha on /x: bad"));

	memset(&m, 0, sizeof(m));
	m.type = JM_HELLO;
	m.pid = 4242;
	CHECK_OK(jm_encode(&m, buf, sizeof(buf), &len, &err));
	CHECK_OK(jm_decode(buf, len, &d, &err));
	CHECK(d.type == JM_HELLO && d.pid == 4242 && d.job_id == 0);

	/* what encode refuses */
	memset(&m, 0, sizeof(m));
	m.type = JM_JOB;
	m.job_id = 1;
	m.threads = 1;
	snprintf(m.stage, sizeof(m.stage), "Alpha");
	snprintf(m.input, sizeof(m.input), "/a");
	snprintf(m.output, sizeof(m.output), "/b");
	CHECK(jm_encode(&m, buf, sizeof(buf), &len, &err) == -VT_ERANGE);
	CHECK(strstr(err.msg, "stage name") != NULL);
	snprintf(m.stage, sizeof(m.stage), "alpha");
	m.threads = 0;
	CHECK(jm_encode(&m, buf, sizeof(buf), &len, &err) == -VT_ERANGE);
	m.threads = 1;
	m.input[0] = 0;
	CHECK(jm_encode(&m, buf, sizeof(buf), &len, &err) == -VT_ERANGE);
	snprintf(m.input, sizeof(m.input), "/a\nb");
	CHECK(jm_encode(&m, buf, sizeof(buf), &len, &err) == -VT_ERANGE);
	snprintf(m.input, sizeof(m.input), "/a");
	CHECK(jm_encode(&m, buf, 16, &len, &err) == -VT_ERANGE);
	CHECK(jm_encode(&m, buf, 40, &len, &err) == -VT_ERANGE); /* fields do not fit */
}

/* Table of damaged messages: each gets -VT_EFORMAT and a message naming the fault. */
static void test_jobmsg_malformed(void)
{
	unsigned char good[JM_MAX_BYTES], b[JM_MAX_BYTES + 8];
	size_t len = good_job(good, sizeof(good));
	struct jm_msg d;
	struct vt_err err;
	struct {
		const char *what;
		int edit;
		const char *expect;
	} cases[] = {
		{"short", 0, "shorter than"},     {"magic", 1, "bad magic"},
		{"version", 2, "version 2"},      {"type", 3, "unknown type"},
		{"body length", 4, "body bytes"}, {"unknown tag", 5, "unexpected field"},
		{"duplicate", 6, "twice"},        {"missing", 7, "missing"},
		{"NUL in string", 8, "invalid"},  {"field past end", 9, "past the end"},
		{"stage chars", 10, "invalid"},   {"threads 0", 11, "threads 0"},
		{"hello with id", 12, "job id"},  {"too long", 13, "more than"},
		{"int size", 14, "invalid"},
	};

	CHECK(len > 0);
	for (size_t c = 0; c < sizeof(cases) / sizeof(cases[0]); c++) {
		size_t n = len;
		memcpy(b, good, len);
		/* the first field is the stage at byte 20: tag, len, "envmatte" */
		switch (cases[c].edit) {
		case 0: n = 10; break;
		case 1: b[0] ^= 1; break;
		case 2: b[4] = 2; break;
		case 3: b[6] = 9; break;
		case 4: b[16]++; break;
		case 5: b[20] = 40; break;
		case 6: /* append a second stage field */
			memcpy(b + len, good + 20, 12);
			n = len + 12;
			put16(b + 16, (unsigned)(n - JM_HEADER_BYTES));
			break;
		case 7: /* drop the stage field */
			memmove(b + 20, b + 32, len - 32);
			n = len - 12;
			put16(b + 16, (unsigned)(n - JM_HEADER_BYTES));
			break;
		case 8: b[25] = 0; break;
		case 9: put16(b + 22, 60000); break;
		case 10: b[24] = 'E'; break;
		case 11: /* threads is the last field: its value is the last 4 bytes */
			memset(b + len - 4, 0, 4);
			break;
		case 12: b[6] = JM_HELLO; break;
		case 13: n = JM_MAX_BYTES + 1; memset(b + len, 0, n - len); break;
		case 14: /* threads field claims 3 bytes */
			put16(b + len - 6, 3);
			n = len - 1;
			put16(b + 16, (unsigned)(n - JM_HEADER_BYTES));
			break;
		}
		memset(&err, 0, sizeof(err));
		int rc = jm_decode(b, n, &d, &err);
		if (rc != -VT_EFORMAT || !strstr(err.msg, cases[c].expect)) {
			printf("  case %s: rc %d, message \"%s\"\n", cases[c].what, rc, err.msg);
			CHECK(0);
		}
	}
	/* the header's job id is kept for an answer when the body is bad */
	memcpy(b, good, len);
	b[20] = 40;
	CHECK(jm_decode(b, len, &d, NULL) == -VT_EFORMAT && d.job_id == 7 && d.type == JM_JOB);

	/* random damage never crashes and never decodes to an invalid message */
	struct rng rng;
	rng_seed(&rng, 5);
	size_t ok = 0;
	for (int it = 0; it < 20000; it++) {
		size_t n = len;
		memcpy(b, good, len);
		int k = 1 + (int)((uint32_t)rng_next(&rng) % 4);
		for (int e = 0; e < k; e++)
			b[(uint32_t)rng_next(&rng) % len] = (unsigned char)(uint32_t)rng_next(&rng);
		if ((uint32_t)rng_next(&rng) % 8 == 0)
			n = (uint32_t)rng_next(&rng) % (len + 1);
		int rc = jm_decode(b, n, &d, NULL);
		CHECK(rc == 0 || rc == -VT_EFORMAT);
		if (rc == 0) {
			ok++;
			CHECK(d.threads >= 1 && d.threads <= 256);
			CHECK(strlen(d.stage) > 0 && strlen(d.input) > 0);
		}
	}
	CHECK(ok < 20000);
}

static size_t xrecv(int fd, unsigned char *buf, size_t cap)
{
	struct pollfd pf = {fd, POLLIN, 0};
	ssize_t n;

	if (poll(&pf, 1, (int)T_TIMEOUT_MS) != 1)
		return 0;
	n = recv(fd, buf, cap, 0);
	return n > 0 ? (size_t)n : 0;
}

/* The worker loop on a socketpair, without the pool: errors for bad messages, then EOF. */
static void test_worker_loop(void)
{
	unsigned char buf[JM_MAX_BYTES + 100];
	struct jm_msg m;
	int sv[2], st;
	size_t n, len;
	pid_t c;

	CHECK(job_stage_known("alpha") && job_stage_known("envmatte") && job_stage_known("pca"));
	CHECK(!job_stage_known("crash-test")); /* VT_POOL_TEST_STAGES not set yet */
	CHECK(!job_stage_known("hdr-nonexistent"));
	setenv("VT_POOL_TEST_STAGES", "1", 1);
	CHECK(job_stage_known("crash-test"));

	CHECK(socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) == 0);
	c = fork();
	if (c == 0) {
		close(sv[0]);
		_exit(job_serve(sv[1]) ? 1 : 0);
	}
	close(sv[1]);
	n = xrecv(sv[0], buf, sizeof(buf));
	CHECK(n > 0 && jm_decode(buf, n, &m, NULL) == 0 && m.type == JM_HELLO &&
	      (pid_t)m.pid == c);

	/* garbage */
	CHECK(send(sv[0], "hello", 5, 0) == 5);
	n = xrecv(sv[0], buf, sizeof(buf));
	CHECK(n > 0 && jm_decode(buf, n, &m, NULL) == 0 && m.type == JM_RESULT &&
	      m.status == -VT_EFORMAT && strstr(m.message, "shorter") != NULL);
	/* oversized */
	memset(buf, 'x', sizeof(buf));
	CHECK(send(sv[0], buf, JM_MAX_BYTES + 50, 0) == JM_MAX_BYTES + 50);
	n = xrecv(sv[0], buf, sizeof(buf));
	CHECK(n > 0 && jm_decode(buf, n, &m, NULL) == 0 && m.status == -VT_EFORMAT &&
	      strstr(m.message, "more than") != NULL);
	/* a hello sent to a worker */
	memset(&m, 0, sizeof(m));
	m.type = JM_HELLO;
	CHECK_OK(jm_encode(&m, buf, sizeof(buf), &len, NULL));
	CHECK(send(sv[0], buf, len, 0) == (ssize_t)len);
	n = xrecv(sv[0], buf, sizeof(buf));
	CHECK(n > 0 && jm_decode(buf, n, &m, NULL) == 0 && m.status == -VT_EFORMAT &&
	      strstr(m.message, "only job messages") != NULL);
	/* an unknown stage and a missing capture set: errors naming them */
	memset(&m, 0, sizeof(m));
	m.type = JM_JOB;
	m.job_id = 11;
	m.threads = 1;
	snprintf(m.stage, sizeof(m.stage), "nope");
	snprintf(m.input, sizeof(m.input), "/nonexistent/in");
	snprintf(m.output, sizeof(m.output), "%s/out", check_tmpdir());
	CHECK_OK(jm_encode(&m, buf, sizeof(buf), &len, NULL));
	CHECK(send(sv[0], buf, len, 0) == (ssize_t)len);
	n = xrecv(sv[0], buf, sizeof(buf));
	CHECK(n > 0 && jm_decode(buf, n, &m, NULL) == 0 && m.job_id == 11 &&
	      m.status == -VT_EMISSING && strstr(m.message, "unknown stage") != NULL);
	memset(&m, 0, sizeof(m));
	m.type = JM_JOB;
	m.job_id = 11;
	m.threads = 1;
	snprintf(m.stage, sizeof(m.stage), "alpha");
	snprintf(m.input, sizeof(m.input), "/nonexistent/in");
	snprintf(m.output, sizeof(m.output), "%s/out", check_tmpdir());
	CHECK_OK(jm_encode(&m, buf, sizeof(buf), &len, NULL));
	CHECK(send(sv[0], buf, len, 0) == (ssize_t)len);
	n = xrecv(sv[0], buf, sizeof(buf));
	CHECK(n > 0 && jm_decode(buf, n, &m, NULL) == 0 && m.job_id == 11 && m.status < 0 &&
	      strstr(m.message, "alpha on /nonexistent/in") != NULL);
	/* a good test job */
	memset(&m, 0, sizeof(m));
	m.type = JM_JOB;
	m.job_id = 12;
	m.threads = 1;
	snprintf(m.stage, sizeof(m.stage), "crash-test");
	snprintf(m.input, sizeof(m.input), "/x/sleep-10");
	snprintf(m.output, sizeof(m.output), "%s/out", check_tmpdir());
	CHECK_OK(jm_encode(&m, buf, sizeof(buf), &len, NULL));
	CHECK(send(sv[0], buf, len, 0) == (ssize_t)len);
	n = xrecv(sv[0], buf, sizeof(buf));
	CHECK(n > 0 && jm_decode(buf, n, &m, NULL) == 0 && m.job_id == 12 && m.status == 0 &&
	      m.elapsed_us >= 10000 && m.message[0] == 0);
	/* EOF ends the worker cleanly */
	close(sv[0]);
	CHECK(waitpid(c, &st, 0) == c && WIFEXITED(st) && WEXITSTATUS(st) == 0);
}

struct results {
	size_t n, ok;
	uint64_t id[64];
	bool okv[64];
	unsigned attempts[64];
	int status[64];
	char message[64][512];
};

static void on_result(void *user, const struct sup_result *r)
{
	struct results *rs = user;

	if (rs->n >= 64)
		return;
	rs->id[rs->n] = r->id;
	rs->okv[rs->n] = r->ok;
	rs->attempts[rs->n] = r->attempts;
	rs->status[rs->n] = r->status;
	snprintf(rs->message[rs->n], sizeof(rs->message[0]), "%s", r->message);
	rs->ok += r->ok;
	rs->n++;
}

static const char *result_msg(const struct results *rs, uint64_t id, bool *ok, unsigned *att,
			      int *status)
{
	for (size_t i = 0; i < rs->n; i++)
		if (rs->id[i] == id) {
			*ok = rs->okv[i];
			*att = rs->attempts[i];
			*status = rs->status[i];
			return rs->message[i];
		}
	return NULL;
}

static uint64_t submit(struct supervisor *p, const char *stage, const char *input, uint64_t after,
		       const char *journal)
{
	struct sup_job_spec sp = {stage, input, "/tmp/vt-pool-unused-out", after, journal};
	struct vt_err err = {{0}};
	uint64_t id = 0;

	if (sup_submit(p, &sp, &id, &err))
		printf("  submit %s %s: %s\n", stage, input, err.msg);
	return id;
}

static void no_children_left(pid_t server, const pid_t *pids, size_t n)
{
	errno = 0;
	CHECK(waitpid(-1, NULL, WNOHANG) == -1 && errno == ECHILD);
	CHECK(kill(server, 0) == -1 && errno == ESRCH);
	for (size_t i = 0; i < n; i++) {
		errno = 0;
		CHECK(kill(pids[i], 0) == -1 && errno == ESRCH);
	}
}

/* Pump the pool until n workers are up (bounded); returns how many are. */
static size_t wait_workers(struct supervisor *p, size_t n)
{
	struct pollfd fds[16];
	struct sup_counts c;

	for (int i = 0; i < 3000; i++) {
		sup_get_counts(p, &c);
		if (c.workers >= n)
			break;
		size_t k = sup_fill(p, fds, 16);
		poll(fds, k, 10);
		sup_handle(p, fds, k);
	}
	sup_get_counts(p, &c);
	return c.workers;
}

static void test_pool_jobs_complete(void)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct results rs;
	struct sup_counts c;
	struct vt_err err = {{0}};
	pid_t pids[8], server;
	size_t np;
	int own;

	memset(&rs, 0, sizeof(rs));
	sup_config_default(&cfg);
	cfg.workers = 3;
	CHECK_OK(sup_create(&cfg, &p, &err));
	if (!p)
		return;
	sup_set_result_fn(p, on_result, &rs);
	{
		struct sup_job_spec bad[3] = {{"no-such-stage", "/x", "/y", 0, NULL},
					       {"alpha", "", "/y", 0, NULL},
					       {"alpha", "/x", "/y", 99, NULL}};
		const char *why[3] = {"unknown stage", "1 to 1023 bytes", "does not exist"};
		for (int i = 0; i < 3; i++) {
			CHECK(sup_submit(p, &bad[i], NULL, &err) == -VT_ERANGE);
			CHECK(strstr(err.msg, why[i]) != NULL);
		}
	}
	for (int i = 0; i < 9; i++)
		CHECK(submit(p, "crash-test", i % 2 ? "/in/sleep-30" : "/in/ok", 0, NULL) ==
		      (uint64_t)i + 1);
	sup_get_counts(p, &c);
	CHECK(c.queued == 9 && c.running == 0 && c.done == 0);
	CHECK_OK(sup_run_until_idle(p, T_TIMEOUT_MS, &err));
	sup_get_counts(p, &c);
	CHECK(c.queued == 0 && c.running == 0 && c.done == 9 && c.failed == 0);
	CHECK(c.restarts == 0 && c.retries == 0);
	CHECK(wait_workers(p, 3) == 3);
	CHECK(rs.n == 9 && rs.ok == 9);
	json_t *j = sup_counts_json(p);
	CHECK(json_integer_value(json_object_get(j, "done")) == 9);
	json_decref(j);

	/* workers run nice'd below us */
	np = sup_worker_pids(p, pids, 8);
	CHECK(np == 3);
	errno = 0;
	own = getpriority(PRIO_PROCESS, 0);
	for (size_t i = 0; i < np; i++) {
		int w = getpriority(PRIO_PROCESS, (id_t)pids[i]);
		CHECK(w == (own + 10 > 19 ? 19 : own + 10));
	}
	server = sup_server_pid(p);
	sup_destroy(p);
	no_children_left(server, pids, np);
}

static size_t journal_records;
static void count_record(void *user, uint64_t seq, enum jr_type type, const void *payload,
			 size_t len)
{
	(void)user;
	(void)seq;
	if (type == JR_JOB_DONE && len > 0 && memchr(payload, '{', len))
		journal_records++;
}

static void test_pool_crash_retry(void)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct results rs;
	struct sup_counts c;
	struct vt_err err = {{0}};
	char journal[300];
	const char *m;
	bool ok;
	unsigned att;
	int status;
	uint64_t segv, killj, exitj, failj, dep, good[4];

	memset(&rs, 0, sizeof(rs));
	snprintf(journal, sizeof(journal), "%s/jobs.journal", check_tmpdir());
	sup_config_default(&cfg);
	cfg.workers = 2;
	CHECK_OK(sup_create(&cfg, &p, &err));
	if (!p)
		return;
	sup_set_result_fn(p, on_result, &rs);
	good[0] = submit(p, "crash-test", "/in/p0/ok", 0, journal);
	segv = submit(p, "crash-test", "/in/p1/segv", 0, journal);
	good[1] = submit(p, "crash-test", "/in/p2/sleep-20", 0, journal);
	killj = submit(p, "crash-test", "/in/p3/kill", 0, journal);
	exitj = submit(p, "crash-test", "/in/p4/exit", 0, journal);
	failj = submit(p, "crash-test", "/in/p5/fail", 0, journal);
	dep = submit(p, "crash-test", "/in/p5/ok", failj, journal);
	good[2] = submit(p, "crash-test", "/in/p6/ok", good[0], journal);
	good[3] = submit(p, "crash-test", "/in/p7/sleep-5", 0, journal);
	uint64_t garbage = submit(p, "crash-test", "/in/p8/garbage", 0, journal);
	uint64_t oversize = submit(p, "crash-test", "/in/p8/oversize", 0, journal);
	uint64_t closej = submit(p, "crash-test", "/in/p8/close", 0, journal);
	CHECK_OK(sup_run_until_idle(p, T_TIMEOUT_MS, &err));
	sup_get_counts(p, &c);
	CHECK(c.done == 4 && c.failed == 8 && c.queued == 0 && c.running == 0);
	CHECK(c.restarts == 18 && c.retries == 12); /* 6 crashing jobs x 3 runs; 2 retries each */
	CHECK(c.workers <= 2); /* a replacement may still be starting */
	for (int i = 0; i < 4; i++) {
		m = result_msg(&rs, good[i], &ok, &att, &status);
		CHECK(m && ok && att == 1 && status == 0);
	}
	m = result_msg(&rs, segv, &ok, &att, &status);
	CHECK(m && !ok && att == 3 && status == -VT_EDEVICE);
	CHECK(m && strstr(m, "SIGSEGV") && strstr(m, "/in/p1/segv") && strstr(m, "3 of 3"));
	m = result_msg(&rs, killj, &ok, &att, &status);
	CHECK(m && !ok && att == 3 && strstr(m, "SIGKILL") && strstr(m, "/in/p3/kill"));
	m = result_msg(&rs, exitj, &ok, &att, &status);
	CHECK(m && !ok && att == 3 && strstr(m, "exited with status 3") &&
	      strstr(m, "/in/p4/exit"));
	m = result_msg(&rs, garbage, &ok, &att, &status);
	CHECK(m && !ok && att == 3 && strstr(m, "malformed message") && strstr(m, "/in/p8/garbage"));
	m = result_msg(&rs, oversize, &ok, &att, &status);
	CHECK(m && !ok && att == 3 && strstr(m, "-byte message (limit 4096)"));
	m = result_msg(&rs, closej, &ok, &att, &status); /* no timeout needed: EOF is enough */
	CHECK(m && !ok && att == 3 && strstr(m, "closed its socket") && strstr(m, "SIGKILL"));
	m = result_msg(&rs, failj, &ok, &att, &status);
	CHECK(m && !ok && att == 1 && status == -VT_EDEVICE && strstr(m, "asked to fail"));
	m = result_msg(&rs, dep, &ok, &att, &status);
	CHECK(m && !ok && att == 0 && strstr(m, "not run") && strstr(m, "failed"));
	if (rs.n != 12 || c.failed != 8)
		for (size_t i = 0; i < rs.n; i++)
			printf("  job %llu: %s\n", (unsigned long long)rs.id[i], rs.message[i]);
	sup_destroy(p);
	journal_records = 0;
	CHECK_OK(jr_scan(journal, count_record, NULL, NULL, &err));
	CHECK(journal_records == 12);
	CHECK(waitpid(-1, NULL, WNOHANG) == -1);
}

static void test_pool_timeout(void)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct results rs;
	struct sup_counts c;
	struct vt_err err = {{0}};
	const char *m;
	bool ok;
	unsigned att;
	int status;
	uint64_t hang, good;

	memset(&rs, 0, sizeof(rs));
	sup_config_default(&cfg);
	cfg.workers = 2;
	cfg.job_timeout_ms = 1000;
	CHECK_OK(sup_create(&cfg, &p, &err));
	if (!p)
		return;
	sup_set_result_fn(p, on_result, &rs);
	hang = submit(p, "crash-test", "/in/p9/hang", 0, NULL);
	good = submit(p, "crash-test", "/in/p9/sleep-50", 0, NULL);
	CHECK_OK(sup_run_until_idle(p, T_TIMEOUT_MS, &err));
	sup_get_counts(p, &c);
	CHECK(c.done == 1 && c.failed == 1 && c.restarts == 3);
	m = result_msg(&rs, hang, &ok, &att, &status);
	CHECK(m && !ok && att == 3 && status == -VT_ETIMEOUT);
	CHECK(m && strstr(m, "timed out after 1000 ms") && strstr(m, "/in/p9/hang"));
	m = result_msg(&rs, good, &ok, &att, &status);
	CHECK(m && ok && att == 1);
	sup_destroy(p);
	CHECK(waitpid(-1, NULL, WNOHANG) == -1);
}

/* Destroying the pool with a job running kills and reaps everything. */
static void test_pool_shutdown(void)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct sup_counts c;
	struct vt_err err = {{0}};
	struct pollfd fds[8];
	pid_t pids[8], server;
	size_t np = 0;

	sup_config_default(&cfg);
	cfg.workers = 2;
	CHECK_OK(sup_create(&cfg, &p, &err));
	if (!p)
		return;
	submit(p, "crash-test", "/in/hang", 0, NULL);
	sup_handle(p, NULL, 0);
	for (int i = 0; i < 3000; i++) { /* until both workers are up and one runs the job */
		sup_get_counts(p, &c);
		if (c.running == 1 && c.workers == 2)
			break;
		size_t n = sup_fill(p, fds, 8);
		poll(fds, n, 10);
		sup_handle(p, fds, n);
	}
	sup_get_counts(p, &c);
	CHECK(c.running == 1 && c.workers == 2);
	np = sup_worker_pids(p, pids, 8);
	CHECK(np == 2);
	server = sup_server_pid(p);
	sup_destroy(p);
	no_children_left(server, pids, np);
}

static void write_file(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	if (f) {
		fputs(text, f);
		fclose(f);
	}
}

/* Viewpoints queued once each; after a "restart" only the unrecorded ones again. */
static void test_pool_resume(void)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct sup_counts c;
	struct vt_err err = {{0}};
	char scan[256], path[400], in[400], out[400], journal[400];

	snprintf(scan, sizeof(scan), "%s", check_tmpdir());
	snprintf(path, sizeof(path), "mkdir -p %s/captures/p000/c0 %s/captures/p000/c1 "
		 "%s/captures/p001/c0 %s/captures/x", scan, scan, scan, scan);
	CHECK(system(path) == 0);
	snprintf(path, sizeof(path), "%s/captures/p000/c0/captures.json", scan);
	write_file(path, "{}");
	snprintf(path, sizeof(path), "%s/captures/p001/c0/captures.json", scan);
	write_file(path, "not json");
	snprintf(journal, sizeof(journal), "%s/jobs.journal", scan);

	sup_config_default(&cfg);
	cfg.workers = 2;
	CHECK_OK(sup_create(&cfg, &p, &err));
	if (!p)
		return;
	CHECK(sup_resume_scan(p, scan, &err) == 6); /* p000/c1 is not complete */
	CHECK(sup_resume_scan(p, scan, &err) == 0); /* already queued */
	snprintf(in, sizeof(in), "%s/captures/p000/c0", scan);
	snprintf(out, sizeof(out), "%s/fit/p000/c0", scan);
	CHECK(sup_submit_viewpoint(p, in, out, journal, &err) == 0);
	CHECK_OK(sup_run_until_idle(p, T_TIMEOUT_MS, &err));
	sup_get_counts(p, &c);
	CHECK(c.failed == 6 && c.done == 0); /* alpha fails on the bad sets; the rest not run */
	sup_destroy(p);

	/* a restarted daemon: everything recorded, nothing queued; a new viewpoint is */
	snprintf(path, sizeof(path), "%s/captures/p000/c1/captures.json", scan);
	write_file(path, "{}");
	p = NULL;
	CHECK_OK(sup_create(&cfg, &p, &err));
	if (!p)
		return;
	CHECK(sup_resume_scan(p, scan, &err) == 3);
	sup_destroy(p);
	snprintf(path, sizeof(path), "%s/nonexistent", scan);
	p = NULL;
	CHECK_OK(sup_create(&cfg, &p, &err));
	CHECK(p && sup_resume_scan(p, path, &err) == 0);
	sup_destroy(p);
	CHECK(waitpid(-1, NULL, WNOHANG) == -1);
}

static void test_pool_config(void)
{
	struct sup_config cfg;
	struct supervisor *p = NULL;
	struct vt_err err = {{0}};

	sup_config_default(&cfg);
	cfg.max_attempts = 0;
	CHECK(sup_create(&cfg, &p, &err) == -VT_ERANGE && p == NULL);
	CHECK(strstr(err.msg, "max_attempts") != NULL);
	sup_config_default(&cfg);
	cfg.workers = 1000;
	CHECK(sup_create(&cfg, &p, &err) == -VT_ERANGE);
	sup_config_default(&cfg);
	cfg.nice = -5;
	CHECK(sup_create(&cfg, &p, &err) == -VT_ERANGE);
	sup_destroy(NULL);
	CHECK(sup_max_fds(NULL) == 0 && sup_fill(NULL, NULL, 0) == 0);
	json_t *j = sup_counts_json(NULL);
	CHECK(json_integer_value(json_object_get(j, "queued")) == 0);
	json_decref(j);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	signal(SIGPIPE, SIG_IGN);
	RUN(test_jobmsg_roundtrip);
	RUN(test_jobmsg_malformed);
	RUN(test_worker_loop);
	RUN(test_pool_config);
	RUN(test_pool_jobs_complete);
	RUN(test_pool_crash_retry);
	RUN(test_pool_timeout);
	RUN(test_pool_shutdown);
	RUN(test_pool_resume);
	return check_done();
}
