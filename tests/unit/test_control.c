/*
 * daemon/control driven in this thread as scannerd's main loop drives it
 * (ctrl_fill, poll with timeout 0 while ctrl_has_work, ctrl_handle), over a
 * Unix socket in a scratch folder, every loop bounded by a deadline:
 * pipelined requests are all answered without another write (issue 17 A)
 * and a flood of them does not starve another client; observers (children
 * that drop to uid 65534 / 65533, so root only) are capped per uid and never
 * get the operator slots, while an operator still connects (issue 17 C);
 * the server's own methods refuse unknown params.
 */
#include <errno.h>
#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "daemon/control.h"
#include "proto/rpc.h"
#include "tests/unit/check.h"

#include "lib/monoclock.h"

#define SOCK_GID 64331

static int m_echo(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		  struct ctrl_error *e)
{
	(void)user;
	(void)peer;
	(void)e;
	*result = json_incref(params);
	return 0;
}

static const struct ctrl_method methods[] = {{"t.echo", false, m_echo}};

struct srv {
	struct ctrl_server *ctrl;
	char path[256];
	struct pollfd fds[64];
};

static int srv_open(struct srv *s, size_t max_clients, size_t operator_slots, size_t per_uid)
{
	struct ctrl_config cc;
	struct vt_err err;
	const char *dir = check_tmpdir();

	memset(s, 0, sizeof(*s));
	chmod(dir, 0755); /* the observers' children must reach the socket */
	snprintf(s->path, sizeof(s->path), "%s/ctl.sock", dir);
	memset(&cc, 0, sizeof(cc));
	cc.path = s->path;
	cc.group = "64331";
	cc.max_clients = max_clients;
	cc.operator_slots = operator_slots;
	cc.max_observers_per_uid = per_uid;
	if (ctrl_open(&cc, methods, 1, NULL, &s->ctrl, &err)) {
		printf("  ctrl_open: %s\n", err.msg);
		return -1;
	}
	return 0;
}

/*
 * One turn of the main loop: fill, poll (0 ms while buffered requests wait,
 * else up to 20 ms, also waking for extra), handle. Returns extra's revents.
 */
static short srv_step(struct srv *s, int extra)
{
	size_t n = ctrl_fill(s->ctrl, s->fds, ctrl_max_fds(s->ctrl));

	s->fds[n].fd = extra;
	s->fds[n].events = POLLIN;
	s->fds[n].revents = 0;
	if (poll(s->fds, n + 1, ctrl_has_work(s->ctrl) ? 0 : 20) < 0 && errno != EINTR)
		return POLLERR;
	ctrl_handle(s->ctrl, s->fds, n);
	return s->fds[n].revents;
}

/* Serve until fd is readable (or hung up), at most timeout_ms. */
static bool srv_until_readable(struct srv *s, int fd, int timeout_ms)
{
	long long end = mono_ms() + timeout_ms;

	while (mono_ms() < end)
		if (srv_step(s, fd))
			return true;
	return false;
}

static int raw_connect(const char *path)
{
	struct sockaddr_un sa;
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);

	memset(&sa, 0, sizeof(sa));
	sa.sun_family = AF_UNIX;
	snprintf(sa.sun_path, sizeof(sa.sun_path), "%s", path);
	if (fd >= 0 && connect(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0) {
		close(fd);
		return -1;
	}
	return fd;
}

static bool send_all(int fd, const char *buf, size_t n)
{
	while (n) {
		ssize_t w = send(fd, buf, n, MSG_NOSIGNAL);
		if (w <= 0)
			return false;
		buf += w;
		n -= (size_t)w;
	}
	return true;
}

/* Reply lines read from a client fd without blocking. */
struct replies {
	struct rpc_linebuf lb;
	int fd;
	long count;             /* complete lines taken */
	long last_id;           /* id of the last one, -1 if none */
	bool in_order;          /* every id was the one after the last */
	bool eof;
};

static void replies_init(struct replies *r, int fd)
{
	memset(r, 0, sizeof(*r));
	rpc_lb_init(&r->lb, 1u << 20);
	r->fd = fd;
	r->last_id = -1;
	r->in_order = true;
	fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
}

static void replies_take(struct replies *r)
{
	char *line;
	size_t len;

	for (int k = 0; k < 1000; k++) {
		while (rpc_lb_next(&r->lb, &line, &len) == 1) {
			json_t *doc = json_loadb(line, len, 0, NULL);
			long id = doc ? (long)json_integer_value(json_object_get(doc, "id")) : -2;
			if (id != r->last_id + 1)
				r->in_order = false;
			r->last_id = id;
			r->count++;
			json_decref(doc);
		}
		long n = rpc_lb_read(&r->lb, r->fd);
		if (n == 0)
			r->eof = true;
		if (n <= 0)
			return;
	}
}

/* Requests t.echo with ids first..first+n-1, one line each, in one buffer. */
static char *requests(long first, long n, size_t *len)
{
	size_t cap = (size_t)n * 80 + 1, off = 0;
	char *buf = malloc(cap);

	for (long i = first; buf && i < first + n; i++)
		off += (size_t)snprintf(buf + off, cap - off,
					"{\"jsonrpc\":\"2.0\",\"method\":\"t.echo\",\"id\":%ld}\n", i);
	*len = off;
	return buf;
}

/* Issue 17 A: 100 requests in one write get 100 replies, the client writing nothing more. */
static void test_pipelined(void)
{
	struct srv s;
	struct replies r;
	size_t len;
	char *req;
	int fd;

	if (srv_open(&s, 8, 2, 4)) {
		CHECK(0);
		return;
	}
	fd = raw_connect(s.path);
	CHECK(fd >= 0);
	req = requests(0, 100, &len);
	CHECK(req && send_all(fd, req, len));
	free(req);
	replies_init(&r, fd);
	for (long long end = mono_ms() + 5000; r.count < 100 && mono_ms() < end;) {
		srv_step(&s, fd);
		replies_take(&r);
	}
	CHECK(r.count == 100 && r.in_order);
	if (r.count != 100)
		printf("  %ld of 100 pipelined requests answered\n", r.count);
	/* nothing left over, so the loop may sleep again */
	CHECK(!ctrl_has_work(s.ctrl));
	rpc_lb_free(&r.lb);
	close(fd);
	ctrl_close(s.ctrl);
}

/*
 * A client with 2000 requests pipelined gets its turn like the others: a
 * second client's one request is answered while most of the first's wait.
 */
static void test_pipelined_fair(void)
{
	struct srv s;
	struct replies a, b;
	size_t len, sent = 0;
	char *req, one[128];
	long a_before_b = -1;
	int fa, fb;

	if (srv_open(&s, 8, 2, 4)) {
		CHECK(0);
		return;
	}
	fa = raw_connect(s.path);
	fb = raw_connect(s.path);
	CHECK(fa >= 0 && fb >= 0);
	replies_init(&a, fa);
	replies_init(&b, fb);
	req = requests(0, 2000, &len);
	/* as much as the socket takes now; the rest is fed in the loop below */
	while (sent < len) {
		ssize_t w = send(fa, req + sent, len - sent, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (w <= 0)
			break;
		sent += (size_t)w;
	}
	snprintf(one, sizeof(one), "{\"jsonrpc\":\"2.0\",\"method\":\"t.echo\",\"id\":0}\n");
	CHECK(send_all(fb, one, strlen(one)));
	for (long long end = mono_ms() + 10000; (a.count < 2000 || b.count < 1) && mono_ms() < end;) {
		ssize_t w = sent < len ? send(fa, req + sent, len - sent, MSG_NOSIGNAL | MSG_DONTWAIT) : 0;
		if (w > 0)
			sent += (size_t)w;
		srv_step(&s, -1);
		replies_take(&a);
		replies_take(&b);
		if (b.count && a_before_b < 0)
			a_before_b = a.count;
	}
	free(req);
	CHECK(a.count == 2000 && a.in_order && b.count == 1);
	CHECK(a_before_b >= 0 && a_before_b < 500);
	if (a_before_b < 0 || a_before_b >= 500)
		printf("  %ld of the first client's replies came before the second's one\n",
		       a_before_b);
	rpc_lb_free(&a.lb);
	rpc_lb_free(&b.lb);
	close(fa);
	close(fb);
	ctrl_close(s.ctrl);
}

/* One call on a fresh connection; the reply line in buf (5 s), false if none. */
static bool call_line(struct srv *s, int fd, const char *req, char *buf, size_t size)
{
	size_t n = 0;

	/* a refused peer's send may fail: its error line is still there to read */
	(void)send_all(fd, req, strlen(req));
	for (long long end = mono_ms() + 5000; mono_ms() < end && n + 1 < size;) {
		if (s && !srv_until_readable(s, fd, 100))
			continue;
		struct pollfd p = {fd, POLLIN, 0};
		if (!s && poll(&p, 1, 100) <= 0)
			continue;
		ssize_t r = read(fd, buf + n, 1);
		if (r <= 0)
			break;
		if (buf[n] == '\n') {
			buf[n] = 0;
			return true;
		}
		n++;
	}
	buf[n] = 0;
	return false;
}

static void test_builtin_params(void)
{
	static const struct {
		const char *req, *want;
	} cases[] = {
		{"{\"jsonrpc\":\"2.0\",\"method\":\"rpc.methods\",\"params\":{\"bogus\":1},\"id\":1}\n",
		 "unknown parameter \\\"bogus\\\""},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"events.subscribe\",\"params\":{\"events\":[\"all\"],"
		 "\"topic\":\"x\"},\"id\":2}\n",
		 "unknown parameter \\\"topic\\\""},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"events.subscribe\",\"params\":{\"events\":[\"state\"]},"
		 "\"id\":3}\n",
		 "\"subscribed\":true"},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"rpc.methods\",\"params\":{},\"id\":4}\n",
		 "\"you_are_operator\":true"},
	};
	struct srv s;
	char buf[4096];
	int fd;

	if (srv_open(&s, 8, 2, 4)) {
		CHECK(0);
		return;
	}
	fd = raw_connect(s.path);
	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		bool got = call_line(&s, fd, cases[i].req, buf, sizeof(buf));
		bool want_error = strstr(cases[i].want, "unknown") != NULL;
		if (!got || !strstr(buf, cases[i].want) ||
		    (want_error && !strstr(buf, "\"code\":-32602"))) {
			printf("  case %zu: \"%s\"\n", i, buf);
			CHECK(0);
		}
	}
	close(fd);
	ctrl_close(s.ctrl);
	/* a configuration that leaves observers no slot is refused */
	{
		struct ctrl_config cc;
		struct ctrl_server *c = NULL;
		struct vt_err err;
		memset(&cc, 0, sizeof(cc));
		cc.path = s.path;
		cc.max_clients = 4;
		cc.operator_slots = 4;
		CHECK(ctrl_open(&cc, methods, 1, NULL, &c, &err) == -VT_ECONFIG && !c);
		CHECK(strstr(err.msg, "operator_slots (4) must be below max_clients (4)") != NULL);
	}
}

/*
 * An observer child: uid/gid `uid` in the socket's group, opens n
 * connections one after the other, calls t.echo on each and writes one
 * letter per connection to report: 'a' answered, 'u' refused by the per-uid
 * cap, 'r' refused for the operator slots, 'f' refused as full, '?' else;
 * then '\n' and the first refusal's message. It keeps the connections open
 * until release is readable (or 30 s).
 */
struct observer {
	pid_t pid;
	int report, release;
	char letters[64], message[512];
};

static char refusal_letter(const char *line)
{
	if (strstr(line, "\"result\""))
		return 'a';
	if (!strstr(line, "-32003"))
		return '?';
	if (strstr(line, "max_observers_per_uid"))
		return 'u';
	if (strstr(line, "operator_slots"))
		return 'r';
	if (strstr(line, "max_clients"))
		return 'f';
	return '?';
}

static int observer_start(struct observer *o, const char *path, uid_t uid, int n)
{
	int rep[2], rel[2];
	gid_t groups[1] = {SOCK_GID};

	memset(o, 0, sizeof(*o));
	if (pipe2(rep, O_CLOEXEC) || pipe2(rel, O_CLOEXEC))
		return -1;
	o->pid = fork();
	if (o->pid < 0)
		return -1;
	if (o->pid == 0) {
		char out[80] = "", line[1024] = "";
		int fd[64], k = 0;
		close(rep[0]);
		close(rel[1]);
		if (setgroups(1, groups) || setgid((gid_t)uid) || setuid(uid))
			_exit(100);
		for (int i = 0; i < n && i < 64; i++) {
			char l[1024] = "";
			fd[k] = raw_connect(path);
			if (fd[k] < 0) {
				out[i] = 'c';
				continue;
			}
			call_line(NULL, fd[k], "{\"jsonrpc\":\"2.0\",\"method\":\"t.echo\",\"id\":1}\n", l,
				  sizeof(l));
			out[i] = refusal_letter(l);
			if (out[i] != 'a' && !line[0])
				snprintf(line, sizeof(line), "%s", l);
			k++;
		}
		dprintf(rep[1], "%s\n%s\n", out, line);
		struct pollfd p = {rel[0], POLLIN, 0};
		poll(&p, 1, 30000);
		_exit(0);
	}
	close(rep[1]);
	close(rel[0]);
	o->report = rep[0];
	o->release = rel[1];
	return 0;
}

/* Serve until the observer has reported (10 s); its letters and message. */
static bool observer_wait_report(struct srv *s, struct observer *o)
{
	char buf[1600];
	size_t n = 0;

	for (long long end = mono_ms() + 10000; mono_ms() < end && n + 1 < sizeof(buf);) {
		if (!srv_until_readable(s, o->report, 100))
			continue;
		ssize_t r = read(o->report, buf + n, sizeof(buf) - 1 - n);
		if (r <= 0)
			break;
		n += (size_t)r;
		buf[n] = 0;
		char *nl = strchr(buf, '\n');
		if (nl && strchr(nl + 1, '\n')) {
			*nl = 0;
			*strchr(nl + 1, '\n') = 0;
			snprintf(o->letters, sizeof(o->letters), "%s", buf);
			snprintf(o->message, sizeof(o->message), "%s", nl + 1);
			return true;
		}
	}
	return false;
}

static void observer_end(struct srv *s, struct observer *o)
{
	int st;

	if (o->pid <= 0)
		return;
	close(o->release);
	/* its connections close as it exits; serve while waiting (bounded) */
	for (int k = 0; k < 500 && waitpid(o->pid, &st, WNOHANG) == 0; k++)
		srv_step(s, -1);
	if (waitpid(o->pid, &st, WNOHANG) == 0) {
		kill(o->pid, SIGKILL);
		waitpid(o->pid, &st, 0);
	}
	close(o->report);
	o->pid = 0;
}

/* An operator (this process, root) calls t.echo on a new connection: the reply line. */
static bool operator_call(struct srv *s, int *fd, char *buf, size_t size)
{
	*fd = raw_connect(s->path);
	return *fd >= 0 &&
	       call_line(s, *fd, "{\"jsonrpc\":\"2.0\",\"method\":\"t.echo\",\"id\":7}\n", buf, size);
}

/* Issue 17 C: one observer uid holding its cap locks nobody out. */
static void test_observer_cap(void)
{
	struct srv s;
	struct observer o;
	struct ctrl_stats st;
	char buf[1024];
	int fd = -1;

	if (geteuid() != 0) {
		SKIP("needs root to drop to another uid in a child");
		return;
	}
	if (srv_open(&s, 16, 4, 3) || observer_start(&o, s.path, 65534, 5)) {
		CHECK(0);
		return;
	}
	CHECK(observer_wait_report(&s, &o));
	CHECK(!strcmp(o.letters, "aaauu"));
	CHECK(strstr(o.message, "too many clients from uid 65534") != NULL);
	if (strcmp(o.letters, "aaauu"))
		printf("  observer got \"%s\": %s\n", o.letters, o.message);
	/* the observer still holds 3: an operator connects and is served */
	CHECK(operator_call(&s, &fd, buf, sizeof(buf)) && strstr(buf, "\"result\""));
	ctrl_get_stats(s.ctrl, &st);
	CHECK(st.refused_per_uid == 2 && st.refused_full == 0 && st.clients == 4);
	close(fd);
	observer_end(&s, &o);
	ctrl_close(s.ctrl);
}

/*
 * Issue 17 C: observers of two uids fill what they may (max_clients -
 * operator_slots); the next observer is told the rest is kept for
 * operators, and operators still get every slot up to max_clients.
 */
static void test_operator_slots(void)
{
	struct srv s;
	struct observer o1, o2;
	char buf[1024];
	int fd[8], n_ok = 0;

	if (geteuid() != 0) {
		SKIP("needs root to drop to other uids in children");
		return;
	}
	if (srv_open(&s, 8, 4, 3) || observer_start(&o1, s.path, 65534, 3)) {
		CHECK(0);
		return;
	}
	CHECK(observer_wait_report(&s, &o1) && !strcmp(o1.letters, "aaa"));
	CHECK(observer_start(&o2, s.path, 65533, 3) == 0);
	CHECK(observer_wait_report(&s, &o2));
	CHECK(!strcmp(o2.letters, "arr"));
	CHECK(strstr(o2.message, "the last 4 of 8 connections are kept for operators") != NULL);
	if (strcmp(o2.letters, "arr"))
		printf("  second observer got \"%s\": %s\n", o2.letters, o2.message);
	for (int i = 0; i < 4; i++)
		if (operator_call(&s, &fd[i], buf, sizeof(buf)) && strstr(buf, "\"result\""))
			n_ok++;
	CHECK(n_ok == 4);
	/* all 8 taken: even an operator is told, naming max_clients */
	CHECK(operator_call(&s, &fd[4], buf, sizeof(buf)) && refusal_letter(buf) == 'f');
	for (int i = 0; i < 5; i++)
		if (fd[i] >= 0)
			close(fd[i]);
	observer_end(&s, &o1);
	observer_end(&s, &o2);
	ctrl_close(s.ctrl);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	signal(SIGPIPE, SIG_IGN);
	RUN(test_pipelined);
	RUN(test_pipelined_fair);
	RUN(test_builtin_params);
	RUN(test_observer_cap);
	RUN(test_operator_slots);
	return check_done();
}
