#include "daemon/spool.h"

#include <dirent.h>
#include <grp.h>
#include <errno.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "daemon/journal.h"
#include "lib/atomic_file.h"
#include "lib/exrio.h"
#include "lib/log.h"
#include "lib/spool_layout.h"

void spool_new_id(const char *plan_name, char *buf, size_t size)
{
	time_t t = time(NULL);
	struct tm tm;

	gmtime_r(&t, &tm);
	snprintf(buf, size, "%04d%02d%02d-%02d%02d%02d-%s", tm.tm_year + 1900, tm.tm_mon + 1,
		 tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, plan_name);
}

bool spool_id_ok(const char *id)
{
	size_t n = strlen(id);

	if (n == 0 || n >= 128 || id[0] == '.')
		return false;
	return strspn(id, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._-") == n;
}

const char *spool_dir(const char *root, const char *id, char *buf, size_t size)
{
	snprintf(buf, size, "%s/%s", root, id);
	return buf;
}

const char *spool_viewpoint_dir(const char *scan_dir, size_t pos, int cam, char *buf,
				size_t size)
{
	sl_viewpoint_dir(scan_dir, pos, cam, buf, size);
	return buf;
}

size_t spool_remove_tmp(const char *dir)
{
	DIR *d = opendir(dir);
	struct dirent *e;
	size_t n = 0;

	if (!d)
		return 0;
	while ((e = readdir(d)) != NULL) {
		char path[PATH_MAX];
		size_t l = strlen(e->d_name);
		if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
			continue;
		snprintf(path, sizeof(path), "%s/%s", dir, e->d_name);
		if (e->d_type == DT_DIR) {
			n += spool_remove_tmp(path);
		} else if (l > 4 && !strcmp(e->d_name + l - 4, ".tmp")) {
			if (unlink(path) == 0) {
				vt_info("spool", "removed partial file %s", path);
				n++;
			}
		}
	}
	closedir(d);
	return n;
}

long long spool_free_mb(const char *path)
{
	struct statvfs st;

	if (statvfs(path, &st) < 0)
		return -1;
	return (long long)((unsigned long long)st.f_bavail * st.f_frsize >> 20);
}

/* The size of the file written: path, or its temp file if not committed. */
static uint64_t written_bytes(const char *path, bool commit)
{
	char tmp[PATH_MAX];
	struct stat st;

	if (!commit && af_tmp_path(path, tmp, sizeof(tmp)))
		return 0;
	return stat(commit ? path : tmp, &st) == 0 ? (uint64_t)st.st_size : 0;
}

static int write_exr(const char *path, const struct vt_image *img, size_t tile_px, bool commit,
		     uint64_t *bytes, struct vt_err *err)
{
	static const char *const rgb[3] = {"R", "G", "B"};
	struct exrio_write_opts o;
	int rc;

	if (!img || img->channels != 3)
		return vt_errf(err, -EINVAL, "exr %s: RGB write needs a 3-channel image", path);
	memset(&o, 0, sizeof(o));
	o.tiled = true;
	o.tile_w = o.tile_h = tile_px;
	o.half = true;
	o.compression = EXRIO_ZIP;
	rc = commit ? exrio_write(path, img, rgb, &o, err)
		    : exrio_write_uncommitted(path, img, rgb, &o, err);
	if (rc)
		return rc;
	if (bytes)
		*bytes = written_bytes(path, commit);
	return 0;
}

static int write_capture(const char *path, const struct vt_image *rad,
			 const struct vt_image *var, const struct vt_image *flags, size_t tile_px,
			 bool commit, uint64_t *bytes, struct vt_err *err)
{
	static const char *const names[7] = {"R", "G", "B", "flags", "variance.R", "variance.G",
					     "variance.B"};
	struct exrio_write_opts o;
	struct vt_image out = {0};
	size_t n, nc;
	int rc;

	if (var && !var->data)
		var = NULL;
	if ((!flags || !flags->data) && !var)
		return write_exr(path, rad, tile_px, commit, bytes, err);
	if (!flags || !flags->data)
		return vt_errf(err, -EINVAL, "%s: a variance without the merge's flags", path);
	if (rad->channels != 3 || flags->channels != 1 || flags->width != rad->width ||
	    flags->height != rad->height)
		return vt_errf(err, -VT_ERANGE, "%s: flags %zux%zux%zu do not match radiance %zux%zux%zu",
			       path, flags->width, flags->height, flags->channels, rad->width,
			       rad->height, rad->channels);
	if (var && (var->channels != 3 || var->width != rad->width || var->height != rad->height))
		return vt_errf(err, -VT_ERANGE,
			       "%s: variance %zux%zux%zu does not match radiance %zux%zux%zu", path,
			       var->width, var->height, var->channels, rad->width, rad->height,
			       rad->channels);
	nc = var ? 7 : 4;
	if ((rc = img_alloc(&out, rad->width, rad->height, nc, err)))
		return rc;
	n = rad->width * rad->height;
	for (size_t i = 0; i < n; i++) {
		float *d = out.data + nc * i;
		d[0] = rad->data[3 * i];
		d[1] = rad->data[3 * i + 1];
		d[2] = rad->data[3 * i + 2];
		d[3] = flags->data[i];
		if (var) {
			d[4] = var->data[3 * i];
			d[5] = var->data[3 * i + 1];
			d[6] = var->data[3 * i + 2];
		}
	}
	memset(&o, 0, sizeof(o));
	o.tiled = true;
	o.tile_w = o.tile_h = tile_px;
	o.half = true;
	/* a capture with its variance is written uncompressed: a noisy capture's
	 * low bits and a float variance barely compress (ZIP keeps ~2/3 of the
	 * bytes), and inflating them was most of every stage's reading (PCA of a
	 * 160x120 glass-sphere: 272 ms CPU with ZIP, 121 ms uncompressed, 162 ms
	 * for ZIP captures without the variance) */
	o.compression = var ? EXRIO_NONE : EXRIO_ZIP;
	/* variances span more decades than half holds (a dim pixel's is ~1e-10) */
	rc = exrio_write_mixed(path, &out, names, &o, var ? 0x70u : 0, commit, err);
	img_free(&out);
	if (rc)
		return rc;
	if (bytes)
		*bytes = written_bytes(path, commit);
	return 0;
}

int spool_write_exr(const char *path, const struct vt_image *img, size_t tile_px,
		    uint64_t *bytes, struct vt_err *err)
{
	return write_exr(path, img, tile_px, true, bytes, err);
}

int spool_write_exr_uncommitted(const char *path, const struct vt_image *img, size_t tile_px,
				uint64_t *bytes, struct vt_err *err)
{
	return write_exr(path, img, tile_px, false, bytes, err);
}

int spool_write_capture(const char *path, const struct vt_image *rad,
			const struct vt_image *var, const struct vt_image *flags, size_t tile_px,
			uint64_t *bytes, struct vt_err *err)
{
	return write_capture(path, rad, var, flags, tile_px, true, bytes, err);
}

int spool_write_capture_uncommitted(const char *path, const struct vt_image *rad,
				    const struct vt_image *var, const struct vt_image *flags,
				    size_t tile_px, uint64_t *bytes, struct vt_err *err)
{
	return write_capture(path, rad, var, flags, tile_px, false, bytes, err);
}

struct list_ctx {
	struct spool_scan *s;
	bool take_id;           /* the id from the journal (calibrations), not the folder */
};

static void list_cb(void *user, uint64_t seq, enum jr_type type, const void *payload,
		    size_t len)
{
	struct spool_scan *s = ((struct list_ctx *)user)->s;
	bool take_id = ((struct list_ctx *)user)->take_id;

	(void)seq;
	if (type == JR_STEP_DONE)
		s->steps_done++;
	if (type == JR_SCAN_BEGIN || type == JR_SCAN_END) {
		json_t *doc = json_loadb(payload, len, 0, NULL);
		if (doc && type == JR_SCAN_BEGIN) {
			json_t *v = json_object_get(doc, "plan");
			if (json_is_string(v))
				snprintf(s->plan, sizeof(s->plan), "%s", json_string_value(v));
			v = json_object_get(doc, "total_steps");
			if (json_is_integer(v))
				s->steps_total = (uint64_t)json_integer_value(v);
			v = json_object_get(doc, "scan_id");
			if (take_id && json_is_string(v))
				snprintf(s->id, sizeof(s->id), "%s", json_string_value(v));
		}
		if (doc && type == JR_SCAN_END) {
			json_t *v = json_object_get(doc, "state");
			if (json_is_string(v))
				snprintf(s->state, sizeof(s->state), "%s", json_string_value(v));
		}
		json_decref(doc);
	}
}

static void mark_damaged(struct spool_scan *s, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));
static void mark_damaged(struct spool_scan *s, const char *fmt, ...)
{
	va_list ap;

	snprintf(s->state, sizeof(s->state), "damaged");
	va_start(ap, fmt);
	vsnprintf(s->problem, sizeof(s->problem), fmt, ap);
	va_end(ap);
}

/* Replay one journal into ctx->s; false if it cannot be read at all (skip it). */
static bool list_journal(const char *path, struct list_ctx *ctx)
{
	struct vt_err err = {{0}};
	int rc = jr_scan(path, list_cb, ctx, NULL, &err);

	if (rc == -VT_ECORRUPT) {
		mark_damaged(ctx->s, "%s", err.msg);
		return true;
	}
	return rc == 0;
}

static int cmp_desc(const void *a, const void *b)
{
	return strcmp(((const struct spool_scan *)b)->id, ((const struct spool_scan *)a)->id);
}

int spool_prepare_root(const char *root, const char *access, const char *group,
		       struct vt_err *err)
{
	mode_t mask, mode;
	int rc;

	if (!strcmp(access, "private"))
		mask = 077;
	else if (!strcmp(access, "group"))
		mask = 027;
	else if (!strcmp(access, "world"))
		mask = 022;
	else
		return vt_errf(err, -VT_ECONFIG, "spool_access: \"%s\" is not one of private, "
			       "group, world", access);
	umask(mask);
	if ((rc = af_mkdirs(root, err)))
		return rc;
	if (group && *group) {
		char buf[16384], *end;
		struct group gr, *res = NULL;
		long v;
		gid_t gid;
		errno = 0;
		v = strtol(group, &end, 10);
		if (!*end && !errno && v >= 0)
			gid = (gid_t)v;
		else if (getgrnam_r(group, &gr, buf, sizeof(buf), &res) == 0 && res)
			gid = res->gr_gid;
		else
			return vt_errf(err, -VT_ECONFIG, "spool_group: group \"%s\" is unknown",
				       group);
		if (chown(root, (uid_t)-1, gid) < 0)
			return vt_errf(err, -errno, "spool %s: chown to group %s: %s", root, group,
				       strerror(errno));
	}
	mode = (0777 & ~mask) | (mask == 077 ? 0 : S_ISGID);
	/* a root we do not own keeps its mode: what we create still gets the umask's */
	if (chmod(root, mode) < 0)
		vt_warn("spool", "%s: chmod %04o: %s (new scans still get spool_access)", root,
			(unsigned)mode, strerror(errno));
	return 0;
}

size_t spool_list(const char *root, struct spool_scan *out, size_t max)
{
	DIR *d = opendir(root);
	struct dirent *e;
	size_t n = 0;

	if (!d)
		return 0;
	while ((e = readdir(d)) != NULL && n < max) {
		char dir[PATH_MAX], path[PATH_MAX];
		struct list_ctx ctx;
		if (!spool_id_ok(e->d_name))
			continue;
		sl_path(spool_dir(root, e->d_name, dir, sizeof(dir)), SL_JOURNAL, path, sizeof(path));
		memset(&out[n], 0, sizeof(out[n]));
		snprintf(out[n].id, sizeof(out[n].id), "%s", e->d_name);
		snprintf(out[n].state, sizeof(out[n].state), "unfinished");
		if (access(path, F_OK) != 0) {
			char plan[PATH_MAX + 16];
			sl_path(dir, SL_PLAN, plan, sizeof(plan));
			if (access(plan, F_OK) != 0)
				continue; /* not a scan folder */
			mark_damaged(&out[n], "scan %s: no journal at %s (deleted or lost?): its "
				     "progress is unknown, so it is not resumed", e->d_name, path);
			n++;
			continue;
		}
		ctx.s = &out[n];
		ctx.take_id = false;
		if (list_journal(path, &ctx))
			n++;
	}
	closedir(d);
	qsort(out, n, sizeof(*out), cmp_desc);
	return n;
}

size_t spool_list_calibrations(const char *root, struct spool_scan *out, size_t max)
{
	char dir[PATH_MAX];
	DIR *d;
	struct dirent *e;
	size_t n = 0;

	snprintf(dir, sizeof(dir), "%s/references", root);
	if (!(d = opendir(dir)))
		return 0;
	while ((e = readdir(d)) != NULL && n < max) {
		char cal[PATH_MAX + 300], path[PATH_MAX + 300];
		struct list_ctx ctx;
		if (!spool_id_ok(e->d_name))
			continue;
		sl_path(spool_dir(dir, e->d_name, cal, sizeof(cal)), SL_JOURNAL, path, sizeof(path));
		if (access(path, R_OK) != 0)
			continue;
		memset(&out[n], 0, sizeof(out[n]));
		snprintf(out[n].plan, sizeof(out[n].plan), "%s", e->d_name);
		snprintf(out[n].state, sizeof(out[n].state), "unfinished");
		ctx.s = &out[n];
		ctx.take_id = true;
		if (list_journal(path, &ctx)) {
			/* the folder is the plan's: its name wins over the journal's */
			snprintf(out[n].plan, sizeof(out[n].plan), "%s", e->d_name);
			if (!out[n].id[0])
				snprintf(out[n].id, sizeof(out[n].id), "%s-calibration", e->d_name);
			n++;
		}
	}
	closedir(d);
	qsort(out, n, sizeof(*out), cmp_desc);
	return n;
}
