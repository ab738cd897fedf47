#include "render/hullio.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/atomic_file.h"
#include "lib/crc32.h"

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "hullio assumes a little-endian host (hull.bin is little-endian)"
#endif

#define HEADER_BYTES 128
#define VIEW_BYTES 16
#define POINT_BYTES 32
static const char magic[8] = { 'V', 'T', 'H', 'U', 'L', 'L', '\r', '\n' };

struct header {
	uint64_t n_points;
	uint32_t version, n_views, vis_words, dim[3], resolution;
	double bmin[3], bmax[3], spacing;
};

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
	if (n_points > ((size_t)1 << 32) || n_views > HULL_MAX_VIEWS)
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

int hullio_write(const char *path, const struct hull *h, struct vt_err *err)
{
	size_t sec[4], total, off = 0;
	uint8_t *buf;
	int rc;

	if (!h || !h->pt || !h->vis || !h->occ || !h->view)
		return vt_errf(err, -VT_EMISSING, "hull.bin %s: no hull to write", path);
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

int hullio_read(const char *path, struct hull *h, struct vt_err *err)
{
	FILE *f;
	uint8_t *buf = NULL;
	long flen;
	size_t off = 0, sec[4], total;
	struct header hd;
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
	if ((rc = check_crc(buf, 0, HEADER_BYTES - 4, path, "header", err)))
		goto out;
	off = 8;
	uint32_t hb;
	get(buf, &off, &hd.version, 4);
	get(buf, &off, &hb, 4);
	get(buf, &off, &hd.n_points, 8);
	get(buf, &off, &hd.n_views, 4);
	get(buf, &off, &hd.vis_words, 4);
	get(buf, &off, hd.dim, 12);
	get(buf, &off, &hd.resolution, 4);
	get(buf, &off, hd.bmin, 24);
	get(buf, &off, hd.bmax, 24);
	get(buf, &off, &hd.spacing, 8);
	if (hd.version != HULLIO_VERSION || hb != HEADER_BYTES) {
		rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: unsupported version %u (this build reads %d)",
			     path, hd.version, HULLIO_VERSION);
		goto out;
	}
	if (!hd.n_views || hd.vis_words != (hd.n_views + 63) / 64 || !hd.dim[0] || !hd.dim[1] ||
	    !hd.dim[2] || !(hd.spacing > 0) || !isfinite(hd.spacing) ||
	    !sizes(hd.n_points, hd.n_views, hd.vis_words, hd.dim, sec, &total)) {
		rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: absurd sizes (%llu points, %u views, %ux%ux%u grid)",
			     path, (unsigned long long)hd.n_points, hd.n_views, hd.dim[0], hd.dim[1],
			     hd.dim[2]);
		goto out;
	}
	for (int k = 0; k < 3; k++)
		if (!isfinite(hd.bmin[k]) || !isfinite(hd.bmax[k]) || !(hd.bmax[k] > hd.bmin[k])) {
			rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: bad bounding box", path);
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
	h->n_points = hd.n_points;
	h->n_views = hd.n_views;
	h->vis_words = hd.vis_words;
	memcpy(h->dim, hd.dim, sizeof(h->dim));
	memcpy(h->bmin, hd.bmin, sizeof(h->bmin));
	memcpy(h->bmax, hd.bmax, sizeof(h->bmax));
	h->spacing = hd.spacing;
	h->resolution = hd.resolution;
	h->view = calloc(hd.n_views, sizeof(*h->view));
	h->pt = malloc((hd.n_points ? hd.n_points : 1) * sizeof(*h->pt));
	h->vis = malloc(sec[2] ? sec[2] : 8);
	h->occ = malloc(sec[3]);
	if (!h->view || !h->pt || !h->vis || !h->occ) {
		rc = -ENOMEM;
		goto out;
	}
	off = start[0];
	for (size_t v = 0; v < hd.n_views; v++) {
		get(buf, &off, &h->view[v].pos, 4);
		get(buf, &off, &h->view[v].camera, 4);
		get(buf, &off, &h->view[v].turntable_deg, 8);
		if (!isfinite(h->view[v].turntable_deg)) {
			rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: viewpoint %zu: bad turntable angle",
				     path, v);
			goto out;
		}
	}
	off = start[1];
	for (size_t i = 0; i < hd.n_points; i++) {
		struct hull_point *p = &h->pt[i];
		get(buf, &off, p->p, 12);
		get(buf, &off, p->n, 12);
		get(buf, &off, &p->radius, 4);
		get(buf, &off, &p->axis, 4);
		double nl = sqrt((double)p->n[0] * p->n[0] + (double)p->n[1] * p->n[1] +
				 (double)p->n[2] * p->n[2]);
		if (!isfinite(p->p[0]) || !isfinite(p->p[1]) || !isfinite(p->p[2]) ||
		    !(fabs(nl - 1) < 1e-3) || !(p->radius > 0) || !isfinite(p->radius) || p->axis > 2) {
			rc = vt_errf(err, -VT_EFORMAT, "hull.bin %s: point %zu: bad position, normal or radius",
				     path, i);
			goto out;
		}
	}
	memcpy(h->vis, buf + start[2], sec[2]);
	memcpy(h->occ, buf + start[3], sec[3]);
out:
	free(buf);
	fclose(f);
	if (rc)
		hull_free(h);
	return rc;
}
