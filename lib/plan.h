/*
 * plan — a scan plan (etc/plans/NAME.json): what the rig does at every turntable
 * position, and the one enumeration of those steps that the sequencer, the
 * journal, the spool and `scansim capture-set --plan` all share.
 *
 * The file (every count and wavelength is the plan's; unknown keys refused):
 *
 *   { "format": "vitrine-scan-plan", "version": 1, "name": "demo",
 *     "turntable": {"positions": 4, "start_deg": 0, "step_deg": 90},
 *     "exposure": {"bracket_us": [2000, 8000, 32000, 128000], "single_us": 8000,
 *                  "hdr": true, "gain_db": 0, "mode": "fixed"},
 *     "alpha": {"cameras": [0, 1, 2, 3, 4, 5], "monitor": "all", "hdr": false,
 *               "backdrops": [{"wavelength_px": 37, "direction": [1, 0], "phase": 0,
 *                              "colors": [[0, 0, 0], [1, 1, 1]]}, ...]},
 *     "envmatte": {"cameras": [0, 4, 5], "hdr": true,
 *                  "monitors": {"back": [0, 4, 5], "bottom": [4, 5]},
 *                  "black": true, "white": true,
 *                  "sweeps": [{"name": "h", "direction": [1, 0], "count": 100,
 *                              "sigma_px": 6}, ...]},
 *     "reflectance": {"cameras": [0, 1, 2, 3, 4, 5], "hdr": true,
 *                     "rotations": 11, "rotation_step_deg": 24, "lights": [0, 1, 2, 3],
 *                     "between_sweeps": false},
 *     "keep": {"raw_exposures": false},
 *     "output": {"tile_px": 64} }
 *
 * A stage may be absent (skipped). "cameras" index the rig's cameras.
 *
 * Exposure "mode": "fixed" (the default) shoots the whole bracket at every
 * HDR step. "adaptive" shoots, from the second turntable position on, the
 * subset of the bracket that workers/exposure.h chooses from the same
 * step's capture one position before (its radiance, variance and flags,
 * per camera; the step shoots the union of its cameras' choices), with
 * "target_rel_sd" (default 0.01), "floor_frac" (1) and "headroom" (2) as
 * struct expo_target; or, with "vs_fixed" > 0 (default 0: off), no pixel
 * that matters ("mask_frac" of the brightest and "mask_min" radiance,
 * default 0, 0) noisier than vs_fixed times the whole bracket leaves it
 * (1: equal error; workers/exposure.h). The first position shoots the whole
 * bracket (it is the metering). The journal records each step's subset (daemon/commit.h).
 *
 * Which monitor each envmatte camera sweeps: without "monitors", every
 * envmatte camera sweeps the "monitor" ("back", the default and the only
 * value allowed). "monitors" (then "monitor" must be absent) maps a monitor
 * name ("back", "bottom") to the envmatte cameras that sweep it; every
 * camera listed must be one of "cameras", every envmatte camera must be in
 * at least one list, a camera may be in both. The same sweeps (names,
 * directions, counts, sigma) are shown on each monitor, their offsets over
 * that monitor's size; while one monitor shows a stripe the other is black,
 * and only that monitor's cameras are triggered. The paper (§5.3) takes the
 * lower camera against the back monitor and the two upper ones against the
 * bottom monitor; in our rig the upper cameras still get about a third of
 * their light through the object from the back monitor (bench_render
 * --diag), so the paper's plan here (etc/plans/paper.json) sweeps both
 * for them: {"back": [0, 4, 5], "bottom": [4, 5]}, cameras 1-3 neither, as
 * in the paper, whose rig showed the monitors' rims through the object from
 * there; their C'' is then imputed from the cameras that swept (render.h).
 * The demo plan sweeps both monitors for every camera: it costs no rig time
 * (every camera shoots each stripe at once), only fits (envmatte: 12 mattes
 * a position instead of 5; scanfit envmatte --threads 1, glass sphere p0 at
 * 160x120, CPU median of 3 on a loaded machine: 0.85 -> 1.98 s a position)
 * and storage, and our simulated rig has no bezel. Measured (bench_render
 * --judge, 160x120, 12 positions, 11 rotations, 20 maps; --env-back all
 * --env-bottom all against {"back": [0, 4, 5], "bottom": [4, 5]}; render vs
 * ceiling, captured / novel dB): glass sphere 28.56 / 27.68 -> 29.97 /
 * 28.68, beer 28.20 / 26.88 -> 29.28 / 27.29 (foam within 10 % in 20 of 20
 * maps), wine glass 27.54 / 27.23 -> 28.56 / 27.76, mug 29.86 / 28.36 ->
 * 29.80 / 28.37; the four scenes' mean 28.54 / 27.54 -> 29.40 / 28.03 (vs
 * the truth 28.66 / 27.61 -> 29.52 / 28.09). The views the imputation served
 * gain most (glass sphere, apartment, city, bands, --judge-views: captured p6
 * c3's back part 7.76 -> 2.26 x 1e-3, the bottom part over the captured
 * views 5.63 -> 2.95). Maps that lose: the mug's captured views in sun-sky
 * -1.15 (p6 c3 28.6 -> 23.4 dB: its own back matte holds, on the mug's
 * diffuse inside, needle lobes scattered over the monitor, which pick the sun
 * out; the same defect is at p8 c4 with either plan, 18.5 dB), the beer's
 * captured views in warehouse -1.34 (p6 c3 24.3 -> 14.5 dB, its own back
 * matte's part on the liquid; cause not found), and -0.25 .. -0.29 dB the
 * beer's novel ones in dawn and sunrise and the wine glass's in studio.
 * The bottom monitor alone for every camera (back [0, 4, 5]) gains the
 * glass sphere only +0.26 / +0.04 (park -0.54 novel). `make demo` (beer,
 * 96x72, orbit at 15 deg between cameras 1 and 2) against main's: orbit
 * mean PSNR bands 15.20 -> 16.20, city 23.17 -> 23.77, sunset 25.14 ->
 * 26.67 dB; 7992 captures against 5436; 675 s at a load of 6-12 against
 * 192 s, scaled by the calibration's time (326 s against 97 s, which the
 * plan does not change) about 201 s: the scan 239 s against 66 s (+8 %). An earlier quick judge (80x60, 4
 * positions, back monitor only, before the exit points and the carry) gave
 * +0.37 / +0.16 over the four scenes, with the mug's sun-sky -5.4 dB.
 * A plan may list more where its rig's bezel does not show; where it
 * shows, only the clean cameras. Either way a lobe cut by the monitor's
 * edge is trusted only for its part on the monitor (render.h;
 * workers/em_format.h em_lobe_share_on; envmatte.json "edge_lobes" counts
 * such lobes per viewpoint). The black (and white) image is
 * shot on every envmatte camera; white is shown on the back monitor only
 * (the fit does not use it).
 *
 * Per turntable position the steps run in the order of DESIGN §1:
 *   move (rotate, settle) → alpha: one step per backdrop, the sinusoid on the
 *   stage's monitor(s), every alpha camera triggered together →
 *   envmatte: black, white (if asked), then each sweep's `count` stripe
 *   positions on the back monitor (its cameras), then the same on the bottom
 *   monitor (its cameras) → reflectance: monitors black, for each arc
 *   rotation (ascending at even positions, descending at odd ones, so the arc
 *   never rewinds) each light in turn.
 * With reflectance "between_sweeps": true (and sweeps and more than one
 * rotation) the light rotations are shot between the sweeps instead, so that
 * the arc turns while the monitors sweep (every lamp is off then):
 *   alpha → black, white → rotation 0's lights → sweep chunk 0 → rotation 1's
 *   lights → ... → chunk R-2 → rotation R-1's lights,
 * the sweeps (in the order above) cut into R - 1 consecutive chunks of
 * floor((c + 1) n / (R - 1)) - floor(c n / (R - 1)) steps (n sweep steps).
 * The sequencer starts the arc's turn to the next rotation at the chunk's
 * first step (daemon/seq_rig.c). Only the order changes: names, patterns
 * and captures are the same.
 *
 * Sweep geometry: direction d is the Gaussian's axis (unit, monitor pixels;
 * [1, 0] is a vertical stripe moving left to right, "horizontal" sweep). The
 * stripe centres are `count` offsets spread evenly over the range of x·d on
 * the monitor [lo, hi] (x over the corners (0,0),(W,0),(0,H),(W,H)):
 *   offset_i = lo + (i + 0.5) * (hi - lo) / count.
 * Arc rotation r is at r * rotation_step_deg.
 *
 * File names per viewpoint folder captures/p<pos>/c<cam>/ (DESIGN §3):
 *   backdrop-<k>.exr (reference backdrop-<k>-ref.exr), black.exr, white.exr,
 *   sweep-<name>-<iii>.exr (back monitor), bottom-sweep-<name>-<iii>.exr
 *   (bottom monitor; captures.json "monitor": "bottom"), light-<rr>-<l>.exr,
 *   and raw exposures (if kept)
 *   as <stem>.e<j>.exr. Stage "hdr": false shoots only single_us; true shoots
 *   the whole bracket and merges it (HDR is only off globally when
 *   exposure.hdr is false).
 *
 * Workload: the paper's plan is 72 positions × (3 + 300 + 300 + 44) steps; the
 * enumeration is O(1) per step and allocation-free after plan_load().
 */
#ifndef VT_PLAN_H
#define VT_PLAN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <jansson.h>

#include "lib/capture_set.h"
#include "lib/error.h"
#include "lib/pattern.h"

#define PLAN_MAX_POSITIONS 3600
#define PLAN_MAX_CAMERAS 16
#define PLAN_MAX_BACKDROPS 8
#define PLAN_MAX_SWEEPS 8
#define PLAN_MAX_SWEEP_COUNT 10000
#define PLAN_MAX_BRACKET 8
#define PLAN_MAX_LIGHTS 8
#define PLAN_MAX_ROTATIONS 360

enum plan_stage { PLAN_ALPHA = 0, PLAN_ENVMATTE = 1, PLAN_REFLECTANCE = 2, PLAN_N_STAGES };

struct plan_backdrop {
	double wavelength_px;   /* > 0 */
	double dir[2];          /* unit */
	double phase;           /* radians */
	double c0[3], c1[3];    /* linear, [0, 1] */
};

struct plan_sweep {
	char name[16];          /* file-name tag: "h", "v", "d" */
	double dir[2];          /* unit */
	size_t count;           /* stripe positions, 1..PLAN_MAX_SWEEP_COUNT */
	double sigma_px;        /* > 0 */
};

struct plan_stage_cfg {
	bool enabled;
	size_t n_cameras;
	int camera[PLAN_MAX_CAMERAS]; /* rig camera indices */
	bool hdr;               /* shoot and merge the bracket */
};

struct plan {
	char name[64];
	size_t positions;       /* turntable positions, 1..PLAN_MAX_POSITIONS */
	double start_deg, step_deg;
	size_t n_bracket;
	double bracket_us[PLAN_MAX_BRACKET]; /* exposure times, ascending, µs */
	double single_us;       /* exposure when a stage is not HDR, µs */
	bool hdr;               /* global switch */
	double gain_db;
	bool adaptive;          /* exposure.mode "adaptive" (workers/exposure.h) */
	double target_rel_sd, floor_frac, headroom; /* its target */
	double vs_fixed, mask_frac, mask_min; /* or: no pixel noisier than the fixed bracket's */

	struct plan_stage_cfg stage[PLAN_N_STAGES];
	int alpha_monitor;      /* RIG_BACK, RIG_BOTTOM or CS_MONITOR_ALL */
	size_t n_backdrops;
	struct plan_backdrop backdrop[PLAN_MAX_BACKDROPS];
	bool env_black, env_white;
	/* envmatte cameras per monitor (subsets of stage[PLAN_ENVMATTE]), index RIG_BACK, RIG_BOTTOM */
	size_t n_env_cameras[2];
	int env_camera[2][PLAN_MAX_CAMERAS];
	size_t n_sweeps;
	struct plan_sweep sweep[PLAN_MAX_SWEEPS];
	size_t rotations;       /* light arc rotations */
	double rotation_step_deg;
	size_t n_lights;
	int light[PLAN_MAX_LIGHTS]; /* rig light indices */
	bool between_sweeps;    /* the rotations between sweep chunks (above) */
	bool keep_raw;
	size_t tile_px;         /* EXR tile size, 16..1024 */

	size_t steps_per_position; /* derived: every step after the move */
};

/* One step: a rig state in which the stage's cameras are all triggered. */
struct plan_step {
	size_t pos;             /* turntable position index */
	size_t k;               /* index within the position, 0..steps_per_position-1 */
	uint64_t id;            /* pos * steps_per_position + k: the journal's key */
	enum plan_stage stage;
	double turntable_deg;
	struct pattern back, bottom; /* what each monitor shows */
	int light;              /* rig light index lit, or -1 (all off) */
	double arc_deg;         /* light arc rotation */
	size_t rotation;        /* arc rotation index (reflectance) */
	bool hdr;               /* whole bracket, else single_us */
	uint32_t exp_mask;      /* set by the sequencer: the bracket entries shot
				 * (bit i: bracket_us[i]); 0 = all of them */
	char stem[48];          /* file name without ".exr": "sweep-h-007" */
	struct cs_image image;  /* the captures.json entry (file, kind, pattern, ...) */
	size_t n_cameras;       /* the cameras triggered at this step: the stage's, or */
	int camera[PLAN_MAX_CAMERAS]; /* for a sweep, those of its monitor (rig indices) */
};

/* Load and validate a plan file; errors name the file and field. */
int plan_load(const char *path, struct plan *plan, struct vt_err *err);
/* Same from a parsed document (borrowed); `where` names it in errors. */
int plan_parse(json_t *doc, const char *where, struct plan *plan, struct vt_err *err);

/* Total steps (positions × steps_per_position). */
uint64_t plan_total_steps(const struct plan *plan);
/* Images the whole scan writes (HDR captures, one per camera per step). */
uint64_t plan_total_images(const struct plan *plan);
/* Exposures actually shot (brackets counted). */
uint64_t plan_total_exposures(const struct plan *plan);

/*
 * Step `id` of the plan for monitors of back_w × back_h and bottom_w ×
 * bottom_h pixels (sweep offsets depend on them). -VT_ERANGE if id is past the end.
 */
int plan_step(const struct plan *plan, uint64_t id, size_t back_w, size_t back_h,
	      size_t bottom_w, size_t bottom_h, struct plan_step *step);

/* Offset of stripe i of sweep s on a W × H monitor (formula above). */
double plan_sweep_offset(const struct plan_sweep *s, size_t i, double width, double height);

/* Whether rig camera `cam` is triggered at the step (step->camera). */
bool plan_step_has_camera(const struct plan *plan, const struct plan_step *step, int cam);

/* Stage name: "alpha", "envmatte", "reflectance". */
const char *plan_stage_name(enum plan_stage s);

#endif
