/*
 * control — scannerd's control socket server (DESIGN §7, proto/schema.md).
 *
 * A Unix stream socket (mode 0660, group from the config) speaking JSON-RPC
 * 2.0 one object per line (proto/rpc.h). Each peer is identified once with
 * SO_PEERCRED / SO_PEERGROUPS: root, the daemon's own user and members of
 * the operator group are operators (may start, pause, abort, move hardware);
 * everyone else who can connect is an observer (read-only methods only).
 *
 * Everything is non-blocking and bounded:
 *   - connections: at most max_clients; observers never get the last
 *     operator_slots of them (so an observer cannot lock the operators out)
 *     and at most max_observers_per_uid each uid. A peer refused gets one
 *     -32003 error line saying which limit (data.setting names it) and is
 *     closed; refusals are counted in ctrl_stats, the first logged.
 *   - input: one line of at most max_line_bytes; a longer one gets -32600
 *     and the connection is closed. A client's socket is read only once its
 *     buffered lines are served (proto/rpc.h's budget: at most one line plus
 *     one 64 KiB read held per client), so a client that sends faster than
 *     it is served waits in its own socket.
 *   - output: a client whose unsent output passes max_output_bytes (it
 *     stopped reading) is dropped, never waited for, so slow clients cannot
 *     stall the main loop or the sequencer.
 *   - time: each client gets one turn per ctrl_handle() of at most 64
 *     requests (and 65536 blank lines, 4 reads); pipelined requests left
 *     over are served in the next turns without the client writing again.
 * Methods come from a caller's table; the server itself implements
 * "events.subscribe" and "rpc.methods".
 *
 * Driven from the daemon's main loop: ctrl_fill() adds the server's fds to a
 * pollfd array, poll() waits (with timeout 0 while ctrl_has_work()), and
 * ctrl_handle() serves what poll() reported and the requests left buffered.
 * Single-threaded: call every function from that one thread (ctrl_broadcast
 * included).
 */
#ifndef VT_CONTROL_H
#define VT_CONTROL_H

#include <poll.h>
#include <stdbool.h>
#include <stddef.h>
#include <sys/types.h>

#include <jansson.h>

#include "lib/error.h"

struct ctrl_server;

struct ctrl_peer {
	pid_t pid;
	uid_t uid;
	gid_t gid;
	bool operator;          /* may call operator-only methods */
	unsigned long serial;   /* connection number, for logs */
};

/* What a method handler reports on failure. */
struct ctrl_error {
	int code;               /* enum rpc_code */
	char message[512];
	json_t *data;           /* optional, owned by the server after return */
};

/*
 * A method: return 0 with *result set (owned by the server; NULL means
 * null), or a negative rpc_code with e->message filled.
 */
typedef int (*ctrl_method_fn)(void *user, const struct ctrl_peer *peer, json_t *params,
			      json_t **result, struct ctrl_error *e);

struct ctrl_method {
	const char *name;
	bool operator_only;
	ctrl_method_fn fn;
};

struct ctrl_config {
	const char *path;           /* socket path; an existing stale socket is replaced */
	const char *group;          /* group owning the socket, NULL/"" = unchanged */
	const char *operator_group; /* NULL/"" = only root and the daemon's user */
	size_t max_clients;         /* connections, 0 = 64 */
	size_t operator_slots;      /* of max_clients, never given to observers; < max_clients */
	size_t max_observers_per_uid; /* observer connections per uid, 0 = no cap */
	size_t max_line_bytes;      /* longest request line, 0 = RPC_MAX_LINE_DEFAULT */
	size_t max_output_bytes;    /* unsent bytes per client, 0 = 4 MiB */
};

/* Event topics for events.subscribe (bit mask). */
enum ctrl_topic {
	CTRL_EV_PROGRESS = 1u << 0,      /* "scan.progress" */
	CTRL_EV_VIEWPOINT = 1u << 1,     /* "scan.viewpoint_done" */
	CTRL_EV_FAULT = 1u << 2,         /* "scan.fault_raised", "scan.fault_cleared" */
	CTRL_EV_STATE = 1u << 3,         /* "scan.state_changed" */
	CTRL_EV_RIG = 1u << 4,           /* "rig.move_done" (rig.move, rig.home) */
	CTRL_EV_ALL = 0x1fu,
};

/*
 * Bind and listen. The method table is borrowed for the server's lifetime;
 * user is passed to every handler. Errors name the socket path and why
 * (another scannerd already listening, unknown group, permissions,
 * operator_slots not below max_clients).
 */
int ctrl_open(const struct ctrl_config *cfg, const struct ctrl_method *methods,
	      size_t n_methods, void *user, struct ctrl_server **out, struct vt_err *err);
/* Close every client, unlink the socket, free. NULL is fine. */
void ctrl_close(struct ctrl_server *srv);

/* Upper bound on the fds ctrl_fill() adds (max_clients + 1). */
size_t ctrl_max_fds(const struct ctrl_server *srv);
/* Add the listening socket and every client to fds; returns how many were added. */
size_t ctrl_fill(struct ctrl_server *srv, struct pollfd *fds, size_t cap);
/*
 * True while requests that were read wait in some client's buffer: poll with
 * timeout 0, the next ctrl_handle() serves them (no fd becomes ready for them).
 */
bool ctrl_has_work(struct ctrl_server *srv);
/*
 * Serve the events poll() reported on the fds ctrl_fill() added (fds[0..n)),
 * and give every client with buffered requests its turn.
 */
void ctrl_handle(struct ctrl_server *srv, const struct pollfd *fds, size_t n);

/* Send a notification to every client subscribed to topic (params stolen). */
void ctrl_broadcast(struct ctrl_server *srv, unsigned topic, const char *method,
		    json_t *params);

struct ctrl_stats {
	size_t clients;         /* connected now */
	unsigned long accepted;
	unsigned long refused_full;     /* all max_clients slots taken */
	unsigned long refused_reserved; /* an observer, only operator_slots left */
	unsigned long refused_per_uid;  /* an observer uid at max_observers_per_uid */
	unsigned long dropped_slow, dropped_bad, requests, errors;
};
void ctrl_get_stats(const struct ctrl_server *srv, struct ctrl_stats *st);

/* Group name or numeric gid to a gid; false if unknown. */
bool ctrl_parse_group(const char *name, gid_t *gid);

#endif
