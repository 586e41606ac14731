#include "gsl_policy.h"

#include <gsl/gsl_errno.h>
#include <pthread.h>

static pthread_once_t gsl_once = PTHREAD_ONCE_INIT;

static void gsl_off(void) { gsl_set_error_handler_off(); }

void tb_gsl_errors_as_values(void) { pthread_once(&gsl_once, gsl_off); }
