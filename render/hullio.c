#include "render/hullio.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/atomic_file.h"
#include "lib/crc32.h"
#include "lib/rig.h"

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "hullio assumes a little-endian host (hull.bin is little-endian)"
#endif

#define HEADER_BYTES 128
#define VIEW_BYTES 16
#define POINT_BYTES 32
static const char magic[8] = { 'V', 'T', 'H', 'U', 'L', 'L', '\r', '\n' };

static void put(uint8_t *buf, size_t *off, const void *src, size_t n)
{
	memcpy(buf + *off, src, n);
	*off += n;
}

static void get(const uint8_t *buf, size_t *off, void *dst, size_t n)
{
	memcpy(dst, buf + *off, n);
	*off += n;
}

static bool sizes(uint64_t n_points, uint32_t n_views, uint32_t vis_words, const uint32_t *dim,
		  size_t sec[4], size_t *total)
{
	size_t nvox;
	if (!img_mul_ok(dim[0], dim[1], dim[2], &nvox))
		return false;
	if (n_points > HULLIO_MAX_POINTS || n_views > HULL_MAX_VIEWS)
		return false;
	sec[0] = (size_t)n_views * VIEW_BYTES;
	sec[1] = (size_t)n_points * POINT_BYTES;
	sec[2] = (size_t)n_points * vis_words * 8;
	sec[3] = nvox;
	*total = HEADER_BYTES;
	for (int i = 0; i < 4; i++)
		*total += sec[i] + 4;
	return true;
}

/*
 * The header's fields against their bounds (hull-format.md "Bounds"): what
 * hull_build can write, with room for rounding. Fields are named as the
 * format document names them.
 */
static int check_header(const struct hull *h, const char *path, struct vt_err *err)
{
	if (h->n_points < 1 || h->n_points > HULLIO_MAX_POINTS)
		return vt_errf(err, -VT_ERANGE, "hull.bin %s: n_points %zu outside [1, %llu]", path,
			       h->n_points, (unsigned long long)HULLIO_MAX_POINTS);
	if (h->n_views < 1 || h->n_views > HULL_MAX_VIEWS)
		return vt_errf(err, -VT_ERANGE, "hull.bin %s: n_views %zu outside [1, %d]", path,
			       h->n_views, HULL_MAX_VIEWS);
	if (h->vis_words != (h->n_views + 63) / 64)
		return vt_errf(err, -VT_ERANGE, "hull.bin %s: vis_words %zu, but n_views %zu needs %zu",
			       path, h->vis_words, h->n_views, (h->n_views + 63) / 64);
	if (h->resolution < HULL_MIN_RESOLUTION || h->resolution > HULL_MAX_RESOLUTION)
		return vt_errf(err, -VT_ERANGE, "hull.bin %s: resolution %u outside [%d, %d]", path,
			       h->resolution, HULL_MIN_RESOLUTION, HULL_MAX_RESOLUTION);
	if (!(h->spacing > 0) || !(h->spacing <= HULLIO_MAX_MM))
		return vt_errf(err, -VT_ERANGE, "hull.bin %s: spacing %g mm outside (0, %g]", path,
			       h->spacing, HULLIO_MAX_MM);
	for (int k = 0; k < 3; k++) {
		static const char axis[3] = { 'x', 'y', 'z' };
		if (h->dim[k] < 2 || h->dim[k] > h->resolution + 1)
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: grid size d%c %u outside [2, resolution + 1 = %u]",
				       path, axis[k], h->dim[k], h->resolution + 1);
		if (!(fabs(h->bmin[k]) <= HULLIO_MAX_MM) || !(fabs(h->bmax[k]) <= HULLIO_MAX_MM))
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: box %c range [%g, %g] mm not finite within +-%g",
				       path, axis[k], h->bmin[k], h->bmax[k], HULLIO_MAX_MM);
		double want = h->bmin[k] + h->dim[k] * h->spacing;
		if (!(fabs(h->bmax[k] - want) <= 1e-6 * h->spacing))
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: box maximum %c %.9g mm is not minimum + d%c x "
				       "spacing = %.9g",
				       path, axis[k], h->bmax[k], axis[k], want);
	}
	return 0;
}

/* Viewpoints: position and camera indices in range, angles finite, no repeats. */
static int check_views(const struct hull *h, const char *path, struct vt_err *err)
{
	for (size_t v = 0; v < h->n_views; v++) {
		const struct hull_view_info *w = &h->view[v];
		if (w->pos < 0 || w->pos >= HULLIO_MAX_POSITIONS)
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: viewpoint %zu: position %d outside [0, %d]", path,
				       v, (int)w->pos, HULLIO_MAX_POSITIONS - 1);
		if (w->camera < 0 || w->camera >= RIG_MAX_CAMERAS)
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: viewpoint %zu: camera %d outside [0, %d]", path, v,
				       (int)w->camera, RIG_MAX_CAMERAS - 1);
		if (!(fabs(w->turntable_deg) <= HULLIO_MAX_TT_DEG))
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: viewpoint %zu: turntable angle %g deg outside "
				       "[-%g, %g]",
				       path, v, w->turntable_deg, HULLIO_MAX_TT_DEG, HULLIO_MAX_TT_DEG);
		for (size_t u = 0; u < v; u++)
			if (h->view[u].pos == w->pos && h->view[u].camera == w->camera)
				return vt_errf(err, -VT_ERANGE,
					       "hull.bin %s: viewpoint %zu repeats viewpoint %zu "
					       "(position %d, camera %d)",
					       path, v, u, (int)w->pos, (int)w->camera);
	}
	return 0;
}

/* Points: inside the box (one spacing of slack), unit normals, radii in (0, 2 h], axis 0..2. */
static int check_points(const struct hull *h, const char *path, struct vt_err *err)
{
	double rmax = HULLIO_MAX_RADIUS_H * h->spacing;
	for (size_t i = 0; i < h->n_points; i++) {
		const struct hull_point *p = &h->pt[i];
		for (int k = 0; k < 3; k++)
			if (!(p->p[k] >= h->bmin[k] - h->spacing && p->p[k] <= h->bmax[k] + h->spacing))
				return vt_errf(err, -VT_ERANGE,
					       "hull.bin %s: point %zu: position (%g, %g, %g) mm not "
					       "finite inside the box",
					       path, i, (double)p->p[0], (double)p->p[1], (double)p->p[2]);
		double nl = sqrt((double)p->n[0] * p->n[0] + (double)p->n[1] * p->n[1] +
				 (double)p->n[2] * p->n[2]);
		if (!(fabs(nl - 1) < 1e-3))
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: point %zu: normal (%g, %g, %g) is not a unit vector",
				       path, i, (double)p->n[0], (double)p->n[1], (double)p->n[2]);
		if (!(p->radius > 0 && p->radius <= rmax))
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: point %zu: radius %g mm outside (0, %g x spacing = %g mm]", path,
				       i, (double)p->radius, HULLIO_MAX_RADIUS_H, rmax);
		if (p->axis > 2)
			return vt_errf(err, -VT_ERANGE, "hull.bin %s: point %zu: LDI axis %u outside [0, 2]",
				       path, i, p->axis);
	}
	return 0;
}

/* Visibility: no bit set for a viewpoint past n_views. */
static int check_vis(const struct hull *h, const char *path, struct vt_err *err)
{
	unsigned used = (unsigned)(h->n_views % 64);
	uint64_t spare = used ? ~(uint64_t)0 << used : 0;
	for (size_t i = 0; spare && i < h->n_points; i++)
		if (h->vis[i * h->vis_words + h->vis_words - 1] & spare)
			return vt_errf(err, -VT_ERANGE,
				       "hull.bin %s: point %zu: visibility bit set past the %zu viewpoints",
				       path, i, h->n_views);
	return 0;
}

int hullio_write(const char *path, const struct hull *h, struct vt_err *err)
{
	size_t sec[4], total, off = 0;
	uint8_t *buf;
	int rc;

	if (!h || !h->pt || !h->vis || !h->occ || !h->view)
		return vt_errf(err, -VT_EMISSING, "hull.bin %s: no hull to write", path);
	/* never write a file the reader refuses */
	if ((rc = check_header(h, path, err)) || (rc = check_views(h, path, err)) ||
	    (rc = check_points(h, path, err)) || (rc = check_vis(h, path, err)))
		return vt_err_prefix(err, rc, "not written");
	if (!sizes(h->n_points, (uint32_t)h->n_views, (uint32_t)h->vis_words, h->dim, sec, &total))
		return vt_errf(err, -VT_ERANGE, "hull.bin %s: hull too large", path);
	buf = calloc(1, total);
	if (!buf)
		return -ENOMEM;
	uint32_t version = HULLIO_VERSION, hb = HEADER_BYTES, nv = (uint32_t)h->n_views,
		 vw = (uint32_t)h->vis_words;
	uint64_t np = h->n_points;
	put(buf, &off, magic, 8);
	put(buf, &off, &version, 4);
	put(buf, &off, &hb, 4);
	put(buf, &off, &np, 8);
	put(buf, &off, &nv, 4);
	put(buf, &off, &vw, 4);
	put(buf, &off, h->dim, 12);
	put(buf, &off, &h->resolution, 4);
	put(buf, &off, h->bmin, 24);
	put(buf, &off, h->bmax, 24);
	put(buf, &off, &h->spacing, 8);
	off = HEADER_BYTES - 4;
	uint32_t crc = vt_crc32(0, buf, off);
	put(buf, &off, &crc, 4);
	size_t start = off;
	for (size_t v = 0; v < h->n_views; v++) {
		put(buf, &off, &h->view[v].pos, 4);
		put(buf, &off, &h->view[v].camera, 4);
		put(buf, &off, &h->view[v].turntable_deg, 8);
	}
	crc = vt_crc32(0, buf + start, off - start);
	put(buf, &off, &crc, 4);
	start = off;
	for (size_t i = 0; i < h->n_points; i++) {
		put(buf, &off, h->pt[i].p, 12);
		put(buf, &off, h->pt[i].n, 12);
		put(buf, &off, &h->pt[i].radius, 4);
		put(buf, &off, &h->pt[i].axis, 4);
	}
	crc = vt_crc32(0, buf + start, off - start);
	put(buf, &off, &crc, 4);
	start = off;
	put(buf, &off, h->vis, sec[2]);
	crc = vt_crc32(0, buf + start, off - start);
	put(buf, &off, &crc, 4);
	start = off;
	put(buf, &off, h->occ, sec[3]);
	crc = vt_crc32(0, buf + start, off - start);
	put(buf, &off, &crc, 4);
	rc = off == total ? af_write(path, buf, total, err)
			  : vt_errf(err, -EIO, "hull.bin %s: internal size mismatch", path);
	free(buf);
	return rc;
}

static int check_crc(const uint8_t *buf, size_t start, size_t len, const char *path,
		     const char *what, struct vt_err *err)
{
	uint32_t stored;
	memcpy(&stored, buf + start + len, 4);
	if (vt_crc32(0, buf + start, len) != stored)
		return vt_errf(err, -VT_ECORRUPT, "hull.bin %s: %s section CRC mismatch (corrupt file)",
			       path, what);
	return 0;
}

/* Header bytes (CRC checked) into the scalar fields of h; -VT_EFORMAT or -VT_ERANGE named. */
static int read_header(const uint8_t *buf, const char *path, struct hull *h, struct vt_err *err)
{
	uint32_t version, hb, nv, vw;
	uint64_t np;
	size_t off = 8;

	get(buf, &off, &version, 4);
	get(buf, &off, &hb, 4);
	get(buf, &off, &np, 8);
	get(buf, &off, &nv, 4);
	get(buf, &off, &vw, 4);
	get(buf, &off, h->dim, 12);
	get(buf, &off, &h->resolution, 4);
	get(buf, &off, h->bmin, 24);
	get(buf, &off, h->bmax, 24);
	get(buf, &off, &h->spacing, 8);
	if (version != HULLIO_VERSION || hb != HEADER_BYTES)
		return vt_errf(err, -VT_EFORMAT, "hull.bin %s: unsupported version %u (this build reads %d)",
			       path, version, HULLIO_VERSION);
	for (; off < HEADER_BYTES - 4; off++)
		if (buf[off])
			return vt_errf(err, -VT_EFORMAT, "hull.bin %s: reserved header byte %zu is not zero",
				       path, off);
	if (np > HULLIO_MAX_POINTS)
		return vt_errf(err, -VT_ERANGE, "hull.bin %s: n_points %llu outside [1, %llu]", path,
			       (unsigned long long)np, (unsigned long long)HULLIO_MAX_POINTS);
	h->n_points = (size_t)np;
	h->n_views = nv;
	h->vis_words = vw;
	return check_header(h, path, err);
}

int hullio_read(const char *path, struct hull *h, struct vt_err *err)
{
	FILE *f;
	uint8_t *buf = NULL;
	long flen;
	size_t off = 0, sec[4], total;
	int rc = 0;

	memset(h, 0, sizeof(*h));
	f = fopen(path, "rb");
	if (!f)
		return vt_errf(err, errno == ENOENT ? -VT_EMISSING : -errno,
			       "hull.bin %s: cannot open (%s); build it with `scanrender hull SPOOL`",
			       path, strerror(errno));
	if (fseek(f, 0, SEEK_END) || (flen = ftell(f)) < 0 || fseek(f, 0, SEEK_SET)) {
		rc = vt_errf(err, -EIO, "hull.bin %s: cannot size the file", path);
		goto out;
	}
	if (flen < HEADER_BYTES) {
		rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: truncated (%ld bytes, header is %d)", path,
			     flen, HEADER_BYTES);
		goto out;
	}
	buf = malloc((size_t)flen);
	if (!buf) {
		rc = -ENOMEM;
		goto out;
	}
	if (fread(buf, 1, (size_t)flen, f) != (size_t)flen) {
		rc = vt_errf(err, -EIO, "hull.bin %s: read error", path);
		goto out;
	}
	if (memcmp(buf, magic, 8)) {
		rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: not a vitrine hull file (bad magic)", path);
		goto out;
	}
	if ((rc = check_crc(buf, 0, HEADER_BYTES - 4, path, "header", err)) ||
	    (rc = read_header(buf, path, h, err)))
		goto out;
	if (!sizes(h->n_points, (uint32_t)h->n_views, (uint32_t)h->vis_words, h->dim, sec, &total)) {
		rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: absurd sizes (%zu points, %zu views, %ux%ux%u grid)",
			     path, h->n_points, h->n_views, h->dim[0], h->dim[1], h->dim[2]);
		goto out;
	}
	if ((size_t)flen != total) {
		rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: %s (%ld bytes, header says %zu)", path,
			     (size_t)flen < total ? "truncated" : "trailing bytes", flen, total);
		goto out;
	}
	static const char *const names[4] = { "viewpoint", "point", "visibility", "occupancy" };
	off = HEADER_BYTES;
	size_t start[4];
	for (int i = 0; i < 4; i++) {
		start[i] = off;
		if ((rc = check_crc(buf, off, sec[i], path, names[i], err)))
			goto out;
		off += sec[i] + 4;
	}
	h->view = calloc(h->n_views, sizeof(*h->view));
	h->pt = malloc(h->n_points * sizeof(*h->pt));
	h->vis = malloc(sec[2] ? sec[2] : 8);
	h->occ = malloc(sec[3]);
	if (!h->view || !h->pt || !h->vis || !h->occ) {
		rc = -ENOMEM;
		goto out;
	}
	off = start[0];
	for (size_t v = 0; v < h->n_views; v++) {
		get(buf, &off, &h->view[v].pos, 4);
		get(buf, &off, &h->view[v].camera, 4);
		get(buf, &off, &h->view[v].turntable_deg, 8);
	}
	off = start[1];
	for (size_t i = 0; i < h->n_points; i++) {
		struct hull_point *p = &h->pt[i];
		get(buf, &off, p->p, 12);
		get(buf, &off, p->n, 12);
		get(buf, &off, &p->radius, 4);
		get(buf, &off, &p->axis, 4);
	}
	memcpy(h->vis, buf + start[2], sec[2]);
	memcpy(h->occ, buf + start[3], sec[3]);
	if ((rc = check_views(h, path, err)) || (rc = check_points(h, path, err)) ||
	    (rc = check_vis(h, path, err)))
		goto out;
out:
	free(buf);
	fclose(f);
	if (rc)
		hull_free(h);
	return rc;
}
