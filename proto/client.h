/*
 * client — the control-socket client library (scanctl and scripts in C).
 *
 * Connects to scannerd's Unix socket, sends JSON-RPC 2.0 requests and waits
 * (with a timeout) for their answers; server notifications (events.subscribe)
 * that arrive meanwhile are kept, in order, for client_next_event(). Errors
 * say what to do: "scannerd is not running: no control socket at PATH",
 * "permission denied on PATH: ... group vitrine", and a JSON-RPC error from
 * the daemon keeps its code (client_call returns it as a positive rpc code
 * in *rpc_code and -VT_EDEVICE).
 *
 * Not thread-safe; one connection per object. Blocking with timeouts.
 */
#ifndef VT_CLIENT_H
#define VT_CLIENT_H

#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "lib/error.h"

struct client;

/* Connect to path; caller frees with client_close. */
int client_connect(const char *path, struct client **out, struct vt_err *err);
void client_close(struct client *c);

/*
 * Call method with params (stolen; NULL = {}), waiting up to timeout_ms.
 * On success *result is the result (caller owns, json_decref). If the
 * daemon answered with a JSON-RPC error, returns -VT_EDEVICE, *rpc_code (if
 * not NULL) holds its code and err its message. -VT_ETIMEOUT when no answer
 * came, -EPIPE when the daemon closed the connection.
 */
int client_call(struct client *c, const char *method, json_t *params, int timeout_ms,
		json_t **result, int *rpc_code, struct vt_err *err);

/*
 * Next notification, waiting up to timeout_ms (0 = only what is there).
 * Returns 1 with *method (caller frees) and *params (caller owns), 0 on
 * timeout, or a negative code (-EPIPE when the daemon went away).
 */
int client_next_event(struct client *c, int timeout_ms, char **method, json_t **params,
		      struct vt_err *err);

/* The connection's fd (for poll()). */
int client_fd(const struct client *c);

#endif
