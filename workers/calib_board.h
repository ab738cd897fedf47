/*
 * calib_board — the ChArUco calibration target: its geometry, its picture, its
 * detection, and the per-camera initial calibration (OpenCV aruco + calib3d,
 * behind this C interface; DESIGN §5).
 *
 * One board definition serves the printed board on the wedge and the pattern
 * the bottom monitor shows to pin the frame (workers/calib_cameras.h): the
 * simulator draws both with calib_board_draw, which is the very OpenCV call
 * (cv::aruco::CharucoBoard::draw) whose board the detector searches for.
 *
 * Board frame (OpenCV's): x along the squares_x direction, y along squares_y,
 * z = x cross y, so z points INTO the printed face (the viewer sees it along
 * +z); unit = `square` per square (mm for a print, monitor pixels for a
 * monitor). Chessboard corner `id` (0 .. (sx-1)(sy-1)-1, OpenCV's numbering)
 * is at ((id % (sx-1) + 1) * square, (id / (sx-1) + 1) * square). The drawn
 * image maps board (X, Y) to image (margin + X * px_per_unit,
 * margin + Y * px_per_unit) in the rig's pixel convention (pixel i covers
 * [i, i+1)); tests/unit/test_calib_board.c checks this by detecting the
 * drawn image.
 *
 * squares_y must be odd: OpenCV 4.6 changed the layout of boards with an even
 * number of rows, so a board drawn by one version would not be found by another.
 *
 * Pixel coordinates in and out are the rig's (lib/rig.h: pixel centres at
 * i + 0.5); OpenCV's (centres at i) are converted here and nowhere else.
 * Workload: up to ~500 images of 640x480 .. 1360x1036 per calibration.
 */
#ifndef VT_CALIB_BOARD_H
#define VT_CALIB_BOARD_H

#include <stddef.h>

#include "lib/error.h"
#include "lib/image.h"

#ifdef __cplusplus
extern "C" {
#endif

#define CALIB_BOARD_MAX_CORNERS 1024
#define CALIB_BOARD_SMOOTH_REL 0.05 /* Gaussian sigma before sub-pixel refinement, of the local square size */

struct calib_board {
	int squares_x, squares_y; /* squares per row and per column; squares_y odd, 3..41 */
	double square;          /* side of a square, board unit (mm or monitor pixels) */
	double marker;          /* side of a marker, board unit, < square */
	int dictionary;         /* OpenCV predefined dictionary id (cv::aruco::DICT_*) */
};

/* Corners of one image: ids and rig-convention pixel positions. */
struct calib_corners {
	size_t n;
	int id[CALIB_BOARD_MAX_CORNERS];
	double px[CALIB_BOARD_MAX_CORNERS], py[CALIB_BOARD_MAX_CORNERS];
	size_t n_markers;       /* ArUco markers found */
};

/* 0, or -VT_ECONFIG naming the field (even rows, marker >= square, unknown dictionary...). */
int calib_board_check(const struct calib_board *b, struct vt_err *err);
size_t calib_board_n_corners(const struct calib_board *b);
/* Board-frame position of corner id (see the file comment). */
void calib_board_corner(const struct calib_board *b, int id, double *x, double *y);

/*
 * The board's picture, 1 channel, 0 black .. 1 white, of
 * (squares_x * square * px_per_unit + 2 margin) x (... squares_y ...) pixels;
 * square * px_per_unit must be an integer so that square edges fall on pixel
 * edges. Caller owns *out (img_free).
 */
int calib_board_draw(const struct calib_board *b, double px_per_unit, int margin_px,
		     struct vt_image *out, struct vt_err *err);

/*
 * Detect the board's corners in a 1-channel image of values in [0, white]
 * (e.g. DN and 2^bits - 1): ArUco markers on an 8-bit copy, corners
 * interpolated from them and checked against one board-to-image homography
 * (RANSAC; a wrong id is a square off), then each corner refined to sub-pixel on the float
 * image smoothed by CALIB_BOARD_SMOOTH_REL of the local square size (the
 * distance to the nearest other corner; sigma 0.7..2.5 px) (cv::cornerSubPix,
 * half-window win_px, 0 = automatic: 0.15 of the local square size, 3..8). A corner whose refinement wanders more than a quarter of its
 * window, or whose window leaves the image, is dropped. Finding nothing is not
 * an error (out->n = 0). Errors: -VT_ERANGE for a bad image, -VT_ELIBRARY for
 * an OpenCV exception (its message in err).
 */
int calib_board_detect(const struct calib_board *b, const struct vt_image *img, double white,
		       int win_px, struct calib_corners *out, struct vt_err *err);

/* One camera's initial calibration from its views of the board (cv::calibrateCamera). */
struct calib_init_view {
	const struct calib_corners *c; /* borrowed */
	double rvec[3], tvec[3]; /* out: board -> camera (angle-axis rad, board units) */
};
struct calib_init {
	double fx, fy, cx, cy;  /* in: a nominal guess; out: the estimate (pixels, rig convention) */
	double dist[5];         /* out: k1 k2 p1 p2 k3 (k3 held at 0, see calib_board.cpp) */
	double rms_px;          /* out: OpenCV's reprojection RMS */
};

/*
 * Initialise one camera of width x height from n views (each with >= 6
 * corners). Refuses, with -VT_ENUMERIC and the reason, fewer than 3 views or
 * views whose board planes are all parallel (the focal length is then not
 * observable: Zhang's degenerate case). The views' poses are written back.
 */
int calib_board_init_camera(const struct calib_board *b, struct calib_init_view *views, size_t n,
			    size_t width, size_t height, struct calib_init *ci,
			    struct vt_err *err);

/* Angle between the board normals of two poses (degrees): used by the degeneracy check. */
double calib_board_normal_angle_deg(const double rvec_a[3], const double rvec_b[3]);

#ifdef __cplusplus
}
#endif

#endif
