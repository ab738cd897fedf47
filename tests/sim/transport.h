/*
 * transport — the light transport of one viewpoint (camera, turntable angle),
 * traced once, so that a frame under any backdrop and light state is a
 * weighted sum instead of a re-trace (DESIGN §8).
 *
 * For every camera pixel: a list of samples, each "this much RGB of that
 * emitter reaches the pixel": a monitor texel (back or bottom, the pixel the
 * ray landed in, since a panel pixel emits one value) or a light slot
 * (arc index * n_lights + light). Samples of one pixel that land in the same
 * texel are merged. A frame is
 *   C(p) = sum_s w_s * M_kind(texel_s)   +   sum_s w_s * level(slot_s).
 *
 * Pixels are supersampled (stratified jitter, spp rays; pixels whose rays
 * disagree about hitting the object are refined with spp_edge rays).
 *
 * File format (transport.bin, little-endian), documented in tests/sim/README.md:
 *   header (struct tr_header, 256 bytes, with its own CRC), then the pixel
 *   offset table (uint64 x (W*H+1)), then samples (struct tr_sample), then
 *   the light arc angles (double x n_arc); a CRC-32 of everything after the
 *   header closes the file.
 */
#ifndef VT_TRANSPORT_H
#define VT_TRANSPORT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "tests/sim/scene.h"

/*
 * Paths whose throughput falls below this are dropped: ~1e-4 of the light of
 * a thin-walled glass, under half a 12-bit step, for 1.7-2x the speed of 1e-5.
 */
#define TR_MIN_WEIGHT 1e-4

/*
 * The simulator's version: the transport file format and what the tracer
 * computes. A cached transport of another version is recomputed; benches put
 * it in their cache folder names (`scansim version`), since every capture
 * moves when it changes. 2: light samples at rough and coat vertices (MIS).
 * 3: diffuse vertices' light samples through thin smooth walls (trace.c);
 * 4: a thin wall judged by the straight ray's exit face (unbiased at grazing).
 */
#define TR_VERSION 4

#define TR_KIND_SHIFT 30
#define TR_TEXEL_MASK ((1u << TR_KIND_SHIFT) - 1)
enum tr_kind { TR_BACK = 0, TR_BOTTOM = 1, TR_LIGHT = 2 };

struct tr_sample {
	uint32_t target;        /* kind << 30 | texel (v * W + u) or light slot */
	float w[3];             /* RGB weight */
};

struct tr_opts {
	int spp;                /* rays per pixel (a square number is stratified); default 16 */
	int spp_edge;           /* rays for object-edge pixels; default 64 */
	uint64_t seed;          /* default 1 */
	int threads;            /* 0: par_threads() */
	int n_arc;              /* light arc angles to trace */
	const double *arc_deg;
	bool object_present;    /* false: object-free reference transport */
};

struct transport {
	uint32_t width, height;         /* camera pixels */
	uint32_t camera;
	double turntable_deg;
	uint32_t mon_w[2], mon_h[2];    /* monitor sizes, pixels */
	uint32_t n_lights, n_arc;
	double *arc_deg;                /* n_arc */
	uint64_t *offset;               /* W*H + 1: samples of pixel p are [offset[p], offset[p+1]) */
	struct tr_sample *sample;
	uint64_t n_samples;
	uint64_t seed;
	uint32_t spp, spp_edge;
	char scene[64];
};

/* Trace the transport of rig camera `camera` at turntable_deg. Free with tr_free. */
int tr_compute(const struct rig *rig, const struct scene *scene, int camera,
	       double turntable_deg, const struct tr_opts *opts, struct transport *tr,
	       struct vt_err *err);
void tr_free(struct transport *tr);

int tr_save(const struct transport *tr, const char *path, struct vt_err *err);
/* Load and verify (sizes, CRCs, every target in range). */
int tr_load(const char *path, struct transport *tr, struct vt_err *err);

/*
 * Synthesise the radiance frame: mon[RIG_BACK], mon[RIG_BOTTOM] are the
 * monitors' emitted images (mon_w x mon_h x 3, linear; NULL = black),
 * light_level[slot*3 + c] scales each light slot's full-power weight
 * (NULL = all off). out must be width x height x 3 (allocated by the caller).
 */
int tr_synthesize(const struct transport *tr, const struct vt_image *const mon[2],
		  const float *light_level, struct vt_image *out, int threads,
		  struct vt_err *err);

/*
 * The oracle for tr_synthesize: trace exactly the rays tr_compute traces and
 * evaluate the emitters at once (no texel merging, no stored samples). out is
 * allocated here (camera size x 3).
 */
int tr_render_direct(const struct rig *rig, const struct scene *scene, int camera,
		     double turntable_deg, const struct tr_opts *opts,
		     const struct vt_image *const mon[2], const float *light_level,
		     struct vt_image *out, struct vt_err *err);

/*
 * tr_compute through a cache folder: the file is named by a hash of
 * world_id (the caller's hash of the rig and scene files), the camera model,
 * the angle and the options; a valid cached file is loaded, otherwise the
 * transport is traced and saved. cache_dir NULL: always trace.
 */
int tr_cached(const char *cache_dir, uint64_t world_id, const struct rig *rig,
	      const struct scene *scene, int camera, double turntable_deg,
	      const struct tr_opts *opts, struct transport *tr, struct vt_err *err);
/* Hash a file's bytes into h (for world ids); -errno if unreadable. */
int tr_hash_file(const char *path, uint64_t *h, struct vt_err *err);

/* Bytes the transport holds in memory. */
size_t tr_bytes(const struct transport *tr);

#endif
