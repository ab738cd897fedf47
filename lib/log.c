#include "lib/log.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static enum vt_log_level level = VT_LOG_INFO;

void vt_log_set_level(enum vt_log_level lvl) { level = lvl; }
enum vt_log_level vt_log_get_level(void) { return level; }

int vt_log_parse_level(const char *s)
{
	if (!strcmp(s, "error")) return VT_LOG_ERROR;
	if (!strcmp(s, "warn")) return VT_LOG_WARN;
	if (!strcmp(s, "info")) return VT_LOG_INFO;
	if (!strcmp(s, "debug")) return VT_LOG_DEBUG;
	return -1;
}

void vt_log(enum vt_log_level lvl, const char *module, const char *fmt, ...)
{
	char line[2048];
	const char *word;
	size_t n;
	int k;
	va_list ap;

	if (lvl > level)
		return;
	switch (lvl) {
	case VT_LOG_ERROR: word = "error"; break;
	case VT_LOG_WARN: word = "warn"; break;
	case VT_LOG_INFO: word = "info"; break;
	default: word = "debug"; break;
	}
	if (getenv("VT_LOG_JOURNAL"))
		k = snprintf(line, sizeof(line), "<%d>%s: ", (int)lvl, module);
	else
		k = snprintf(line, sizeof(line), "%s %s: ", word, module);
	n = k < 0 ? 0 : (size_t)k;
	if (n >= sizeof(line))
		n = sizeof(line) - 1;
	va_start(ap, fmt);
	k = vsnprintf(line + n, sizeof(line) - n, fmt, ap);
	va_end(ap);
	n += k < 0 ? 0 : (size_t)k;
	if (n > sizeof(line) - 2)
		n = sizeof(line) - 2;
	line[n++] = '\n';
	if (write(2, line, n) < 0) {
		/* nowhere left to report it */
	}
}
