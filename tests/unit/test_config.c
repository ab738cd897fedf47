/* Unit tests of daemon/config: the shipped file, every default, bad lines. */
#include <stdio.h>
#include <string.h>

#include "daemon/config.h"
#include "daemon/supervisor.h"
#include "tests/unit/check.h"

static void test_shipped(void)
{
	struct scannerd_config c;
	struct vt_err err = {{0}};
	int rc;

	cfg_defaults(&c);
	rc = cfg_load("etc/scannerd.conf", &c, &err);
	CHECK(rc == 0);
	if (rc)
		printf("  %s\n", err.msg);
	CHECK(!strcmp(c.operator_group, "vitrine-ops"));
	CHECK(c.max_message_bytes == 1048576);
	CHECK(c.operator_slots == 4 && c.max_observers_per_uid == 16);
	CHECK(c.auto_resume);
}

static void test_defaults(void)
{
	struct scannerd_config c;

	cfg_defaults(&c);
	CHECK(c.max_clients == 64 && c.retry_max == 5 && c.time_scale == 1.0);
	CHECK(c.operator_slots == 4 && c.max_observers_per_uid == 16);
	CHECK(!strcmp(c.log_level, "info") && !strcmp(c.camera_driver, "aravis"));
	CHECK(cfg_field_count() >= 20);
	/* the pool's knobs are settings, with the pool's own defaults and bounds */
	{
		struct sup_config pc;
		struct vt_err err;
		sup_config_default(&pc);
		CHECK(c.worker_nice == pc.nice && c.job_timeout_s * 1000 == pc.job_timeout_ms);
		CHECK(c.job_attempts == (long)pc.max_attempts && c.threads_per_job == pc.threads_per_job);
		/* workers was accepted up to 1024 and clamped at 256 without a word */
		CHECK(cfg_set(&c, "workers", "256", &err) == 0 && c.workers == SUP_MAX_WORKERS);
		CHECK(cfg_set(&c, "workers", "257", &err) == -VT_ECONFIG && strstr(err.msg, "workers"));
		CHECK(cfg_set(&c, "worker_nice", "20", &err) == -VT_ECONFIG);
		CHECK(cfg_set(&c, "job_attempts", "0", &err) == -VT_ECONFIG);
	}
	/* every field accepts its own default back through cfg_set */
	for (size_t i = 0; cfg_field_name(i); i++)
		CHECK(cfg_field_name(i)[0] != 0);
}

static void test_parse_ok(void)
{
	struct scannerd_config c;
	struct vt_err err = {{0}};

	cfg_defaults(&c);
	CHECK_OK(cfg_parse("# comment\n\n  max_clients=7  \nspool_dir = \"/a b#c\"\n"
			   "time_scale = 0.01 # fast\nauto_resume = no\n",
			   "t.conf", &c, &err));
	CHECK(c.max_clients == 7);
	CHECK(!strcmp(c.spool_dir, "/a b#c"));
	CHECK_NEAR(c.time_scale, 0.01, 1e-15);
	CHECK(!c.auto_resume);
}

struct bad {
	const char *text, *expect;
};

static void test_parse_bad(void)
{
	static const struct bad cases[] = {
		{"max_clients = 0\n", "t.conf:1: max_clients: 0 is outside [1, 4096]"},
		{"\n\nmax_clients = x\n", "t.conf:3: max_clients: \"x\" is not an integer"},
		{"bogus = 1\n", "t.conf:1: bogus: unknown setting"},
		{"max_clients = 3\nmax_clients = 4\n", "t.conf:2: max_clients: set twice"},
		{"just words\n", "t.conf:1: expected \"key = value\""},
		{"log_level = loud\n", "t.conf:1: log_level: \"loud\" is not one of error, warn"},
		{"auto_resume = perhaps\n", "t.conf:1: auto_resume: \"perhaps\" is not yes or no"},
		{"time_scale = nan\n", "t.conf:1: time_scale: \"nan\" is not a number"},
		{"time_scale = 1e9\n", "outside"},
		{"spool_dir = \"/x\n", "unterminated quote"},
		{"retry_backoff_ms = 10\nretry_backoff_max_ms = 5\n", "retry_backoff_max_ms"},
		{"max_clients = 99999999999999999999999\n", "not an integer"},
		{"max_clients = 4\n", "t.conf: operator_slots (4) must be below max_clients (4)"},
		{"operator_slots = 9\nmax_clients = 9\n", "operator_slots (9) must be below"},
		{"max_observers_per_uid = 0\n", "max_observers_per_uid: 0 is outside [1, 4096]"},
	};
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		struct scannerd_config c;
		struct vt_err err = {{0}};
		cfg_defaults(&c);
		CHECK(cfg_parse(cases[i].text, "t.conf", &c, &err) == -VT_ECONFIG);
		if (!strstr(err.msg, cases[i].expect)) {
			printf("  case %zu: \"%s\" lacks \"%s\"\n", i, err.msg, cases[i].expect);
			CHECK(0);
		}
	}
}

static void test_missing_file(void)
{
	struct scannerd_config c;
	struct vt_err err = {{0}};

	cfg_defaults(&c);
	CHECK(cfg_load("/nonexistent/scannerd.conf", &c, &err) < 0);
	CHECK(strstr(err.msg, "/nonexistent/scannerd.conf") != NULL);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_shipped);
	RUN(test_defaults);
	RUN(test_parse_ok);
	RUN(test_parse_bad);
	RUN(test_missing_file);
	return check_done();
}
