#include "tests/sim/ply.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <math.h>

enum ptype { P_NONE, P_I8, P_U8, P_I16, P_U16, P_I32, P_U32, P_F32, P_F64 };

struct prop {
	char name[32];
	enum ptype type;        /* scalar type, or the list's item type */
	enum ptype count_type;  /* P_NONE: scalar */
};

#define MAX_PROPS 32
#define MAX_ELEMS 16

struct elem {
	char name[32];
	size_t count;
	int n_props;
	struct prop prop[MAX_PROPS];
};

struct reader {
	const char *path;
	const unsigned char *p, *end;
	bool binary;
};

static enum ptype parse_type(const char *s)
{
	static const struct { const char *name; enum ptype t; } tab[] = {
		{ "char", P_I8 },    { "int8", P_I8 },     { "uchar", P_U8 },   { "uint8", P_U8 },
		{ "short", P_I16 },  { "int16", P_I16 },   { "ushort", P_U16 }, { "uint16", P_U16 },
		{ "int", P_I32 },    { "int32", P_I32 },   { "uint", P_U32 },   { "uint32", P_U32 },
		{ "float", P_F32 },  { "float32", P_F32 }, { "double", P_F64 }, { "float64", P_F64 },
	};
	for (size_t i = 0; i < sizeof(tab) / sizeof(tab[0]); i++)
		if (!strcmp(s, tab[i].name))
			return tab[i].t;
	return P_NONE;
}

static size_t type_size(enum ptype t)
{
	switch (t) {
	case P_I8: case P_U8: return 1;
	case P_I16: case P_U16: return 2;
	case P_I32: case P_U32: case P_F32: return 4;
	case P_F64: return 8;
	default: return 0;
	}
}

/* Read one value as double; -VT_EFORMAT when the data ends or is not a number. */
static int read_value(struct reader *r, enum ptype t, double *out)
{
	if (r->binary) {
		size_t n = type_size(t);
		unsigned char b[8];
		if ((size_t)(r->end - r->p) < n)
			return -VT_EFORMAT;
		memcpy(b, r->p, n);
		r->p += n;
		switch (t) {
		case P_I8: *out = (int8_t)b[0]; break;
		case P_U8: *out = b[0]; break;
		case P_I16: { int16_t v; memcpy(&v, b, 2); *out = v; break; }
		case P_U16: { uint16_t v; memcpy(&v, b, 2); *out = v; break; }
		case P_I32: { int32_t v; memcpy(&v, b, 4); *out = v; break; }
		case P_U32: { uint32_t v; memcpy(&v, b, 4); *out = v; break; }
		case P_F32: { float v; memcpy(&v, b, 4); *out = v; break; }
		case P_F64: { double v; memcpy(&v, b, 8); *out = v; break; }
		default: return -VT_EFORMAT;
		}
		return 0;
	}
	while (r->p < r->end && (*r->p == ' ' || *r->p == '\t' || *r->p == '\n' || *r->p == '\r'))
		r->p++;
	if (r->p >= r->end)
		return -VT_EFORMAT;
	char tok[64];
	size_t n = 0;
	while (r->p < r->end && n + 1 < sizeof(tok) && *r->p > ' ')
		tok[n++] = (char)*r->p++;
	tok[n] = 0;
	char *e;
	errno = 0;
	*out = strtod(tok, &e);
	if (*e || e == tok || errno)
		return -VT_EFORMAT;
	return 0;
}

static int parse_header(struct reader *r, struct elem *el, int *n_el, struct vt_err *err)
{
	const char *path = r->path;
	char line[256];
	bool have_format = false;
	int lineno = 0;

	if ((size_t)(r->end - r->p) < 4 || memcmp(r->p, "ply", 3) != 0 ||
	    (r->p[3] != '\n' && r->p[3] != '\r'))
		return vt_errf(err, -VT_EFORMAT, "ply %s: not a PLY file (no 'ply' magic)", path);
	*n_el = 0;
	for (;;) {
		size_t n = 0;
		if (r->p >= r->end)
			return vt_errf(err, -VT_EFORMAT, "ply %s: header ends without end_header", path);
		while (r->p < r->end && *r->p != '\n') {
			if (n + 1 >= sizeof(line))
				return vt_errf(err, -VT_EFORMAT, "ply %s: header line %d too long", path,
					       lineno + 1);
			line[n++] = (char)*r->p++;
		}
		if (r->p < r->end)
			r->p++;
		if (n && line[n - 1] == '\r')
			n--;
		line[n] = 0;
		lineno++;
		char w0[32] = "", w1[32] = "", w2[32] = "", w3[32] = "", w4[32] = "";
		int nw = sscanf(line, "%31s %31s %31s %31s %31s", w0, w1, w2, w3, w4);
		if (nw <= 0 || !strcmp(w0, "comment") || !strcmp(w0, "obj_info") || !strcmp(w0, "ply"))
			continue;
		if (!strcmp(w0, "end_header"))
			break;
		if (!strcmp(w0, "format")) {
			if (!strcmp(w1, "ascii"))
				r->binary = false;
			else if (!strcmp(w1, "binary_little_endian"))
				r->binary = true;
			else
				return vt_errf(err, -VT_EFORMAT,
					       "ply %s: line %d: format '%s' not supported "
					       "(ascii or binary_little_endian)", path, lineno, w1);
			have_format = true;
		} else if (!strcmp(w0, "element")) {
			char *e;
			if (*n_el >= MAX_ELEMS)
				return vt_errf(err, -VT_EFORMAT, "ply %s: too many elements", path);
			errno = 0;
			unsigned long long c = strtoull(w2, &e, 10);
			if (nw < 3 || *e || e == w2 || errno || w2[0] == '-' || c > PLY_MAX_ELEMENTS)
				return vt_errf(err, -VT_EFORMAT, "ply %s: line %d: bad element count '%s'",
					       path, lineno, w2);
			struct elem *x = &el[(*n_el)++];
			memset(x, 0, sizeof(*x));
			snprintf(x->name, sizeof(x->name), "%s", w1);
			x->count = (size_t)c;
		} else if (!strcmp(w0, "property")) {
			if (*n_el == 0)
				return vt_errf(err, -VT_EFORMAT, "ply %s: line %d: property before element",
					       path, lineno);
			struct elem *x = &el[*n_el - 1];
			if (x->n_props >= MAX_PROPS)
				return vt_errf(err, -VT_EFORMAT, "ply %s: too many properties", path);
			struct prop *p = &x->prop[x->n_props++];
			if (!strcmp(w1, "list")) {
				p->count_type = parse_type(w2);
				p->type = parse_type(w3);
				snprintf(p->name, sizeof(p->name), "%s", w4);
				if (nw < 5 || p->count_type == P_NONE || p->type == P_NONE ||
				    p->count_type == P_F32 || p->count_type == P_F64)
					return vt_errf(err, -VT_EFORMAT, "ply %s: line %d: bad list property",
						       path, lineno);
			} else {
				p->count_type = P_NONE;
				p->type = parse_type(w1);
				snprintf(p->name, sizeof(p->name), "%s", w2);
				if (nw < 3 || p->type == P_NONE)
					return vt_errf(err, -VT_EFORMAT, "ply %s: line %d: bad property type '%s'",
						       path, lineno, w1);
			}
		} else {
			return vt_errf(err, -VT_EFORMAT, "ply %s: line %d: unknown header keyword '%s'",
				       path, lineno, w0);
		}
	}
	if (!have_format)
		return vt_errf(err, -VT_EFORMAT, "ply %s: no format line", path);
	return 0;
}

static int read_file(const char *path, unsigned char **buf, size_t *len, struct vt_err *err)
{
	FILE *f = fopen(path, "rb");
	long sz;

	*buf = NULL;
	if (!f)
		return vt_errf(err, errno == ENOENT ? -VT_EMISSING : -errno, "ply %s: %s", path,
			       strerror(errno));
	if (fseek(f, 0, SEEK_END) || (sz = ftell(f)) < 0 || fseek(f, 0, SEEK_SET)) {
		fclose(f);
		return vt_errf(err, -EIO, "ply %s: cannot size the file", path);
	}
	if ((size_t)sz > PLY_MAX_BYTES) {
		fclose(f);
		return vt_errf(err, -VT_ERANGE, "ply %s: %ld bytes is over the %zu-byte cap", path, sz,
			       PLY_MAX_BYTES);
	}
	*buf = malloc((size_t)sz + 1);
	if (!*buf) {
		fclose(f);
		return vt_errf(err, -ENOMEM, "ply %s: out of memory", path);
	}
	if (fread(*buf, 1, (size_t)sz, f) != (size_t)sz) {
		fclose(f);
		free(*buf);
		*buf = NULL;
		return vt_errf(err, -EIO, "ply %s: read failed", path);
	}
	fclose(f);
	(*buf)[sz] = 0;
	*len = (size_t)sz;
	return 0;
}

int ply_load(const char *path, struct ply_mesh *m, struct vt_err *err)
{
	struct elem el[MAX_ELEMS];
	struct reader r = { path, NULL, NULL, false };
	unsigned char *buf;
	size_t len = 0, tri_cap = 0;
	int n_el = 0, rc;

	memset(m, 0, sizeof(*m));
	if ((rc = read_file(path, &buf, &len, err)))
		return rc;
	r.p = buf;
	r.end = buf + len;
	if ((rc = parse_header(&r, el, &n_el, err)))
		goto out_free;
	struct elem *ve = NULL, *fe = NULL;
	int ix = -1, iy = -1, iz = -1, ii = -1;
	for (int e = 0; e < n_el; e++) {
		if (!strcmp(el[e].name, "vertex")) {
			ve = &el[e];
			for (int k = 0; k < ve->n_props; k++) {
				if (ve->prop[k].count_type != P_NONE)
					continue;
				if (!strcmp(ve->prop[k].name, "x")) ix = k;
				if (!strcmp(ve->prop[k].name, "y")) iy = k;
				if (!strcmp(ve->prop[k].name, "z")) iz = k;
			}
		} else if (!strcmp(el[e].name, "face")) {
			fe = &el[e];
			for (int k = 0; k < fe->n_props; k++)
				if (fe->prop[k].count_type != P_NONE &&
				    (!strcmp(fe->prop[k].name, "vertex_indices") ||
				     !strcmp(fe->prop[k].name, "vertex_index")))
					ii = k;
		}
	}
	if (!ve || ix < 0 || iy < 0 || iz < 0) {
		rc = vt_errf(err, -VT_EFORMAT, "ply %s: no vertex element with x, y, z", path);
		goto out_free;
	}
	if (!fe || ii < 0) {
		rc = vt_errf(err, -VT_EFORMAT, "ply %s: no face element with vertex_indices", path);
		goto out_free;
	}
	if (ve->count < 3 || fe->count < 1) {
		rc = vt_errf(err, -VT_EFORMAT, "ply %s: %zu vertices, %zu faces: not a mesh", path,
			     ve->count, fe->count);
		goto out_free;
	}
	m->n_vert = ve->count;
	m->v = malloc(3 * sizeof(double) * ve->count);
	tri_cap = fe->count + 16;
	m->tri = malloc(3 * sizeof(uint32_t) * tri_cap);
	if (!m->v || !m->tri) {
		rc = vt_errf(err, -ENOMEM, "ply %s: out of memory", path);
		goto out_free;
	}
	for (int e = 0; e < n_el; e++) {
		struct elem *x = &el[e];
		for (size_t i = 0; i < x->count; i++) {
			for (int k = 0; k < x->n_props; k++) {
				struct prop *p = &x->prop[k];
				double val;
				if (p->count_type == P_NONE) {
					if (read_value(&r, p->type, &val)) {
						rc = vt_errf(err, -VT_EFORMAT,
							     "ply %s: truncated or bad data in %s %zu (property %s)",
							     path, x->name, i, p->name);
						goto out_free;
					}
					if (x == ve && (k == ix || k == iy || k == iz)) {
						if (!isfinite(val)) {
							rc = vt_errf(err, -VT_EFORMAT,
								     "ply %s: vertex %zu: non-finite coordinate",
								     path, i);
							goto out_free;
						}
						m->v[3 * i + (k == ix ? 0 : k == iy ? 1 : 2)] = val;
					}
					continue;
				}
				double cnt;
				if (read_value(&r, p->count_type, &cnt) || cnt < 0 || cnt > 1024 ||
				    cnt != (double)(long)cnt) {
					rc = vt_errf(err, -VT_EFORMAT,
						     "ply %s: truncated or bad list count in %s %zu", path,
						     x->name, i);
					goto out_free;
				}
				uint32_t idx[1024];
				size_t nc = (size_t)cnt;
				for (size_t c = 0; c < nc; c++) {
					if (read_value(&r, p->type, &val)) {
						rc = vt_errf(err, -VT_EFORMAT,
							     "ply %s: truncated or bad data in %s %zu", path,
							     x->name, i);
						goto out_free;
					}
					if (x == fe && k == ii) {
						if (val < 0 || val >= (double)m->n_vert ||
						    val != (double)(long)val) {
							rc = vt_errf(err, -VT_EFORMAT,
								     "ply %s: face %zu: vertex index %g out of range "
								     "[0, %zu)", path, i, val, m->n_vert);
							goto out_free;
						}
						idx[c] = (uint32_t)val;
					}
				}
				if (x != fe || k != ii)
					continue;
				if (nc < 3) {
					rc = vt_errf(err, -VT_EFORMAT, "ply %s: face %zu has %zu vertices",
						     path, i, nc);
					goto out_free;
				}
				for (size_t c = 1; c + 1 < nc; c++) {
					if (m->n_tri == tri_cap) {
						if (tri_cap > PLY_MAX_ELEMENTS) {
							rc = vt_errf(err, -VT_ERANGE, "ply %s: too many triangles", path);
							goto out_free;
						}
						tri_cap *= 2;
						uint32_t *t = realloc(m->tri, 3 * sizeof(uint32_t) * tri_cap);
						if (!t) {
							rc = vt_errf(err, -ENOMEM, "ply %s: out of memory", path);
							goto out_free;
						}
						m->tri = t;
					}
					m->tri[3 * m->n_tri] = idx[0];
					m->tri[3 * m->n_tri + 1] = idx[c];
					m->tri[3 * m->n_tri + 2] = idx[c + 1];
					m->n_tri++;
				}
			}
		}
	}
	free(buf);
	return 0;
out_free:
	free(buf);
	ply_free(m);
	return rc;
}

int ply_save(const char *path, const struct ply_mesh *m, bool binary, struct vt_err *err)
{
	FILE *f = fopen(path, "wb");

	if (!f)
		return vt_errf(err, -errno, "ply %s: %s", path, strerror(errno));
	fprintf(f, "ply\nformat %s 1.0\ncomment vitrine scansim mesh\n"
		   "element vertex %zu\nproperty float x\nproperty float y\nproperty float z\n"
		   "element face %zu\nproperty list uchar uint vertex_indices\nend_header\n",
		binary ? "binary_little_endian" : "ascii", m->n_vert, m->n_tri);
	for (size_t i = 0; i < m->n_vert; i++) {
		if (binary) {
			float v[3] = { (float)m->v[3 * i], (float)m->v[3 * i + 1], (float)m->v[3 * i + 2] };
			fwrite(v, sizeof(float), 3, f);
		} else {
			fprintf(f, "%.9g %.9g %.9g\n", m->v[3 * i], m->v[3 * i + 1], m->v[3 * i + 2]);
		}
	}
	for (size_t i = 0; i < m->n_tri; i++) {
		if (binary) {
			unsigned char three = 3;
			fwrite(&three, 1, 1, f);
			fwrite(&m->tri[3 * i], sizeof(uint32_t), 3, f);
		} else {
			fprintf(f, "3 %u %u %u\n", m->tri[3 * i], m->tri[3 * i + 1], m->tri[3 * i + 2]);
		}
	}
	if (ferror(f) | fclose(f))
		return vt_errf(err, -EIO, "ply %s: write failed", path);
	return 0;
}

void ply_free(struct ply_mesh *m)
{
	if (!m)
		return;
	free(m->v);
	free(m->tri);
	memset(m, 0, sizeof(*m));
}
