#include "tests/sim/sim_faults.h"

#include <errno.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include "lib/json_util.h"
#include "lib/log.h"
#include "lib/monoclock.h"

#define MAX_EVENTS 512
#define MAX_CLIENTS 8
#define LINE_MAX_BYTES 4096

struct event {
	uint64_t due_ns;
	json_t *fault;                  /* owned reference */
	bool end;                       /* undo the fault */
};

struct client {
	int fd;
	char buf[LINE_MAX_BYTES];
	size_t len;
};

struct simfault {
	struct simfault_targets t;
	char sock_path[108];
	int listen_fd, wake_fd;
	struct client cl[MAX_CLIENTS];
	pthread_t thread;
	bool thread_started;
	pthread_mutex_t lock;           /* events */
	struct event ev[MAX_EVENTS];
	size_t n_ev;
	bool quit;
};

enum dev_kind { D_CAMERA, D_TURNTABLE, D_LIGHTS, D_BACKDROP };

struct target {
	enum dev_kind kind;
	struct simcam *cam;
	struct simtt *tt;
	struct simlight *lights;
	struct simbd *bd;
};

static int resolve(const struct simfault_targets *t, const char *dev, struct target *out,
		   const char *where, struct vt_err *err)
{
	memset(out, 0, sizeof(*out));
	if (!strncmp(dev, "camera:", 7)) {
		const char *id = dev + 7;
		char *end;
		long n = strtol(id, &end, 10);
		out->kind = D_CAMERA;
		for (size_t i = 0; i < t->n_cams; i++)
			if (t->cam[i] && ((*end == 0 && end != id && (size_t)n == i) ||
					  !strcmp(simcam_serial(t->cam[i]), id)))
				out->cam = t->cam[i];
		if (!out->cam)
			return vt_errf(err, -VT_ECONFIG, "%s.device: no camera \"%s\"", where, id);
		return 0;
	}
	if (!strcmp(dev, "turntable:object") || !strcmp(dev, "turntable:lights")) {
		out->kind = D_TURNTABLE;
		out->tt = dev[10] == 'o' ? t->object_tt : t->light_tt;
		if (!out->tt)
			return vt_errf(err, -VT_ECONFIG, "%s.device: \"%s\" is not running", where, dev);
		return 0;
	}
	if (!strcmp(dev, "lights")) {
		out->kind = D_LIGHTS;
		out->lights = t->lights;
		if (!out->lights)
			return vt_errf(err, -VT_ECONFIG, "%s.device: the light array is not running",
				       where);
		return 0;
	}
	if (!strcmp(dev, "backdrop:back") || !strcmp(dev, "backdrop:bottom")) {
		out->kind = D_BACKDROP;
		out->bd = t->backdrop[dev[9] == 'b' && dev[10] == 'a' ? RIG_BACK : RIG_BOTTOM];
		if (!out->bd)
			return vt_errf(err, -VT_ECONFIG, "%s.device: \"%s\" is not running", where, dev);
		return 0;
	}
	return vt_errf(err, -VT_ECONFIG,
		       "%s.device: \"%s\" is not camera:SERIAL|N, turntable:object|lights, lights "
		       "or backdrop:back|bottom", where, dev);
}

static const char *const fault_keys[] = { "device", "fault", "ratio", "for_s", "code", "count",
					  "frames", "end", "at_s", NULL };

/* Validate; on success *tg, fault name and parameters are set. */
static int parse(const struct simfault_targets *t, const json_t *o, const char *where,
		 struct target *tg, const char **fault, double *ratio, double *for_s, long *code,
		 long *count, long *frames, bool *end, struct vt_err *err)
{
	const char *dev;
	int rc;

	if (!json_is_object(o))
		return vt_errf(err, -VT_ECONFIG, "%s: not an object", where);
	if ((rc = vtj_known_keys(o, fault_keys, where, err)) ||
	    (rc = vtj_str(o, "device", &dev, where, err)) ||
	    (rc = vtj_str(o, "fault", fault, where, err)) ||
	    (rc = vtj_num_opt(o, "ratio", 0, 1, 0.1, ratio, where, err)) ||
	    (rc = vtj_num_opt(o, "for_s", 0, 1e7, 0, for_s, where, err)) ||
	    (rc = vtj_int_opt(o, "code", 1, 11, 4, code, where, err)) ||
	    (rc = vtj_int_opt(o, "count", 1, 1000000, 1, count, where, err)) ||
	    (rc = vtj_int_opt(o, "frames", 0, 1000000, 0, frames, where, err)) ||
	    (rc = vtj_bool_opt(o, "end", false, end, where, err)) ||
	    (rc = resolve(t, dev, tg, where, err)))
		return rc;
	static const struct { enum dev_kind k; const char *f; } ok[] = {
		{ D_CAMERA, "packet_loss" }, { D_CAMERA, "vanish" },
		{ D_TURNTABLE, "stall" }, { D_TURNTABLE, "silent" }, { D_TURNTABLE, "exception" },
		{ D_LIGHTS, "unplug" }, { D_BACKDROP, "frozen" },
	};
	for (size_t i = 0; i < sizeof(ok) / sizeof(ok[0]); i++)
		if (ok[i].k == tg->kind && !strcmp(ok[i].f, *fault))
			return 0;
	return vt_errf(err, -VT_ECONFIG, "%s.fault: \"%s\" does not apply to \"%s\"", where, *fault,
		       dev);
}

int simfault_check(const struct simfault_targets *t, const json_t *fault, const char *where,
		   struct vt_err *err)
{
	struct target tg;
	const char *f;
	double ratio, for_s;
	long code, count, frames;
	bool end;
	return parse(t, fault, where, &tg, &f, &ratio, &for_s, &code, &count, &frames, &end, err);
}

/* Queue an event (lock held). */
static int push_event(struct simfault *f, uint64_t due, const json_t *fault, bool end)
{
	if (f->n_ev >= MAX_EVENTS)
		return -ENOSPC;
	f->ev[f->n_ev++] = (struct event){ due, json_incref((json_t *)fault), end };
	return 0;
}

static void wake(struct simfault *f)
{
	uint64_t one = 1;
	if (f->wake_fd >= 0 && write(f->wake_fd, &one, sizeof(one)) < 0)
		vt_warn("sim_faults", "wake: %s", strerror(errno));
}

static int apply(struct simfault *f, const json_t *o, bool force_end, struct vt_err *err)
{
	struct target tg;
	const char *fault;
	double ratio, for_s;
	long code, count, frames;
	bool end;
	int rc = parse(&f->t, o, "fault", &tg, &fault, &ratio, &for_s, &code, &count, &frames, &end,
		       err);
	if (rc)
		return rc;
	end |= force_end;
	const char *dev = json_string_value(json_object_get(o, "device"));
	vt_info("sim_faults", "%s %s%s", dev, fault, end ? " ends" : "");
	bool timed_end = false; /* schedule an end after for_s */
	if (!strcmp(fault, "packet_loss") && frames && !end) {
		simcam_fault_drop_frames(tg.cam, (int)frames);
	} else if (!strcmp(fault, "packet_loss")) {
		simcam_fault_loss(tg.cam, end ? 0 : ratio);
		if (end)
			simcam_fault_drop_frames(tg.cam, 0);
		timed_end = !end && for_s > 0;
	} else if (!strcmp(fault, "vanish")) {
		rc = simcam_fault_vanish(tg.cam, end ? 0 : for_s > 0 ? for_s : 1e7);
	} else if (!strcmp(fault, "stall")) {
		simtt_fault_stall(tg.tt, !end);
		timed_end = !end && for_s > 0;
	} else if (!strcmp(fault, "silent")) {
		simtt_fault_silent(tg.tt, end ? 0 : for_s > 0 ? for_s : 1e7);
	} else if (!strcmp(fault, "exception")) {
		simtt_fault_exception(tg.tt, (int)code, end ? 0 : (int)count);
	} else if (!strcmp(fault, "unplug")) {
		rc = end ? simlight_replug(tg.lights) : simlight_unplug(tg.lights);
		timed_end = !end && for_s > 0;
	} else if (!strcmp(fault, "frozen")) {
		simbd_fault_frozen(tg.bd, !end);
		timed_end = !end && for_s > 0;
	}
	if (rc)
		return vt_errf(err, rc, "%s %s: failed (%s)", dev, fault, vt_strerror(rc));
	if (timed_end) {
		pthread_mutex_lock(&f->lock);
		rc = push_event(f, mono_ns() + (uint64_t)(for_s * 1e9), o, true);
		pthread_mutex_unlock(&f->lock);
		wake(f);
		if (rc)
			return vt_errf(err, rc, "%s %s: too many pending faults", dev, fault);
	}
	return 0;
}

int simfault_apply(struct simfault *f, const json_t *fault, struct vt_err *err)
{
	return apply(f, fault, false, err);
}

static json_t *status(struct simfault *f)
{
	json_t *o = json_pack("{s:b}", "ok", 1), *cams = json_array();
	for (size_t i = 0; i < f->t.n_cams; i++)
		if (f->t.cam[i])
			json_array_append_new(cams, json_pack("{s:s,s:s,s:b,s:I}", "serial",
				simcam_serial(f->t.cam[i]), "address", simcam_address(f->t.cam[i]),
				"present", simcam_present(f->t.cam[i]), "frames",
				(json_int_t)simcam_frames(f->t.cam[i])));
	json_object_set_new(o, "cameras", cams);
	json_t *tts = json_object();
	struct simtt *tt[2] = { f->t.object_tt, f->t.light_tt };
	for (int i = 0; i < 2; i++) {
		if (!tt[i])
			continue;
		struct simtt_state st;
		simtt_get_state(tt[i], &st);
		json_object_set_new(tts, i ? "lights" : "object",
				    json_pack("{s:f,s:f,s:i,s:i,s:i}", "angle_deg", st.angle_deg,
					      "position_deg", st.position_deg, "status", st.status,
					      "fault", st.fault, "moves", (int)st.moves));
	}
	json_object_set_new(o, "turntables", tts);
	if (f->t.lights) {
		json_t *ch = json_array();
		for (int c = 1; c <= 16; c++)
			json_array_append_new(ch, json_integer(simlight_channel(f->t.lights, c)));
		json_object_set_new(o, "lights", json_pack("{s:b,s:o}", "plugged",
							   simlight_plugged(f->t.lights), "channels",
							   ch));
	}
	return o;
}

static void reply(int fd, json_t *o)
{
	char *s = json_dumps(o, JSON_COMPACT);
	if (s) {
		size_t n = strlen(s);
		s[n] = '\n'; /* in place of the NUL: one line per reply */
		if (send(fd, s, n + 1, MSG_NOSIGNAL | MSG_DONTWAIT) < 0)
			vt_debug("sim_faults", "reply: %s", strerror(errno));
		free(s);
	}
	json_decref(o);
}

static void handle_line(struct simfault *f, int fd, const char *line)
{
	json_error_t je;
	struct vt_err err = { "" };
	json_t *o = json_loads(line, 0, &je);
	if (!o) {
		reply(fd, json_pack("{s:b,s:s}", "ok", 0, "error", je.text));
		return;
	}
	const char *cmd = json_string_value(json_object_get(o, "cmd"));
	if (cmd && !strcmp(cmd, "status")) {
		reply(fd, status(f));
	} else if (cmd && !strcmp(cmd, "scene") && f->t.scene) {
		int rc = f->t.scene(f->t.scene_ctx, o, &err);
		reply(fd, rc ? json_pack("{s:b,s:s}", "ok", 0, "error", vt_err_msg(&err, rc)) :
			       json_pack("{s:b}", "ok", 1));
	} else if (cmd) {
		reply(fd, json_pack("{s:b,s:s}", "ok", 0, "error",
				    "unknown cmd (\"status\", \"scene\")"));
	} else {
		int rc = apply(f, o, false, &err);
		reply(fd, rc ? json_pack("{s:b,s:s}", "ok", 0, "error", vt_err_msg(&err, rc)) :
			       json_pack("{s:b}", "ok", 1));
	}
	json_decref(o);
}

static void client_read(struct simfault *f, struct client *c)
{
	ssize_t n = recv(c->fd, c->buf + c->len, sizeof(c->buf) - c->len, MSG_DONTWAIT);
	if (n <= 0) {
		if (n < 0 && (errno == EAGAIN || errno == EINTR))
			return;
		close(c->fd);
		c->fd = -1;
		c->len = 0;
		return;
	}
	c->len += (size_t)n;
	for (;;) {
		char *nl = memchr(c->buf, '\n', c->len);
		if (!nl)
			break;
		*nl = 0;
		handle_line(f, c->fd, c->buf);
		size_t used = (size_t)(nl - c->buf) + 1;
		memmove(c->buf, nl + 1, c->len - used);
		c->len -= used;
	}
	if (c->len == sizeof(c->buf)) { /* a line too long: refuse and drop the client */
		reply(c->fd, json_pack("{s:b,s:s}", "ok", 0, "error", "line longer than 4096 bytes"));
		close(c->fd);
		c->fd = -1;
		c->len = 0;
	}
}

static void *fault_thread(void *arg)
{
	struct simfault *f = arg;
	struct pollfd pfd[2 + MAX_CLIENTS];

	for (;;) {
		/* due events */
		pthread_mutex_lock(&f->lock);
		if (f->quit) {
			pthread_mutex_unlock(&f->lock);
			break;
		}
		uint64_t now = mono_ns(), next = UINT64_MAX;
		struct event due = { 0 };
		bool have = false;
		for (size_t i = 0; i < f->n_ev; i++) {
			if (f->ev[i].due_ns <= now && !have) {
				due = f->ev[i];
				f->ev[i] = f->ev[--f->n_ev];
				have = true;
				i--;
			} else if (f->ev[i].due_ns < next) {
				next = f->ev[i].due_ns;
			}
		}
		pthread_mutex_unlock(&f->lock);
		if (have) {
			struct vt_err err = { "" };
			if (apply(f, due.fault, due.end, &err))
				vt_error("sim_faults", "%s", err.msg);
			json_decref(due.fault);
			continue;
		}
		int n = 0;
		pfd[n++] = (struct pollfd){ .fd = f->wake_fd, .events = POLLIN };
		if (f->listen_fd >= 0)
			pfd[n++] = (struct pollfd){ .fd = f->listen_fd, .events = POLLIN };
		int first_client = n;
		for (int i = 0; i < MAX_CLIENTS; i++)
			if (f->cl[i].fd >= 0)
				pfd[n++] = (struct pollfd){ .fd = f->cl[i].fd, .events = POLLIN };
		int timeout = -1;
		if (next != UINT64_MAX) {
			uint64_t d = next > now ? next - now : 0;
			timeout = (int)(d / 1000000 + 1);
		}
		if (poll(pfd, (nfds_t)n, timeout) < 0 && errno != EINTR)
			break;
		if (pfd[0].revents & POLLIN) {
			uint64_t v;
			if (read(f->wake_fd, &v, sizeof(v)) < 0)
				vt_debug("sim_faults", "wake read: %s", strerror(errno));
		}
		if (f->listen_fd >= 0 && (pfd[1].revents & POLLIN)) {
			int c = accept4(f->listen_fd, NULL, NULL, SOCK_CLOEXEC);
			int slot = -1;
			for (int i = 0; c >= 0 && i < MAX_CLIENTS; i++)
				if (f->cl[i].fd < 0) {
					slot = i;
					break;
				}
			if (c >= 0 && slot < 0)
				close(c);
			else if (c >= 0)
				f->cl[slot] = (struct client){ .fd = c };
		}
		for (int k = first_client; k < n; k++) {
			if (!pfd[k].revents)
				continue;
			for (int i = 0; i < MAX_CLIENTS; i++)
				if (f->cl[i].fd == pfd[k].fd)
					client_read(f, &f->cl[i]);
		}
	}
	return NULL;
}

static int load_schedule(struct simfault *f, const char *path, struct vt_err *err)
{
	json_t *doc = NULL, *arr;
	int rc = vtj_load(path, &doc, err);
	char where[512], w2[600];

	if (rc)
		return rc;
	snprintf(where, sizeof(where), "%s", path);
	if ((rc = vtj_arr(doc, "faults", &arr, where, err)))
		goto out;
	uint64_t t0 = mono_ns();
	for (size_t i = 0; i < json_array_size(arr); i++) {
		json_t *o = json_array_get(arr, i);
		double at;
		vtj_where_index(w2, sizeof(w2), where, "faults", i);
		if ((rc = simfault_check(&f->t, o, w2, err)) ||
		    (rc = vtj_num(o, "at_s", 0, 1e7, &at, w2, err)))
			goto out;
		if (push_event(f, t0 + (uint64_t)(at * 1e9), o, false)) {
			rc = vt_errf(err, -VT_ERANGE, "%s: more than %d faults", where, MAX_EVENTS);
			goto out;
		}
	}
out:
	json_decref(doc);
	return rc;
}

static int bind_socket(struct simfault *f, const char *path, struct vt_err *err)
{
	struct sockaddr_un sa = { .sun_family = AF_UNIX };

	if (strlen(path) >= sizeof(sa.sun_path))
		return vt_errf(err, -ENAMETOOLONG, "control socket %s: path too long", path);
	snprintf(sa.sun_path, sizeof(sa.sun_path), "%s", path);
	f->listen_fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (f->listen_fd < 0)
		return vt_errf(err, -errno, "control socket: %s", strerror(errno));
	mode_t old = umask(077);
	int rc = bind(f->listen_fd, (struct sockaddr *)&sa, sizeof(sa));
	umask(old);
	if (rc < 0)
		return vt_errf(err, -errno, "control socket %s: bind: %s", path, strerror(errno));
	snprintf(f->sock_path, sizeof(f->sock_path), "%s", path);
	if (listen(f->listen_fd, MAX_CLIENTS) < 0)
		return vt_errf(err, -errno, "control socket %s: listen: %s", path, strerror(errno));
	return 0;
}

int simfault_start(const struct simfault_targets *t, const char *schedule_path,
		   const char *socket_path, struct simfault **out, struct vt_err *err)
{
	struct simfault *f = calloc(1, sizeof(*f));
	int rc;

	*out = NULL;
	if (!f)
		return vt_errf(err, -ENOMEM, "faults: out of memory");
	f->t = *t;
	f->listen_fd = -1;
	for (int i = 0; i < MAX_CLIENTS; i++)
		f->cl[i].fd = -1;
	pthread_mutex_init(&f->lock, NULL);
	f->wake_fd = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
	if (f->wake_fd < 0) {
		rc = vt_errf(err, -errno, "faults: eventfd: %s", strerror(errno));
		goto fail;
	}
	if (schedule_path && (rc = load_schedule(f, schedule_path, err)))
		goto fail;
	if (socket_path && (rc = bind_socket(f, socket_path, err)))
		goto fail;
	if ((rc = -pthread_create(&f->thread, NULL, fault_thread, f))) {
		vt_errf(err, rc, "faults: pthread_create failed");
		goto fail;
	}
	f->thread_started = true;
	*out = f;
	return 0;
fail:
	simfault_stop(f);
	return rc;
}

void simfault_stop(struct simfault *f)
{
	if (!f)
		return;
	if (f->thread_started) {
		pthread_mutex_lock(&f->lock);
		f->quit = true;
		pthread_mutex_unlock(&f->lock);
		wake(f);
		pthread_join(f->thread, NULL);
	}
	for (int i = 0; i < MAX_CLIENTS; i++)
		if (f->cl[i].fd >= 0)
			close(f->cl[i].fd);
	if (f->listen_fd >= 0)
		close(f->listen_fd);
	if (f->sock_path[0])
		unlink(f->sock_path);
	if (f->wake_fd >= 0)
		close(f->wake_fd);
	for (size_t i = 0; i < f->n_ev; i++)
		json_decref(f->ev[i].fault);
	pthread_mutex_destroy(&f->lock);
	free(f);
}
