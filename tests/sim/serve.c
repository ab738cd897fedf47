#include "tests/sim/serve.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <pthread.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "lib/atomic_file.h"
#include "lib/cliarg.h"
#include "lib/json_util.h"
#include "lib/log.h"
#include "lib/plan.h"
#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/calib_scene.h"
#include "tests/sim/scene.h"
#include "tests/sim/sim_backdrop.h"
#include "tests/sim/sim_calib.h"
#include "tests/sim/sim_camera.h"
#include "tests/sim/sim_faults.h"
#include "tests/sim/sim_lights.h"
#include "tests/sim/sim_turntable.h"
#include "tests/sim/transport.h"
#include "tests/sim/simopts.h"

struct serve_args {
	struct sim_common w;    /* the world and how to trace it (tests/sim/simopts.h) */
	const char *faults, *ready, *plan, *shm_prefix, *control;
	const char *arcs, *rtu;
	double time_scale, quantum;
	bool noise, precompute, no_usb;
};

struct serve {
	struct serve_args a;
	struct rig rig;
	struct scene *scene;
	uint64_t world_id;              /* the cameras' world (the ball scenes' cache ids) */
	struct simtt *tt[2];            /* object, lights */
	struct simbd *bd[RIG_MAX_MONITORS];
	struct simlight *lights;
	struct simcam_world *world;
	struct simcam *cam[RIG_MAX_CAMERAS];
	struct simfault *faults;
	char shm_prefix[96], control[108];
	bool ready_written;
};

static void usage(FILE *f)
{
	fputs("usage: scansim serve --scene NAME|FILE|none [options]\n"
	      "  --scene none        an empty turntable (object-free transports: calibration)\n"
	      "  --rig FILE          rig (etc/rig-sim.json)\n"
	      "  --time-scale F      motion, settle, warm-up, latency and exposure times x F (1)\n"
	      "  --faults FILE       fault schedule (tests/sim/sim_faults.h)\n"
	      "  --ready-file PATH   endpoints as JSON once everything listens\n"
	      "  --size WxH          resample every camera (tests: 64x48)\n"
	      "  --spp N --spp-edge N --seed N --threads N   tracing (as scansim render)\n"
	      "  --cache DIR         transport cache (.cache/transport)\n"
	      "  --plan FILE         light arc angles from the plan; with --precompute, trace\n"
	      "                      every position of the plan before becoming ready\n"
	      "  --arcs A,B,...      light arc angles traced (default: the plan's, else 0)\n"
	      "  --angle-quantum D   turntable angles are rendered rounded to D degrees (0.1)\n"
	      "  --no-noise          sensor noise off\n"
	      "  --shm-prefix P      backdrop segments P-back, P-bottom (/vitrine-sim<pid>)\n"
	      "  --control PATH      control socket ($TMPDIR/scansim-<pid>.sock)\n"
	      "  --rtu object|lights serve that turntable as Modbus RTU on a pseudo-terminal\n"
	      "  --no-usb            no light array (and no umockdev preload)\n",
	      f);
}

enum {
	O_SCALE = 1000, O_FAULTS, O_READY, O_PLAN, O_ARCS, O_QUANTUM, O_NO_NOISE, O_NOISE, O_SHM,
	O_CONTROL, O_RTU, O_NO_USB, O_PRECOMPUTE, O_HELP
};

/* --arcs A,B,...: up to SIMCAM_MAX_ARC angles, each a finite number of degrees. */
static int parse_arcs(const char *s, double *arc, size_t *n, struct vt_err *err)
{
	const char *all = s;

	*n = 0;
	while (*s) {
		const char *c = strchr(s, ',');
		size_t len = c ? (size_t)(c - s) : strlen(s);
		char one[64];
		int rc;
		if (*n >= SIMCAM_MAX_ARC)
			return vt_errf(err, -VT_EUSAGE, "--arcs: at most %d angles", SIMCAM_MAX_ARC);
		if (len >= sizeof(one))
			return vt_errf(err, -VT_EUSAGE, "--arcs: angle %zu is too long", *n + 1);
		snprintf(one, sizeof(one), "%.*s", (int)len, s);
		if ((rc = cliarg_double("--arcs", one, -3600, 3600, &arc[(*n)++], NULL)))
			return vt_errf(err, rc, "--arcs %s: angle %zu is not a number in [-3600, 3600]",
				       all, *n);
		s = c ? c + 1 : s + len;
		if (c && !*s)
			return vt_errf(err, -VT_EUSAGE, "--arcs: ends with ','");
	}
	return *n ? 0 : vt_errf(err, -VT_EUSAGE, "--arcs: empty");
}

static int parse_args(int argc, char **argv, struct serve_args *a, struct vt_err *err)
{
	static const struct option opts[] = {
		{ "time-scale", required_argument, 0, O_SCALE },
		{ "faults", required_argument, 0, O_FAULTS },
		{ "ready-file", required_argument, 0, O_READY },
		{ "plan", required_argument, 0, O_PLAN },
		{ "arcs", required_argument, 0, O_ARCS },
		{ "angle-quantum", required_argument, 0, O_QUANTUM },
		{ "no-noise", no_argument, 0, O_NO_NOISE },
		{ "noise", no_argument, 0, O_NOISE },
		{ "shm-prefix", required_argument, 0, O_SHM },
		{ "control", required_argument, 0, O_CONTROL },
		{ "rtu", required_argument, 0, O_RTU },
		{ "no-usb", no_argument, 0, O_NO_USB },
		{ "precompute", no_argument, 0, O_PRECOMPUTE },
		{ "help", no_argument, 0, O_HELP },
		SIMOPT_LONG_OPTIONS,
		{ 0, 0, 0, 0 },
	};
	int c, rc = 0;

	memset(a, 0, sizeof(*a));
	simopt_defaults(&a->w, ".cache/transport");
	a->time_scale = 1;
	a->noise = true;
	a->quantum = 0.1;
	optind = 1;
	while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
		const char *o = c >= O_SCALE && c < O_HELP ? opts[c - O_SCALE].name : "";
		char opt[40];
		if (simopt_parse(c, optarg, &a->w, &rc, err)) {
			if (rc)
				return rc;
			continue;
		}
		snprintf(opt, sizeof(opt), "--%s", o);
		switch (c) {
		case O_SCALE: rc = cliarg_double(opt, optarg, 1e-6, 1e3, &a->time_scale, err); break;
		case O_FAULTS: a->faults = optarg; break;
		case O_READY: a->ready = optarg; break;
		case O_PLAN: a->plan = optarg; break;
		case O_ARCS: a->arcs = optarg; break;
		case O_QUANTUM: rc = cliarg_double(opt, optarg, 1e-6, 10, &a->quantum, err); break;
		case O_NO_NOISE: a->noise = false; break;
		case O_NOISE: a->noise = true; break;
		case O_SHM: a->shm_prefix = optarg; break;
		case O_CONTROL: a->control = optarg; break;
		case O_RTU:
			if (strcmp(optarg, "object") && strcmp(optarg, "lights"))
				return vt_errf(err, -VT_EUSAGE, "--rtu %s: object or lights", optarg);
			a->rtu = optarg;
			break;
		case O_NO_USB: a->no_usb = true; break;
		case O_PRECOMPUTE: a->precompute = true; break;
		case O_HELP: usage(stdout); exit(0);
		default: usage(stderr); return -VT_EUSAGE;
		}
		if (rc)
			return rc;
	}
	if (optind < argc)
		return vt_errf(err, -VT_EUSAGE, "unexpected argument \"%s\"", argv[optind]);
	if (!a->w.scene_arg)
		return vt_errf(err, -VT_EUSAGE, "serve needs --scene");
	if (a->arcs) {
		double arc[SIMCAM_MAX_ARC];
		size_t n;
		if ((rc = parse_arcs(a->arcs, arc, &n, err)))
			return rc;
	}
	simopt_finish(&a->w); /* --scene none: scene_path "", the empty turntable */
	return 0;
}

/* The full command line of this process, for re-executing it under the preload. */
static char **own_argv(void)
{
	static char buf[16384];
	static char *argv[256];
	int fd = open("/proc/self/cmdline", O_RDONLY | O_CLOEXEC);
	ssize_t n = fd >= 0 ? read(fd, buf, sizeof(buf) - 1) : -1;
	if (fd >= 0)
		close(fd);
	if (n <= 0)
		return NULL;
	buf[n] = 0;
	int k = 0;
	for (ssize_t i = 0; i < n && k < 255; i += (ssize_t)strlen(buf + i) + 1)
		argv[k++] = buf + i;
	argv[k] = NULL;
	return argv;
}

/*
 * Segments of an earlier simulator that was killed (SIGKILL leaves them):
 * /dev/shm/vitrine-sim<pid>-* whose pid is gone are removed.
 */
static void remove_stale_segments(void)
{
	DIR *d = opendir("/dev/shm");
	struct dirent *e;

	if (!d)
		return;
	while ((e = readdir(d))) {
		int pid, n = 0;
		if (sscanf(e->d_name, "vitrine-sim%d-%n", &pid, &n) != 1 || n == 0 || pid <= 0)
			continue;
		if (kill(pid, 0) == 0 || errno != ESRCH)
			continue;
		char name[300];
		snprintf(name, sizeof(name), "/%s", e->d_name);
		if (shm_unlink(name) == 0)
			vt_info("serve", "removed %s, left by a simulator that is gone", name);
	}
	closedir(d);
}

static void hook_prefetch(void *ctx, double angle_deg)
{
	simcam_prefetch(ctx, angle_deg);
}

static json_t *ready_json(struct serve *sv)
{
	json_t *o = json_pack("{s:i,s:f}", "pid", (int)getpid(), "time_scale", sv->a.time_scale);
	json_t *cams = json_array();
	for (size_t i = 0; i < sv->rig.n_cameras; i++)
		json_array_append_new(cams, json_pack("{s:s,s:s,s:i,s:i}", "serial",
			sv->rig.cam[i].serial, "address", sv->rig.cam[i].address, "width",
			(int)sv->rig.cam[i].width, "height", (int)sv->rig.cam[i].height));
	json_object_set_new(o, "cameras", cams);
	json_t *tts = json_object();
	for (int i = 0; i < 2; i++)
		if (sv->tt[i])
			json_object_set_new(tts, i ? "lights" : "object",
					    json_string(simtt_endpoint(sv->tt[i])));
	json_object_set_new(o, "turntables", tts);
	if (sv->lights) {
		char node[64], env[1024], id[8];
		const char *dir = simlight_testbed_dir(sv->lights);
		snprintf(env, sizeof(env), "LD_PRELOAD=libumockdev-preload.so.0 UMOCKDEV_DIR=%s", dir);
		json_t *la = json_pack("{s:s,s:s,s:s}", "umockdev_dir", dir, "devnode",
				       simlight_devnode(sv->lights, node, sizeof(node)), "env", env);
		snprintf(id, sizeof(id), "%04x", sv->rig.light_vid ? sv->rig.light_vid : 0x16c0);
		json_object_set_new(la, "vid", json_string(id));
		snprintf(id, sizeof(id), "%04x", sv->rig.light_pid ? sv->rig.light_pid : 0x05dc);
		json_object_set_new(la, "pid", json_string(id));
		json_object_set_new(o, "light_array", la);
	}
	json_t *bds = json_array();
	for (size_t m = 0; m < sv->rig.n_monitors; m++)
		if (sv->bd[m])
			json_array_append_new(bds, json_pack("{s:s,s:s,s:i,s:i,s:I}", "monitor",
				sv->rig.mon[m].name, "shm", simbd_name(sv->bd[m]), "width",
				(int)sv->rig.mon[m].width_px, "height", (int)sv->rig.mon[m].height_px,
				"latency_ns", (json_int_t)simbd_latency_ns(sv->bd[m])));
	json_object_set_new(o, "backdrops", bds);
	if (sv->control[0])
		json_object_set_new(o, "control", json_string(sv->control));
	return o;
}

static void stop_all(struct serve *sv)
{
	simfault_stop(sv->faults);
	sv->faults = NULL;
	for (size_t i = 0; i < RIG_MAX_CAMERAS; i++) {
		simcam_stop(sv->cam[i]);
		sv->cam[i] = NULL;
	}
	for (int i = 0; i < 2; i++)
		if (sv->tt[i])
			simtt_set_move_hook(sv->tt[i], NULL, NULL);
	simcam_world_free(sv->world);
	sv->world = NULL;
	simlight_stop(sv->lights);
	sv->lights = NULL;
	for (int m = 0; m < RIG_MAX_MONITORS; m++) {
		simbd_destroy(sv->bd[m]);
		sv->bd[m] = NULL;
	}
	for (int i = 0; i < 2; i++) {
		simtt_stop(sv->tt[i]);
		sv->tt[i] = NULL;
	}
	scene_free(sv->scene);
	sv->scene = NULL;
	if (sv->ready_written)
		unlink(sv->a.ready);
}

/*
 * {"cmd": "scene", "scene": S, ...}: what the operator of a calibration plan
 * just did (the simulated operator, `scansim operator`, sends it):
 *   "board", "tilt_deg": T [, "ss": N] [, "board": {squares_x, squares_y,
 *        square_mm, marker_mm, dictionary}]  the printed ChArUco board on the
 *        wedge at tilt T (tests/sim/calib_scene.h; default its standard board), rendered
 *        through the true rig at N x N rays a pixel (4)
 *   "ball", "center_mm": [x, y, z], "radius_mm": R  the mirror ball (reflectance
 *        0.9, as `scansim calib-set` shoots it) at that place, traced as transports
 *        (the lights' highlights at every served arc angle; cached by place and rig)
 *   "empty"  board and wedge (or the ball) removed: the transports again (the scene
 *        serve was started with; --scene none for a calibration)
 */
static int serve_ball(struct serve *sv, const json_t *req, struct vt_err *err)
{
	double c[3], r;
	struct scene *sc = NULL;
	char name[64];
	int rc;

	if ((rc = vtj_vec(req, "center_mm", 3, -2000, 2000, c, "scene ball", err)) ||
	    (rc = vtj_num(req, "radius_mm", 1, 500, &r, "scene ball", err)) ||
	    (rc = simcal_ball_scene(v3(c[0], c[1], c[2]), r, 0.9, &sc, err)))
		return rc;
	/* the cache's world: the rig's (serve's world id) and the ball's place and size */
	uint64_t id = rng_hash(sv->world_id, 0xba11);
	for (int i = 0; i < 3; i++)
		id = rng_hash(id, (uint64_t)llround(c[i] * 1000));
	id = rng_hash(id, (uint64_t)llround(r * 1000));
	snprintf(name, sizeof(name), "ball:%.6g:%.6g:%.6g:%.6g", c[0], c[1], c[2], r);
	if ((rc = simcam_world_set_scene(sv->world, NULL, NULL, 0, err)))
		return rc;
	return simcam_world_set_transport_scene(sv->world, sc, id, name, err);
}

static int serve_scene(void *ctx, const json_t *req, struct vt_err *err)
{
	struct serve *sv = ctx;
	const char *what = json_string_value(json_object_get(req, "scene"));
	const json_t *jt = json_object_get(req, "tilt_deg"), *jss = json_object_get(req, "ss");
	struct calib_scene *cs;
	char name[64];
	int ss = 4, rc;

	if (!what)
		return vt_errf(err, -VT_EUSAGE, "scene: no \"scene\" (\"board\", \"ball\" or \"empty\")");
	if (!strcmp(what, "empty"))
		return (rc = simcam_world_set_scene(sv->world, NULL, NULL, 0, err))
			       ? rc
			       : simcam_world_set_transport_scene(sv->world, NULL, 0, NULL, err);
	if (!strcmp(what, "ball"))
		return serve_ball(sv, req, err);
	if (strcmp(what, "board"))
		return vt_errf(err, -VT_EUSAGE, "scene \"%.40s\": not \"board\", \"ball\" or \"empty\"", what);
	if (!json_is_number(jt) || !(json_number_value(jt) > 0) || json_number_value(jt) > 90)
		return vt_errf(err, -VT_ERANGE, "scene board: \"tilt_deg\" must be a number in (0, 90]");
	if (jss && (!json_is_integer(jss) || json_integer_value(jss) < 1 ||
		    json_integer_value(jss) > 16))
		return vt_errf(err, -VT_ERANGE, "scene board: \"ss\" must be an integer in 1..16");
	if (jss)
		ss = (int)json_integer_value(jss);
	if (!(cs = calloc(1, sizeof(*cs))))
		return vt_errf(err, -ENOMEM, "scene: out of memory");
	calib_scene_default(cs);
	cs->wedge_deg = json_number_value(jt);
	const json_t *jb = json_object_get(req, "board");
	if (jb) { /* the print the plan names (default: calib_scene_default's) */
		double sq, mk;
		long sx, sy, d;
		if ((rc = vtj_int(jb, "squares_x", 3, 41, &sx, "scene board.board", err)) ||
		    (rc = vtj_int(jb, "squares_y", 3, 41, &sy, "scene board.board", err)) ||
		    (rc = vtj_num(jb, "square_mm", 1, 1000, &sq, "scene board.board", err)) ||
		    (rc = vtj_num(jb, "marker_mm", 0.5, 1000, &mk, "scene board.board", err)) ||
		    (rc = vtj_int(jb, "dictionary", 0, 20, &d, "scene board.board", err))) {
			free(cs);
			return rc;
		}
		cs->board = (struct calib_board){ (int)sx, (int)sy, sq, mk, (int)d };
		if ((rc = calib_board_check(&cs->board, err))) {
			free(cs);
			return rc;
		}
	}
	if ((rc = calib_scene_setup(cs, err))) {
		calib_scene_free(cs);
		free(cs);
		return rc;
	}
	snprintf(name, sizeof(name), "board-tilt-%.17g", cs->wedge_deg);
	if ((rc = simcam_world_set_scene(sv->world, cs, name, ss, err))) {
		calib_scene_free(cs);
		free(cs);
	}
	return rc;
}

static int start_all(struct serve *sv, struct vt_err *err)
{
	struct serve_args *a = &sv->a;
	struct plan plan;
	bool have_plan = false;
	int rc;

	if ((rc = rig_load(a->w.rig_path, &sv->rig, err)))
		return rc;
	for (size_t i = 0; a->w.width && i < sv->rig.n_cameras; i++)
		if ((rc = rig_camera_resize(&sv->rig.cam[i], a->w.width, a->w.height, err)))
			return rc;
	if (a->w.scene_path[0] && (rc = scene_load(a->w.scene_path, &sv->scene, err)))
		return rc;
	if (a->plan) {
		if ((rc = plan_load(a->plan, &plan, err)))
			return rc;
		have_plan = true;
	}

	/* turntables */
	const struct rig_turntable *rt[2] = { &sv->rig.object_tt, &sv->rig.light_tt };
	static const char *const names[2] = { "object", "lights" };
	for (int i = 0; i < 2; i++) {
		struct simtt_opts o = { .name = names[i], .rig = *rt[i], .time_scale = a->time_scale,
					.seed = rng_hash(a->w.seed, (uint64_t)i), .powerup_deg = -1 };
		o.rtu_pty = (a->rtu && !strcmp(a->rtu, names[i])) ||
			    !strcmp(rt[i]->protocol, "modbus-rtu");
		if ((rc = simtt_start(&o, &sv->tt[i], err)))
			return rc;
	}

	/* backdrops */
	if (!a->shm_prefix)
		remove_stale_segments();
	if (a->shm_prefix)
		snprintf(sv->shm_prefix, sizeof(sv->shm_prefix), "%s", a->shm_prefix);
	else
		snprintf(sv->shm_prefix, sizeof(sv->shm_prefix), "/vitrine-sim%d", (int)getpid());
	for (size_t m = 0; m < sv->rig.n_monitors; m++) {
		char name[128];
		snprintf(name, sizeof(name), "%s-%s", sv->shm_prefix, sv->rig.mon[m].name);
		if ((rc = simbd_create(name, &sv->rig.mon[m], a->time_scale, &sv->bd[m], err)))
			return rc;
	}

	/* light array */
	if (!a->no_usb && (rc = simlight_start(&sv->rig, a->time_scale, &sv->lights, err)))
		return rc;

	/* cameras */
	struct simcam_world_opts wo = { .rig = &sv->rig, .scene = sv->scene,
					.empty = !a->w.scene_path[0], .cache_dir = a->w.cache,
					.spp = a->w.spp, .spp_edge = a->w.spp_edge,
					.trace_seed = a->w.seed, .threads = a->w.threads,
					.angle_quantum_deg = a->quantum, .noise = a->noise,
					.noise_seed = a->w.seed, .time_scale = a->time_scale,
					.object_tt = sv->tt[0], .light_tt = sv->tt[1],
					.lights = sv->lights };
	for (size_t m = 0; m < RIG_MAX_MONITORS; m++)
		wo.backdrop[m] = sv->bd[m];
	uint64_t h = 0x76697472696e65ull; /* the world id, as scansim render computes it */
	if ((rc = tr_hash_file(a->w.rig_path, &h, err)) ||
	    (a->w.scene_path[0] && (rc = tr_hash_file(a->w.scene_path, &h, err))))
		return rc;
	wo.world_id = h;
	sv->world_id = h;
	if (a->arcs) {
		if ((rc = parse_arcs(a->arcs, wo.arc_deg, &wo.n_arc, err)))
			return rc;
	} else if (have_plan && plan.rotations > 0) {
		wo.n_arc = plan.rotations < SIMCAM_MAX_ARC ? plan.rotations : SIMCAM_MAX_ARC;
		for (size_t r = 0; r < wo.n_arc; r++)
			wo.arc_deg[r] = (double)r * plan.rotation_step_deg;
	} else {
		wo.n_arc = 1;
		wo.arc_deg[0] = 0;
	}
	if ((rc = simcam_world_new(&wo, &sv->world, err)))
		return rc;
	simtt_set_move_hook(sv->tt[0], hook_prefetch, sv->world);
	if (a->precompute && have_plan) {
		double *ang = calloc(plan.positions, sizeof(double));
		if (!ang)
			return vt_errf(err, -ENOMEM, "serve: out of memory");
		for (size_t p = 0; p < plan.positions; p++)
			ang[p] = plan.start_deg + (double)p * plan.step_deg;
		vt_info("serve", "precomputing %zu positions x %zu cameras", plan.positions,
			sv->rig.n_cameras);
		rc = simcam_world_precompute(sv->world, ang, plan.positions, err);
		free(ang);
		if (rc)
			return rc;
	}
	for (size_t i = 0; i < sv->rig.n_cameras; i++)
		if ((rc = simcam_start(sv->world, (int)i, &sv->cam[i], err)))
			return rc;

	/* faults and the control socket */
	struct simfault_targets t = { .n_cams = sv->rig.n_cameras, .object_tt = sv->tt[0],
				      .light_tt = sv->tt[1], .lights = sv->lights,
				      .scene = serve_scene, .scene_ctx = sv };
	for (size_t i = 0; i < sv->rig.n_cameras; i++)
		t.cam[i] = sv->cam[i];
	for (size_t m = 0; m < RIG_MAX_MONITORS; m++)
		t.backdrop[m] = sv->bd[m];
	if (a->control) {
		snprintf(sv->control, sizeof(sv->control), "%s", a->control);
	} else {
		const char *tmp = getenv("TMPDIR");
		snprintf(sv->control, sizeof(sv->control), "%s/scansim-%d.sock", tmp ? tmp : "/tmp",
			 (int)getpid());
	}
	return simfault_start(&t, a->faults, sv->control, &sv->faults, err);
}

int serve_main(int argc, char **argv)
{
	struct serve sv;
	struct vt_err err = { "" };
	sigset_t set;
	int rc;

	memset(&sv, 0, sizeof(sv));
	if ((rc = parse_args(argc, argv, &sv.a, &err))) {
		fprintf(stderr, "scansim serve: %s\n", vt_err_msg(&err, rc));
		return 2;
	}
	if (!sv.a.no_usb && !simlight_preloaded()) {
		char **full = own_argv();
		rc = full ? simlight_preload_reexec(full) : -ENOENT;
		fprintf(stderr, "scansim serve: cannot re-execute under libumockdev-preload.so.0: %s "
			"(use --no-usb to run without the light array)\n", vt_strerror(rc));
		return 1;
	}
	/* every thread inherits this mask; the main thread takes the signals with sigwait */
	sigemptyset(&set);
	sigaddset(&set, SIGTERM);
	sigaddset(&set, SIGINT);
	sigaddset(&set, SIGHUP);
	pthread_sigmask(SIG_BLOCK, &set, NULL);
	signal(SIGPIPE, SIG_IGN);

	if ((rc = start_all(&sv, &err))) {
		fprintf(stderr, "scansim serve: %s\n", vt_err_msg(&err, rc));
		stop_all(&sv);
		return 1;
	}
	json_t *ready = ready_json(&sv);
	char *line = json_dumps(ready, JSON_COMPACT);
	json_decref(ready);
	if (!line) {
		stop_all(&sv);
		return 1;
	}
	if (sv.a.ready) {
		size_t n = strlen(line);
		line[n] = '\n';
		rc = af_write(sv.a.ready, line, n + 1, &err);
		line[n] = 0;
		if (rc) {
			fprintf(stderr, "scansim serve: ready file: %s\n", vt_err_msg(&err, rc));
			free(line);
			stop_all(&sv);
			return 1;
		}
		sv.ready_written = true;
	}
	printf("%s\n", line);
	fflush(stdout);
	free(line);
	vt_info("serve", "ready: %zu cameras, 2 turntables, %s, %zu backdrops (time scale %g)",
		sv.rig.n_cameras, sv.lights ? "light array" : "no light array", sv.rig.n_monitors,
		sv.a.time_scale);

	int sig = 0;
	while (sigwait(&set, &sig) != 0 || (sig != SIGTERM && sig != SIGINT && sig != SIGHUP))
		;
	vt_info("serve", "signal %d: stopping", sig);
	stop_all(&sv);
	return 0;
}
