/*
 * fuzz_config — scannerd.conf (daemon/config.h).
 *
 * cfg_load on the bytes as a file, and cfg_parse on them as text: both give
 * the same answer (the file only adds its NUL and size checks). A parse that
 * succeeds leaves every field within the bounds config.h documents and every
 * string NUL-terminated; a failed one names the file ("NAME:" first).
 */
#include "tests/fuzz/fuzz.h"

#include <math.h>

#include "daemon/config.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static bool one_of(const char *s, const char *const *set)
{
	for (; *set; set++)
		if (!strcmp(s, *set))
			return true;
	return false;
}

static void check_ok(const struct scannerd_config *c)
{
	static const char *const levels[] = { "error", "warn", "info", "debug", NULL };
	static const char *const access[] = { "private", "group", "world", NULL };
	static const char *const cams[] = { "aravis", NULL };
	static const char *const lights[] = { "udmx", NULL };

	FUZZ_CHECK(FUZZ_STR_OK(c->control_socket) && FUZZ_STR_OK(c->control_group) &&
			   FUZZ_STR_OK(c->operator_group) && FUZZ_STR_OK(c->spool_dir) &&
			   FUZZ_STR_OK(c->plan_dir) && FUZZ_STR_OK(c->rig) &&
			   FUZZ_STR_OK(c->backdrop) && FUZZ_STR_OK(c->spool_group),
		   "a string field is not NUL-terminated");
	FUZZ_CHECK(c->max_clients >= 1 && c->max_clients <= 4096, "max_clients %ld",
		   c->max_clients);
	FUZZ_CHECK(c->max_message_bytes >= 1024 && c->max_message_bytes <= 16L << 20,
		   "max_message_bytes %ld", c->max_message_bytes);
	FUZZ_CHECK(c->client_buffer_bytes > 0, "client_buffer_bytes %ld", c->client_buffer_bytes);
	FUZZ_CHECK(c->retry_max >= 1 && c->retry_max <= 100, "retry_max %ld", c->retry_max);
	FUZZ_CHECK(c->retry_backoff_ms >= 0 && c->retry_backoff_max_ms >= c->retry_backoff_ms,
		   "backoff %ld..%ld", c->retry_backoff_ms, c->retry_backoff_max_ms);
	FUZZ_CHECK(c->min_free_mb >= 0 && c->device_timeout_ms > 0 && c->frame_timeout_ms > 0 &&
			   c->reconnect_poll_ms > 0 && c->workers >= 0,
		   "a time or count out of range");
	FUZZ_CHECK(isfinite(c->time_scale) && c->time_scale > 0, "time_scale %g", c->time_scale);
	FUZZ_CHECK(one_of(c->log_level, levels) && one_of(c->spool_access, access) &&
			   one_of(c->camera_driver, cams) && one_of(c->lights_driver, lights),
		   "an enum field outside its choices");
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct scannerd_config a, b;
	struct vt_err ea = { { 0 } }, eb = { { 0 } };
	char *text;
	const char *path;
	int ra, rb;

	if (size > (1u << 16))
		return 0;
	path = fuzz_write("scannerd.conf", data, size);
	cfg_defaults(&a);
	ra = cfg_load(path, &a, &ea);
	if (ra == 0)
		check_ok(&a);
	else
		FUZZ_CHECK_ERR(ra, &ea);
	if (memchr(data, 0, size))
		return 0; /* text cannot hold a NUL; cfg_load refused it above */
	text = malloc(size + 1);
	if (!text)
		return 0;
	memcpy(text, data, size);
	text[size] = 0;
	cfg_defaults(&b);
	rb = cfg_parse(text, "fuzz.conf", &b, &eb);
	free(text);
	if (rb == 0) {
		check_ok(&b);
	} else {
		FUZZ_CHECK_ERR(rb, &eb);
		FUZZ_CHECK(!strncmp(eb.msg, "fuzz.conf", 9), "message does not name the file: %s",
			   eb.msg);
	}
	FUZZ_CHECK(ra == rb, "cfg_load %d, cfg_parse %d", ra, rb);
	/* a parse changes fields as it goes; only a whole success must agree field by field */
	if (ra == 0)
		FUZZ_CHECK(!memcmp(&a, &b, sizeof(a)), "cfg_load and cfg_parse differ");
	return 0;
}
