/*
 * control — scannerd's control socket server (DESIGN §7, proto/schema.md).
 *
 * A Unix stream socket (mode 0660, group from the config) speaking JSON-RPC
 * 2.0 one object per line (proto/rpc.h). Each peer is identified once with
 * SO_PEERCRED / SO_PEERGROUPS: root, the daemon's own user and members of
 * the operator group are operators (may start, pause, abort, move hardware);
 * everyone else who can connect is an observer (read-only methods only).
 *
 * Everything is non-blocking and bounded: the line length, the client count
 * (one past the limit gets a -32003 error and is closed), and the unsent
 * output per client. A client whose output passes its limit (it stopped
 * reading) is dropped, never waited for, so slow clients cannot stall the
 * main loop or the sequencer. Methods come from a caller's table; the server
 * itself implements "events.subscribe" and "rpc.methods".
 *
 * Driven from the daemon's main loop: ctrl_fill() adds the server's fds to a
 * pollfd array, ctrl_handle() serves what poll() reported. Single-threaded:
 * call every function from that one thread (ctrl_broadcast included).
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
	size_t max_clients;
	size_t max_line_bytes;
	size_t max_output_bytes;    /* per client */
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
 * (another scannerd already listening, unknown group, permissions).
 */
int ctrl_open(const struct ctrl_config *cfg, const struct ctrl_method *methods,
	      size_t n_methods, void *user, struct ctrl_server **out, struct vt_err *err);
/* Close every client, unlink the socket, free. NULL is fine. */
void ctrl_close(struct ctrl_server *srv);

/* Upper bound on the fds ctrl_fill() adds (max_clients + 1). */
size_t ctrl_max_fds(const struct ctrl_server *srv);
/* Add the listening socket and every client to fds; returns how many were added. */
size_t ctrl_fill(struct ctrl_server *srv, struct pollfd *fds, size_t cap);
/* Serve the events poll() reported on the fds ctrl_fill() added (fds[0..n)). */
void ctrl_handle(struct ctrl_server *srv, const struct pollfd *fds, size_t n);

/* Send a notification to every client subscribed to topic (params stolen). */
void ctrl_broadcast(struct ctrl_server *srv, unsigned topic, const char *method,
		    json_t *params);

struct ctrl_stats {
	size_t clients;         /* connected now */
	unsigned long accepted, refused_full, dropped_slow, dropped_bad, requests, errors;
};
void ctrl_get_stats(const struct ctrl_server *srv, struct ctrl_stats *st);

/* Group name or numeric gid to a gid; false if unknown. */
bool ctrl_parse_group(const char *name, gid_t *gid);

#endif
