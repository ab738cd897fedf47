/*
 * sim_camera — the simulated GigE Vision cameras: one Aravis fake camera
 * (arv_gv_fake_camera_new) per rig camera on its own address, whose frames
 * are synthesised at the software trigger from the state of the rig at that
 * moment: the object turntable's angle, what the backdrop panels show (with
 * their display latency), the lamps' output and the light arc's angle.
 *
 * A frame: radiance = tr_synthesize(transport of (camera, angle), monitors,
 * lights), then sensor_expose() (tests/sim/sensor.h) with the exposure time
 * (ExposureTimeAbs, µs) and gain (GainRaw, integer dB: linear 10^(raw/20))
 * set through the camera's own features, noise seeded by the capture's
 * identity (camera, angle, the content hash of both panels and the shot tag
 * their frames carry (drivers/backdrop-shm.md), the lamp levels, arc angle,
 * exposure, gain), so the same capture twice is bit-identical.
 * Pixel formats: RGB8 (default), BayerRG8 (R at even row and column), Mono8,
 * Mono16 (Rec. 709 luma, left-aligned to 16 bits, little-endian). DNs of a
 * `bits`-bit sensor map to 8 bits by dropping the low bits (DN >> (bits-8)).
 * Frames are delivered after the exposure time (times the time scale).
 *
 * Transports, per (camera, angle quantised to angle_quantum_deg, default
 * 0.1°, so a turntable's repeatability error never asks for a new trace):
 * loaded or traced through tr_cached() (a cache folder, keyed by the rig and
 * scene files, the camera model, the angle and the tracing options) when a
 * trigger first needs them, or ahead of time: simcam_prefetch() (the
 * turntable's move hook) queues all cameras at the target angle on a
 * background thread, and simcam_world_precompute() does a list of angles
 * before serving. At most `keep` angles per camera stay in memory.
 * Workload: six cameras at a few frames per second each; a frame costs one
 * pass over the transport samples plus the sensor model.
 */
#ifndef VT_SIM_CAMERA_H
#define VT_SIM_CAMERA_H

#include <stdbool.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "tests/sim/scene.h"
#include "tests/sim/sim_backdrop.h"
#include "tests/sim/sim_lights.h"
#include "tests/sim/sim_turntable.h"
#include "tests/sim/transport.h"

#define SIMCAM_MAX_ARC 64

/* GenICam pixel format codes (PFNC) served by the fake cameras. */
#define SIMCAM_PF_MONO8 0x01080001u
#define SIMCAM_PF_MONO16 0x01100007u
#define SIMCAM_PF_BAYERRG8 0x01080009u
#define SIMCAM_PF_RGB8 0x02180014u

struct simcam_world_opts {
	const struct rig *rig;          /* copied (cameras already resized by the caller) */
	const struct scene *scene;      /* borrowed for the world's lifetime */
	bool empty;                     /* empty turntable: object-free transports (scene may be NULL) */
	const char *cache_dir;          /* transport cache; NULL: trace every time */
	uint64_t world_id;              /* hash of the rig and scene files (tr_cached) */
	int spp, spp_edge;              /* tracing; 0: transport defaults */
	uint64_t trace_seed;            /* tracing seed (default 1) */
	int threads;                    /* tracing threads; 0: all */
	size_t n_arc;                   /* light arc angles traced, 1..SIMCAM_MAX_ARC */
	double arc_deg[SIMCAM_MAX_ARC];
	double angle_quantum_deg;       /* 0: 0.1 */
	size_t keep;                    /* angles kept in memory per camera; 0: 2 */
	bool noise;                     /* sensor noise on */
	uint64_t noise_seed;            /* base of every capture seed */
	double time_scale;              /* exposure waits scale by this; > 0 */
	/* where the state comes from (all optional): */
	struct simtt *object_tt, *light_tt;
	struct simbd *backdrop[RIG_MAX_MONITORS];
	struct simlight *lights;
};

struct simcam_world;

int simcam_world_new(const struct simcam_world_opts *o, struct simcam_world **out,
		     struct vt_err *err);
void simcam_world_free(struct simcam_world *w);
/* Queue all cameras' transports at angle_deg on the background thread. */
void simcam_prefetch(struct simcam_world *w, double angle_deg);
/* Load/trace every camera at each of n angles now (bounded by the caller's choice of n). */
int simcam_world_precompute(struct simcam_world *w, const double *angle_deg, size_t n,
			    struct vt_err *err);
/* Switch sensor noise at run time (tests: the same frame with and without noise). */
void simcam_world_set_noise(struct simcam_world *w, bool on);
/*
 * Show a calibration scene (issue 15: the board on the wedge at a tilt, the
 * bottom monitor's pin picture) instead of the transports: frames render
 * `scene` (ownership taken: heap-allocated, calib_scene_setup done) through
 * the true cameras at ss x ss rays a pixel, named `name` in the noise seed.
 * NULL goes back to the transports (the plan's scene or the empty rig).
 */
struct calib_scene;
int simcam_world_set_scene(struct simcam_world *w, struct calib_scene *scene, const char *name,
			   int ss, struct vt_err *err);
/*
 * Trace the transports in another scene (issue 15: the mirror ball at a
 * place on the turntable, tests/sim/sim_calib.h's simcal_ball_scene):
 * ownership of `scene` taken (kept to the world's end: a trace under way may
 * read it; at most SIMCAM_MAX_TSCENES distinct ones), `id` its transport-cache
 * world id, `name` in the frames' noise seeds (a frame repeated is the same
 * bytes) and its identity (a scene named as one shown before is that one: its
 * transports kept). NULL: the plan's scene (or the empty rig) again. A calibration
 * scene (simcam_world_set_scene) shown takes precedence over either.
 */
#define SIMCAM_MAX_TSCENES 64
struct scene;
int simcam_world_set_transport_scene(struct simcam_world *w, struct scene *scene, uint64_t id,
				     const char *name, struct vt_err *err);
/* Transports traced (not loaded) and loaded from the cache so far. */
void simcam_world_stats(struct simcam_world *w, uint64_t *traced, uint64_t *loaded);

/* What one capture saw. */
struct simcam_capture {
	double turntable_deg;           /* quantised angle whose transport was used */
	double arc_deg;                 /* arc angle used (nearest traced) */
	size_t arc_index;
	uint64_t backdrop_frame[RIG_MAX_MONITORS], backdrop_hash[RIG_MAX_MONITORS];
	double light_level[RIG_MAX_LIGHTS];
	uint64_t seed;                  /* noise seed of the capture */
};

/*
 * The frame camera `cam` sees at CLOCK_MONOTONIC t_ns: sensor DNs as floats,
 * width x height x 3 (allocated here, free with img_free). What
 * the fill callback uses; exported for tests and benchmarks.
 */
int simcam_render(struct simcam_world *w, int cam, uint64_t t_ns, double exposure_ms,
		  double gain, struct vt_image *dn, struct simcam_capture *cap, struct vt_err *err);
/*
 * The frame of an exposure open over [t_ns, t1_ns] (CLOCK_MONOTONIC): the
 * sensor integrates what the rig showed in that window, so a pattern change
 * or a lamp warming inside it shows in the frame as the time-weighted mix
 * (simbd_window; the lights' mean output). t1_ns <= t_ns: the rig at t_ns
 * (simcam_render). cap->backdrop_frame is the frame shown at the window's end.
 */
int simcam_render_window(struct simcam_world *w, int cam, uint64_t t_ns, uint64_t t1_ns,
			 double exposure_ms, double gain, struct vt_image *dn,
			 struct simcam_capture *cap, struct vt_err *err);
/* Whether the rig's backdrops or lights changed between a capture at t0_ns and t1_ns. */
bool simcam_window_changed(struct simcam_world *w, const struct simcam_capture *cap,
			   uint64_t t0_ns, uint64_t t1_ns);
/*
 * Pack DNs (W x H x 3) of a `bits`-bit sensor into pixel format pf, the
 * region (x0, y0, width, height), into out (out_size bytes). Returns the
 * bytes written, or a negative code (-VT_ERANGE: too small or bad region,
 * -ENOTSUP: format).
 */
long simcam_pack(const struct vt_image *dn, int bits, uint32_t pf, size_t x0, size_t y0,
		 size_t width, size_t height, void *out, size_t out_size);

struct simcam;

/* Start rig camera `cam` as a fake GigE camera on its rig address. */
int simcam_start(struct simcam_world *w, int cam, struct simcam **out, struct vt_err *err);
void simcam_stop(struct simcam *c);
const char *simcam_serial(const struct simcam *c);
const char *simcam_address(const struct simcam *c);
uint64_t simcam_frames(struct simcam *c);

/* Faults. GVSP packet loss ratio in [0, 1] (each packet, at random: Aravis's own dropping). */
void simcam_fault_loss(struct simcam *c, double ratio);
/* Lose every packet of the next n frames (deterministic; 0 cancels). */
void simcam_fault_drop_frames(struct simcam *c, int n);
/*
 * The camera vanishes (its sockets close, as on a power or cable loss) for
 * `seconds` of real time, then comes back in its power-up state (a client
 * must reconnect). 0 brings it back now.
 */
int simcam_fault_vanish(struct simcam *c, double seconds);
bool simcam_present(struct simcam *c);

#endif
