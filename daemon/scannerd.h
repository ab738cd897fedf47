/*
 * scannerd — what the daemon's parts share: its config, the sequencer, the
 * control server, the worker pool and the hull builder. Owned by main
 * (daemon/scannerd_main.c), borrowed by the control methods
 * (daemon/methods.h); used from the main loop's thread only.
 */
#ifndef VT_SCANNERD_H
#define VT_SCANNERD_H

#include "daemon/config.h"
#include "daemon/control.h"
#include "daemon/hullbuild.h"
#include "daemon/supervisor.h"
#include "daemon/sequencer.h"
#include "daemon/slurm.h"

struct scannerd {
	struct scannerd_config cfg;
	struct sequencer *seq;
	struct ctrl_server *ctrl;
	struct supervisor *pool;        /* pool = local; NULL with pool = slurm */
	struct slurm_backend *slurm;    /* pool = slurm */
	struct hull_builder hull;
};

#endif
