// GSL's default error handler aborts the process. tailbeat checks the status
// of every GSL call instead, so the handler is turned off once for the whole
// process (never restored: saving and restoring a global from several
// threads would race). Private to the library.
#ifndef TB_GSL_POLICY_H
#define TB_GSL_POLICY_H

// Turns GSL's aborting error handler off; cheap and thread-safe to repeat.
void tb_gsl_errors_as_values(void);

#endif
