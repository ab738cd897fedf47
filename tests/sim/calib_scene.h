/*
 * calib_scene — the simulator's geometric calibration scenes (issue 15):
 * the printed ChArUco board on a wedge on the object turntable, and the
 * bottom monitor showing a ChArUco picture (the frame pin,
 * workers/calib_cameras.h). Both pictures come from calib_board_draw, the
 * OpenCV call whose board the detector looks for.
 *
 * A scene is one textured plane: picture pixel (i, j) (continuous, pixel i
 * covering [i, i+1)) lies at o + i e1 + j e2 in the turntable frame at angle 0;
 * it emits towards e2 x e1 (the viewer of the picture), and its back is felt.
 * A frame is rendered by ss x ss jittered stratified rays per camera pixel
 * (the jitter seeded by pixel and turntable angle: a regular grid shifts each
 * edge by its sub-pixel phase alike all along it; bench_calib's corner error
 * against truth, regular / jittered: 0.144 / 0.123 px RMS at ss 2, 0.074 /
 * 0.059 at ss 4) through the
 * TRUE camera (its distortion included, undistorted per pixel corner and
 * interpolated, < 1e-5 px), nearest-texel lookup (a print's or a plasma pixel's
 * value is constant over its area), then lib sensor (tests/sim/sensor.h) with
 * noise. Outside the picture and behind it: `felt` radiance.
 *
 * Workload: 6 cameras x 3 tilts x 24 steps of 640x480 at ss = 4: ~0.1 s a frame.
 */
#ifndef VT_CALIB_SCENE_H
#define VT_CALIB_SCENE_H

#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"
#include "workers/calib_board.h"

/* The printed board on its wedge, and its picture (owned: calib_scene_free). */
struct calib_scene {
	struct calib_board board; /* the print, mm */
	double wedge_deg;       /* the face's tilt from horizontal, (0, 90] */
	double face_azimuth_deg; /* where the face's normal points (turntable frame at angle 0) */
	struct vec3 center_mm;  /* the board centre at turntable angle 0; z < 0: resting on
				 * the wedge, its lower edge 10 mm above the turntable, on the axis */
	double px_per_mm;       /* picture resolution (square * px_per_mm an integer) */
	int margin_px;          /* white margin of the print */
	double white, black;    /* radiance of the print's white and black (felt: `felt`) */
	double felt;
	/* derived by calib_scene_setup */
	struct vec3 o, e1, e2;  /* picture frame, turntable frame at angle 0 */
	struct mat3 R;          /* board -> turntable rotation at angle 0 (columns: the board's x, y, z) */
	struct vec3 t;          /* board origin in the turntable frame at angle 0 */
	struct vt_image pic;    /* radiance picture, 1 channel */
	int on_turntable;       /* 1: turns with the object */
};

/* The standard board: 15 x 11 squares of 24 mm, 14 mm markers, DICT_4X4_100. */
void calib_scene_default(struct calib_scene *s);
/* Derive the pose of the print (s->board etc. set), without its picture. */
int calib_scene_pose(struct calib_scene *s, struct vt_err *err);
/* calib_scene_pose, and draw the picture. */
int calib_scene_setup(struct calib_scene *s, struct vt_err *err);
/*
 * The bottom monitor of `rig` showing the board b (square in monitor pixels),
 * centred; the scene's picture is the whole monitor. The board's corner id
 * is then at monitor pixel (*u0 + X, *v0 + Y) with (X, Y) its board
 * position (calib_board.h).
 */
int calib_scene_monitor(struct calib_scene *s, const struct rig *rig, const struct calib_board *b,
			double *u0, double *v0, struct vt_err *err);
void calib_scene_free(struct calib_scene *s);

/* Turntable-frame position (at angle 0) of board corner id of a print scene. */
struct vec3 calib_scene_corner(const struct calib_scene *s, int id);

/*
 * A camera's undistorted normalised coordinates at every pixel corner
 * ((W+1) x (H+1) x 2 floats): prepared once per camera, borrowed by renders.
 */
struct calib_lens {
	const struct rig_camera *cam; /* borrowed */
	struct vt_image xy;
};
int calib_lens_prepare(const struct rig_camera *cam, struct calib_lens *lens, struct vt_err *err);
void calib_lens_free(struct calib_lens *lens);

/*
 * Radiance frame (W x H x 3) of the scene at turntable angle tt_deg seen
 * through lens, ss x ss rays a pixel (1..16). Caller owns *out.
 */
int calib_scene_render(const struct calib_scene *s, const struct calib_lens *lens, double tt_deg,
		       int ss, int threads, struct vt_image *out, struct vt_err *err);

/*
 * The frame a camera delivers: render, expose (exposure_ms, noise seeded by
 * seed), and average the channels: DN image, 1 channel (values 0..2^bits-1).
 */
int calib_scene_capture(const struct calib_scene *s, const struct calib_lens *lens, double tt_deg,
			int ss, double exposure_ms, int noise, uint64_t seed, int threads,
			struct vt_image *dn, struct vt_err *err);

#endif
