#include "tests/sim/sim_camera.h"

#include <errno.h>
#include <math.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <time.h>

#include <arv.h>

#include "lib/log.h"
#include "lib/monoclock.h"
#include "lib/rng.h"
#include "tests/sim/calib_scene.h"
#include "tests/sim/sensor.h"

#define MAX_ENTRIES 96
#define MAX_JOBS 256
/* the fake camera looks for a software trigger every 1/TRIGGER_POLL_HZ s (see g_poll below) */
#define TRIGGER_POLL_HZ 1e6
#define MAX_CAMS_TRACKED RIG_MAX_CAMERAS

enum { E_FREE, E_COMPUTING, E_READY, E_FAILED };

struct entry {
	int state;
	int cam;
	int64_t key;                    /* angle / quantum */
	uint64_t gen;                   /* the transport scene it was traced in (tgen) */
	int refs;
	uint64_t last_use;
	struct transport tr;
	char err[512];
	int rc;
};

struct job {
	int cam;
	int64_t key;
};

/*
 * The radiance frame a camera synthesised last, and what it was made of: the
 * frames of an exposure bracket see the same rig state, so all but the
 * first expose the same radiance (synthesis is deterministic: the frames are
 * the same as synthesised anew).
 */
struct radiance_cache {
	pthread_mutex_t lock;
	bool valid;
	int64_t key;                    /* transport (angle key) */
	uint64_t gen;                   /* and its transport scene */
	uint64_t backdrop_hash[RIG_MAX_MONITORS];
	size_t arc_index;
	double light_level[RIG_MAX_LIGHTS];
	struct vt_image rad;
};

struct simcam_world {
	struct simcam_world_opts o;
	struct rig rig;
	double quantum;
	int64_t n_keys;                 /* keys per turn */

	pthread_mutex_t revive_lock;    /* held while reviving a camera; taken before lock */
	pthread_mutex_t lock;           /* store, jobs, camera list */
	pthread_cond_t cond;            /* an entry changed state; a job or timer arrived */
	struct entry e[MAX_ENTRIES];
	uint64_t use_clock;
	struct job jobs[MAX_JOBS];
	size_t n_jobs;
	bool quit;
	pthread_t thread;
	bool thread_started;
	struct simcam *cams[MAX_CAMS_TRACKED];
	uint64_t traced, loaded;
	struct radiance_cache rc[MAX_CAMS_TRACKED];
	/* a calibration scene in place of the transports (simcam_world_set_scene) */
	pthread_rwlock_t scene_lock;    /* held shared by renders, exclusive by a switch */
	struct calib_scene *cscene;     /* owned; NULL: the transports */
	struct calib_lens lens[MAX_CAMS_TRACKED];
	bool lens_ready;
	int scene_ss;
	char scene_name[64];
	uint64_t scene_gen;             /* bumped by every switch */
	/* each camera's last calibration-scene radiance: a retried or repeated
	 * frame at the same angle is not rendered again */
	pthread_mutex_t cal_mu[MAX_CAMS_TRACKED];
	struct vt_image cal_rad[MAX_CAMS_TRACKED];
	uint64_t cal_gen[MAX_CAMS_TRACKED];
	double cal_deg[MAX_CAMS_TRACKED];
	/* the scene the transports are traced in (simcam_world_set_transport_scene), under
	 * lock: the plan's (o.scene, o.empty, o.world_id) at tgen 0; the scenes switched to
	 * are kept until the world ends (a trace may still read one) */
	uint64_t tgen;
	const struct scene *tscene;
	bool tempty;
	uint64_t tworld;
	char tname[64];
	struct scene *towned[SIMCAM_MAX_TSCENES];
	char towned_name[SIMCAM_MAX_TSCENES][64];
	size_t n_towned;
};

struct simcam {
	struct simcam_world *w;
	int cam;
	char serial[32], address[64];
	ArvGvFakeCamera *gv;            /* NULL while vanished */
	double loss;
	int drop_frames;                /* whole frames still to lose */
	bool dropping;                  /* the last frame was sent with every packet lost */
	uint64_t revive_at_ns;          /* 0: not scheduled */
	uint64_t frames;                /* atomic */
	uint64_t render_ns, late_ns;    /* fill thread only: time rendering, beyond the exposure */
	uint64_t mixed;                 /* frames whose exposure saw the rig change (atomic) */
	bool warned;
	pthread_mutex_t lock;           /* gv, loss, revive_at_ns */
};

static int64_t angle_key(const struct simcam_world *w, double deg)
{
	int64_t k = (int64_t)llround(deg / w->quantum) % w->n_keys;
	return k < 0 ? k + w->n_keys : k;
}

/* ---- transport store ---- */

static struct entry *find_entry(struct simcam_world *w, int cam, int64_t key)
{
	for (int i = 0; i < MAX_ENTRIES; i++)
		if (w->e[i].state != E_FREE && w->e[i].cam == cam && w->e[i].key == key &&
		    w->e[i].gen == w->tgen)
			return &w->e[i];
	return NULL;
}

/* A free slot, evicting the least recently used idle entry of the camera if it has too many. */
static struct entry *new_entry(struct simcam_world *w, int cam)
{
	size_t count = 0;
	struct entry *lru = NULL, *any_lru = NULL, *free_e = NULL;
	for (int i = 0; i < MAX_ENTRIES; i++) {
		struct entry *e = &w->e[i];
		if (e->state == E_FREE) {
			if (!free_e)
				free_e = e;
			continue;
		}
		bool idle = e->refs == 0 && (e->state == E_READY || e->state == E_FAILED);
		if (e->cam == cam) {
			count++;
			if (idle && (!lru || e->last_use < lru->last_use))
				lru = e;
		}
		if (idle && (!any_lru || e->last_use < any_lru->last_use))
			any_lru = e;
	}
	struct entry *victim = count >= w->o.keep ? lru : NULL;
	if (!victim && !free_e)
		victim = any_lru;
	if (victim) {
		tr_free(&victim->tr);
		memset(victim, 0, sizeof(*victim));
		return victim;
	}
	return free_e;
}

/* The transport of (cam, key), loading or tracing it if needed; refs++ on success. */
static struct entry *store_get(struct simcam_world *w, int cam, int64_t key, struct vt_err *err)
{
	pthread_mutex_lock(&w->lock);
	for (;;) {
		struct entry *e = find_entry(w, cam, key);
		if (e && e->state == E_COMPUTING) {
			pthread_cond_wait(&w->cond, &w->lock);
			continue;
		}
		if (e && e->state == E_READY) {
			e->refs++;
			e->last_use = ++w->use_clock;
			pthread_mutex_unlock(&w->lock);
			return e;
		}
		if (e && e->state == E_FAILED && e->refs == 0) {
			memset(e, 0, sizeof(*e)); /* try again */
			continue;
		}
		e = new_entry(w, cam);
		if (!e) {
			pthread_mutex_unlock(&w->lock);
			vt_errf(err, -ENOMEM, "camera %d: transport store full", cam);
			return NULL;
		}
		e->state = E_COMPUTING;
		e->cam = cam;
		e->key = key;
		e->gen = w->tgen;
		e->refs = 1;
		const struct scene *scene = w->tscene;
		bool empty = w->tempty;
		uint64_t world = w->tworld;
		pthread_mutex_unlock(&w->lock);

		struct tr_opts to = { .spp = w->o.spp, .spp_edge = w->o.spp_edge,
				      .seed = w->o.trace_seed, .threads = w->o.threads,
				      .n_arc = (int)w->o.n_arc, .arc_deg = w->o.arc_deg,
				      .object_present = !empty };
		struct vt_err e2 = { "" };
		struct transport tr = { 0 };
		double deg = (double)key * w->quantum;
		uint64_t t0 = mono_ns();
		int rc = tr_cached(w->o.cache_dir, world, &w->rig, scene, cam, deg, &to, &tr, &e2);
		double secs = (double)(mono_ns() - t0) * 1e-9;
		if (!rc && (tr.width != w->rig.cam[cam].width || tr.height != w->rig.cam[cam].height ||
			    tr.n_arc != w->o.n_arc || tr.n_lights != w->rig.n_lights))
			rc = vt_errf(&e2, -VT_ECORRUPT, "transport of camera %d at %g deg: %ux%u, %u arcs,"
				     " %u lights, expected %zux%zu, %zu, %zu", cam, deg, tr.width,
				     tr.height, tr.n_arc, tr.n_lights, w->rig.cam[cam].width,
				     w->rig.cam[cam].height, w->o.n_arc, w->rig.n_lights);
		pthread_mutex_lock(&w->lock);
		if (rc) {
			tr_free(&tr);
			e->state = E_FAILED;
			e->rc = rc;
			snprintf(e->err, sizeof(e->err), "%s", vt_err_msg(&e2, rc));
			e->refs--;
			pthread_cond_broadcast(&w->cond);
			pthread_mutex_unlock(&w->lock);
			vt_errf(err, rc, "%s", e->err);
			return NULL;
		}
		/* a cache hit takes milliseconds; a trace takes far longer */
		if (w->o.cache_dir && secs < 0.05 * (1 + tr.width * (double)tr.height / 1e5))
			w->loaded++;
		else
			w->traced++;
		e->tr = tr;
		e->state = E_READY;
		e->last_use = ++w->use_clock;
		pthread_cond_broadcast(&w->cond);
		pthread_mutex_unlock(&w->lock);
		vt_debug("sim_camera", "transport camera %d at %g deg ready (%.2f s)", cam, deg, secs);
		return e;
	}
}

static void store_put(struct simcam_world *w, struct entry *e)
{
	pthread_mutex_lock(&w->lock);
	e->refs--;
	pthread_mutex_unlock(&w->lock);
}

/* ---- the background thread: prefetch jobs and camera revivals ---- */

static int revive(struct simcam *c, struct vt_err *err);

static void *world_thread(void *arg)
{
	struct simcam_world *w = arg;

	pthread_mutex_lock(&w->lock);
	while (!w->quit) {
		if (w->n_jobs) {
			struct job j = w->jobs[0];
			memmove(w->jobs, w->jobs + 1, (w->n_jobs - 1) * sizeof(w->jobs[0]));
			w->n_jobs--;
			pthread_mutex_unlock(&w->lock);
			struct vt_err err = { "" };
			struct entry *e = store_get(w, j.cam, j.key, &err);
			if (e)
				store_put(w, e);
			else
				vt_warn("sim_camera", "prefetch: %s", err.msg);
			pthread_mutex_lock(&w->lock);
			continue;
		}
		uint64_t now = mono_ns(), next = 0;
		struct simcam *due = NULL;
		for (int i = 0; i < MAX_CAMS_TRACKED; i++) {
			struct simcam *c = w->cams[i];
			if (!c)
				continue;
			pthread_mutex_lock(&c->lock);
			uint64_t at = c->revive_at_ns;
			pthread_mutex_unlock(&c->lock);
			if (at && at <= now && !due)
				due = c;
			else if (at && (!next || at < next))
				next = at;
		}
		if (due) {
			/* revive under revive_lock so simcam_stop cannot free it meanwhile */
			pthread_mutex_unlock(&w->lock);
			pthread_mutex_lock(&w->revive_lock);
			pthread_mutex_lock(&w->lock);
			bool still = false;
			for (int i = 0; i < MAX_CAMS_TRACKED; i++)
				still |= w->cams[i] == due;
			pthread_mutex_unlock(&w->lock);
			struct vt_err err = { "" };
			if (still && revive(due, &err))
				vt_error("sim_camera", "%s", err.msg);
			pthread_mutex_unlock(&w->revive_lock);
			pthread_mutex_lock(&w->lock);
			continue;
		}
		if (w->n_jobs || w->quit)
			continue;
		if (next) {
			struct timespec ts;
			clock_gettime(CLOCK_REALTIME, &ts);
			uint64_t d = next > now ? next - now : 0;
			ts.tv_sec += (time_t)(d / 1000000000ull);
			ts.tv_nsec += (long)(d % 1000000000ull);
			if (ts.tv_nsec >= 1000000000L) {
				ts.tv_sec++;
				ts.tv_nsec -= 1000000000L;
			}
			pthread_cond_timedwait(&w->cond, &w->lock, &ts);
		} else {
			pthread_cond_wait(&w->cond, &w->lock);
		}
	}
	pthread_mutex_unlock(&w->lock);
	return NULL;
}

int simcam_world_new(const struct simcam_world_opts *o, struct simcam_world **out,
		     struct vt_err *err)
{
	struct simcam_world *w;

	*out = NULL;
	if (!o->rig || (!o->scene && !o->empty) || o->n_arc < 1 || o->n_arc > SIMCAM_MAX_ARC ||
	    !(o->time_scale > 0) || o->angle_quantum_deg < 0 || o->angle_quantum_deg > 10)
		return vt_errf(err, -VT_ECONFIG,
			       "cameras: bad options (rig, scene, %zu arc angles, time scale %g, "
			       "quantum %g)", o->n_arc, o->time_scale, o->angle_quantum_deg);
	if (o->rig->n_cameras > MAX_CAMS_TRACKED)
		return vt_errf(err, -VT_ECONFIG, "cameras: %zu cameras, at most %d",
			       o->rig->n_cameras, MAX_CAMS_TRACKED);
	w = calloc(1, sizeof(*w));
	if (!w)
		return vt_errf(err, -ENOMEM, "cameras: out of memory");
	w->o = *o;
	w->rig = *o->rig;
	w->o.rig = &w->rig;
	if (!w->o.keep)
		w->o.keep = 2;
	w->quantum = o->angle_quantum_deg > 0 ? o->angle_quantum_deg : 0.1;
	w->tscene = o->scene;
	w->tempty = o->empty;
	w->tworld = o->world_id;
	w->n_keys = llround(360.0 / w->quantum);
	if (w->n_keys < 1)
		w->n_keys = 1;
	pthread_mutex_init(&w->lock, NULL);
	pthread_rwlock_init(&w->scene_lock, NULL);
	for (int i = 0; i < MAX_CAMS_TRACKED; i++)
		pthread_mutex_init(&w->cal_mu[i], NULL);
	pthread_mutex_init(&w->revive_lock, NULL);
	pthread_cond_init(&w->cond, NULL);
	for (int i = 0; i < MAX_CAMS_TRACKED; i++)
		pthread_mutex_init(&w->rc[i].lock, NULL);
	int rc = pthread_create(&w->thread, NULL, world_thread, w);
	if (rc) {
		simcam_world_free(w);
		return vt_errf(err, -rc, "cameras: pthread_create failed");
	}
	w->thread_started = true;
	*out = w;
	return 0;
}

void simcam_world_free(struct simcam_world *w)
{
	if (!w)
		return;
	if (w->thread_started) {
		pthread_mutex_lock(&w->lock);
		w->quit = true;
		pthread_cond_broadcast(&w->cond);
		pthread_mutex_unlock(&w->lock);
		pthread_join(w->thread, NULL);
	}
	for (int i = 0; i < MAX_ENTRIES; i++)
		tr_free(&w->e[i].tr);
	for (int i = 0; i < MAX_CAMS_TRACKED; i++) {
		img_free(&w->rc[i].rad);
		pthread_mutex_destroy(&w->rc[i].lock);
	}
	if (w->cscene) {
		calib_scene_free(w->cscene);
		free(w->cscene);
	}
	for (size_t i = 0; i < w->n_towned; i++)
		scene_free(w->towned[i]);
	for (int i = 0; i < MAX_CAMS_TRACKED; i++) {
		calib_lens_free(&w->lens[i]);
		img_free(&w->cal_rad[i]);
		pthread_mutex_destroy(&w->cal_mu[i]);
	}
	pthread_rwlock_destroy(&w->scene_lock);
	pthread_cond_destroy(&w->cond);
	pthread_mutex_destroy(&w->lock);
	pthread_mutex_destroy(&w->revive_lock);
	free(w);
}

void simcam_prefetch(struct simcam_world *w, double angle_deg)
{
	int64_t key = angle_key(w, angle_deg);
	pthread_mutex_lock(&w->lock);
	for (size_t c = 0; c < w->rig.n_cameras; c++) {
		bool queued = find_entry(w, (int)c, key) != NULL;
		for (size_t j = 0; j < w->n_jobs && !queued; j++)
			queued = w->jobs[j].cam == (int)c && w->jobs[j].key == key;
		if (!queued && w->n_jobs < MAX_JOBS)
			w->jobs[w->n_jobs++] = (struct job){ (int)c, key };
	}
	pthread_cond_broadcast(&w->cond);
	pthread_mutex_unlock(&w->lock);
}

int simcam_world_precompute(struct simcam_world *w, const double *angle_deg, size_t n,
			    struct vt_err *err)
{
	for (size_t i = 0; i < n; i++)
		for (size_t c = 0; c < w->rig.n_cameras; c++) {
			struct entry *e = store_get(w, (int)c, angle_key(w, angle_deg[i]), err);
			if (!e)
				return -VT_EDEVICE;
			store_put(w, e);
		}
	return 0;
}

void simcam_world_set_noise(struct simcam_world *w, bool on)
{
	__atomic_store_n(&w->o.noise, on, __ATOMIC_RELAXED);
}

void simcam_world_stats(struct simcam_world *w, uint64_t *traced, uint64_t *loaded)
{
	pthread_mutex_lock(&w->lock);
	if (traced)
		*traced = w->traced;
	if (loaded)
		*loaded = w->loaded;
	pthread_mutex_unlock(&w->lock);
}

/* ---- frames ---- */

static size_t nearest_arc(const struct simcam_world *w, double deg)
{
	size_t best = 0;
	double bd = 1e9;
	for (size_t i = 0; i < w->o.n_arc; i++) {
		double d = fabs(fmod(deg - w->o.arc_deg[i] + 540.0, 360.0) - 180.0);
		if (d < bd) {
			bd = d;
			best = i;
		}
	}
	return best;
}

/* tr_synthesize into rad (allocated), or the camera's last radiance if made of the same */
static int synthesize(struct simcam_world *w, int cam, int64_t key, uint64_t gen,
		      const struct simcam_capture *cap, const struct transport *tr,
		      const struct vt_image *const mon[2], const float *levels, struct vt_image *rad,
		      struct vt_err *err)
{
	struct radiance_cache *c = &w->rc[cam];
	size_t nl = w->rig.n_lights, bytes = img_count(rad) * sizeof(float);
	int rc;

	pthread_mutex_lock(&c->lock);
	if (c->valid && c->key == key && c->gen == gen && c->arc_index == cap->arc_index &&
	    !memcmp(c->backdrop_hash, cap->backdrop_hash, sizeof(c->backdrop_hash)) &&
	    !memcmp(c->light_level, cap->light_level, nl * sizeof(double)) &&
	    c->rad.width == rad->width && c->rad.height == rad->height) {
		memcpy(rad->data, c->rad.data, bytes);
		pthread_mutex_unlock(&c->lock);
		return 0;
	}
	c->valid = false;
	pthread_mutex_unlock(&c->lock);
	if ((rc = tr_synthesize(tr, mon, levels, rad, 1, err)))
		return rc;
	pthread_mutex_lock(&c->lock);
	if (c->rad.width != rad->width || c->rad.height != rad->height) {
		img_free(&c->rad);
		if (img_alloc(&c->rad, rad->width, rad->height, 3, NULL)) {
			pthread_mutex_unlock(&c->lock);
			return 0; /* no cache, no harm */
		}
	}
	memcpy(c->rad.data, rad->data, bytes);
	c->key = key;
	c->gen = gen;
	c->arc_index = cap->arc_index;
	memcpy(c->backdrop_hash, cap->backdrop_hash, sizeof(c->backdrop_hash));
	memcpy(c->light_level, cap->light_level, nl * sizeof(double));
	c->valid = true;
	pthread_mutex_unlock(&c->lock);
	return 0;
}

/*
 * A frame of the calibration scene (under scene_lock, shared): the picture
 * through the true camera at the quantised turntable angle, then the same
 * sensor as the transports' frames; the noise seed names the scene, so a
 * capture repeated (a resumed calibration) is bit-identical.
 */
static int render_calib_scene(struct simcam_world *w, int cam, double exposure_ms, double gain,
			      struct vt_image *dn, struct simcam_capture *cap, struct vt_err *err)
{
	struct vt_image *rad = &w->cal_rad[cam];
	char spec[128];
	int rc = 0;

	pthread_mutex_lock(&w->cal_mu[cam]);
	if (!rad->data || w->cal_gen[cam] != w->scene_gen || w->cal_deg[cam] != cap->turntable_deg) {
		img_free(rad);
		w->cal_gen[cam] = 0;
		if ((rc = calib_scene_render(w->cscene, &w->lens[cam], cap->turntable_deg,
					     w->scene_ss, 1, rad, err))) {
			pthread_mutex_unlock(&w->cal_mu[cam]);
			return rc;
		}
		w->cal_gen[cam] = w->scene_gen;
		w->cal_deg[cam] = cap->turntable_deg;
	}
	snprintf(spec, sizeof(spec), "scene:%s;gain:%a", w->scene_name, gain);
	cap->seed = sensor_capture_seed(w->o.noise_seed, cam, cap->turntable_deg, spec, -1,
					cap->arc_deg, exposure_ms);
	struct sensor_shot shot = { .exposure_ms = exposure_ms, .gain = gain,
				    .noise = __atomic_load_n(&w->o.noise, __ATOMIC_RELAXED),
				    .seed = cap->seed };
	struct rig_camera c = w->rig.cam[cam];
	c.bayer = false;
	rc = sensor_expose(&c, rad, &shot, dn, err);
	pthread_mutex_unlock(&w->cal_mu[cam]);
	return rc;
}

int simcam_world_set_scene(struct simcam_world *w, struct calib_scene *scene, const char *name,
			   int ss, struct vt_err *err)
{
	struct calib_scene *old;
	int rc;

	if (scene && (ss < 1 || ss > 16 || !name || !*name || strlen(name) >= sizeof(w->scene_name)))
		return vt_errf(err, -VT_ERANGE, "scene: bad name or %d rays a pixel side (1..16)", ss);
	pthread_rwlock_wrlock(&w->scene_lock);
	if (scene && !w->lens_ready) {
		for (size_t c = 0; c < w->rig.n_cameras; c++)
			if ((rc = calib_lens_prepare(&w->rig.cam[c], &w->lens[c], err))) {
				for (size_t k = 0; k < c; k++)
					calib_lens_free(&w->lens[k]);
				pthread_rwlock_unlock(&w->scene_lock);
				return rc;
			}
		w->lens_ready = true;
	}
	old = w->cscene;
	w->cscene = scene;
	w->scene_ss = ss;
	w->scene_gen++;
	snprintf(w->scene_name, sizeof(w->scene_name), "%s", scene ? name : "");
	pthread_rwlock_unlock(&w->scene_lock);
	if (old) {
		calib_scene_free(old);
		free(old);
	}
	vt_info("cameras", "scene: %s", scene ? name : "the transports (plan scene)");
	return 0;
}

int simcam_world_set_transport_scene(struct simcam_world *w, struct scene *scene, uint64_t id,
				     const char *name, struct vt_err *err)
{
	pthread_mutex_lock(&w->lock);
	if (scene && (!name || !*name || strlen(name) >= sizeof(w->tname))) {
		pthread_mutex_unlock(&w->lock);
		scene_free(scene);
		return vt_errf(err, -VT_ERANGE, "transport scene: a name of 1..%zu characters",
			       sizeof(w->tname) - 1);
	}
	/* a scene shown before (the same name: a place confirmed again) is that one again */
	size_t k = 0;
	while (scene && k < w->n_towned && strcmp(w->towned_name[k], name))
		k++;
	if (scene && k < w->n_towned) {
		scene_free(scene);
		scene = w->towned[k];
	} else if (scene && w->n_towned >= SIMCAM_MAX_TSCENES) {
		pthread_mutex_unlock(&w->lock);
		scene_free(scene);
		return vt_errf(err, -VT_ERANGE, "transport scene: more than %d scenes",
			       SIMCAM_MAX_TSCENES);
	} else if (scene) {
		w->towned[w->n_towned] = scene;
		snprintf(w->towned_name[w->n_towned++], sizeof(w->towned_name[0]), "%s", name);
	}
	w->tscene = scene ? scene : w->o.scene;
	w->tempty = scene ? false : w->o.empty;
	w->tworld = scene ? id : w->o.world_id;
	snprintf(w->tname, sizeof(w->tname), "%s", scene ? name : "");
	/* the plan's scene is generation 0, scene k generation k + 1: no entry traced in
	 * one scene is taken for another */
	w->tgen = scene ? (uint64_t)k + 1 : 0;
	pthread_mutex_unlock(&w->lock);
	vt_info("cameras", "transport scene: %s", scene ? name : "the plan's");
	return 0;
}

/* The mean of each light's output over [t0, t1] (trapezoids: the warm-up ramps are linear). */
#define LIGHT_WINDOW_STEPS 32
static void light_window(struct simlight *l, uint64_t t0, uint64_t t1, double *level, size_t n)
{
	double a[RIG_MAX_LIGHTS], b[RIG_MAX_LIGHTS];

	simlight_levels(l, t0, level, n);
	if (t1 <= t0)
		return;
	double sum[RIG_MAX_LIGHTS] = { 0 };
	bool steady = true;
	memcpy(a, level, n * sizeof(double));
	for (int k = 1; k <= LIGHT_WINDOW_STEPS; k++) {
		simlight_levels(l, t0 + (uint64_t)((double)(t1 - t0) * k / LIGHT_WINDOW_STEPS), b, n);
		for (size_t i = 0; i < n; i++) {
			steady &= b[i] == level[i];
			sum[i] += (a[i] + b[i]) / (2.0 * LIGHT_WINDOW_STEPS);
			a[i] = b[i];
		}
	}
	if (!steady) /* a steady lamp keeps its level exactly (it names the frame's noise) */
		memcpy(level, sum, n * sizeof(double));
}

int simcam_render(struct simcam_world *w, int cam, uint64_t t_ns, double exposure_ms,
		  double gain, struct vt_image *dn, struct simcam_capture *cap, struct vt_err *err)
{
	return simcam_render_window(w, cam, t_ns, t_ns, exposure_ms, gain, dn, cap, err);
}

bool simcam_window_changed(struct simcam_world *w, const struct simcam_capture *cap,
			   uint64_t t0_ns, uint64_t t1_ns)
{
	double lv[RIG_MAX_LIGHTS];
	size_t nl = w->rig.n_lights;

	for (size_t m = 0; m < w->rig.n_monitors && m < 2; m++)
		if (w->o.backdrop[m] && simbd_frame_at(w->o.backdrop[m], t1_ns) != cap->backdrop_frame[m])
			return true;
	if (w->o.lights && nl) {
		light_window(w->o.lights, t0_ns, t1_ns, lv, nl);
		for (size_t i = 0; i < nl; i++)
			if (lv[i] != cap->light_level[i])
				return true;
	}
	return false;
}

/* A mix of what a panel showed over a window: the shares' weighted sum (light adds linearly). */
static int blend_frames(struct simbd_snapshot *const *snap, const double *share, size_t n,
			struct vt_image *out, uint64_t *hash, struct vt_err *err)
{
	const struct vt_image *ref = NULL;
	uint64_t h = 0x77696e646f77ull;
	int rc;

	for (size_t k = 0; k < n; k++) {
		if (snap[k]->frame)
			ref = &snap[k]->img;
		uint64_t bits;
		memcpy(&bits, &share[k], sizeof(bits));
		h = (h ^ (snap[k]->frame ? snap[k]->hash : 0)) * 0x100000001b3ull;
		h = (h ^ bits) * 0x100000001b3ull;
	}
	*hash = h ? h : 1;
	if (!ref)
		return 0; /* black throughout */
	if ((rc = img_alloc(out, ref->width, ref->height, 3, err)))
		return rc;
	size_t cnt = img_count(out);
	for (size_t k = 0; k < n; k++) {
		if (!snap[k]->frame)
			continue; /* black adds nothing */
		const float *p = snap[k]->img.data;
		float a = (float)share[k];
		for (size_t i = 0; i < cnt; i++)
			out->data[i] += a * p[i];
	}
	return 0;
}

int simcam_render_window(struct simcam_world *w, int cam, uint64_t t_ns, uint64_t t1_ns,
			 double exposure_ms, double gain, struct vt_image *dn,
			 struct simcam_capture *cap, struct vt_err *err)
{
	struct simcam_capture local;
	struct simbd_snapshot *snap[RIG_MAX_MONITORS][SIMBD_N_SLOTS + 1] = { { NULL } };
	double share[SIMBD_N_SLOTS + 1];
	size_t n_snap[RIG_MAX_MONITORS] = { 0 };
	struct vt_image mix[RIG_MAX_MONITORS] = { { 0 } };
	struct vt_image rad = { 0 };
	float *levels = NULL;
	int rc;

	if (!cap)
		cap = &local;
	memset(cap, 0, sizeof(*cap));
	memset(dn, 0, sizeof(*dn));
	if (cam < 0 || (size_t)cam >= w->rig.n_cameras)
		return vt_errf(err, -VT_ERANGE, "camera %d: the rig has %zu", cam, w->rig.n_cameras);
	double tt = 0, arc = 0;
	struct simtt_state st;
	if (w->o.object_tt) {
		simtt_get_state(w->o.object_tt, &st);
		tt = st.angle_deg;
	}
	if (w->o.light_tt) {
		simtt_get_state(w->o.light_tt, &st);
		arc = st.angle_deg;
	}
	int64_t key = angle_key(w, tt);
	cap->turntable_deg = (double)key * w->quantum;
	cap->arc_index = nearest_arc(w, arc);
	cap->arc_deg = w->o.arc_deg[cap->arc_index];
	pthread_rwlock_rdlock(&w->scene_lock);
	if (w->cscene) {
		rc = render_calib_scene(w, cam, exposure_ms, gain, dn, cap, err);
		pthread_rwlock_unlock(&w->scene_lock);
		return rc;
	}
	pthread_rwlock_unlock(&w->scene_lock);

	struct entry *e = store_get(w, cam, key, err);
	if (!e)
		return -VT_EDEVICE;
	const struct transport *tr = &e->tr;
	const struct vt_image *mon[2] = { NULL, NULL };
	for (size_t m = 0; m < w->rig.n_monitors && m < 2; m++) {
		if (!w->o.backdrop[m])
			continue;
		/* what the sensor integrates: every frame the panel showed during the exposure */
		n_snap[m] = simbd_window(w->o.backdrop[m], t_ns, t1_ns, snap[m], share,
					 SIMBD_N_SLOTS + 1);
		if (!n_snap[m]) {
			rc = vt_errf(err, -ENOMEM, "camera %d: out of memory for a backdrop", cam);
			goto out;
		}
		struct simbd_snapshot *s0 = snap[m][0];
		cap->backdrop_frame[m] = snap[m][n_snap[m] - 1]->frame;
		if (n_snap[m] == 1) {
			cap->backdrop_hash[m] = s0->frame ? s0->hash : 0;
			if (s0->frame)
				mon[m] = &s0->img;
		} else {
			if ((rc = blend_frames(snap[m], share, n_snap[m], &mix[m],
					       &cap->backdrop_hash[m], err)))
				goto out;
			if (mix[m].data)
				mon[m] = &mix[m];
		}
	}
	size_t nl = w->rig.n_lights;
	if (w->o.lights && nl)
		light_window(w->o.lights, t_ns, t1_ns, cap->light_level, nl);
	levels = calloc(w->o.n_arc * (nl ? nl : 1) * 3, sizeof(float));
	if (!levels) {
		rc = vt_errf(err, -ENOMEM, "camera %d: out of memory", cam);
		goto out;
	}
	bool any_light = false;
	for (size_t i = 0; i < nl; i++)
		for (int c = 0; c < 3; c++) {
			levels[(cap->arc_index * nl + i) * 3 + (size_t)c] = (float)cap->light_level[i];
			any_light |= cap->light_level[i] > 0;
		}
	if ((rc = img_alloc(&rad, tr->width, tr->height, 3, err)) ||
	    (rc = synthesize(w, cam, key, e->gen, cap, tr, mon, any_light ? levels : NULL, &rad, err)))
		goto out;
	char spec[160 + 32 * RIG_MAX_LIGHTS];
	int n = snprintf(spec, sizeof(spec), "backdrops:%016llx:%016llx;gain:%a;lights",
			 (unsigned long long)cap->backdrop_hash[0],
			 (unsigned long long)cap->backdrop_hash[1], gain);
	for (size_t i = 0; i < nl && n > 0 && (size_t)n < sizeof(spec); i++)
		n += snprintf(spec + n, sizeof(spec) - (size_t)n, ":%a", cap->light_level[i]);
	/* the empty turntable (the alpha references) is another capture, with its own
	 * draws: the same seed as the object's capture would cancel the noise in C - B */
	if (w->o.empty && n > 0 && (size_t)n < sizeof(spec))
		n += snprintf(spec + n, sizeof(spec) - (size_t)n, ";empty");
	/* a transport scene switched to (the mirror ball at a place): its own draws */
	if (e->gen && n > 0 && (size_t)n < sizeof(spec)) {
		pthread_mutex_lock(&w->lock);
		n += snprintf(spec + n, sizeof(spec) - (size_t)n, ";tscene:%s", w->tname);
		pthread_mutex_unlock(&w->lock);
	}
	/* the driver's shot tag (a flat-field pair: the same pixels, two captures) */
	for (int m = 0; m < RIG_MAX_MONITORS && n > 0 && (size_t)n < sizeof(spec); m++)
		if (n_snap[m] && snap[m][0]->shot)
			n += snprintf(spec + n, sizeof(spec) - (size_t)n, ";shot%d:%llx", m,
				      (unsigned long long)snap[m][0]->shot);
	/* with every lamp off the arc's angle changes nothing in the picture, nor in its
	 * draws: a frame shot while the arc turns (daemon/seq_rig.c) is the same frame */
	cap->seed = sensor_capture_seed(w->o.noise_seed, cam, cap->turntable_deg, spec, -1,
					any_light ? cap->arc_deg : 0.0, exposure_ms);
	struct sensor_shot shot = { .exposure_ms = exposure_ms, .gain = gain, .noise = __atomic_load_n(&w->o.noise, __ATOMIC_RELAXED),
				    .seed = cap->seed };
	struct rig_camera c = w->rig.cam[cam];
	c.bayer = false; /* RGB DNs; the mosaic is taken when packing */
	rc = sensor_expose(&c, &rad, &shot, dn, err);
out:
	free(levels);
	img_free(&rad);
	for (int m = 0; m < RIG_MAX_MONITORS; m++) {
		for (size_t k = 0; k < n_snap[m]; k++)
			simbd_release(w->o.backdrop[m], snap[m][k]);
		img_free(&mix[m]);
	}
	store_put(w, e);
	return rc;
}

static inline unsigned to8(float v, int bits)
{
	unsigned d = v > 0 ? (unsigned)v : 0;
	return bits >= 8 ? d >> (bits - 8) : d << (8 - bits);
}

static inline unsigned luma(const float *p)
{
	double y = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
	return y > 0 ? (unsigned)(y + 0.5) : 0;
}

long simcam_pack(const struct vt_image *dn, int bits, uint32_t pf, size_t x0, size_t y0,
		 size_t width, size_t height, void *out, size_t out_size)
{
	size_t bpp = pf == SIMCAM_PF_RGB8 ? 3 : pf == SIMCAM_PF_MONO16 ? 2 :
		     (pf == SIMCAM_PF_MONO8 || pf == SIMCAM_PF_BAYERRG8) ? 1 : 0;
	uint8_t *o = out;

	if (!bpp)
		return -ENOTSUP;
	if (dn->channels != 3 || bits < 1 || bits > 16 || x0 + width > dn->width ||
	    y0 + height > dn->height || width * height * bpp > out_size)
		return -VT_ERANGE;
	unsigned max = (1u << bits) - 1;
	for (size_t y = 0; y < height; y++)
		for (size_t x = 0; x < width; x++) {
			const float *p = img_px(dn, x0 + x, y0 + y);
			size_t i = y * width + x;
			switch (pf) {
			case SIMCAM_PF_RGB8:
				for (int c = 0; c < 3; c++)
					o[i * 3 + (size_t)c] = (uint8_t)to8(p[c], bits);
				break;
			case SIMCAM_PF_BAYERRG8:
				o[i] = (uint8_t)to8(p[sensor_bayer_channel(x0 + x, y0 + y)], bits);
				break;
			case SIMCAM_PF_MONO8: {
				unsigned yv = luma(p);
				o[i] = (uint8_t)to8((float)(yv > max ? max : yv), bits);
				break;
			}
			default: { /* Mono16, little-endian, left-aligned */
				unsigned yv = luma(p);
				yv = (yv > max ? max : yv) << (16 - bits);
				o[i * 2] = (uint8_t)yv;
				o[i * 2 + 1] = (uint8_t)(yv >> 8);
			}
			}
		}
	return (long)(width * height * bpp);
}

/* ---- fake cameras ---- */

/*
 * Aravis's GV fake camera thread (arvgvfakecamera.c) checks for a software
 * trigger once per trigger period and, until the next period starts, polls
 * its sockets with a timeout in whole milliseconds: through the last
 * millisecond of every period it calls g_poll(fds, n, 0) in a loop. That was
 * a busy spin of six threads, which starved the daemon and the renderer on a
 * small machine.
 *
 * The executable's g_poll takes the place of GLib's (the same as poll(2) on
 * Unix: GPollFD is struct pollfd). On a fake camera's thread (told by its
 * first descriptor, the GVCP socket on UDP port 3956), with the period below
 * a millisecond every wait comes as a zero timeout, and becomes a sleep until
 * a control packet arrives (at most IDLE_WAKE_MS, so the camera still stops
 * promptly). No periodic wake-ups, no spin. Every other caller and every
 * non-zero timeout is passed on as is.
 *
 * The period is 1 us (TRIGGER_POLL_HZ): the thread leaves its polling loop
 * only once the period that began before a packet has ended, and a software
 * trigger that follows an exposure change within one period (every frame of
 * a bracket) used to wait for that period's end: 250 us on average at 2 kHz.
 * A packet that arrives early still waits for its period's start, now at
 * most a microsecond.
 */
#define IDLE_WAKE_MS 50
static __thread int on_fake_thread = -1;
static __thread uint64_t awaited_tick_us; /* the period start a packet arrived before */

gint g_poll(GPollFD *fds, guint nfds, gint timeout)
{
	if (timeout == 0 && on_fake_thread < 0 && nfds > 0) {
		/* the fake camera's thread polls its GVCP socket (UDP port 3956) first */
		struct sockaddr_in a;
		socklen_t len = sizeof(a);
		on_fake_thread = getsockname(fds[0].fd, (struct sockaddr *)&a, &len) == 0 &&
				 a.sin_family == AF_INET && ntohs(a.sin_port) == 3956;
		/* the exposure's sleep in fill() ends when the exposure does, not 50 us later */
		if (on_fake_thread > 0)
			prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
	}
	if (timeout == 0 && on_fake_thread > 0) {
		/* the same period start as arv_fake_camera_get_sleep_time_for_next_frame */
		uint64_t period_us = (uint64_t)(1e6 / TRIGGER_POLL_HZ);
		uint64_t now_us = (uint64_t)g_get_real_time();
		uint64_t tick_us = now_us - now_us % period_us + period_us;
		struct timespec ts = {0, IDLE_WAKE_MS * 1000000L};
		int n;
		if (tick_us == awaited_tick_us) /* a packet came early: wake at the start */
			ts.tv_nsec = (long)((tick_us - now_us) * 1000);
		n = ppoll((struct pollfd *)fds, nfds, &ts, NULL);
		if (n > 0)
			awaited_tick_us = tick_us;
		return n;
	}
	return poll((struct pollfd *)fds, nfds, timeout);
}

static void fill(ArvBuffer *buffer, void *data, guint32 exposure_us, guint32 gain_raw,
		 ArvPixelFormat pf)
{
	struct simcam *c = data;
	struct simcam_world *w = c->w;
	uint64_t t0 = mono_ns();
	size_t size = 0;
	void *p = (void *)arv_buffer_get_data(buffer, &size);
	guint32 x0 = 0, y0 = 0, width = 0, height = 0;
	struct vt_image dn = { 0 };
	struct vt_err err = { "" };

	pthread_mutex_lock(&c->lock);
	ArvFakeCamera *f = c->gv ? arv_gv_fake_camera_get_fake_camera(c->gv) : NULL;
	/* the packets of this frame are sent after we return, with the ratio set now */
	if (c->gv && c->drop_frames > 0) {
		c->drop_frames--;
		c->dropping = true;
		g_object_set(c->gv, "gvsp-lost-ratio", 1.0, NULL);
	} else if (c->gv && c->dropping) {
		c->dropping = false;
		g_object_set(c->gv, "gvsp-lost-ratio", c->loss, NULL);
	}
	pthread_mutex_unlock(&c->lock);
	if (!p || !f)
		return;
	/* the buffer was allocated with the payload at acquisition start (it cannot
	 * change while streaming); arv_buffer_get_data() reports the received size */
	size = arv_fake_camera_get_payload(f);
	arv_fake_camera_read_register(f, ARV_FAKE_CAMERA_REGISTER_X_OFFSET, &x0);
	arv_fake_camera_read_register(f, ARV_FAKE_CAMERA_REGISTER_Y_OFFSET, &y0);
	arv_fake_camera_read_register(f, ARV_FAKE_CAMERA_REGISTER_WIDTH, &width);
	arv_fake_camera_read_register(f, ARV_FAKE_CAMERA_REGISTER_HEIGHT, &height);
	double exposure_ms = exposure_us / 1000.0;
	double gain = pow(10.0, (double)gain_raw / 20.0);
	/*
	 * The exposure opens at the frame's timestamp (arv_fake_camera_fill_buffer
	 * takes it from the wall clock, in us, just before this call; the leader
	 * carries it to the client) and closes exposure_us x time scale later. The frame is
	 * rendered from the rig at the opening, during the exposure; if the rig
	 * changed before it closed (a pattern published too early, a lamp still
	 * warming), it is rendered again from what the sensor integrated.
	 */
	uint64_t ts = mono_from_realtime_ns(arv_buffer_get_timestamp(buffer)); /* wall clock, us */
	/* fill_buffer stamps the frame just before this call; on a loaded machine the
	 * call can come hundreds of ms later (a preempted thread), and the window must
	 * still open at the stamp the client receives (a frame is rendered from its
	 * own window): only a stamp ahead of now or seconds old is not this frame's */
	if (ts == 0 || ts > t0 + 1000000 || t0 - ts > 10000000000ull)
		ts = t0;
	uint64_t wait = (uint64_t)(exposure_us * 1000.0 * w->o.time_scale);
	struct simcam_capture cap;
	int rc = simcam_render(w, c->cam, ts, exposure_ms, gain, &dn, &cap, &err);
	long n = rc ? rc : simcam_pack(&dn, w->rig.cam[c->cam].bits, (uint32_t)pf, x0, y0, width,
					height, p, size);
	uint64_t spent = mono_ns() - ts;
	if (wait > spent) {
		uint64_t end = ts + wait;
		struct timespec tsp = { (time_t)(end / 1000000000ull), (long)(end % 1000000000ull) };
		while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &tsp, NULL) == EINTR)
			;
	}
	if (n >= 0 && wait && simcam_window_changed(w, &cap, ts, ts + wait)) {
		__atomic_add_fetch(&c->mixed, 1, __ATOMIC_RELAXED);
		img_free(&dn);
		rc = simcam_render_window(w, c->cam, ts, ts + wait, exposure_ms, gain, &dn, NULL, &err);
		n = rc ? rc : simcam_pack(&dn, w->rig.cam[c->cam].bits, (uint32_t)pf, x0, y0, width,
					  height, p, size);
	}
	if (n < 0) {
		memset(p, 0, size);
		if (!c->warned)
			vt_error("sim_camera", "camera %s: frame: %s (format 0x%08x, %ux%u at %u,%u, "
				 "buffer %zu bytes)", c->serial,
				 rc ? err.msg : n == -ENOTSUP ? "pixel format not served" :
							      "region outside the sensor",
				 (unsigned)pf, width, height, x0, y0, size);
		c->warned = true;
	}
	img_free(&dn);
	/* the frame left the camera when its exposure ended (the absolute deadline above,
	 * so neither the render nor a wake-up in between moves it) */
	c->render_ns += spent;
	if (spent > wait)
		c->late_ns += spent - wait;
	__atomic_add_fetch(&c->frames, 1, __ATOMIC_RELAXED);
}

static int create_fake(struct simcam *c, struct vt_err *err)
{
	const struct rig_camera *rc = &c->w->rig.cam[c->cam];
	ArvGvFakeCamera *gv = arv_gv_fake_camera_new(c->address, c->serial);

	if (!gv || !arv_gv_fake_camera_is_running(gv)) {
		if (gv)
			g_object_unref(gv);
		return vt_errf(err, -EADDRNOTAVAIL,
			       "camera %s: cannot listen on %s:3956 (the address must be on an "
			       "interface: run inside tests/sim/netns.sh)", c->serial, c->address);
	}
	ArvFakeCamera *f = arv_gv_fake_camera_get_fake_camera(gv);
	arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_SENSOR_WIDTH, (guint32)rc->width);
	arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_SENSOR_HEIGHT, (guint32)rc->height);
	arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_WIDTH, (guint32)rc->width);
	arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_HEIGHT, (guint32)rc->height);
	arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_PIXEL_FORMAT, SIMCAM_PF_RGB8);
	arv_fake_camera_set_trigger_frequency(f, TRIGGER_POLL_HZ);
	arv_fake_camera_set_fill_pattern(f, fill, c);
	g_object_set(gv, "gvsp-lost-ratio", c->loss, NULL);
	pthread_mutex_lock(&c->lock);
	c->gv = gv;
	pthread_mutex_unlock(&c->lock);
	return 0;
}

static int revive(struct simcam *c, struct vt_err *err)
{
	pthread_mutex_lock(&c->lock);
	c->revive_at_ns = 0;
	bool present = c->gv != NULL;
	pthread_mutex_unlock(&c->lock);
	if (present)
		return 0;
	int rc = create_fake(c, err);
	if (!rc)
		vt_info("sim_camera", "camera %s is back on %s", c->serial, c->address);
	return rc;
}

int simcam_start(struct simcam_world *w, int cam, struct simcam **out, struct vt_err *err)
{
	struct simcam *c;
	int rc;

	*out = NULL;
	if (cam < 0 || (size_t)cam >= w->rig.n_cameras)
		return vt_errf(err, -VT_ERANGE, "camera %d: the rig has %zu", cam, w->rig.n_cameras);
	c = calloc(1, sizeof(*c));
	if (!c)
		return vt_errf(err, -ENOMEM, "camera: out of memory");
	c->w = w;
	c->cam = cam;
	snprintf(c->serial, sizeof(c->serial), "%s", w->rig.cam[cam].serial);
	snprintf(c->address, sizeof(c->address), "%s", w->rig.cam[cam].address);
	pthread_mutex_init(&c->lock, NULL);
	if ((rc = create_fake(c, err))) {
		pthread_mutex_destroy(&c->lock);
		free(c);
		return rc;
	}
	pthread_mutex_lock(&w->lock);
	for (int i = 0; i < MAX_CAMS_TRACKED; i++)
		if (!w->cams[i]) {
			w->cams[i] = c;
			break;
		}
	pthread_mutex_unlock(&w->lock);
	*out = c;
	return 0;
}

void simcam_stop(struct simcam *c)
{
	if (!c)
		return;
	struct simcam_world *w = c->w;
	pthread_mutex_lock(&w->revive_lock);
	pthread_mutex_lock(&w->lock);
	for (int i = 0; i < MAX_CAMS_TRACKED; i++)
		if (w->cams[i] == c)
			w->cams[i] = NULL;
	pthread_mutex_unlock(&w->lock);
	pthread_mutex_unlock(&w->revive_lock);
	pthread_mutex_lock(&c->lock);
	ArvGvFakeCamera *gv = c->gv;
	c->gv = NULL;
	pthread_mutex_unlock(&c->lock);
	if (gv)
		g_object_unref(gv); /* joins its thread, closes its sockets */
	uint64_t nf = __atomic_load_n(&c->frames, __ATOMIC_RELAXED);
	if (nf)
		vt_info("sim_camera", "camera %s: %llu frames, rendering %.2f ms each, %.3f s "
			"beyond the exposures, %llu exposed while the rig changed", c->serial,
			(unsigned long long)nf, c->render_ns / 1e6 / (double)nf, c->late_ns / 1e9,
			(unsigned long long)__atomic_load_n(&c->mixed, __ATOMIC_RELAXED));
	pthread_mutex_destroy(&c->lock);
	free(c);
}

const char *simcam_serial(const struct simcam *c) { return c->serial; }
const char *simcam_address(const struct simcam *c) { return c->address; }
uint64_t simcam_frames(struct simcam *c) { return __atomic_load_n(&c->frames, __ATOMIC_RELAXED); }

bool simcam_present(struct simcam *c)
{
	pthread_mutex_lock(&c->lock);
	bool p = c->gv != NULL;
	pthread_mutex_unlock(&c->lock);
	return p;
}

void simcam_fault_loss(struct simcam *c, double ratio)
{
	if (!(ratio >= 0))
		ratio = 0;
	if (ratio > 1)
		ratio = 1;
	pthread_mutex_lock(&c->lock);
	c->loss = ratio;
	if (c->gv)
		g_object_set(c->gv, "gvsp-lost-ratio", ratio, NULL);
	pthread_mutex_unlock(&c->lock);
}

void simcam_fault_drop_frames(struct simcam *c, int n)
{
	pthread_mutex_lock(&c->lock);
	c->drop_frames = n > 0 ? n : 0;
	pthread_mutex_unlock(&c->lock);
}

int simcam_fault_vanish(struct simcam *c, double seconds)
{
	pthread_mutex_lock(&c->lock);
	ArvGvFakeCamera *gv = c->gv;
	c->gv = NULL;
	pthread_mutex_unlock(&c->lock);
	if (gv) {
		g_object_unref(gv);
		vt_info("sim_camera", "camera %s vanished for %g s", c->serial, seconds);
	}
	if (seconds <= 0)
		return revive(c, NULL);
	pthread_mutex_lock(&c->lock);
	c->revive_at_ns = mono_ns() + (uint64_t)(seconds * 1e9);
	pthread_mutex_unlock(&c->lock);
	pthread_mutex_lock(&c->w->lock);
	pthread_cond_broadcast(&c->w->cond);
	pthread_mutex_unlock(&c->w->lock);
	return 0;
}
