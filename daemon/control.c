#include "daemon/control.h"

#include <errno.h>
#include <fcntl.h>
#include <grp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include "lib/log.h"
#include "proto/rpc.h"

/*
 * One client's turn in a ctrl_handle(): at most this many requests, blank
 * lines and reads; what is left waits for the next turn (ctrl_has_work()).
 */
#define MAX_REQUESTS_PER_TURN 64
#define MAX_BLANK_PER_TURN 65536
#define MAX_READS_PER_TURN 4
#define MAX_PEER_GROUPS 256

struct conn {
	int fd;
	struct ctrl_peer peer;
	struct rpc_linebuf in;
	struct rpc_outbuf out;
	unsigned topics;        /* subscribed event topics */
	bool closing;           /* flush what is queued, then close */
	bool dead;              /* close now */
};

struct ctrl_server {
	int listen_fd;
	char path[108];
	struct ctrl_config cfg;
	bool have_operator_gid;
	gid_t operator_gid;
	const struct ctrl_method *methods;
	size_t n_methods;
	void *user;
	struct conn **client; /* max_clients slots, NULL when free */
	size_t n_clients;
	struct conn **fill_map; /* which client each filled fd after the first is */
	size_t n_filled;
	unsigned long serial;
	struct ctrl_stats stats;
};

bool ctrl_parse_group(const char *name, gid_t *gid)
{
	char buf[16384], *end;
	struct group gr, *res = NULL;
	long v;

	if (!name || !*name)
		return false;
	errno = 0;
	v = strtol(name, &end, 10);
	if (!*end && !errno && v >= 0) {
		*gid = (gid_t)v;
		return true;
	}
	if (getgrnam_r(name, &gr, buf, sizeof(buf), &res) != 0 || !res)
		return false;
	*gid = res->gr_gid;
	return true;
}

/* Defaults for the zero fields of cfg; -VT_ECONFIG if its limits leave observers no slot. */
static int config_check(struct ctrl_config *cfg, struct vt_err *err)
{
	if (cfg->max_clients == 0)
		cfg->max_clients = 64;
	if (cfg->max_line_bytes == 0)
		cfg->max_line_bytes = RPC_MAX_LINE_DEFAULT;
	if (cfg->max_output_bytes == 0)
		cfg->max_output_bytes = 4u << 20;
	if (cfg->operator_slots >= cfg->max_clients)
		return vt_errf(err, -VT_ECONFIG,
			       "control socket %s: operator_slots (%zu) must be below max_clients "
			       "(%zu): observers would have no slot",
			       cfg->path, cfg->operator_slots, cfg->max_clients);
	return 0;
}

int ctrl_open(const struct ctrl_config *cfg, const struct ctrl_method *methods,
	      size_t n_methods, void *user, struct ctrl_server **out, struct vt_err *err)
{
	struct sockaddr_un sa;
	struct ctrl_server *srv;
	gid_t gid;
	int rc, fd;

	*out = NULL;
	if (!cfg->path || strlen(cfg->path) >= sizeof(sa.sun_path))
		return vt_errf(err, -ENAMETOOLONG, "control socket %s: path longer than %zu",
			       cfg->path ? cfg->path : "(null)", sizeof(sa.sun_path) - 1);
	srv = calloc(1, sizeof(*srv));
	if (!srv)
		return vt_errf(err, -ENOMEM, "control socket: out of memory");
	srv->cfg = *cfg;
	if ((rc = config_check(&srv->cfg, err)))
		goto out_free;
	snprintf(srv->path, sizeof(srv->path), "%s", cfg->path);
	srv->methods = methods;
	srv->n_methods = n_methods;
	srv->user = user;
	srv->listen_fd = -1;
	srv->client = calloc(srv->cfg.max_clients, sizeof(*srv->client));
	srv->fill_map = calloc(srv->cfg.max_clients, sizeof(*srv->fill_map));
	if (!srv->client || !srv->fill_map) {
		rc = vt_errf(err, -ENOMEM, "control socket: out of memory");
		goto out_free;
	}
	if (cfg->operator_group && *cfg->operator_group) {
		if (!ctrl_parse_group(cfg->operator_group, &srv->operator_gid)) {
			rc = vt_errf(err, -VT_ECONFIG, "control socket: operator group \"%s\" is unknown",
				     cfg->operator_group);
			goto out_free;
		}
		srv->have_operator_gid = true;
	}

	fd = socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
	if (fd < 0) {
		rc = vt_errf(err, -errno, "control socket %s: socket: %s", srv->path,
			     strerror(errno));
		goto out_free;
	}
	srv->listen_fd = fd;
	memset(&sa, 0, sizeof(sa));
	sa.sun_family = AF_UNIX;
	memcpy(sa.sun_path, srv->path, strlen(srv->path) + 1);
	{
		/* a live daemon answers connect(); a stale socket file does not */
		int probe = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
		bool live = probe >= 0 && connect(probe, (struct sockaddr *)&sa, sizeof(sa)) == 0;
		if (probe >= 0)
			close(probe);
		if (live) {
			rc = vt_errf(err, -EADDRINUSE,
				     "control socket %s: another scannerd is listening there",
				     srv->path);
			goto out_close;
		}
	}
	/*
	 * Bound under a temporary name, given mode 0660 and the configured group
	 * (connecting needs group membership), listening, and only then renamed
	 * into place: a client never sees the socket with other permissions, and
	 * a stale socket file is replaced in one step.
	 */
	if (strlen(srv->path) + 5 > sizeof(sa.sun_path)) {
		rc = vt_errf(err, -ENAMETOOLONG, "control socket %s: path longer than %zu",
			     srv->path, sizeof(sa.sun_path) - 5);
		goto out_close;
	}
	snprintf(sa.sun_path, sizeof(sa.sun_path), "%s.new", srv->path);
	unlink(sa.sun_path);
	if (bind(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0) {
		rc = vt_errf(err, -errno, "control socket %s: bind: %s", sa.sun_path,
			     strerror(errno));
		goto out_close;
	}
	if (chmod(sa.sun_path, 0660) < 0) {
		rc = vt_errf(err, -errno, "control socket %s: chmod: %s", sa.sun_path,
			     strerror(errno));
		goto out_unlink;
	}
	if (cfg->group && *cfg->group) {
		if (!ctrl_parse_group(cfg->group, &gid)) {
			rc = vt_errf(err, -VT_ECONFIG, "control socket %s: group \"%s\" is unknown",
				     srv->path, cfg->group);
			goto out_unlink;
		}
		if (chown(sa.sun_path, (uid_t)-1, gid) < 0) {
			rc = vt_errf(err, -errno, "control socket %s: chown to group %s: %s",
				     srv->path, cfg->group, strerror(errno));
			goto out_unlink;
		}
	}
	if (listen(fd, 128) < 0) {
		rc = vt_errf(err, -errno, "control socket %s: listen: %s", srv->path,
			     strerror(errno));
		goto out_unlink;
	}
	if (rename(sa.sun_path, srv->path) < 0) {
		rc = vt_errf(err, -errno, "control socket: renaming %s to %s: %s", sa.sun_path,
			     srv->path, strerror(errno));
		goto out_unlink;
	}
	*out = srv;
	return 0;
out_unlink:
	unlink(sa.sun_path);
out_close:
	close(fd);
out_free:
	free(srv->client);
	free(srv->fill_map);
	free(srv);
	return rc;
}

static void client_free(struct conn *c)
{
	if (!c)
		return;
	if (c->fd >= 0)
		close(c->fd);
	rpc_lb_free(&c->in);
	rpc_ob_free(&c->out);
	free(c);
}

void ctrl_close(struct ctrl_server *srv)
{
	if (!srv)
		return;
	for (size_t i = 0; i < srv->cfg.max_clients; i++)
		client_free(srv->client[i]);
	if (srv->listen_fd >= 0) {
		close(srv->listen_fd);
		unlink(srv->path);
	}
	free(srv->client);
	free(srv->fill_map);
	free(srv);
}

size_t ctrl_max_fds(const struct ctrl_server *srv) { return srv->cfg.max_clients + 1; }

static bool peer_is_operator(const struct ctrl_server *srv, int fd, const struct ucred *cr)
{
	gid_t groups[MAX_PEER_GROUPS];
	socklen_t len = sizeof(groups);

	if (cr->uid == 0 || cr->uid == geteuid())
		return true;
	if (!srv->have_operator_gid)
		return false;
	if (cr->gid == srv->operator_gid)
		return true;
#ifdef SO_PEERGROUPS
	if (getsockopt(fd, SOL_SOCKET, SO_PEERGROUPS, groups, &len) == 0) {
		for (size_t i = 0; i < len / sizeof(gid_t); i++)
			if (groups[i] == srv->operator_gid)
				return true;
	}
#endif
	return false;
}

/* Queue a line for c; a client that no longer reads is marked dead. */
static void client_send(struct ctrl_server *srv, struct conn *c, char *line, size_t len)
{
	if (!line) {
		vt_error("control", "client %lu: out of memory encoding a reply", c->peer.serial);
		c->dead = true;
		return;
	}
	if (!c->dead && rpc_ob_append(&c->out, line, len) != 0) {
		vt_warn("control", "client %lu (pid %d): dropped: %zu bytes unread (limit %zu)",
			c->peer.serial, (int)c->peer.pid, rpc_ob_pending(&c->out),
			srv->cfg.max_output_bytes);
		srv->stats.dropped_slow++;
		c->dead = true;
	}
	free(line);
	if (!c->dead) {
		int rc = rpc_ob_flush(&c->out, c->fd);
		if (rc) {
			vt_debug("control", "client %lu: write: %s", c->peer.serial, vt_strerror(rc));
			c->dead = true;
		}
	}
}

/* Observer connections of uid now. */
static size_t observers_of(const struct ctrl_server *srv, uid_t uid)
{
	size_t n = 0;

	for (size_t i = 0; i < srv->cfg.max_clients; i++) {
		const struct conn *c = srv->client[i];
		if (c && !c->dead && !c->peer.operator && c->peer.uid == uid)
			n++;
	}
	return n;
}

/*
 * Whether a new peer gets a slot: operators get any of max_clients;
 * observers none of the last operator_slots, and at most
 * max_observers_per_uid per uid. On refusal, msg and *data say why (data
 * names the setting) and the refusal is counted.
 */
static bool admit(struct ctrl_server *srv, const struct ctrl_peer *p, char *msg, size_t size,
		  json_t **data)
{
	const struct ctrl_config *cfg = &srv->cfg;
	unsigned long *count;
	const char *setting;
	size_t limit;

	if (srv->n_clients >= cfg->max_clients) {
		snprintf(msg, size, "too many clients connected (%zu, the max_clients limit)",
			 cfg->max_clients);
		setting = "max_clients";
		limit = cfg->max_clients;
		count = &srv->stats.refused_full;
	} else if (p->operator) {
		return true;
	} else if (cfg->max_observers_per_uid &&
		   observers_of(srv, p->uid) >= cfg->max_observers_per_uid) {
		snprintf(msg, size,
			 "too many clients from uid %d: it holds %zu observer connections, the "
			 "max_observers_per_uid limit",
			 (int)p->uid, cfg->max_observers_per_uid);
		setting = "max_observers_per_uid";
		limit = cfg->max_observers_per_uid;
		count = &srv->stats.refused_per_uid;
	} else if (srv->n_clients >= cfg->max_clients - cfg->operator_slots) {
		snprintf(msg, size,
			 "too many clients connected: the last %zu of %zu connections are kept "
			 "for operators (operator_slots)",
			 cfg->operator_slots, cfg->max_clients);
		setting = "operator_slots";
		limit = cfg->operator_slots;
		count = &srv->stats.refused_reserved;
	} else {
		return true;
	}
	/* a recurring refusal is logged once, then counted (ctrl_get_stats) */
	if ((*count)++ == 0)
		vt_warn("control", "pid %d uid %d refused: %s (further refusals are counted)",
			(int)p->pid, (int)p->uid, msg);
	*data = json_pack("{s:s, s:I}", "setting", setting, "limit", (json_int_t)limit);
	return false;
}

/* Take one connection from the backlog; false when there was none. */
static bool accept_one(struct ctrl_server *srv)
{
	struct ucred cr;
	socklen_t len = sizeof(cr);
	struct ctrl_peer peer;
	struct conn *c;
	char msg[256];
	json_t *data = NULL;
	size_t slot;
	int fd;

	fd = accept4(srv->listen_fd, NULL, NULL, SOCK_NONBLOCK | SOCK_CLOEXEC);
	if (fd < 0) {
		if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR &&
		    errno != ECONNABORTED)
			vt_warn("control", "accept: %s", strerror(errno));
		return false;
	}
	if (getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cr, &len) < 0) {
		vt_warn("control", "SO_PEERCRED: %s; connection refused", strerror(errno));
		close(fd);
		return true;
	}
	memset(&peer, 0, sizeof(peer));
	peer.pid = cr.pid;
	peer.uid = cr.uid;
	peer.gid = cr.gid;
	peer.operator = peer_is_operator(srv, fd, &cr);
	if (!admit(srv, &peer, msg, sizeof(msg), &data)) {
		size_t n;
		char *line = rpc_error_line(NULL, RPC_TOO_MANY_CLIENTS, msg, data, &n);
		if (line && send(fd, line, n, MSG_NOSIGNAL | MSG_DONTWAIT) < 0) {
			/* best effort: the peer is closed either way */
		}
		free(line);
		close(fd);
		return true;
	}
	c = calloc(1, sizeof(*c));
	if (!c) {
		close(fd);
		return true;
	}
	c->fd = fd;
	c->peer = peer;
	c->peer.serial = ++srv->serial;
	rpc_lb_init(&c->in, srv->cfg.max_line_bytes);
	rpc_ob_init(&c->out, srv->cfg.max_output_bytes);
	for (slot = 0; srv->client[slot]; slot++)
		;
	srv->client[slot] = c;
	srv->n_clients++;
	srv->stats.accepted++;
	vt_debug("control", "client %lu connected: pid %d uid %d gid %d (%s)", c->peer.serial,
		 (int)cr.pid, (int)cr.uid, (int)cr.gid, c->peer.operator ? "operator" : "observer");
	return true;
}

static unsigned parse_topics(json_t *params, char *msg, size_t size)
{
	static const struct {
		const char *name;
		unsigned bit;
	} names[] = {{"progress", CTRL_EV_PROGRESS}, {"viewpoint", CTRL_EV_VIEWPOINT},
		     {"fault", CTRL_EV_FAULT},       {"state", CTRL_EV_STATE},
		     {"rig", CTRL_EV_RIG},           {"all", CTRL_EV_ALL}};
	json_t *ev = json_object_get(params, "events"), *v;
	unsigned mask = 0;
	size_t i;

	if (!ev)
		return CTRL_EV_ALL;
	if (!json_is_array(ev) || json_array_size(ev) == 0) {
		snprintf(msg, size, "params.events must be a non-empty array of topic names");
		return 0;
	}
	json_array_foreach(ev, i, v)
	{
		size_t k;
		for (k = 0; k < sizeof(names) / sizeof(names[0]); k++)
			if (json_is_string(v) && !strcmp(json_string_value(v), names[k].name))
				break;
		if (k == sizeof(names) / sizeof(names[0])) {
			snprintf(msg, size,
				 "params.events[%zu]: not one of progress, viewpoint, fault, state, rig, all",
				 i);
			return 0;
		}
		mask |= names[k].bit;
	}
	return mask;
}

/* -32602 naming the first member of params not in allowed (NULL-terminated). */
static bool unknown_param(json_t *params, const char *const *allowed, char *msg, size_t size)
{
	const char *key;
	json_t *v;

	json_object_foreach(params, key, v)
	{
		const char *const *a;
		for (a = allowed; *a && strcmp(*a, key); a++)
			;
		if (!*a) {
			snprintf(msg, size, "unknown parameter \"%.100s\"", key);
			return true;
		}
	}
	return false;
}

/* The server's own methods; NULL if req is not one of them. */
static char *serve_builtin(struct ctrl_server *srv, struct conn *c,
			   const struct rpc_request *req, size_t *n)
{
	static const char *const subscribe_params[] = {"events", NULL};
	static const char *const no_params[] = {NULL};
	char msg[512];

	if (!strcmp(req->method, "events.subscribe")) {
		unsigned mask = 0;
		if (!unknown_param(req->params, subscribe_params, msg, sizeof(msg)))
			mask = parse_topics(req->params, msg, sizeof(msg));
		if (!mask) {
			srv->stats.errors++;
			return rpc_error_line(req->id, RPC_INVALID_PARAMS, msg, NULL, n);
		}
		c->topics = mask;
		return rpc_result_line(req->id, json_pack("{s:b}", "subscribed", 1), n);
	}
	if (!strcmp(req->method, "rpc.methods")) {
		json_t *arr;
		if (unknown_param(req->params, no_params, msg, sizeof(msg))) {
			srv->stats.errors++;
			return rpc_error_line(req->id, RPC_INVALID_PARAMS, msg, NULL, n);
		}
		arr = json_array();
		for (size_t i = 0; i < srv->n_methods; i++)
			json_array_append_new(arr, json_pack("{s:s, s:b}", "name",
							     srv->methods[i].name, "operator",
							     srv->methods[i].operator_only));
		json_array_append_new(arr, json_pack("{s:s, s:b}", "name", "events.subscribe",
						     "operator", 0));
		return rpc_result_line(req->id, json_pack("{s:o, s:b}", "methods", arr,
							  "you_are_operator", c->peer.operator),
				       n);
	}
	return NULL;
}

static void serve_request(struct ctrl_server *srv, struct conn *c, char *line, size_t len)
{
	struct rpc_request req;
	char msg[512];
	json_t *result = NULL;
	char *out = NULL;
	size_t n = 0;
	int code;

	srv->stats.requests++;
	code = rpc_parse_request(line, len, &req, msg, sizeof(msg));
	if (code) {
		srv->stats.errors++;
		out = rpc_error_line(req.id, code, msg, NULL, &n);
		goto reply;
	}
	out = serve_builtin(srv, c, &req, &n);
	if (out)
		goto reply;
	for (size_t i = 0; i < srv->n_methods; i++) {
		const struct ctrl_method *m = &srv->methods[i];
		struct ctrl_error e;
		if (strcmp(m->name, req.method))
			continue;
		if (m->operator_only && !c->peer.operator) {
			srv->stats.errors++;
			snprintf(msg, sizeof(msg),
				 "permission denied: %s needs an operator (uid %d is an observer; "
				 "operators are root, the daemon's user%s%s)",
				 m->name, (int)c->peer.uid,
				 srv->have_operator_gid ? " and group " : "",
				 srv->have_operator_gid ? srv->cfg.operator_group : "");
			out = rpc_error_line(req.id, RPC_PERMISSION_DENIED, msg, NULL, &n);
			goto reply;
		}
		memset(&e, 0, sizeof(e));
		code = m->fn(srv->user, &c->peer, req.params, &result, &e);
		if (code) {
			srv->stats.errors++;
			json_decref(result);
			out = rpc_error_line(req.id, code, e.message[0] ? e.message : "failed",
					     e.data, &n);
		} else {
			json_decref(e.data);
			out = rpc_result_line(req.id, result, &n);
		}
		goto reply;
	}
	srv->stats.errors++;
	snprintf(msg, sizeof(msg), "method \"%.128s\" not found (rpc.methods lists them)",
		 req.method);
	out = rpc_error_line(req.id, RPC_METHOD_NOT_FOUND, msg, NULL, &n);
reply:
	/* JSON-RPC: notifications (no id) get no answer, even on error */
	if (req.doc && !req.id && code != RPC_PARSE_ERROR)
		free(out);
	else
		client_send(srv, c, out, n);
	rpc_request_free(&req);
}

/* A line past max_message_bytes: say so, then close (the stream cannot go on). */
static void client_too_long(struct ctrl_server *srv, struct conn *c)
{
	char msg[128], *eline;
	size_t n = 0;

	snprintf(msg, sizeof(msg), "request line longer than %zu bytes", srv->cfg.max_line_bytes);
	srv->stats.dropped_bad++;
	vt_warn("control", "client %lu (pid %d): %s; closing", c->peer.serial, (int)c->peer.pid,
		msg);
	eline = rpc_error_line(NULL, RPC_INVALID_REQUEST, msg, NULL, &n);
	client_send(srv, c, eline, n);
	c->closing = true;
}

/*
 * One turn of c: serve the lines it has buffered, reading (when readable,
 * and only once no complete line is left: the input budget of rpc.h) up to
 * MAX_READS_PER_TURN times, within the turn's request and blank-line
 * budgets. Lines left over wait in c->in for the next turn, which
 * ctrl_has_work() announces; so pipelined requests never need another write
 * to be answered, and a client that floods gets one turn like the others.
 */
static void client_turn(struct ctrl_server *srv, struct conn *c, bool readable)
{
	int requests = 0, blank = 0, reads = 0;
	char *line;
	size_t len;

	while (!c->dead && !c->closing && requests < MAX_REQUESTS_PER_TURN &&
	       blank < MAX_BLANK_PER_TURN) {
		int got = rpc_lb_next(&c->in, &line, &len);
		long r;
		if (got < 0) {
			client_too_long(srv, c);
			return;
		}
		if (got > 0) {
			if (len) {
				requests++;
				serve_request(srv, c, line, len);
			} else {
				blank++;
			}
			continue;
		}
		if (!readable || reads == MAX_READS_PER_TURN)
			return;
		reads++;
		r = rpc_lb_read(&c->in, c->fd);
		if (r == -E2BIG || r > 0)
			continue; /* the next rpc_lb_next() reports an overlong line */
		if (r == 0) {
			c->closing = true; /* peer shut down its side: answer what was asked */
			return;
		}
		if (r != -EAGAIN)
			c->dead = true;
		return;
	}
}

static void reap(struct ctrl_server *srv)
{
	for (size_t i = 0; i < srv->cfg.max_clients; i++) {
		struct conn *c = srv->client[i];
		if (!c)
			continue;
		if (c->closing && !c->dead && rpc_ob_pending(&c->out) == 0)
			c->dead = true;
		if (c->dead) {
			vt_debug("control", "client %lu closed", c->peer.serial);
			client_free(c);
			srv->client[i] = NULL;
			srv->n_clients--;
		}
	}
}

/* Complete lines wait in c's buffer: its next turn needs no poll event. */
static bool client_has_work(struct conn *c)
{
	return !c->dead && !c->closing && rpc_lb_ready(&c->in);
}

bool ctrl_has_work(struct ctrl_server *srv)
{
	for (size_t i = 0; i < srv->cfg.max_clients; i++)
		if (srv->client[i] && client_has_work(srv->client[i]))
			return true;
	return false;
}

size_t ctrl_fill(struct ctrl_server *srv, struct pollfd *fds, size_t cap)
{
	size_t n = 0;

	reap(srv);
	srv->n_filled = 0;
	if (cap == 0)
		return 0;
	fds[n].fd = srv->listen_fd;
	fds[n].events = POLLIN;
	fds[n].revents = 0;
	n++;
	for (size_t i = 0; i < srv->cfg.max_clients && n < cap; i++) {
		struct conn *c = srv->client[i];
		if (!c)
			continue;
		/* no POLLIN while lines wait: nothing more is read until they are served */
		fds[n].fd = c->fd;
		fds[n].events = (short)((c->closing || client_has_work(c) ? 0 : POLLIN) |
					(rpc_ob_pending(&c->out) ? POLLOUT : 0));
		fds[n].revents = 0;
		srv->fill_map[srv->n_filled++] = c;
		n++;
	}
	return n;
}

void ctrl_handle(struct ctrl_server *srv, const struct pollfd *fds, size_t n)
{
	if (n && (fds[0].revents & POLLIN))
		for (int k = 0; k < 32 && accept_one(srv); k++)
			;
	for (size_t i = 1; i < n && i - 1 < srv->n_filled; i++) {
		struct conn *c = srv->fill_map[i - 1];
		short re = fds[i].revents;
		bool readable = re & (POLLIN | POLLHUP | POLLERR);
		if (c->dead)
			continue;
		if (re & POLLOUT) {
			int rc = rpc_ob_flush(&c->out, c->fd);
			if (rc)
				c->dead = true;
		}
		if (readable || client_has_work(c))
			client_turn(srv, c, readable);
		/* hung up with nothing left to read or serve */
		if ((re & (POLLHUP | POLLERR)) && !(re & POLLIN) && !client_has_work(c))
			c->dead = true;
	}
	srv->n_filled = 0;
	reap(srv);
}

void ctrl_broadcast(struct ctrl_server *srv, unsigned topic, const char *method,
		    json_t *params)
{
	char *line;
	size_t n;

	line = rpc_notify_line(method, params, &n);
	if (!line)
		return;
	for (size_t i = 0; i < srv->cfg.max_clients; i++) {
		struct conn *c = srv->client[i];
		if (!c || c->dead || !(c->topics & topic))
			continue;
		char *copy = malloc(n);
		if (!copy) {
			c->dead = true;
			continue;
		}
		memcpy(copy, line, n);
		client_send(srv, c, copy, n);
	}
	free(line);
}

void ctrl_get_stats(const struct ctrl_server *srv, struct ctrl_stats *st)
{
	*st = srv->stats;
	st->clients = srv->n_clients;
}
