#include "tests/sim/transport.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "lib/atomic_file.h"
#include "lib/crc32.h"
#include "lib/parallel.h"
#include "lib/rng.h"
#include "tests/sim/trace.h"

#define TR_MAGIC "VTTRANS1"

/* On-disk header: 256 bytes, little-endian; header_crc (offset 248) covers bytes 0-247. */
struct tr_header {
	char magic[8];
	uint32_t version, header_bytes;
	uint32_t width, height, camera, n_lights, n_arc, spp, spp_edge;
	uint32_t mon_w[2], mon_h[2];
	uint32_t sample_bytes;
	double turntable_deg;
	uint64_t seed, n_samples;
	char scene[64];
	uint8_t pad[256 - 8 - 4 * 15 - 8 - 16 - 64 - 4];
	uint32_t header_crc;
};
_Static_assert(sizeof(struct tr_header) == 256, "transport header is 256 bytes");
_Static_assert(sizeof(struct tr_sample) == 16, "a sample is 16 bytes");

/* One pixel's hits before merging, in a per-thread buffer. */
struct hit {
	uint32_t target;
	double w[3];
};

struct hitbuf {
	struct hit *h;
	size_t n, cap;
};

struct row_out {
	struct tr_sample *s;
	size_t n, cap;
	uint64_t *count; /* per pixel of the row */
};

struct compute_ctx {
	const struct rig *rig;
	const struct rig_camera *cam;
	const struct trace_world *world;
	const struct tr_opts *opts;
	uint32_t mon_w[2], mon_h[2];
	uint32_t n_lights;
	uint64_t seed;
	struct row_out *rows;
	struct hitbuf *bufs; /* per thread */
	int failed;
};

static void push_hit(struct hitbuf *b, uint32_t target, const double *w)
{
	if (b->n == b->cap) {
		size_t cap = b->cap ? b->cap * 2 : 256;
		struct hit *p = realloc(b->h, cap * sizeof(*p));
		if (!p)
			abort(); /* bookkeeping allocation: small, per thread */
		b->h = p;
		b->cap = cap;
	}
	b->h[b->n].target = target;
	memcpy(b->h[b->n].w, w, sizeof(b->h[b->n].w));
	b->n++;
}

struct sink_ctx {
	struct hitbuf *buf;
	const struct compute_ctx *cc;
};

static void sink(void *ctx, const struct trace_hit *h)
{
	struct sink_ctx *s = ctx;
	uint32_t target;

	if (!(h->w[0] > 0 || h->w[1] > 0 || h->w[2] > 0))
		return;
	if (h->kind == TRACE_BACK || h->kind == TRACE_BOTTOM) {
		int m = h->kind == TRACE_BACK ? 0 : 1;
		double fu = floor(h->u), fv = floor(h->v);
		if (!(fu >= 0 && fv >= 0 && fu < s->cc->mon_w[m] && fv < s->cc->mon_h[m]))
			return; /* off the panel: felt */
		target = ((uint32_t)m << TR_KIND_SHIFT) |
			 ((uint32_t)fv * s->cc->mon_w[m] + (uint32_t)fu);
	} else if (h->kind == TRACE_LIGHT) {
		target = ((uint32_t)TR_LIGHT << TR_KIND_SHIFT) | (uint32_t)h->light_slot;
	} else {
		return;
	}
	push_hit(s->buf, target, h->w);
}

static int cmp_hit(const void *a, const void *b)
{
	uint32_t x = ((const struct hit *)a)->target, y = ((const struct hit *)b)->target;
	return x < y ? -1 : x > y;
}

/*
 * The rays of pixel (px, py): spp stratified jittered sub-pixel rays from a
 * stream seeded by the viewpoint seed, spp and the pixel, so tr_compute and
 * tr_render_direct trace exactly the same rays. Returns whether the rays
 * disagree about hitting the object (an edge pixel, worth refining).
 */
static bool trace_pixel(const struct compute_ctx *cc, size_t px, size_t py, int spp,
			trace_sink_fn fn, void *ctx, bool check_edge)
{
	int side = (int)lrint(sqrt((double)spp));
	bool stratified = side * side == spp;
	uint64_t pixel = (uint64_t)py * cc->cam->width + px;
	struct rng rng;
	double w0[3];
	int hits = 0;

	rng_seed(&rng, rng_hash(rng_hash(cc->seed, (uint64_t)spp), pixel));
	w0[0] = w0[1] = w0[2] = 1.0 / spp;
	for (int s = 0; s < spp; s++) {
		double jx = rng_uniform(&rng), jy = rng_uniform(&rng);
		double sx = stratified ? ((s % side) + jx) / side : jx;
		double sy = stratified ? ((s / side) + jy) / side : jy;
		struct vec3 o, d;
		rig_camera_ray(cc->cam, (double)px + sx, (double)py + sy, &o, &d);
		if (check_edge && trace_hits_object(cc->world, o, d))
			hits++;
		trace_ray(cc->world, o, d, w0, &rng, fn, ctx);
	}
	return check_edge && hits > 0 && hits < spp;
}

/* Trace pixel (x, y) with edge refinement, hits to fn; `reset` clears before a re-trace. */
static void trace_pixel_refined(const struct compute_ctx *cc, size_t x, size_t y,
				trace_sink_fn fn, void *ctx, void (*reset)(void *ctx))
{
	bool refine = cc->opts->object_present && cc->opts->spp_edge > cc->opts->spp;

	if (trace_pixel(cc, x, y, cc->opts->spp, fn, ctx, refine)) {
		reset(ctx);
		trace_pixel(cc, x, y, cc->opts->spp_edge, fn, ctx, false);
	}
}

static void reset_hits(void *ctx)
{
	((struct sink_ctx *)ctx)->buf->n = 0;
}

static void compute_rows(void *ctx, size_t begin, size_t end, int thread)
{
	struct compute_ctx *cc = ctx;
	struct hitbuf *buf = &cc->bufs[thread];
	size_t w = cc->cam->width;

	for (size_t y = begin; y < end; y++) {
		struct row_out *row = &cc->rows[y];
		row->count = calloc(w, sizeof(uint64_t));
		if (!row->count) {
			cc->failed = 1;
			return;
		}
		for (size_t x = 0; x < w; x++) {
			struct sink_ctx sc = { buf, cc };
			buf->n = 0;
			trace_pixel_refined(cc, x, y, sink, &sc, reset_hits);
			if (buf->n > 1)
				qsort(buf->h, buf->n, sizeof(struct hit), cmp_hit);
			for (size_t i = 0; i < buf->n;) {
				double acc[3] = { 0, 0, 0 };
				size_t j = i;
				for (; j < buf->n && buf->h[j].target == buf->h[i].target; j++)
					for (int c = 0; c < 3; c++)
						acc[c] += buf->h[j].w[c];
				if (row->n == row->cap) {
					size_t cap = row->cap ? row->cap * 2 : w * 2;
					struct tr_sample *p = realloc(row->s, cap * sizeof(*p));
					if (!p) {
						cc->failed = 1;
						return;
					}
					row->s = p;
					row->cap = cap;
				}
				struct tr_sample *s = &row->s[row->n++];
				s->target = buf->h[i].target;
				for (int c = 0; c < 3; c++)
					s->w[c] = (float)acc[c];
				row->count[x]++;
				i = j;
			}
		}
	}
}

void tr_free(struct transport *tr)
{
	if (!tr)
		return;
	free(tr->arc_deg);
	free(tr->offset);
	free(tr->sample);
	memset(tr, 0, sizeof(*tr));
}

size_t tr_bytes(const struct transport *tr)
{
	return sizeof(*tr) + (size_t)(tr->width * (size_t)tr->height + 1) * sizeof(uint64_t) +
	       (size_t)tr->n_samples * sizeof(struct tr_sample) + tr->n_arc * sizeof(double);
}

static int prepare(const struct rig *rig, const struct scene *scene, int camera,
		   double turntable_deg, struct tr_opts *opts, struct compute_ctx *cc,
		   struct trace_world **world, struct vt_err *err)
{
	struct trace_setup setup = { 0 };
	uint64_t tt_bits;
	int rc;

	if (camera < 0 || (size_t)camera >= rig->n_cameras)
		return vt_errf(err, -VT_ERANGE, "camera %d: the rig has %zu cameras", camera,
			       rig->n_cameras);
	if (opts->spp <= 0)
		opts->spp = 16;
	if (opts->spp_edge <= 0)
		opts->spp_edge = 64;
	if (!opts->seed)
		opts->seed = 1;
	if (opts->spp > 65536 || opts->spp_edge > 65536)
		return vt_errf(err, -VT_ERANGE, "spp %d / spp_edge %d: at most 65536",
			       opts->spp, opts->spp_edge);
	if (opts->n_arc < 0 || opts->n_arc > 4096 || (opts->n_arc && !opts->arc_deg))
		return vt_errf(err, -VT_ERANGE, "%d light arc angles", opts->n_arc);
	setup.scene = opts->object_present ? scene : NULL;
	setup.rig = rig;
	setup.turntable_deg = turntable_deg;
	setup.arc_deg = opts->arc_deg;
	setup.n_arc = opts->n_arc;
	setup.min_weight = TR_MIN_WEIGHT;
	if ((rc = trace_world_new(&setup, world, err)))
		return rc;
	memcpy(&tt_bits, &turntable_deg, sizeof(tt_bits));
	cc->rig = rig;
	cc->cam = &rig->cam[camera];
	cc->world = *world;
	cc->opts = opts;
	cc->n_lights = (uint32_t)rig->n_lights;
	for (int m = 0; m < 2; m++) {
		cc->mon_w[m] = (uint32_t)rig->mon[m].width_px;
		cc->mon_h[m] = (uint32_t)rig->mon[m].height_px;
	}
	/* the seed names the viewpoint, so any (camera, angle) is reproducible alone */
	cc->seed = rng_hash(rng_hash(rng_hash(opts->seed, (uint64_t)camera), tt_bits),
			    opts->object_present);
	return 0;
}

int tr_compute(const struct rig *rig, const struct scene *scene, int camera,
	       double turntable_deg, const struct tr_opts *opts_in, struct transport *tr,
	       struct vt_err *err)
{
	struct tr_opts opts = *opts_in;
	struct trace_world *world = NULL;
	struct compute_ctx cc = { 0 };
	const struct rig_camera *cam;
	size_t npix;
	int rc, nthreads;

	memset(tr, 0, sizeof(*tr));
	if ((rc = prepare(rig, scene, camera, turntable_deg, &opts, &cc, &world, err)))
		return rc;
	cam = cc.cam;
	npix = cam->width * cam->height;
	nthreads = opts.threads > 0 ? opts.threads : par_threads();
	cc.rows = calloc(cam->height, sizeof(*cc.rows));
	cc.bufs = calloc((size_t)nthreads, sizeof(*cc.bufs));
	if (!cc.rows || !cc.bufs) {
		rc = vt_errf(err, -ENOMEM, "out of memory tracing camera %d", camera);
		goto out;
	}
	par_for(cam->height, 1, nthreads, compute_rows, &cc);
	if (cc.failed) {
		rc = vt_errf(err, -ENOMEM, "out of memory tracing camera %d", camera);
		goto out;
	}

	tr->width = (uint32_t)cam->width;
	tr->height = (uint32_t)cam->height;
	tr->camera = (uint32_t)camera;
	tr->turntable_deg = turntable_deg;
	memcpy(tr->mon_w, cc.mon_w, sizeof(cc.mon_w));
	memcpy(tr->mon_h, cc.mon_h, sizeof(cc.mon_h));
	tr->n_lights = cc.n_lights;
	tr->n_arc = (uint32_t)opts.n_arc;
	tr->seed = opts.seed;
	tr->spp = (uint32_t)opts.spp;
	tr->spp_edge = (uint32_t)opts.spp_edge;
	snprintf(tr->scene, sizeof(tr->scene), "%s",
		 opts.object_present && scene ? scene_name(scene) : "(object-free)");
	for (size_t y = 0; y < cam->height; y++)
		tr->n_samples += cc.rows[y].n;
	tr->offset = malloc((npix + 1) * sizeof(uint64_t));
	tr->sample = malloc((tr->n_samples ? tr->n_samples : 1) * sizeof(struct tr_sample));
	tr->arc_deg = malloc((tr->n_arc ? tr->n_arc : 1) * sizeof(double));
	if (!tr->offset || !tr->sample || !tr->arc_deg) {
		tr_free(tr);
		rc = vt_errf(err, -ENOMEM, "out of memory for %llu transport samples",
			     (unsigned long long)tr->n_samples);
		goto out;
	}
	if (tr->n_arc)
		memcpy(tr->arc_deg, opts.arc_deg, tr->n_arc * sizeof(double));
	{
		uint64_t at = 0;
		size_t p = 0;
		for (size_t y = 0; y < cam->height; y++) {
			const struct row_out *row = &cc.rows[y];
			if (row->n)
				memcpy(tr->sample + at, row->s, row->n * sizeof(struct tr_sample));
			for (size_t x = 0; x < cam->width; x++) {
				tr->offset[p++] = at;
				at += row->count[x];
			}
		}
		tr->offset[p] = at;
	}
	rc = 0;
out:
	if (cc.rows)
		for (size_t y = 0; y < cam->height; y++) {
			free(cc.rows[y].s);
			free(cc.rows[y].count);
		}
	if (cc.bufs)
		for (int t = 0; t < nthreads; t++)
			free(cc.bufs[t].h);
	free(cc.rows);
	free(cc.bufs);
	trace_world_free(world);
	return rc;
}

struct synth_ctx {
	const struct transport *tr;
	const float *mon[2];
	const float *light;
	float *out;
};

static void synth_rows(void *ctx, size_t begin, size_t end, int thread)
{
	const struct synth_ctx *sc = ctx;
	const struct transport *tr = sc->tr;

	for (size_t p = begin * tr->width; p < end * tr->width; p++) {
		float r = 0, g = 0, b = 0;
		for (uint64_t i = tr->offset[p]; i < tr->offset[p + 1]; i++) {
			const struct tr_sample *s = &tr->sample[i];
			uint32_t kind = s->target >> TR_KIND_SHIFT, t = s->target & TR_TEXEL_MASK;
			const float *e = kind == TR_LIGHT ? sc->light : sc->mon[kind];
			if (!e)
				continue;
			e += (size_t)t * 3;
			r += s->w[0] * e[0];
			g += s->w[1] * e[1];
			b += s->w[2] * e[2];
		}
		sc->out[p * 3] = r;
		sc->out[p * 3 + 1] = g;
		sc->out[p * 3 + 2] = b;
	}
}

int tr_synthesize(const struct transport *tr, const struct vt_image *const mon[2],
		  const float *light_level, struct vt_image *out, int threads,
		  struct vt_err *err)
{
	struct synth_ctx sc = { tr, { NULL, NULL }, light_level, out->data };

	if (out->width != tr->width || out->height != tr->height || out->channels != 3)
		return vt_errf(err, -VT_ERANGE, "frame is %zux%zux%zu, the transport %ux%ux3",
			       out->width, out->height, out->channels, tr->width, tr->height);
	for (int m = 0; m < 2; m++) {
		if (!mon || !mon[m])
			continue;
		if (mon[m]->width != tr->mon_w[m] || mon[m]->height != tr->mon_h[m] ||
		    mon[m]->channels != 3)
			return vt_errf(err, -VT_ERANGE, "%s monitor image is %zux%zux%zu, expected %ux%ux3",
				       m ? "bottom" : "back", mon[m]->width, mon[m]->height,
				       mon[m]->channels, tr->mon_w[m], tr->mon_h[m]);
		sc.mon[m] = mon[m]->data;
	}
	par_for(tr->height, 16, threads, synth_rows, &sc);
	return 0;
}

int tr_save(const struct transport *tr, const char *path, struct vt_err *err)
{
	struct tr_header h;
	char tmp[4096];
	FILE *f;
	uint32_t crc = 0;
	size_t npix = (size_t)tr->width * tr->height;
	int rc;

	memset(&h, 0, sizeof(h));
	memcpy(h.magic, TR_MAGIC, 8);
	h.version = TR_VERSION;
	h.header_bytes = sizeof(h);
	h.width = tr->width;
	h.height = tr->height;
	h.camera = tr->camera;
	h.n_lights = tr->n_lights;
	h.n_arc = tr->n_arc;
	h.spp = tr->spp;
	h.spp_edge = tr->spp_edge;
	memcpy(h.mon_w, tr->mon_w, sizeof(h.mon_w));
	memcpy(h.mon_h, tr->mon_h, sizeof(h.mon_h));
	h.sample_bytes = sizeof(struct tr_sample);
	h.turntable_deg = tr->turntable_deg;
	h.seed = tr->seed;
	h.n_samples = tr->n_samples;
	snprintf(h.scene, sizeof(h.scene), "%s", tr->scene);
	h.header_crc = vt_crc32(0, &h, offsetof(struct tr_header, header_crc));

	if (af_tmp_path(path, tmp, sizeof(tmp)))
		return vt_errf(err, -ENAMETOOLONG, "path too long: %s", path);
	f = fopen(tmp, "wb");
	if (!f)
		return vt_errf(err, -errno, "create %s: %s", tmp, strerror(errno));
	crc = vt_crc32(crc, tr->offset, (npix + 1) * sizeof(uint64_t));
	crc = vt_crc32(crc, tr->sample, tr->n_samples * sizeof(struct tr_sample));
	crc = vt_crc32(crc, tr->arc_deg, tr->n_arc * sizeof(double));
	if (fwrite(&h, sizeof(h), 1, f) != 1 ||
	    fwrite(tr->offset, sizeof(uint64_t), npix + 1, f) != npix + 1 ||
	    fwrite(tr->sample, sizeof(struct tr_sample), tr->n_samples, f) != tr->n_samples ||
	    fwrite(tr->arc_deg, sizeof(double), tr->n_arc, f) != tr->n_arc ||
	    fwrite(&crc, sizeof(crc), 1, f) != 1) {
		fclose(f);
		af_abort(tmp);
		return vt_errf(err, -EIO, "write %s: %s", tmp, strerror(errno));
	}
	if (fclose(f) != 0) {
		af_abort(tmp);
		return vt_errf(err, -EIO, "close %s: %s", tmp, strerror(errno));
	}
	rc = af_commit(tmp, path, err);
	if (rc)
		af_abort(tmp);
	return rc;
}

int tr_load(const char *path, struct transport *tr, struct vt_err *err)
{
	struct tr_header h;
	struct stat st;
	FILE *f;
	uint32_t crc = 0, file_crc;
	size_t npix, bytes;
	int rc = 0;

	memset(tr, 0, sizeof(*tr));
	f = fopen(path, "rb");
	if (!f)
		return vt_errf(err, -errno, "open %s: %s", path, strerror(errno));
	if (fread(&h, sizeof(h), 1, f) != 1) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: truncated header", path);
		goto out;
	}
	if (memcmp(h.magic, TR_MAGIC, 8)) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: not a vitrine transport file", path);
		goto out;
	}
	if (h.header_crc != vt_crc32(0, &h, offsetof(struct tr_header, header_crc))) {
		rc = vt_errf(err, -VT_ECORRUPT, "%s: header CRC mismatch", path);
		goto out;
	}
	if (h.version != TR_VERSION || h.header_bytes != sizeof(h) ||
	    h.sample_bytes != sizeof(struct tr_sample)) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: version %u / layout not supported", path, h.version);
		goto out;
	}
	if (!h.width || !h.height || h.width > 16384 || h.height > 16384 || h.n_arc > 4096 ||
	    h.n_lights > 64 || h.mon_w[0] > 16384 || h.mon_h[0] > 16384 || h.mon_w[1] > 16384 ||
	    h.mon_h[1] > 16384 || h.n_samples > ((uint64_t)1 << 34)) {
		rc = vt_errf(err, -VT_ERANGE, "%s: header sizes out of range (%ux%u, %llu samples)",
			     path, h.width, h.height, (unsigned long long)h.n_samples);
		goto out;
	}
	npix = (size_t)h.width * h.height;
	/* a forged header must not make us allocate what the file cannot hold */
	if (fstat(fileno(f), &st) < 0 ||
	    (uint64_t)st.st_size < sizeof(h) + (npix + 1) * sizeof(uint64_t) +
					   h.n_samples * sizeof(struct tr_sample) +
					   h.n_arc * sizeof(double) + sizeof(file_crc)) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: truncated", path);
		goto out;
	}
	tr->width = h.width;
	tr->height = h.height;
	tr->camera = h.camera;
	tr->turntable_deg = h.turntable_deg;
	memcpy(tr->mon_w, h.mon_w, sizeof(h.mon_w));
	memcpy(tr->mon_h, h.mon_h, sizeof(h.mon_h));
	tr->n_lights = h.n_lights;
	tr->n_arc = h.n_arc;
	tr->seed = h.seed;
	tr->spp = h.spp;
	tr->spp_edge = h.spp_edge;
	tr->n_samples = h.n_samples;
	memcpy(tr->scene, h.scene, sizeof(tr->scene));
	tr->scene[sizeof(tr->scene) - 1] = 0;
	bytes = (size_t)h.n_samples * sizeof(struct tr_sample);
	tr->offset = malloc((npix + 1) * sizeof(uint64_t));
	tr->sample = malloc(bytes ? bytes : 1);
	tr->arc_deg = malloc((h.n_arc ? h.n_arc : 1) * sizeof(double));
	if (!tr->offset || !tr->sample || !tr->arc_deg) {
		rc = vt_errf(err, -ENOMEM, "%s: out of memory", path);
		goto out;
	}
	if (fread(tr->offset, sizeof(uint64_t), npix + 1, f) != npix + 1 ||
	    fread(tr->sample, sizeof(struct tr_sample), h.n_samples, f) != h.n_samples ||
	    fread(tr->arc_deg, sizeof(double), h.n_arc, f) != h.n_arc ||
	    fread(&file_crc, sizeof(file_crc), 1, f) != 1) {
		rc = vt_errf(err, -VT_EFORMAT, "%s: truncated", path);
		goto out;
	}
	crc = vt_crc32(crc, tr->offset, (npix + 1) * sizeof(uint64_t));
	crc = vt_crc32(crc, tr->sample, bytes);
	crc = vt_crc32(crc, tr->arc_deg, h.n_arc * sizeof(double));
	if (crc != file_crc) {
		rc = vt_errf(err, -VT_ECORRUPT, "%s: data CRC mismatch", path);
		goto out;
	}
	/* the CRC vouches for the bytes; these checks vouch for the writer */
	if (tr->offset[0] != 0 || tr->offset[npix] != h.n_samples) {
		rc = vt_errf(err, -VT_ECORRUPT, "%s: offset table inconsistent", path);
		goto out;
	}
	for (size_t p = 0; p < npix; p++)
		if (tr->offset[p + 1] < tr->offset[p]) {
			rc = vt_errf(err, -VT_ECORRUPT, "%s: offsets decrease at pixel %zu", path, p);
			goto out;
		}
	for (uint64_t i = 0; i < h.n_samples; i++) {
		uint32_t kind = tr->sample[i].target >> TR_KIND_SHIFT,
			 t = tr->sample[i].target & TR_TEXEL_MASK;
		bool ok = kind == TR_LIGHT ? t < h.n_lights * h.n_arc
			  : kind < 2      ? t < (uint64_t)h.mon_w[kind] * h.mon_h[kind]
					  : false;
		if (!ok || !isfinite(tr->sample[i].w[0]) || !isfinite(tr->sample[i].w[1]) ||
		    !isfinite(tr->sample[i].w[2])) {
			rc = vt_errf(err, -VT_ECORRUPT, "%s: sample %llu has a bad target or weight",
				     path, (unsigned long long)i);
			goto out;
		}
	}
out:
	fclose(f);
	if (rc)
		tr_free(tr);
	return rc;
}

struct direct_ctx {
	const struct compute_ctx *cc;
	const struct vt_image *const *mon;
	const float *light;
	double acc[3];
};

static void direct_sink(void *ctx, const struct trace_hit *h)
{
	struct direct_ctx *d = ctx;
	const float *e = NULL;

	if (h->kind == TRACE_BACK || h->kind == TRACE_BOTTOM) {
		int m = h->kind == TRACE_BACK ? 0 : 1;
		double fu = floor(h->u), fv = floor(h->v);
		if (!d->mon || !d->mon[m] || !(fu >= 0 && fv >= 0 && fu < d->cc->mon_w[m] &&
					       fv < d->cc->mon_h[m]))
			return;
		e = img_px(d->mon[m], (size_t)fu, (size_t)fv);
	} else if (h->kind == TRACE_LIGHT && d->light) {
		e = d->light + (size_t)h->light_slot * 3;
	}
	if (e)
		for (int c = 0; c < 3; c++)
			d->acc[c] += h->w[c] * e[c];
}

static void reset_direct(void *ctx)
{
	struct direct_ctx *d = ctx;
	d->acc[0] = d->acc[1] = d->acc[2] = 0;
}

struct direct_rows_ctx {
	const struct compute_ctx *cc;
	const struct vt_image *const *mon;
	const float *light;
	struct vt_image *out;
};

static void direct_rows(void *ctx, size_t begin, size_t end, int thread)
{
	const struct direct_rows_ctx *r = ctx;

	for (size_t y = begin; y < end; y++)
		for (size_t x = 0; x < r->cc->cam->width; x++) {
			struct direct_ctx d = { r->cc, r->mon, r->light, { 0, 0, 0 } };
			trace_pixel_refined(r->cc, x, y, direct_sink, &d, reset_direct);
			for (int c = 0; c < 3; c++)
				img_px(r->out, x, y)[c] = (float)d.acc[c];
		}
}

int tr_render_direct(const struct rig *rig, const struct scene *scene, int camera,
		     double turntable_deg, const struct tr_opts *opts_in,
		     const struct vt_image *const mon[2], const float *light_level,
		     struct vt_image *out, struct vt_err *err)
{
	struct tr_opts opts = *opts_in;
	struct trace_world *world = NULL;
	struct compute_ctx cc = { 0 };
	int rc;

	if ((rc = prepare(rig, scene, camera, turntable_deg, &opts, &cc, &world, err)))
		return rc;
	for (int m = 0; m < 2; m++)
		if (mon && mon[m] && (mon[m]->width != cc.mon_w[m] || mon[m]->height != cc.mon_h[m] ||
				      mon[m]->channels != 3)) {
			trace_world_free(world);
			return vt_errf(err, -VT_ERANGE, "%s monitor image has the wrong size",
				       m ? "bottom" : "back");
		}
	if ((rc = img_alloc(out, cc.cam->width, cc.cam->height, 3, err))) {
		trace_world_free(world);
		return rc;
	}
	struct direct_rows_ctx r = { &cc, mon, light_level, out };
	par_for(cc.cam->height, 1, opts.threads, direct_rows, &r);
	trace_world_free(world);
	return 0;
}

int tr_hash_file(const char *path, uint64_t *h, struct vt_err *err)
{
	FILE *f = fopen(path, "rb");
	unsigned char buf[65536];
	size_t n;

	if (!f)
		return vt_errf(err, -errno, "open %s: %s", path, strerror(errno));
	while ((n = fread(buf, 1, sizeof(buf), f)) > 0)
		*h = rng_hash(*h, vt_crc32(0, buf, n) ^ ((uint64_t)n << 32));
	fclose(f);
	return 0;
}

int tr_cached(const char *cache_dir, uint64_t world_id, const struct rig *rig,
	      const struct scene *scene, int camera, double turntable_deg,
	      const struct tr_opts *opts, struct transport *tr, struct vt_err *err)
{
	const struct rig_camera *cam;
	char path[4096];
	uint64_t h = world_id, bits;
	int rc;

	if (!cache_dir || camera < 0 || (size_t)camera >= rig->n_cameras)
		return tr_compute(rig, scene, camera, turntable_deg, opts, tr, err);
	cam = &rig->cam[camera];
	h = rng_hash(h, vt_crc32(0, cam, sizeof(*cam)));
	memcpy(&bits, &turntable_deg, sizeof(bits));
	h = rng_hash(h, bits);
	h = rng_hash(h, (uint64_t)opts->spp << 32 | (uint32_t)opts->spp_edge);
	h = rng_hash(h, opts->seed);
	h = rng_hash(h, (uint64_t)opts->object_present << 32 | (uint32_t)opts->n_arc);
	for (int i = 0; i < opts->n_arc; i++) {
		memcpy(&bits, &opts->arc_deg[i], sizeof(bits));
		h = rng_hash(h, bits);
	}
	if ((rc = af_mkdirs(cache_dir, err)))
		return rc;
	snprintf(path, sizeof(path), "%s/transport-c%d-%016llx.bin", cache_dir, camera,
		 (unsigned long long)h);
	if (tr_load(path, tr, NULL) == 0)
		return 0;
	if ((rc = tr_compute(rig, scene, camera, turntable_deg, opts, tr, err)))
		return rc;
	return tr_save(tr, path, err);
}
