/*
 * calib_session — the simulator's non-board calibration shots (issue 15), into
 * a calibration set (workers/calib_set.h, version 2 sections), all through the
 * TRUE rig with sensor noise on, each frame with its own noise seed
 * (seed, section, camera, place, frame index: the two frames of a flat-field
 * pair differ):
 *   graycode  Gray codes + inverses + phase shifts (calib_graycode.h) on the
 *             back monitor at turntable 0 and on the bottom monitor at
 *             bottom_angles turntable angles (360 / n apart), every camera;
 *   response  ramps on both monitors, an exposure stack per camera;
 *   flat      both monitors white, flat-field pairs at several exposures;
 *   ball      a mirror ball at ball_positions places on the turntable (the
 *             turntable turned 360 / n between them), each light alone at
 *             each of n_arc light-arc angles, every camera.
 * Frames come from the simulator's empty-rig and ball transports
 * (tests/sim/sim_calib.h), cached in cache_dir when set.
 */
#ifndef VT_CALIB_SESSION_H
#define VT_CALIB_SESSION_H

#include <jansson.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/rig.h"

#define CALSESS_BOARD 1u
#define CALSESS_GRAYCODE 2u
#define CALSESS_RESPONSE 4u
#define CALSESS_FLAT 8u
#define CALSESS_BALL 16u
#define CALSESS_ALL 31u

struct calib_session_opts {
	unsigned sections;      /* CALSESS_* bits (the board is calib_shoot.h's) */
	size_t bottom_angles;   /* default 4 */
	int period_px, steps;   /* Gray-code phase period and steps: 32, 8 */
	double gray_ms;         /* 12 */
	size_t ramp_exposures;  /* 17, 0.5 .. 128 ms, steps alternating 3:5 in log exposure */
	size_t flat_pairs;      /* 18, 0.02 .. 20 ms geometrically (~1.5x apart) */
	size_t ball_positions;  /* 4 */
	double ball_radius_mm, ball_offset_mm; /* 40, 150 (from the axis) */
	size_t n_arc;           /* 11, over 0 .. arc_span_deg */
	double arc_span_deg;    /* 240 */
	double ball_ms;         /* 0.01 */
	int spp;                /* transport rays a pixel: 16 */
	int noise;              /* 1 */
	uint64_t seed;
	const char *cache_dir;  /* NULL: no cache */
	unsigned camera_mask;   /* 0: all */
	int progress;           /* lines on stderr */
};

void calib_session_default(struct calib_session_opts *o);
/* Shoot the sections into set doc / folder dir; *n_images counts the PNGs written. */
int calib_session_shoot(const struct rig *truth, const struct calib_session_opts *o, json_t *doc,
			const char *dir, size_t *n_images, struct vt_err *err);
/* "graycode,flat" -> bits (CALSESS_*); "all"; error names the unknown word. */
int calib_session_parse_sections(const char *spec, unsigned *bits, struct vt_err *err);

#endif
