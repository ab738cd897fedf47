#include "workers/pca_model.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "lib/atomic_file.h"
#include "lib/crc32.h"

void pca_free(struct pca_model *m)
{
	if (!m)
		return;
	for (size_t b = 0; b < m->n_blocks && m->block; b++) {
		free(m->block[b].mean);
		free(m->block[b].pc);
		free(m->block[b].coef);
	}
	free(m->block);
	free(m->light);
	free(m->rotation_deg);
	memset(m, 0, sizeof(*m));
}

int pca_reconstruct(const struct pca_model *m, size_t j, struct vt_image *out,
		    struct vt_err *err)
{
	int rc;
	if (j >= m->n_images)
		return vt_errf(err, -VT_ERANGE, "pca: image %zu of %u", j, m->n_images);
	if ((rc = img_alloc(out, m->width, m->height, 3, err)))
		return rc;
	for (size_t b = 0; b < m->n_blocks; b++) {
		const struct pca_block *bl = &m->block[b];
		for (size_t y = 0; y < PCA_BLOCK; y++)
			for (size_t x = 0; x < PCA_BLOCK; x++) {
				size_t px = bl->bx * PCA_BLOCK + x, py = bl->by * PCA_BLOCK + y;
				if (px >= m->width || py >= m->height)
					continue;
				for (int ch = 0; ch < 3; ch++) {
					size_t r = (y * PCA_BLOCK + x) * 3 + ch;
					double v = bl->mean[r];
					for (size_t i = 0; i < bl->k; i++)
						v += (double)bl->coef[j * bl->k + i] * bl->pc[i * PCA_DIM + r];
					out->data[(py * m->width + px) * 3 + ch] = (float)v;
				}
			}
	}
	return 0;
}

/* eq. 6: relight in PCA coefficient space */
int pca_relight(const struct pca_model *m, const double *w, struct vt_image *out,
		struct vt_err *err)
{
	int rc;
	if ((rc = img_alloc(out, m->width, m->height, 3, err)))
		return rc;
	double wsum[3] = { 0 };
	for (size_t j = 0; j < m->n_images; j++)
		for (int ch = 0; ch < 3; ch++)
			wsum[ch] += w[3 * j + ch];
	double t[PCA_DIM * 3];
	for (size_t b = 0; b < m->n_blocks; b++) {
		const struct pca_block *bl = &m->block[b];
		/* t[i][c] = sum_j w_jc coef_ji */
		for (size_t i = 0; i < bl->k; i++)
			for (int ch = 0; ch < 3; ch++) {
				double s = 0;
				for (size_t j = 0; j < m->n_images; j++)
					s += w[3 * j + ch] * bl->coef[j * bl->k + i];
				t[i * 3 + ch] = s;
			}
		for (size_t y = 0; y < PCA_BLOCK; y++)
			for (size_t x = 0; x < PCA_BLOCK; x++) {
				size_t px = bl->bx * PCA_BLOCK + x, py = bl->by * PCA_BLOCK + y;
				if (px >= m->width || py >= m->height)
					continue;
				for (int ch = 0; ch < 3; ch++) {
					size_t r = (y * PCA_BLOCK + x) * 3 + ch;
					double v = bl->mean[r] * wsum[ch];
					for (size_t i = 0; i < bl->k; i++)
						v += t[i * 3 + ch] * bl->pc[i * PCA_DIM + r];
					out->data[(py * m->width + px) * 3 + ch] = (float)v;
				}
			}
	}
	return 0;
}

double pca_compression_ratio(const struct pca_model *m)
{
	double raw = 0, stored = 0;
	for (size_t b = 0; b < m->n_blocks; b++) {
		raw += (double)PCA_DIM * m->n_images;
		stored += PCA_DIM + (double)m->block[b].k * (PCA_DIM + m->n_images);
	}
	return stored > 0 ? raw / stored : 0;
}

double pca_mean_k(const struct pca_model *m)
{
	double s = 0;
	for (size_t b = 0; b < m->n_blocks; b++)
		s += m->block[b].k;
	return m->n_blocks ? s / (double)m->n_blocks : 0;
}

/* ---- pca.bin (workers/pca-format.md) -------------------------------------- */

#define PCA_MAGIC "VTPCABLK"
#define PCA_VERSION 1
#define HDR_BYTES 64
#define IDX_BYTES 24

static void put32(unsigned char *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}
static void put64(unsigned char *p, uint64_t v)
{
	for (int i = 0; i < 8; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}
static uint32_t get32(const unsigned char *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t get64(const unsigned char *p)
{
	return (uint64_t)get32(p) | (uint64_t)get32(p + 4) << 32;
}
static void putf(unsigned char *p, float f)
{
	uint32_t u;
	memcpy(&u, &f, 4);
	put32(p, u);
}
static float getf(const unsigned char *p)
{
	uint32_t u = get32(p);
	float f;
	memcpy(&f, &u, 4);
	return f;
}

static size_t block_bytes(uint32_t k, uint32_t n)
{
	return 4 * ((size_t)PCA_DIM + (size_t)k * PCA_DIM + (size_t)n * k);
}

int pca_write(const char *path, const struct pca_model *m, struct vt_err *err)
{
	size_t n = m->n_images, meta = 8 * n, idx = IDX_BYTES * m->n_blocks + 4;
	size_t size = HDR_BYTES + meta + idx;
	for (size_t b = 0; b < m->n_blocks; b++)
		size += block_bytes(m->block[b].k, m->n_images);
	unsigned char *buf = calloc(1, size);
	if (!buf)
		return -ENOMEM;
	memcpy(buf, PCA_MAGIC, 8);
	put32(buf + 8, PCA_VERSION);
	put32(buf + 12, HDR_BYTES);
	put32(buf + 16, m->width);
	put32(buf + 20, m->height);
	put32(buf + 24, m->n_images);
	put32(buf + 28, PCA_BLOCK);
	put32(buf + 32, 3);
	put32(buf + 36, (uint32_t)m->n_blocks);
	putf(buf + 40, (float)m->mean_radiance);
	putf(buf + 44, (float)m->rms_bound);
	putf(buf + 48, (float)m->rms_error);
	put32(buf + 52, m->global_budget ? 1 : 0);
	put32(buf + 56, 0);
	put32(buf + 60, vt_crc32(0, buf, 60));
	unsigned char *p = buf + HDR_BYTES;
	for (size_t j = 0; j < n; j++) {
		put32(p + 8 * j, (uint32_t)m->light[j]);
		putf(p + 8 * j + 4, m->rotation_deg[j]);
	}
	p += meta;
	unsigned char *ix = p;
	uint64_t off = HDR_BYTES + meta + idx;
	for (size_t b = 0; b < m->n_blocks; b++) {
		const struct pca_block *bl = &m->block[b];
		unsigned char *d = buf + off, *q = d;
		for (size_t r = 0; r < PCA_DIM; r++, q += 4)
			putf(q, bl->mean[r]);
		for (size_t i = 0; i < (size_t)bl->k * PCA_DIM; i++, q += 4)
			putf(q, bl->pc[i]);
		for (size_t i = 0; i < (size_t)bl->k * n; i++, q += 4)
			putf(q, bl->coef[i]);
		size_t len = block_bytes(bl->k, m->n_images);
		put32(ix + IDX_BYTES * b, bl->bx);
		put32(ix + IDX_BYTES * b + 4, bl->by);
		put32(ix + IDX_BYTES * b + 8, bl->k);
		put32(ix + IDX_BYTES * b + 12, vt_crc32(0, d, len));
		put64(ix + IDX_BYTES * b + 16, off);
		off += len;
	}
	/* one CRC over the image metadata and the index */
	put32(ix + IDX_BYTES * m->n_blocks, vt_crc32(0, buf + HDR_BYTES, meta + IDX_BYTES * m->n_blocks));
	int rc = af_write(path, buf, size, err);
	free(buf);
	return rc;
}

/* Is any of v[0..n) NaN or infinite? */
static bool first_nonfinite(const float *v, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if (!isfinite(v[i]))
			return true;
	return false;
}

int pca_read(const char *path, struct pca_model *m, struct vt_err *err)
{
	FILE *f = NULL;
	unsigned char *buf = NULL;
	struct stat st;
	int rc = 0;

	memset(m, 0, sizeof(*m));
	if (!(f = fopen(path, "rb")))
		return vt_errf(err, -errno, "pca.bin %s: cannot open", path);
	if (fstat(fileno(f), &st) || st.st_size < HDR_BYTES) {
		rc = vt_errf(err, -VT_EFORMAT, "pca.bin %s: truncated (%lld bytes)", path,
			     (long long)st.st_size);
		goto out;
	}
	size_t size = (size_t)st.st_size;
	if (!(buf = malloc(size))) {
		rc = -ENOMEM;
		goto out;
	}
	if (fread(buf, 1, size, f) != size) {
		rc = vt_errf(err, -EIO, "pca.bin %s: read error", path);
		goto out;
	}
	if (memcmp(buf, PCA_MAGIC, 8)) {
		rc = vt_errf(err, -VT_EFORMAT, "pca.bin %s: not a vitrine PCA file (bad magic)", path);
		goto out;
	}
	if (get32(buf + 60) != vt_crc32(0, buf, 60)) {
		rc = vt_errf(err, -VT_ECORRUPT, "pca.bin %s: header CRC mismatch", path);
		goto out;
	}
	if (get32(buf + 8) != PCA_VERSION || get32(buf + 12) != HDR_BYTES ||
	    get32(buf + 28) != PCA_BLOCK || get32(buf + 32) != 3) {
		rc = vt_errf(err, -VT_EFORMAT, "pca.bin %s: unsupported version %u or layout", path,
			     get32(buf + 8));
		goto out;
	}
	m->width = get32(buf + 16);
	m->height = get32(buf + 20);
	m->n_images = get32(buf + 24);
	size_t nb = get32(buf + 36), n = m->n_images;
	size_t bw = ((size_t)m->width + 7) / 8, bh = ((size_t)m->height + 7) / 8;
	if (!m->width || !m->height || m->width > 65536 || m->height > 65536 || !n ||
	    n > PCA_MAX_IMAGES || nb > bw * bh) {
		rc = vt_errf(err, -VT_EFORMAT, "pca.bin %s: absurd sizes (%ux%u, %zu images, %zu blocks)",
			     path, m->width, m->height, n, nb);
		goto out;
	}
	size_t meta = 8 * n, idx = IDX_BYTES * nb + 4;
	if (size < HDR_BYTES + meta + idx) {
		rc = vt_errf(err, -VT_EFORMAT, "pca.bin %s: truncated block index", path);
		goto out;
	}
	const unsigned char *ix = buf + HDR_BYTES + meta;
	if (get32(ix + IDX_BYTES * nb) != vt_crc32(0, buf + HDR_BYTES, meta + IDX_BYTES * nb)) {
		rc = vt_errf(err, -VT_ECORRUPT, "pca.bin %s: block index CRC mismatch", path);
		goto out;
	}
	m->mean_radiance = getf(buf + 40);
	m->rms_bound = getf(buf + 44);
	m->rms_error = getf(buf + 48);
	m->global_budget = get32(buf + 52) & 1;
	m->light = calloc(n, sizeof(int32_t));
	m->rotation_deg = calloc(n, sizeof(float));
	m->block = calloc(nb ? nb : 1, sizeof(*m->block));
	if (!m->light || !m->rotation_deg || !m->block) {
		rc = -ENOMEM;
		goto out;
	}
	for (size_t j = 0; j < n; j++) {
		m->light[j] = (int32_t)get32(buf + HDR_BYTES + 8 * j);
		m->rotation_deg[j] = getf(buf + HDR_BYTES + 8 * j + 4);
		if (!isfinite(m->rotation_deg[j])) {
			rc = vt_errf(err, -VT_ECORRUPT, "pca.bin %s: image %zu: non-finite rotation",
				     path, j);
			goto out;
		}
	}
	size_t rmax = n < PCA_DIM ? n : PCA_DIM;
	for (size_t b = 0; b < nb; b++) {
		const unsigned char *e = ix + IDX_BYTES * b;
		struct pca_block *bl = &m->block[b];
		uint64_t off = get64(e + 16);
		bl->bx = get32(e);
		bl->by = get32(e + 4);
		bl->k = get32(e + 8);
		m->n_blocks = b + 1;
		if (bl->bx >= bw || bl->by >= bh || bl->k > rmax) {
			rc = vt_errf(err, -VT_EFORMAT, "pca.bin %s: block %zu: bad position or k %u", path,
				     b, bl->k);
			goto out;
		}
		size_t len = block_bytes(bl->k, m->n_images);
		if (off > size || len > size - off) {
			rc = vt_errf(err, -VT_EFORMAT, "pca.bin %s: block %zu (%u, %u) lies past the end",
				     path, b, bl->bx, bl->by);
			goto out;
		}
		const unsigned char *d = buf + off;
		if (vt_crc32(0, d, len) != get32(e + 12)) {
			rc = vt_errf(err, -VT_ECORRUPT, "pca.bin %s: block %zu (%u, %u): CRC mismatch",
				     path, b, bl->bx, bl->by);
			goto out;
		}
		bl->mean = malloc(PCA_DIM * sizeof(float));
		bl->pc = malloc((bl->k ? bl->k : 1) * PCA_DIM * sizeof(float));
		bl->coef = malloc((bl->k ? bl->k : 1) * n * sizeof(float));
		if (!bl->mean || !bl->pc || !bl->coef) {
			rc = -ENOMEM;
			goto out;
		}
		for (size_t r = 0; r < PCA_DIM; r++, d += 4)
			bl->mean[r] = getf(d);
		for (size_t i = 0; i < (size_t)bl->k * PCA_DIM; i++, d += 4)
			bl->pc[i] = getf(d);
		for (size_t i = 0; i < (size_t)bl->k * n; i++, d += 4)
			bl->coef[i] = getf(d);
		/* a CRC only proves the bytes are the writer's: a NaN written is refused too */
		const char *what = first_nonfinite(bl->mean, PCA_DIM) ? "mean" :
				   first_nonfinite(bl->pc, (size_t)bl->k * PCA_DIM) ? "component" :
				   first_nonfinite(bl->coef, (size_t)bl->k * n) ? "coefficient" : NULL;
		if (what) {
			rc = vt_errf(err, -VT_ECORRUPT, "pca.bin %s: block %zu (%u, %u): non-finite %s",
				     path, b, bl->bx, bl->by, what);
			goto out;
		}
	}
out:
	if (f)
		fclose(f);
	free(buf);
	if (rc)
		pca_free(m);
	return rc;
}
