/*
 * config — scannerd's configuration file (etc/scannerd.conf), read through one
 * table of fields (name, type, bounds, default, help), as redis's config.c.
 *
 * The file is "key = value" lines; '#' starts a comment; blank lines are
 * ignored; values may be double-quoted. Every key must be known, may appear
 * once, and is checked against its bounds. An error names the file, the line
 * and why: "etc/scannerd.conf:12: max_clients: 0 is outside [1, 4096]".
 * The table is also the one list of knobs (cfg_describe() prints it for docs
 * and tests). Loaded once at start-up; not thread-safe, not reloaded.
 */
#ifndef VT_CONFIG_H
#define VT_CONFIG_H

#include <limits.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "lib/error.h"

struct scannerd_config {
	char control_socket[108];   /* Unix socket path (sun_path limit) */
	char control_group[64];     /* group owning the socket ("" = daemon's group) */
	char operator_group[64];    /* peers in this group may change scans ("" = none) */
	long max_clients;           /* concurrent control connections, 1..4096 */
	long operator_slots;        /* of max_clients, never given to observers, < max_clients */
	long max_observers_per_uid; /* observer connections per uid, 1..4096 */
	long max_message_bytes;     /* longest request line, bytes, 1 KiB..16 MiB */
	long client_buffer_bytes;   /* unsent output per client before it is dropped */
	char spool_dir[PATH_MAX];   /* spool root: one folder per scan */
	char plan_dir[PATH_MAX];    /* where scan.start looks up plans by name */
	char rig[PATH_MAX];         /* rig description (lib/rig.h) */
	char backdrop[PATH_MAX];    /* backdrop backend: "shm:NAME" or "drm:/dev/dri/cardN" */
	char camera_driver[32];     /* camera backend name ("aravis") */
	char lights_driver[32];     /* light array backend name ("udmx") */
	char log_level[16];         /* error, warn, info, debug */
	long min_free_mb;           /* pause the scan below this much free spool space, MiB */
	long device_timeout_ms;     /* every driver call, ms */
	long frame_timeout_ms;      /* one camera frame beyond its exposure, ms */
	long retry_max;             /* attempts per device call before a fault, 1..100 */
	long retry_backoff_ms;      /* first retry delay, doubles up to the max, ms */
	long retry_backoff_max_ms;  /* ms */
	long reconnect_poll_ms;     /* while paused on a fault: how often to retry, ms */
	long workers;               /* fitting workers (0 = one per core), 0..SUP_MAX_WORKERS */
	long worker_nice;           /* workers' (and the hull's) nice increment, 0..19 */
	long job_timeout_s;         /* a job running longer is killed and retried, s; 0 = never */
	long job_attempts;          /* runs of a job whose worker dies before it fails, 1..10 */
	long threads_per_job;       /* threads a stage may use, 0 = cores / workers */
	double time_scale;          /* rig waits (settle, warm-up) multiplied by this (simulator) */
	bool publish_ahead;         /* the next pattern published during the last exposure (seq_rig.c) */
	long publish_ahead_margin_us; /* a camera's longest trigger-to-exposure delay, us */
	bool auto_resume;           /* resume by itself when a faulted device is back */
	bool resume_on_start;       /* continue an unfinished scan found in the spool */
	bool allow_no_references;   /* scan without alpha reference images (alpha fits skipped) */
	char spool_access[16];      /* who may read the spool: private, group, world */
	char spool_group[64];       /* group of the spool root, inherited ("" = the daemon's) */
	char pool[16];              /* fitting backend: "local" (forked workers) or "slurm" (daemon/slurm.h) */
	char slurm_partition[64];   /* sbatch --partition ("" = the cluster's default) */
	char slurm_account[64];     /* sbatch --account ("" = the user's default) */
	char slurm_time_limit[32];  /* sbatch --time of one job */
	long slurm_cpus_per_job;    /* sbatch --cpus-per-task, and the stage's threads */
	long slurm_poll_ms;         /* how often squeue is asked, ms */
	char slurm_scanfit[PATH_MAX]; /* scanfit as the nodes see it ("" = beside scannerd) */
	char slurm_bin[PATH_MAX];   /* folder of sbatch, squeue, sacct ("" = PATH) */
};

/* Defaults for every field. */
void cfg_defaults(struct scannerd_config *cfg);
/* Read path over the defaults; errors "file:line: key: why". */
int cfg_load(const char *path, struct scannerd_config *cfg, struct vt_err *err);
/* Parse from memory (name is used in errors). */
int cfg_parse(const char *text, const char *name, struct scannerd_config *cfg,
	      struct vt_err *err);
/* Set one field from a string (as a line would); errors name the key. */
int cfg_set(struct scannerd_config *cfg, const char *key, const char *value,
	    struct vt_err *err);
/* Print every knob with its type, bounds, default and help, one a line. */
void cfg_describe(FILE *out);
/* Number of fields in the table (for tests). */
size_t cfg_field_count(void);
/* Name of field i (NULL past the end). */
const char *cfg_field_name(size_t i);

#endif
