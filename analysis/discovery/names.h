// Comma-separated name lists, as subsets and --holdout split give them
// (private to analysis/; subset.c).
#ifndef TB_NAMES_H
#define TB_NAMES_H

#include <stdbool.h>

// Whether `name` is one of the comma-separated entries of `list`.
bool dz_in_list(const char *list, const char *name);

#endif
