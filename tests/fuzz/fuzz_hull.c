/*
 * fuzz_hull — model/hull.bin (render/hullio.h, render/hull-format.md).
 *
 * Each input is read twice: as it is (the CRCs catch nearly every change),
 * and with the header and section CRCs recomputed where the header's sizes
 * place them, so the fuzzer reaches the checks behind the CRCs: a forged
 * file is what a buggy writer or an attacker produces. A hull that reads
 * has 1..HULL_MAX_VIEWS viewpoints, vis_words = ceil(n_views / 64), a grid
 * with a finite box and spacing, and every point finite with a unit normal,
 * a positive finite radius and an axis 0..2. A failed read says why.
 */
#include "tests/fuzz/fuzz.h"

#include <math.h>

#include "render/hull.h"
#include "render/hullio.h"

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	fuzz_quiet();
	return 0;
}

static void fix_crcs(unsigned char *b, size_t n)
{
	uint64_t pts, sec[4];
	size_t off = 128;

	if (n < 128)
		return;
	fuzz_fix_crc(b, n, 0, 124, 124);
	pts = fuzz_get_u64(b + 16);
	if (pts > n)
		return;
	sec[0] = (uint64_t)fuzz_get_u32(b + 24) * 16;
	sec[1] = pts * 32;
	sec[2] = pts * fuzz_get_u32(b + 28) * 8;
	sec[3] = (uint64_t)fuzz_get_u32(b + 32) * fuzz_get_u32(b + 36);
	if (fuzz_get_u32(b + 32) && sec[3] / fuzz_get_u32(b + 32) != fuzz_get_u32(b + 36))
		return;
	if (sec[3] > n || (sec[3] *= fuzz_get_u32(b + 40)) > (uint64_t)n * 256)
		return;
	for (int i = 0; i < 4; i++) {
		if (sec[i] > n || off > n || sec[i] + 4 > n - off)
			return;
		fuzz_fix_crc(b, n, off, (size_t)sec[i], off + (size_t)sec[i]);
		off += (size_t)sec[i] + 4;
	}
}

static void check(const unsigned char *data, size_t size)
{
	struct hull h;
	struct vt_err err = { { 0 } };
	const char *path = fuzz_write("hull.bin", data, size);
	int rc = hullio_read(path, &h, &err);

	if (rc) {
		FUZZ_CHECK_ERR(rc, &err);
		FUZZ_CHECK(strstr(err.msg, path) || rc == -ENOMEM, "message does not name the file");
		return;
	}
	FUZZ_CHECK(h.n_views >= 1 && h.n_views <= HULL_MAX_VIEWS, "%zu views", h.n_views);
	FUZZ_CHECK(h.vis_words == (h.n_views + 63) / 64, "vis_words %zu", h.vis_words);
	FUZZ_CHECK(h.view && h.pt && h.vis && h.occ, "arrays");
	FUZZ_CHECK(h.dim[0] && h.dim[1] && h.dim[2] && isfinite(h.spacing) && h.spacing > 0,
		   "grid");
	for (int k = 0; k < 3; k++)
		FUZZ_CHECK(isfinite(h.bmin[k]) && isfinite(h.bmax[k]) && h.bmax[k] > h.bmin[k],
			   "box");
	for (size_t v = 0; v < h.n_views; v++)
		FUZZ_CHECK(isfinite(h.view[v].turntable_deg), "view %zu angle", v);
	for (size_t i = 0; i < h.n_points; i++) {
		const struct hull_point *p = &h.pt[i];
		double nl = sqrt((double)p->n[0] * p->n[0] + (double)p->n[1] * p->n[1] +
				 (double)p->n[2] * p->n[2]);
		FUZZ_CHECK(isfinite(p->p[0]) && isfinite(p->p[1]) && isfinite(p->p[2]) &&
				   fabs(nl - 1) < 1e-3 && isfinite(p->radius) && p->radius > 0 &&
				   p->axis <= 2,
			   "point %zu", i);
	}
	/* every bit of the visibility vectors and voxel is there to read */
	uint64_t acc = 0;
	for (size_t i = 0; i < h.n_points * h.vis_words; i++)
		acc ^= h.vis[i];
	for (size_t i = 0; i < (size_t)h.dim[0] * h.dim[1] * h.dim[2]; i++)
		acc += h.occ[i];
	(void)acc;
	double mid[3], o;
	for (int k = 0; k < 3; k++)
		mid[k] = 0.5 * (h.bmin[k] + h.bmax[k]);
	o = hull_occupancy(&h, mid);
	FUZZ_CHECK(o >= 0 && o <= 1, "occupancy %g at the box centre", o);
	o = hull_occupancy(&h, h.bmin);
	FUZZ_CHECK(o >= 0 && o <= 1, "occupancy %g at the box corner", o);
	hull_free(&h);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	fuzz_with_fixed_crcs(data, size, (4u << 20), check, fix_crcs);
	return 0;
}
