/*
 * seq_manual — manual moves (rig.move, rig.home) on their own thread,
 * allowed only while no scan holds the rig.
 */
#ifndef VT_SEQ_MANUAL_H
#define VT_SEQ_MANUAL_H

#include "daemon/seq_private.h"



#endif
