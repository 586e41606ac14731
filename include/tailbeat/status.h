/// \file status.h
/// One status convention for the whole library: 0 is success, negative values
/// are errors (as CVODE does). A failing call also leaves a message naming the
/// place (file:line, option or parameter) and the reason, read with
/// tb_last_error(); the message is per thread.
#ifndef TAILBEAT_STATUS_H
#define TAILBEAT_STATUS_H

#ifdef __cplusplus
extern "C" {
#endif

typedef enum tb_status {
    TB_OK = 0,
    TB_ERR_INPUT = -1,  ///< invalid input: a file, a parameter, an option
    TB_ERR_IO = -2,     ///< a file could not be opened, read or written
    TB_ERR_SOLVER = -3, ///< the integrator or a fit failed
    TB_ERR_NOMEM = -4,  ///< out of memory
    TB_ERR_USAGE = -5   ///< a call that the API does not allow
} tb_status;

/// Short name of a status ("ok", "input error", ...). Never NULL.
const char *tb_status_str(tb_status s);

/// Records a formatted message for the current thread and returns `code`,
/// so that a caller can write `return tb_fail(TB_ERR_INPUT, "%s:%d: ...", ...)`.
tb_status tb_fail(tb_status code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/// The message of the last failure on this thread ("" when none).
const char *tb_last_error(void);

/// Prefixes the current message with "prefix: " (for adding context).
void tb_error_prefix(const char *prefix);

/// Clears the message.
void tb_clear_error(void);

#ifdef __cplusplus
}
#endif
#endif
