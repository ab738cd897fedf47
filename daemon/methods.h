/*
 * methods — the control socket's methods (proto/schema.md): scan.start,
 * scan.calibrate, scan.status, scan.pause, scan.resume, scan.abort,
 * scan.list, rig.status, rig.move, rig.home. Each checks its params
 * (unknown ones refused, -32602) and calls the sequencer; the control
 * server (daemon/control.h) adds events.subscribe and rpc.methods.
 * The handlers' user pointer is the daemon's struct scannerd.
 */
#ifndef VT_METHODS_H
#define VT_METHODS_H

#include <stddef.h>

#include "daemon/control.h"
#include "daemon/scannerd.h"

/* The method table (static; *n entries) for ctrl_open, with a struct scannerd as user. */
const struct ctrl_method *methods_table(size_t *n);

#endif
