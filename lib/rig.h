/*
 * rig — the scanner's description: cameras, monitors, lights, turntables.
 *
 * Read from rig JSON (etc/rig-sim.json is the simulator's; calibration writes
 * the real rig's as rig.json in the spool). Frames and units as DESIGN §1:
 * lab frame, origin at the object turntable's centre on its top surface, z up,
 * millimetres, right-handed. Angles in the file are degrees.
 *
 * Camera model (OpenCV convention): camera frame x right, y down, z forward;
 * pixel (i, j) covers [i, i+1) x [j, j+1) and its centre is (i + 0.5, j + 0.5);
 * a camera-frame point (X, Y, Z) projects through Brown–Conrady distortion
 * (k1, k2, p1, p2, k3) to (fx * x_d + cx, fy * y_d + cy) with x = X/Z, y = Y/Z.
 *
 * Monitors are planes: pixel (u, v) of a monitor lies at
 * origin + u * pitch * u_axis + v * pitch * v_axis in the monitor's own frame,
 * u to the right and v down as seen by a viewer in front (DESIGN §3); they
 * emit towards that viewer, along v_axis x u_axis. A monitor "on_turntable" is
 * given at turntable angle 0 and turns with the object.
 *
 * Lights sit on the overhead arc; light i at arc angle phi is at
 * (r cos(el) cos(az + phi), r cos(el) sin(az + phi), z0 + r sin(el)), a small
 * sphere of radius_mm emitting `radiance` (RGB, monitor-white = 1).
 *
 * A calibrated rig (workers/calib_rig.h writes it) may carry an "uncertainty"
 * object in each camera, monitor and light (standard deviations of its
 * estimates, same units) and a top-level "calibration" object (what was
 * solved, residuals); rig_load accepts and ignores both: they inform, no stage
 * reads them.
 */
#ifndef VT_RIG_H
#define VT_RIG_H

#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/vecmath.h"

#define RIG_MAX_CAMERAS 16
#define RIG_MAX_LIGHTS 8
#define RIG_MAX_MONITORS 2
#define RIG_RESPONSE_SAMPLES 1024

enum rig_monitor_id { RIG_BACK = 0, RIG_BOTTOM = 1 };

/* The camera response: normalised irradiance x in [0, 1] -> normalised value y in [0, 1]. */
struct rig_response {
	char kind[16];          /* "linear", "gamma" or "table" */
	double gamma;           /* "gamma": y = x^(1/gamma) */
	double toe;             /* "gamma": y = ((x + toe)^(1/g) - toe^(1/g)) / ((1 + toe)^(1/g) - toe^(1/g)) */
	size_t n;               /* "table": samples of y at x = i/(n-1), increasing */
	double table[RIG_RESPONSE_SAMPLES];
};

/*
 * The sensor's noise model (EMVA 1288 terms), what the HDR merge weights
 * by and the exposure chooser plans with. A raw sample d (DN) is
 *   y = (d - dark_dn) / (saturation_dn - dark_dn)      normalised value, [0, 1]
 *   x = response^-1(y)                                 normalised irradiance
 *   e = x (saturation_dn - dark_dn) / (K_dn_per_e g)   electrons (g: analog gain)
 * and e ~ Poisson(mean) + N(0, read_noise_e^2), plus the DN quantisation
 * (1/12 DN^2). So K_dn_per_e is the system gain at analog gain 1 in
 * linearised DN per electron, and (saturation_dn - dark_dn) / K_dn_per_e the
 * electrons at saturation. In rig JSON each camera may carry
 *   "noise": {"K_dn_per_e": 0.20475, "read_noise_e": 4, "dark_dn": 0,
 *             "saturation_dn": 4095, "source": "emva1288"}
 * (calibration writes it from its photon-transfer measurement). Without the
 * block the camera's own sensor fields stand in, the simulator's true values:
 * K = (2^bits - 1) / full_well_e, read_noise_e, dark 0, saturation 2^bits - 1,
 * source "sensor-fields".
 */
struct rig_noise {
	double K_dn_per_e;      /* system gain at analog gain 1, DN per electron */
	double read_noise_e;    /* temporal dark noise, electrons RMS */
	double dark_dn;         /* black level (offset), DN */
	double saturation_dn;   /* the DN where the output clips, > dark_dn, <= 2^bits - 1 */
	char source[32];        /* where it came from: "emva1288", "sensor-fields", ... */
};

struct rig_camera {
	char serial[32];
	char address[64];       /* GigE address (simulator: 127.0.0.x) */
	size_t width, height;   /* pixels */
	double fx, fy, cx, cy;  /* pixels */
	double dist[5];         /* k1 k2 p1 p2 k3 */
	struct vec3 center;     /* mm, lab frame */
	struct mat3 R;          /* lab -> camera rotation: X_cam = R (X_lab - center) */
	struct rig_response response;
	int bits;               /* 8, 12 or 16 */
	double full_well_e;     /* electrons at saturation */
	double read_noise_e;    /* electrons RMS */
	double e_per_radiance_ms; /* electrons per ms per unit radiance at gain 1 */
	struct rig_noise noise; /* what fits and capture assume (above); full_well_e and
				 * read_noise_e are what scansim's sensor does */
	bool bayer;             /* BayerRG mosaic sensor */
	bool envmatte;          /* used for environment mattes (paper §5.3) */
};

struct rig_monitor {
	char name[16];          /* "back", "bottom" */
	size_t width_px, height_px;
	double pitch_mm;        /* pixel pitch */
	struct vec3 origin;     /* mm: the corner at pixel coordinate (0, 0) */
	struct vec3 u_axis, v_axis; /* unit vectors */
	bool on_turntable;
	double max_radiance;    /* radiance of a full-white pixel (monitor-white = 1) */
	double refresh_hz;      /* display refresh */
	int latency_frames;     /* refreshes between a write and the light (plasma: 2) */
};

struct rig_light {
	double elevation_deg, azimuth_deg; /* on the arc at arc angle 0 */
	double distance_mm;     /* from (0, 0, z0) */
	double radius_mm;       /* emitting sphere */
	double radiance[3];     /* RGB at full power */
	double warmup_ms;       /* lamp time to full output */
	int channel;            /* uDMX channel (1-based) */
};

struct rig_turntable {
	char protocol[16];      /* "modbus-tcp" or "modbus-rtu" */
	char host[64];          /* TCP host, or RTU device path */
	int port;               /* TCP port */
	int unit;               /* Modbus unit id */
	double max_speed_dps;   /* degrees per second */
	double accel_dps2;      /* degrees per second^2 */
	double settle_ms;       /* after reaching the target */
	double position_noise_deg; /* RMS repeatability */
};

struct rig {
	char name[64];
	size_t n_cameras;
	struct rig_camera cam[RIG_MAX_CAMERAS];
	size_t n_monitors;
	struct rig_monitor mon[RIG_MAX_MONITORS]; /* index RIG_BACK, RIG_BOTTOM */
	size_t n_lights;
	struct rig_light light[RIG_MAX_LIGHTS];
	double light_arc_z0_mm; /* height of the arc centre */
	struct rig_turntable object_tt, light_tt;
	unsigned light_vid, light_pid; /* USB ids of the light array */
};

/* Load and validate a rig file; errors name the file and the field. */
int rig_load(const char *path, struct rig *rig, struct vt_err *err);

/* Ray through continuous pixel coordinate (px, py), undistorting; lab frame, unit dir. */
void rig_camera_ray(const struct rig_camera *cam, double px, double py, struct vec3 *org,
		    struct vec3 *dir);
/* Project a lab point; false if it is behind the camera. */
bool rig_camera_project(const struct rig_camera *cam, struct vec3 p, double *px, double *py);

/*
 * Resample camera `cam` to width x height (binning / a smaller sensor mode):
 * intrinsics scale with the size, pose and distortion stay. -VT_ERANGE if
 * the aspect ratio changes by more than 3 % (1360x1036 from 640x480 is 1.6 %).
 */
int rig_camera_resize(struct rig_camera *cam, size_t width, size_t height, struct vt_err *err);

/*
 * A distortion-free pinhole of w x h pixels and vertical field fov_deg on a
 * sphere of dist_mm around the turntable target (0, 0, 70), at azimuth az_deg
 * and elevation el_deg (lab frame), looking at the target, image up towards
 * +z. The one definition of an "orbit" pose: scanrender and scansim
 * truth-render both use it, so a render and its truth share the camera.
 */
void rig_orbit_camera(double az_deg, double el_deg, double dist_mm, size_t w, size_t h,
		      double fov_deg, struct rig_camera *cam);

/* Monitor plane at turntable angle tt_deg: origin, axes (mm, lab frame). */
void rig_monitor_frame(const struct rig_monitor *m, double tt_deg, struct vec3 *origin,
		       struct vec3 *u_axis, struct vec3 *v_axis);
/* Light position at arc angle arc_deg (lab frame, mm). */
struct vec3 rig_light_position(const struct rig *rig, size_t light, double arc_deg);

/* Electrons of a normalised irradiance x = 1 at analog gain g (0 means 1), under cam->noise. */
double rig_noise_full_scale_e(const struct rig_camera *cam, double g);

/* Response curve and its inverse, both on [0, 1], monotone. */
double rig_response(const struct rig_response *r, double x);
double rig_response_inverse(const struct rig_response *r, double y);
/* The response prepared once for many samples (the HDR merge, the
 * simulated sensor): the same values as rig_response / rig_response_inverse,
 * without their per-call pow()s of constants. */
struct rig_curve {
	const struct rig_response *r;
	double g, a, b;         /* "gamma": 1/gamma, (1 + toe)^(1/g), toe^(1/g) */
};
void rig_curve_prepare(const struct rig_response *r, struct rig_curve *c);
double rig_curve_response(const struct rig_curve *c, double x);
double rig_curve_inverse(const struct rig_curve *c, double y);

#endif
