// Output files written through a temporary and renamed on success, so that an
// interrupted or failed run never leaves a truncated result (private).
#ifndef TB_OUTFILE_H
#define TB_OUTFILE_H

#include <stdio.h>

#include "tailbeat/status.h"

typedef struct tb_outfile {
    FILE *f;          // write here
    char path[4096];  // final path ("-" for stdout)
    char tmp[4120];   // temporary path
    int direct;       // not a regular file (/dev/null, a FIFO): written in place
    int finished;     // closed by tb_out_finish(), the temporary not yet renamed
} tb_outfile;

// Opens `path` for writing ("-" or NULL: stdout). An existing non-regular
// file (a device, a FIFO) is written in place; a symbolic link is followed.
tb_status tb_out_open(tb_outfile *o, const char *path);
// Flushes, closes and renames into place. On failure the temporary is removed.
tb_status tb_out_commit(tb_outfile *o);
// Flushes and closes, checking that everything was written, but leaves the
// temporary unrenamed: for outputs that must appear together (finish each,
// then tb_out_commit() each). On failure the temporary is removed.
tb_status tb_out_finish(tb_outfile *o);
// Discards what was written (the final path is left untouched). Accepts a
// never-opened, finished or already committed outfile.
void tb_out_abort(tb_outfile *o);

#endif
