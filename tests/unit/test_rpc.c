/*
 * proto/rpc (codec, bounded buffers) and daemon/control (the socket server)
 * driven by real clients over a Unix socket: malformed JSON, an oversized
 * line, unknown methods, wrong params, notifications, 100 concurrent
 * clients, a client that never reads, and the operator / observer split
 * (children that drop to uid 65534 with or without the operator group).
 */
#include <errno.h>
#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "daemon/control.h"
#include "proto/client.h"
#include "proto/rpc.h"
#include "tests/unit/check.h"

#include "lib/monoclock.h"

/* ---- codec ---- */

static void test_parse_requests(void)
{
	struct rpc_request r;
	char msg[256];
	int rc;

	const char *ok = "{\"jsonrpc\":\"2.0\",\"method\":\"a.b\",\"params\":{\"x\":1},\"id\":7}";
	rc = rpc_parse_request(ok, strlen(ok), &r, msg, sizeof(msg));
	CHECK(rc == 0 && !strcmp(r.method, "a.b") && json_integer_value(r.id) == 7);
	CHECK(json_integer_value(json_object_get(r.params, "x")) == 1);
	rpc_request_free(&r);
	/* a notification has no id */
	const char *n = "{\"jsonrpc\":\"2.0\",\"method\":\"a\"}";
	CHECK(rpc_parse_request(n, strlen(n), &r, msg, sizeof(msg)) == 0 && r.id == NULL);
	rpc_request_free(&r);

	static const struct {
		const char *line;
		int code;
		bool id_known;
	} bad[] = {
		{"{\"jsonrpc\":\"2.0\",\"method\":", RPC_PARSE_ERROR, false},
		{"not json", RPC_PARSE_ERROR, false},
		{"[1,2]", RPC_INVALID_REQUEST, false},
		{"42", RPC_INVALID_REQUEST, false},
		{"{\"method\":\"a\",\"id\":1}", RPC_INVALID_REQUEST, true},
		{"{\"jsonrpc\":\"1.0\",\"method\":\"a\",\"id\":1}", RPC_INVALID_REQUEST, true},
		{"{\"jsonrpc\":\"2.0\",\"method\":5,\"id\":1}", RPC_INVALID_REQUEST, true},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"a\",\"id\":{}}", RPC_INVALID_REQUEST, false},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"a\",\"params\":[1],\"id\":1}", RPC_INVALID_PARAMS, true},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"a\",\"params\":3,\"id\":\"x\"}", RPC_INVALID_PARAMS, true},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"a\",\"extra\":1,\"id\":1}", RPC_INVALID_REQUEST, true},
		{"{\"jsonrpc\":\"2.0\",\"method\":\"a\",\"id\":1,\"id\":2}", RPC_PARSE_ERROR, false},
	};
	for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); i++) {
		msg[0] = 0;
		rc = rpc_parse_request(bad[i].line, strlen(bad[i].line), &r, msg, sizeof(msg));
		if (rc != bad[i].code || !msg[0] || (bad[i].id_known && json_is_null(r.id))) {
			printf("  case %zu: rc %d msg \"%s\"\n", i, rc, msg);
			CHECK(0);
		}
		rpc_request_free(&r);
	}
	/* embedded NUL */
	CHECK(rpc_parse_request("{\"a\0\":1}", 8, &r, msg, sizeof(msg)) == RPC_PARSE_ERROR);
	rpc_request_free(&r);
}

static void test_encode(void)
{
	json_t *id = json_integer(3);
	size_t n;
	char *l = rpc_result_line(id, json_pack("{s:s}", "a", "x\ny"), &n);
	struct rpc_response r;
	struct vt_err err;

	CHECK(l && l[n - 1] == '\n' && memchr(l, '\n', n - 1) == NULL);
	CHECK_OK(rpc_parse_response(l, n - 1, &r, &err));
	CHECK(r.id == 3 && !r.code && !strcmp(json_string_value(json_object_get(r.result, "a")), "x\ny"));
	rpc_response_free(&r);
	free(l);
	l = rpc_error_line(NULL, RPC_METHOD_NOT_FOUND, "nope", json_pack("{s:i}", "k", 1), &n);
	CHECK_OK(rpc_parse_response(l, n - 1, &r, &err));
	CHECK(r.code == RPC_METHOD_NOT_FOUND && !strcmp(r.message, "nope") && r.id == -1);
	CHECK(json_integer_value(json_object_get(r.data, "k")) == 1);
	rpc_response_free(&r);
	free(l);
	l = rpc_notify_line("scan.progress", json_pack("{s:i}", "p", 2), &n);
	CHECK_OK(rpc_parse_response(l, n - 1, &r, &err));
	CHECK(r.notification && !strcmp(r.method, "scan.progress"));
	rpc_response_free(&r);
	free(l);
	json_decref(id);
}

static void test_linebuf(void)
{
	struct rpc_linebuf lb;
	struct rpc_outbuf ob;
	char *line;
	size_t len;
	char big[200];

	rpc_lb_init(&lb, 100);
	CHECK_OK(rpc_lb_feed(&lb, "ab", 2));
	CHECK(rpc_lb_next(&lb, &line, &len) == 0);
	CHECK_OK(rpc_lb_feed(&lb, "c\r\nde\n\nf", 8));
	CHECK(rpc_lb_next(&lb, &line, &len) == 1 && len == 3 && !strcmp(line, "abc"));
	CHECK(rpc_lb_next(&lb, &line, &len) == 1 && len == 2 && !strcmp(line, "de"));
	CHECK(rpc_lb_next(&lb, &line, &len) == 1 && len == 0);
	CHECK(rpc_lb_next(&lb, &line, &len) == 0);
	memset(big, 'x', sizeof(big));
	CHECK(rpc_lb_feed(&lb, big, 99) == 0);  /* "f" + 99 = 100: at the limit */
	CHECK(rpc_lb_feed(&lb, big, 1) == -E2BIG);
	rpc_lb_free(&lb);
	rpc_lb_init(&lb, 100);
	big[150] = '\n';
	CHECK(rpc_lb_feed(&lb, big, 151) == -E2BIG); /* a complete line that is too long */
	rpc_lb_free(&lb);

	rpc_ob_init(&ob, 10);
	CHECK_OK(rpc_ob_append(&ob, "12345", 5));
	CHECK_OK(rpc_ob_append(&ob, "12345", 5));
	CHECK(rpc_ob_append(&ob, "1", 1) == -ENOBUFS);
	CHECK(rpc_ob_pending(&ob) == 10);
	rpc_ob_free(&ob);
}

/* A stream of numbered lines "k\n" written as fast as a non-blocking socket takes them. */
struct line_writer {
	char buf[4096];
	size_t off, len;        /* unsent bytes are buf[off, len) */
	long next;              /* number of the next line to generate */
};

static void fill_lines(int fd, struct line_writer *w)
{
	for (int k = 0; k < 1000; k++) {
		if (w->off == w->len) {
			w->off = w->len = 0;
			while (w->len + 24 < sizeof(w->buf))
				w->len += (size_t)snprintf(w->buf + w->len, sizeof(w->buf) - w->len,
							   "%ld\n", w->next++);
		}
		ssize_t n = send(fd, w->buf + w->off, w->len - w->off, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (n <= 0)
			return;
		w->off += (size_t)n;
	}
}

/*
 * Issue 17 B: a peer that streams tiny lines faster than they are taken (64
 * per wakeup, as the server does) must not grow the buffer: nothing more is
 * read while complete lines wait, so at most one read is held. Every line
 * still arrives, in order.
 */
static void test_linebuf_budget(void)
{
	struct rpc_linebuf lb;
	int sv[2];
	struct line_writer w = {.off = 0};
	long want = 0;
	size_t most = 0;
	bool in_order = true;

	CHECK(socketpair(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0, sv) == 0);
	rpc_lb_init(&lb, 1u << 20);
	for (int wake = 0; wake < 400; wake++) {
		char *line;
		size_t len;
		fill_lines(sv[1], &w);
		long r = rpc_lb_read(&lb, sv[0]);
		CHECK(r > 0 || r == -EBUSY || r == -EAGAIN);
		for (int k = 0; k < 64 && rpc_lb_next(&lb, &line, &len) == 1; k++)
			if (strtol(line, NULL, 10) != want++)
				in_order = false;
		if (lb.cap > most)
			most = lb.cap;
	}
	CHECK(in_order);
	CHECK(want > 100 * 64); /* the reader kept up: most wakeups took 64 lines */
	/* one read of RPC_LB_READ_BYTES, never one per wakeup */
	CHECK(most <= RPC_LB_READ_BYTES);
	if (most > RPC_LB_READ_BYTES)
		printf("  buffer grew to %zu bytes\n", most);
	rpc_lb_free(&lb);
	close(sv[0]);
	close(sv[1]);
}

/*
 * Issue 17 B: bytes are examined for '\n' once. An 8 MiB line arriving in
 * 256-byte pieces costs 8 MiB of scanning (the old rescan from the line's
 * start on every piece was 128 GiB, seconds); then 1,000,000 blank lines.
 */
static void test_linebuf_no_rescan(void)
{
	struct rpc_linebuf lb;
	char piece[256], *line;
	size_t len, total = 8u << 20;
	double t0;
	long blank = 0;
	int rc = 0;

	memset(piece, 'x', sizeof(piece));
	rpc_lb_init(&lb, 16u << 20);
	t0 = mono_s();
	for (size_t n = 0; n < total && !rc; n += sizeof(piece))
		rc = rpc_lb_feed(&lb, piece, sizeof(piece));
	CHECK_OK(rc);
	CHECK(rpc_lb_next(&lb, &line, &len) == 0);
	CHECK_OK(rpc_lb_feed(&lb, "\n", 1));
	CHECK(rpc_lb_next(&lb, &line, &len) == 1 && len == total);
	{
		char *nl = malloc(1000000);
		memset(nl, '\n', 1000000);
		CHECK_OK(rpc_lb_feed(&lb, nl, 1000000));
		free(nl);
	}
	while (rpc_lb_next(&lb, &line, &len) == 1 && len == 0 && blank < 2000000)
		blank++;
	CHECK(blank == 1000000);
	double dt = mono_s() - t0;
	CHECK(dt < 0.5);
	if (dt >= 0.5 || getenv("VT_VERBOSE"))
		printf("  %.2f s to take the lines\n", dt);
	rpc_lb_free(&lb);
}

/* 100 requests in one write: every line comes out of one read, none needs another. */
static void test_linebuf_pipelined(void)
{
	struct rpc_linebuf lb;
	char buf[8192], *line;
	size_t n = 0, len;
	int sv[2], got = 0;
	bool in_order = true;

	for (int i = 0; i < 100; i++)
		n += (size_t)snprintf(buf + n, sizeof(buf) - n,
				      "{\"jsonrpc\":\"2.0\",\"method\":\"a\",\"id\":%d}\n", i);
	CHECK(socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) == 0);
	CHECK(send(sv[1], buf, n, MSG_NOSIGNAL) == (ssize_t)n);
	rpc_lb_init(&lb, 1024);
	CHECK(rpc_lb_read(&lb, sv[0]) == (long)n);
	while (rpc_lb_next(&lb, &line, &len) == 1 && got < 200) {
		char want[64];
		snprintf(want, sizeof(want), "\"id\":%d}", got++);
		if (!strstr(line, want))
			in_order = false;
	}
	CHECK(got == 100 && in_order);
	CHECK(!rpc_lb_ready(&lb));
	/* an overlong line after good ones: the good ones first, then -E2BIG, sticky */
	rpc_lb_free(&lb);
	rpc_lb_init(&lb, 10);
	CHECK_OK(rpc_lb_feed(&lb, "ok\n0123456789abc\nnext\n", 23));
	CHECK(rpc_lb_next(&lb, &line, &len) == 1 && !strcmp(line, "ok"));
	CHECK(rpc_lb_ready(&lb));
	CHECK(rpc_lb_next(&lb, &line, &len) == -E2BIG);
	CHECK(rpc_lb_next(&lb, &line, &len) == -E2BIG);
	CHECK(rpc_lb_read(&lb, sv[0]) == -E2BIG);
	rpc_lb_free(&lb);
	close(sv[0]);
	close(sv[1]);
}

/* ---- the server, in a thread of this process ---- */

struct server {
	struct ctrl_server *srv;
	pthread_t thr;
	int stop_fd;
	pthread_mutex_t mu;     /* serialises broadcasts with the loop */
	char path[256];
	int aborts;
};

static int m_echo(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		  struct ctrl_error *e)
{
	json_t *x = json_object_get(params, "x");

	(void)user;
	if (!json_is_integer(x)) {
		snprintf(e->message, sizeof(e->message), "params.x must be an integer");
		return RPC_INVALID_PARAMS;
	}
	*result = json_pack("{s:I, s:b}", "x", json_integer_value(x), "operator", peer->operator);
	return 0;
}

static int m_abort(void *user, const struct ctrl_peer *peer, json_t *params, json_t **result,
		   struct ctrl_error *e)
{
	struct server *s = user;

	(void)peer;
	(void)params;
	(void)e;
	s->aborts++;
	*result = json_pack("{s:b}", "aborting", 1);
	return 0;
}

static const struct ctrl_method test_methods[] = {
	{"test.echo", false, m_echo},
	{"scan.abort", true, m_abort},
};

static void *serve(void *arg)
{
	struct server *s = arg;
	struct pollfd fds[300];

	for (;;) {
		pthread_mutex_lock(&s->mu);
		size_t n = ctrl_fill(s->srv, fds, 299);
		pthread_mutex_unlock(&s->mu);
		fds[n].fd = s->stop_fd;
		fds[n].events = POLLIN;
		fds[n].revents = 0;
		pthread_mutex_lock(&s->mu);
		int timeout = ctrl_has_work(s->srv) ? 0 : 1000;
		pthread_mutex_unlock(&s->mu);
		if (poll(fds, n + 1, timeout) < 0 && errno != EINTR)
			break;
		if (fds[n].revents)
			break;
		pthread_mutex_lock(&s->mu);
		ctrl_handle(s->srv, fds, n);
		pthread_mutex_unlock(&s->mu);
	}
	return NULL;
}

static int start_server(struct server *s, size_t max_clients, const char *group,
			const char *op_group)
{
	struct ctrl_config cc;
	struct vt_err err;
	const char *dir = check_tmpdir();

	memset(s, 0, sizeof(*s));
	chmod(dir, 0755);
	snprintf(s->path, sizeof(s->path), "%s/ctl.sock", dir);
	memset(&cc, 0, sizeof(cc));
	cc.path = s->path;
	cc.group = group;
	cc.operator_group = op_group;
	cc.max_clients = max_clients;
	cc.max_line_bytes = 1u << 20;
	cc.max_output_bytes = 256u << 10;
	if (ctrl_open(&cc, test_methods, 2, s, &s->srv, &err)) {
		printf("  ctrl_open: %s\n", err.msg);
		return -1;
	}
	s->stop_fd = eventfd(0, EFD_CLOEXEC);
	pthread_mutex_init(&s->mu, NULL);
	pthread_create(&s->thr, NULL, serve, s);
	return 0;
}

static void stop_server(struct server *s)
{
	uint64_t one = 1;

	if (!s->srv)
		return;
	if (write(s->stop_fd, &one, sizeof(one)) < 0)
		perror("write");
	pthread_join(s->thr, NULL);
	ctrl_close(s->srv);
	close(s->stop_fd);
	pthread_mutex_destroy(&s->mu);
}

static int raw_connect(const char *path)
{
	struct sockaddr_un sa;
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);

	memset(&sa, 0, sizeof(sa));
	sa.sun_family = AF_UNIX;
	snprintf(sa.sun_path, sizeof(sa.sun_path), "%s", path);
	if (connect(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0) {
		close(fd);
		return -1;
	}
	return fd;
}

/* Read one line (up to 5 s). Returns length or -1 (EOF/timeout). */
static long read_line(int fd, char *buf, size_t size)
{
	size_t n = 0;

	while (n + 1 < size) {
		struct pollfd p = {fd, POLLIN, 0};
		if (poll(&p, 1, 5000) <= 0)
			return -1;
		ssize_t r = read(fd, buf + n, 1);
		if (r <= 0)
			return n ? (long)n : -1;
		if (buf[n] == '\n') {
			buf[n] = 0;
			return (long)n;
		}
		n++;
	}
	buf[n] = 0;
	return (long)n;
}

static int error_code_of(const char *line)
{
	json_t *doc = json_loads(line, 0, NULL);
	int code = 0;

	if (doc)
		code = (int)json_integer_value(json_object_get(json_object_get(doc, "error"), "code"));
	json_decref(doc);
	return code;
}

static bool send_str(int fd, const char *s)
{
	size_t n = strlen(s);
	return send(fd, s, n, MSG_NOSIGNAL) == (ssize_t)n;
}

static void test_bad_input(void)
{
	struct server s;
	char buf[4096];
	int fd;

	if (start_server(&s, 16, NULL, NULL)) {
		CHECK(0);
		return;
	}
	fd = raw_connect(s.path);
	CHECK(fd >= 0);
	/* malformed JSON: -32700, the connection stays usable */
	CHECK(send_str(fd, "{\"jsonrpc\":\"2.0\",\"method\"\n"));
	CHECK(read_line(fd, buf, sizeof(buf)) > 0 && error_code_of(buf) == RPC_PARSE_ERROR);
	CHECK(strstr(buf, "\"id\":null") != NULL);
	/* unknown method, wrong params, a notification (no answer), then a good call */
	CHECK(send_str(fd, "{\"jsonrpc\":\"2.0\",\"method\":\"no.such\",\"id\":1}\n"
			   "{\"jsonrpc\":\"2.0\",\"method\":\"test.echo\",\"params\":{\"x\":\"a\"},\"id\":2}\n"
			   "{\"jsonrpc\":\"2.0\",\"method\":\"test.echo\",\"params\":{\"x\":5}}\n"
			   "{\"jsonrpc\":\"2.0\",\"method\":\"test.echo\",\"params\":{\"x\":9},\"id\":\"s\"}\n"));
	CHECK(read_line(fd, buf, sizeof(buf)) > 0 && error_code_of(buf) == RPC_METHOD_NOT_FOUND &&
	      strstr(buf, "\"id\":1"));
	CHECK(read_line(fd, buf, sizeof(buf)) > 0 && error_code_of(buf) == RPC_INVALID_PARAMS &&
	      strstr(buf, "\"id\":2"));
	CHECK(read_line(fd, buf, sizeof(buf)) > 0 && strstr(buf, "\"x\":9") &&
	      strstr(buf, "\"id\":\"s\""));
	/* a request of more than 1 MiB on one line: -32600, then closed */
	{
		size_t n = (1u << 20) + 100;
		char *big = malloc(n);
		memset(big, ' ', n);
		memcpy(big, "{\"jsonrpc\":\"2.0\",\"method\":\"test.echo\",\"params\":{\"p\":\"", 52);
		size_t sent = 0;
		while (sent < n) {
			ssize_t w = send(fd, big + sent, n - sent, MSG_NOSIGNAL);
			if (w <= 0)
				break;
			sent += (size_t)w;
		}
		free(big);
		CHECK(read_line(fd, buf, sizeof(buf)) > 0 && error_code_of(buf) == RPC_INVALID_REQUEST &&
		      strstr(buf, "longer than"));
		CHECK(read_line(fd, buf, sizeof(buf)) < 0); /* closed */
	}
	close(fd);
	/* the server still serves others */
	fd = raw_connect(s.path);
	CHECK(send_str(fd, "{\"jsonrpc\":\"2.0\",\"method\":\"test.echo\",\"params\":{\"x\":1},\"id\":1}\n"));
	CHECK(read_line(fd, buf, sizeof(buf)) > 0 && strstr(buf, "\"result\""));
	close(fd);
	stop_server(&s);
}

static void test_many_clients(void)
{
	struct server s;
	int fd[101];
	char buf[512], req[128];
	int answered = 0;

	if (start_server(&s, 100, NULL, NULL)) {
		CHECK(0);
		return;
	}
	for (int i = 0; i < 100; i++)
		fd[i] = raw_connect(s.path);
	for (int i = 0; i < 100; i++) {
		snprintf(req, sizeof(req),
			 "{\"jsonrpc\":\"2.0\",\"method\":\"test.echo\",\"params\":{\"x\":%d},\"id\":%d}\n",
			 i, i);
		CHECK(fd[i] >= 0 && send_str(fd[i], req));
	}
	for (int i = 0; i < 100; i++) {
		char want[32];
		snprintf(want, sizeof(want), "\"x\":%d,", i);
		if (read_line(fd[i], buf, sizeof(buf)) > 0 && strstr(buf, want))
			answered++;
	}
	CHECK(answered == 100);
	/* the 101st is told and closed */
	fd[100] = raw_connect(s.path);
	CHECK(fd[100] >= 0);
	CHECK(read_line(fd[100], buf, sizeof(buf)) > 0 &&
	      error_code_of(buf) == RPC_TOO_MANY_CLIENTS);
	CHECK(read_line(fd[100], buf, sizeof(buf)) < 0);
	for (int i = 0; i <= 100; i++)
		close(fd[i]);
	stop_server(&s);
}

static void test_slow_client_dropped(void)
{
	struct server s;
	struct client *good = NULL;
	struct vt_err err;
	struct ctrl_stats st;
	json_t *res = NULL;
	char buf[512];
	int slow;
	double t0, worst = 0;

	if (start_server(&s, 16, NULL, NULL)) {
		CHECK(0);
		return;
	}
	slow = raw_connect(s.path);
	CHECK(send_str(slow, "{\"jsonrpc\":\"2.0\",\"method\":\"events.subscribe\",\"id\":1}\n"));
	CHECK(read_line(slow, buf, sizeof(buf)) > 0 && strstr(buf, "subscribed"));
	CHECK_OK(client_connect(s.path, &good, &err));
	/* 40 MB of events; the slow client never reads again */
	for (int i = 0; i < 4000; i++) {
		json_t *p = json_pack("{s:i, s:s%}", "i", i, "pad", buf, (size_t)0);
		char pad[10001];
		memset(pad, 'p', 10000);
		pad[10000] = 0;
		json_object_set_new(p, "pad", json_string(pad));
		t0 = mono_s();
		pthread_mutex_lock(&s.mu);
		ctrl_broadcast(s.srv, CTRL_EV_PROGRESS, "scan.progress", p);
		pthread_mutex_unlock(&s.mu);
		if (mono_s() - t0 > worst)
			worst = mono_s() - t0;
	}
	/* broadcasting never waited for the slow reader */
	CHECK(worst < 0.5);
	CHECK_OK(client_call(good, "test.echo", json_pack("{s:i}", "x", 4), 5000, &res, NULL, &err));
	CHECK(json_integer_value(json_object_get(res, "x")) == 4);
	json_decref(res);
	pthread_mutex_lock(&s.mu);
	ctrl_get_stats(s.srv, &st);
	pthread_mutex_unlock(&s.mu);
	CHECK(st.dropped_slow == 1);
	/* the slow client's connection is gone: after its buffer, EOF */
	{
		char sink[65536];
		long total = 0;
		for (int k = 0; k < 100000; k++) {
			struct pollfd p = {slow, POLLIN, 0};
			if (poll(&p, 1, 5000) <= 0)
				break;
			ssize_t r = read(slow, sink, sizeof(sink));
			if (r <= 0)
				break;
			total += r;
		}
		CHECK(total < 40000000); /* it did not get everything */
	}
	close(slow);
	client_close(good);
	stop_server(&s);
}

/* In a child: become uid/gid 65534 with `groups`, call method; exit with the rpc code (0 ok). */
static int child_call(const char *path, const gid_t *groups, size_t n, const char *method)
{
	pid_t pid = fork();
	int st;

	if (pid == 0) {
		struct client *c;
		struct vt_err err;
		json_t *res = NULL;
		int code = 0;
		if (setgroups(n, groups) || setgid(65534) || setuid(65534))
			_exit(100);
		if (client_connect(path, &c, &err))
			_exit(strstr(err.msg, "permission denied") ? 101 : 102);
		int rc = client_call(c, method, NULL, 5000, &res, &code, &err);
		json_decref(res);
		client_close(c);
		_exit(rc == 0 ? 0 : code == RPC_PERMISSION_DENIED ? 1 : code == RPC_INVALID_PARAMS ? 2 : 103);
	}
	if (pid < 0 || waitpid(pid, &st, 0) != pid || !WIFEXITED(st))
		return -1;
	return WEXITSTATUS(st);
}

static void test_operator_observer(void)
{
	struct server s;
	const gid_t sock_gid = 64321, op_gid = 64322;
	gid_t observer[1] = {sock_gid}, op[2] = {sock_gid, op_gid}, none[1] = {64323};
	int rc;

	if (geteuid() != 0) {
		SKIP("needs root to drop to another uid in a child");
		return;
	}
	if (start_server(&s, 16, "64321", "64322")) {
		CHECK(0);
		return;
	}
	/* observers read but may not abort */
	rc = child_call(s.path, observer, 1, "scan.abort");
	CHECK(rc == 1);
	rc = child_call(s.path, observer, 1, "test.echo");
	CHECK(rc == 2); /* reached the method (x missing): read-only calls are allowed */
	CHECK(s.aborts == 0);
	/* members of the operator group may */
	rc = child_call(s.path, op, 2, "scan.abort");
	CHECK(rc == 0);
	CHECK(s.aborts == 1);
	/* outside the socket's group: connecting is refused by the file mode (0660) */
	rc = child_call(s.path, none, 1, "scan.status");
	CHECK(rc == 101);
	{
		struct stat st;
		CHECK(stat(s.path, &st) == 0 && (st.st_mode & 0777) == 0660 && st.st_gid == sock_gid);
	}
	stop_server(&s);
}

/* fuzz_rpc: a parse error's message quoted invalid UTF-8 from the request; its answer must encode. */
static void test_parse_error_utf8(void)
{
	static const char line[] = "{\"i\\\xdd\x8f\xc5\xffy}\x8f";
	struct rpc_request req;
	char msg[512];
	size_t n = 0;
	char *out;

	CHECK(rpc_parse_request(line, sizeof(line) - 1, &req, msg, sizeof(msg)) == RPC_PARSE_ERROR);
	out = rpc_error_line(req.id, RPC_PARSE_ERROR, msg, NULL, &n);
	CHECK(out != NULL && n > 0);
	free(out);
	rpc_request_free(&req);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_parse_requests);
	RUN(test_encode);
	RUN(test_linebuf);
	RUN(test_linebuf_budget);
	RUN(test_linebuf_no_rescan);
	RUN(test_linebuf_pipelined);
	RUN(test_bad_input);
	RUN(test_many_clients);
	RUN(test_slow_client_dropped);
	RUN(test_operator_observer);
	RUN(test_parse_error_utf8);
	return check_done();
}
