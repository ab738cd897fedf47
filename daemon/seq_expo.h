/*
 * seq_expo — adaptive exposure in the sequencer (plan exposure.mode
 * "adaptive", lib/plan.h; the choice itself is workers/exposure.h).
 *
 * Step k of position p is metered by step k of position p - 1 on each of
 * its cameras: the writer keeps every capture's summary (radiance rounded
 * to half, as the file holds it, its variance and flags) in memory, and
 * after a restart the summary is made again from that capture's file, so a
 * resumed scan chooses what an uninterrupted one chose. The step shoots the
 * union of its cameras' choices. Position 0, a calibration run, a camera
 * without a metering capture (or one without a variance channel): the
 * whole bracket.
 */
#ifndef VT_SEQ_EXPO_H
#define VT_SEQ_EXPO_H

#include "daemon/seq_private.h"

/* The bracket entries step st shoots (bit i: bracket_us[i]); 0 = all of them. */
uint32_t seq_expo_choose(struct sequencer *s, const struct plan_step *st);
/* Keep camera cam's merged capture of step st as the next position's metering (writer). */
void seq_expo_store(struct sequencer *s, const struct plan_step *st, int cam,
		    const struct vt_image *rad, const struct vt_image *var,
		    const struct vt_image *flags);
/* Drop the summaries (end of a run). */
void seq_expo_free(struct sequencer *s);

#endif
