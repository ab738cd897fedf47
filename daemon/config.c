#include "daemon/config.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "daemon/supervisor.h"
#include "lib/log.h"

enum cfg_type { CFG_STRING, CFG_LONG, CFG_DOUBLE, CFG_BOOL, CFG_ENUM };

struct cfg_field {
	const char *name;
	enum cfg_type type;
	size_t offset;
	size_t size;            /* string buffer size */
	double lo, hi;          /* numeric bounds */
	const char *dflt;       /* default, as text */
	const char *const *choices; /* CFG_ENUM */
	const char *help;
};

static const char *const log_levels[] = {"error", "warn", "info", "debug", NULL};
static const char *const camera_drivers[] = {"aravis", NULL};
static const char *const lights_drivers[] = {"udmx", NULL};
static const char *const spool_accesses[] = {"private", "group", "world", NULL};
static const char *const pools[] = {"local", "slurm", NULL};

#define OFF(f) offsetof(struct scannerd_config, f)
#define SZ(f) sizeof(((struct scannerd_config *)0)->f)
#define STR(f, d, h) {#f, CFG_STRING, OFF(f), SZ(f), 0, 0, d, NULL, h}
#define LNG(f, lo, hi, d, h) {#f, CFG_LONG, OFF(f), 0, lo, hi, d, NULL, h}
#define DBL(f, lo, hi, d, h) {#f, CFG_DOUBLE, OFF(f), 0, lo, hi, d, NULL, h}
#define BOOL(f, d, h) {#f, CFG_BOOL, OFF(f), 0, 0, 1, d, NULL, h}
#define ENUM(f, c, d, h) {#f, CFG_ENUM, OFF(f), SZ(f), 0, 0, d, c, h}

static const struct cfg_field fields[] = {
	STR(control_socket, "/run/scannerd/control.sock", "control socket path (mode 0660)"),
	STR(control_group, "", "group owning the control socket (empty: the daemon's group)"),
	STR(operator_group, "",
	    "group whose members may start, pause, abort and move hardware (root and the "
	    "daemon's own user always may)"),
	LNG(max_clients, 1, 4096, "64", "concurrent control connections"),
	LNG(operator_slots, 0, 4095, "4",
	    "of max_clients, connections observers never get (kept for operators; below "
	    "max_clients)"),
	LNG(max_observers_per_uid, 1, 4096, "16", "control connections one observer uid may hold"),
	LNG(max_message_bytes, 1024, 16 << 20, "1048576", "longest request line, bytes"),
	LNG(client_buffer_bytes, 65536, 64 << 20, "4194304",
	    "unsent output per client before it is dropped, bytes"),
	STR(spool_dir, "/var/lib/vitrine/spool", "spool root, one folder per scan"),
	STR(plan_dir, "/etc/vitrine/plans", "where scan.start finds plans by name"),
	STR(rig, "/etc/vitrine/rig.json", "rig description"),
	STR(backdrop, "drm:/dev/dri/card0",
	    "backdrop backend: shm:PREFIX (simulator) or drm:/dev/dri/cardN"),
	ENUM(camera_driver, camera_drivers, "aravis", "camera backend"),
	ENUM(lights_driver, lights_drivers, "udmx", "light array backend"),
	ENUM(log_level, log_levels, "info", "log level"),
	LNG(min_free_mb, 0, 1L << 30, "1024", "pause the scan below this free spool space, MiB"),
	LNG(device_timeout_ms, 10, 600000, "5000", "timeout of every driver call, ms"),
	LNG(frame_timeout_ms, 10, 600000, "3000", "camera frame timeout beyond the exposure, ms"),
	LNG(retry_max, 1, 100, "5", "attempts per device call before a fault"),
	LNG(retry_backoff_ms, 0, 600000, "100", "first retry delay (doubles each retry), ms"),
	LNG(retry_backoff_max_ms, 0, 3600000, "5000", "longest retry delay, ms"),
	LNG(reconnect_poll_ms, 10, 600000, "1000", "while paused on a fault: reconnect period, ms"),
	LNG(workers, 0, SUP_MAX_WORKERS, "0", "fitting workers (0: one per core)"),
	LNG(worker_nice, 0, 19, "10", "added to the daemon's nice value for the workers and the hull"),
	LNG(job_timeout_s, 0, 7 * 24 * 3600, "1800",
	    "a fitting job running longer is killed and retried, s (0: never)"),
	LNG(job_attempts, 1, 10, "3", "runs of a fitting job whose worker dies before it fails"),
	LNG(threads_per_job, 0, 256, "0", "threads a fitting job may use (0: cores / workers)"),
	DBL(time_scale, 1e-6, 1000, "1", "multiply the rig's waits (settle, warm-up) by this"),
	BOOL(publish_ahead, "yes", "publish the next backdrop pattern during the last exposure, "
	     "timed to light up once it closes (cameras whose frames carry the host's clock; "
	     "checked by the frames' timestamps, a step that overlapped is shot again)"),
	LNG(publish_ahead_margin_us, 0, 1000000, "1000", "publish ahead: the longest time a "
	    "camera takes from its trigger to opening the exposure, us (real time)"),
	BOOL(auto_resume, "yes", "resume by itself when a faulted device is back"),
	BOOL(resume_on_start, "yes", "continue an unfinished scan found in the spool"),
	BOOL(allow_no_references, "no", "scan a plan with an alpha stage without its calibration's "
	     "reference images (the alpha fits are then skipped)"),
	ENUM(spool_access, spool_accesses, "group",
	     "who may read scans: private (folders 0700, files 0600), group (0750, 0640: "
	     "spool_group), world (0755, 0644)"),
	STR(spool_group, "", "group of the spool root, inherited by every scan folder (empty: "
	    "the daemon's group)"),
	ENUM(pool, pools, "local", "where fitting jobs run: local (forked workers) or slurm (each "
	     "job submitted with sbatch; the spool on a filesystem the nodes share)"),
	STR(slurm_partition, "", "pool = slurm: sbatch --partition (empty: the cluster's default)"),
	STR(slurm_account, "", "pool = slurm: sbatch --account (empty: the user's default)"),
	STR(slurm_time_limit, "30:00", "pool = slurm: sbatch --time of one job (MM:SS, HH:MM:SS, D-HH)"),
	LNG(slurm_cpus_per_job, 1, 256, "1", "pool = slurm: sbatch --cpus-per-task, the threads of a job"),
	LNG(slurm_poll_ms, 100, 600000, "2000", "pool = slurm: how often squeue is asked, ms"),
	STR(slurm_scanfit, "", "pool = slurm: scanfit's path on the nodes (empty: beside scannerd)"),
	STR(slurm_bin, "", "pool = slurm: folder of sbatch, squeue and sacct (empty: PATH)"),
};

#define N_FIELDS (sizeof(fields) / sizeof(fields[0]))

size_t cfg_field_count(void) { return N_FIELDS; }

const char *cfg_field_name(size_t i) { return i < N_FIELDS ? fields[i].name : NULL; }

static int set_field(struct scannerd_config *cfg, const struct cfg_field *f, const char *v,
		     struct vt_err *err)
{
	char *base = (char *)cfg + f->offset, *end;

	switch (f->type) {
	case CFG_STRING:
		if (strlen(v) >= f->size)
			return vt_errf(err, -VT_ECONFIG, "%s: longer than %zu characters", f->name,
				       f->size - 1);
		memcpy(base, v, strlen(v) + 1);
		return 0;
	case CFG_ENUM:
		for (const char *const *c = f->choices; *c; c++)
			if (!strcmp(*c, v)) {
				memcpy(base, v, strlen(v) + 1);
				return 0;
			}
		{
			char list[256] = "";
			for (const char *const *c = f->choices; *c; c++) {
				strncat(list, *c, sizeof(list) - strlen(list) - 3);
				if (c[1])
					strncat(list, ", ", sizeof(list) - strlen(list) - 1);
			}
			return vt_errf(err, -VT_ECONFIG, "%s: \"%s\" is not one of %s", f->name, v,
				       list);
		}
	case CFG_LONG: {
		long l;
		errno = 0;
		l = strtol(v, &end, 10);
		if (!*v || *end || errno)
			return vt_errf(err, -VT_ECONFIG, "%s: \"%s\" is not an integer", f->name, v);
		if ((double)l < f->lo || (double)l > f->hi)
			return vt_errf(err, -VT_ECONFIG, "%s: %ld is outside [%.0f, %.0f]", f->name,
				       l, f->lo, f->hi);
		*(long *)base = l;
		return 0;
	}
	case CFG_DOUBLE: {
		double d;
		errno = 0;
		d = strtod(v, &end);
		if (!*v || *end || errno || !isfinite(d))
			return vt_errf(err, -VT_ECONFIG, "%s: \"%s\" is not a number", f->name, v);
		if (d < f->lo || d > f->hi)
			return vt_errf(err, -VT_ECONFIG, "%s: %g is outside [%g, %g]", f->name, d,
				       f->lo, f->hi);
		*(double *)base = d;
		return 0;
	}
	case CFG_BOOL:
		if (!strcmp(v, "yes") || !strcmp(v, "true") || !strcmp(v, "1"))
			*(bool *)base = true;
		else if (!strcmp(v, "no") || !strcmp(v, "false") || !strcmp(v, "0"))
			*(bool *)base = false;
		else
			return vt_errf(err, -VT_ECONFIG, "%s: \"%s\" is not yes or no", f->name, v);
		return 0;
	}
	return vt_errf(err, -VT_ECONFIG, "%s: bad field type", f->name);
}

void cfg_defaults(struct scannerd_config *cfg)
{
	memset(cfg, 0, sizeof(*cfg));
	for (size_t i = 0; i < N_FIELDS; i++) {
		int rc = set_field(cfg, &fields[i], fields[i].dflt, NULL);
		if (rc)
			vt_error("config", "default of %s is invalid (bug)", fields[i].name);
	}
}

int cfg_set(struct scannerd_config *cfg, const char *key, const char *value,
	    struct vt_err *err)
{
	for (size_t i = 0; i < N_FIELDS; i++)
		if (!strcmp(fields[i].name, key))
			return set_field(cfg, &fields[i], value, err);
	return vt_errf(err, -VT_ECONFIG, "%s: unknown setting", key);
}

static char *trim(char *s)
{
	char *e;

	while (isspace((unsigned char)*s))
		s++;
	e = s + strlen(s);
	while (e > s && isspace((unsigned char)e[-1]))
		*--e = 0;
	return s;
}

int cfg_parse(const char *text, const char *name, struct scannerd_config *cfg,
	      struct vt_err *err)
{
	bool seen[N_FIELDS] = {false};
	const char *p = text;
	unsigned line = 0;

	while (*p) {
		char buf[8192], *key, *val, *eq;
		const char *nl = strchr(p, '\n');
		size_t len = nl ? (size_t)(nl - p) : strlen(p);
		size_t i;
		struct vt_err e2;
		int rc;

		line++;
		if (len >= sizeof(buf))
			return vt_errf(err, -VT_ECONFIG, "%s:%u: line longer than %zu characters",
				       name, line, sizeof(buf) - 1);
		memcpy(buf, p, len);
		buf[len] = 0;
		p += len + (nl ? 1 : 0);
		if (memchr(buf, 0, len))
			return vt_errf(err, -VT_ECONFIG, "%s:%u: NUL byte in line", name, line);
		key = trim(buf);
		if (!*key || *key == '#')
			continue;
		eq = strchr(key, '=');
		if (!eq)
			return vt_errf(err, -VT_ECONFIG, "%s:%u: expected \"key = value\"", name,
				       line);
		*eq = 0;
		val = trim(eq + 1);
		key = trim(key);
		if (*val == '"') {
			char *q = strrchr(val + 1, '"');
			if (!q || q[1])
				return vt_errf(err, -VT_ECONFIG, "%s:%u: %s: unterminated quote",
					       name, line, key);
			*q = 0;
			val++;
		} else {
			char *hash = strchr(val, '#');
			if (hash) {
				*hash = 0;
				val = trim(val);
			}
		}
		for (i = 0; i < N_FIELDS; i++)
			if (!strcmp(fields[i].name, key))
				break;
		if (i == N_FIELDS)
			return vt_errf(err, -VT_ECONFIG, "%s:%u: %s: unknown setting", name, line,
				       key);
		if (seen[i])
			return vt_errf(err, -VT_ECONFIG, "%s:%u: %s: set twice", name, line, key);
		seen[i] = true;
		rc = set_field(cfg, &fields[i], val, &e2);
		if (rc)
			return vt_errf(err, rc, "%s:%u: %s", name, line, e2.msg);
	}
	if (cfg->operator_slots >= cfg->max_clients)
		return vt_errf(err, -VT_ECONFIG,
			       "%s: operator_slots (%ld) must be below max_clients (%ld): observers "
			       "would have no slot",
			       name, cfg->operator_slots, cfg->max_clients);
	if (cfg->retry_backoff_max_ms < cfg->retry_backoff_ms)
		return vt_errf(err, -VT_ECONFIG,
			       "%s: retry_backoff_max_ms (%ld) is below retry_backoff_ms (%ld)",
			       name, cfg->retry_backoff_max_ms, cfg->retry_backoff_ms);
	return 0;
}

int cfg_load(const char *path, struct scannerd_config *cfg, struct vt_err *err)
{
	FILE *f = fopen(path, "re");
	char *text = NULL;
	size_t len = 0, cap = 0;
	int rc;

	if (!f)
		return vt_errf(err, -errno, "config %s: %s", path, strerror(errno));
	for (;;) {
		if (len + 4096 + 1 > cap) {
			if (cap > (1u << 20)) {
				fclose(f);
				free(text);
				return vt_errf(err, -VT_ECONFIG, "config %s: larger than 1 MiB", path);
			}
			cap = cap ? cap * 2 : 8192;
			text = realloc(text, cap);
			if (!text) {
				fclose(f);
				return vt_errf(err, -ENOMEM, "config %s: out of memory", path);
			}
		}
		size_t n = fread(text + len, 1, 4096, f);
		len += n;
		if (n < 4096)
			break;
	}
	if (ferror(f)) {
		rc = vt_errf(err, -EIO, "config %s: read error", path);
		goto out;
	}
	text[len] = 0;
	if (strlen(text) != len) {
		rc = vt_errf(err, -VT_ECONFIG, "config %s: NUL byte in file", path);
		goto out;
	}
	rc = cfg_parse(text, path, cfg, err);
out:
	fclose(f);
	free(text);
	return rc;
}

void cfg_describe(FILE *out)
{
	static const char *const tname[] = {"string", "integer", "number", "yes|no", "choice"};

	for (size_t i = 0; i < N_FIELDS; i++) {
		const struct cfg_field *f = &fields[i];
		fprintf(out, "%s (%s", f->name, tname[f->type]);
		if (f->type == CFG_LONG)
			fprintf(out, " in [%.0f, %.0f]", f->lo, f->hi);
		else if (f->type == CFG_DOUBLE)
			fprintf(out, " in [%g, %g]", f->lo, f->hi);
		fprintf(out, ", default \"%s\"): %s\n", f->dflt, f->help);
	}
}
