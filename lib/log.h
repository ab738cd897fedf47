/*
 * log — levelled logging to stderr (journald picks stderr up under systemd).
 *
 * One line per message: "<level> module: text". With VT_LOG_JOURNAL set in the
 * environment (as etc/scannerd.service does) lines carry sd-daemon "<N>"
 * priority prefixes instead of words. Thread-safe: one write(2) per line.
 */
#ifndef VT_LOG_H
#define VT_LOG_H

enum vt_log_level { VT_LOG_ERROR = 3, VT_LOG_WARN = 4, VT_LOG_INFO = 6, VT_LOG_DEBUG = 7 };

void vt_log_set_level(enum vt_log_level lvl);
enum vt_log_level vt_log_get_level(void);
/* Parse "error", "warn", "info", "debug"; returns -1 if unknown. */
int vt_log_parse_level(const char *s);

void vt_log(enum vt_log_level lvl, const char *module, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

#define vt_error(mod, ...) vt_log(VT_LOG_ERROR, mod, __VA_ARGS__)
#define vt_warn(mod, ...)  vt_log(VT_LOG_WARN, mod, __VA_ARGS__)
#define vt_info(mod, ...)  vt_log(VT_LOG_INFO, mod, __VA_ARGS__)
#define vt_debug(mod, ...) vt_log(VT_LOG_DEBUG, mod, __VA_ARGS__)

#endif
