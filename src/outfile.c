// Atomic output files: write to "path.tmp.PID", rename on success.
#include "outfile.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

tb_status tb_out_open(tb_outfile *o, const char *path)
{
    memset(o, 0, sizeof *o);
    if (!path || strcmp(path, "-") == 0) {
        o->f = stdout;
        strcpy(o->path, "-");
        return TB_OK;
    }
    if (strlen(path) >= sizeof o->path) return tb_fail(TB_ERR_INPUT, "%s: path too long", path);
    strcpy(o->path, path);
    struct stat sb;
    if (stat(path, &sb) == 0 && S_ISDIR(sb.st_mode)) return tb_fail(TB_ERR_INPUT, "%s: is a directory", path);
    if (stat(path, &sb) == 0 && !S_ISREG(sb.st_mode)) {
        // /dev/null, /dev/stdout, a FIFO: written in place. Renaming a
        // temporary over them would replace the device or pipe with a file.
        o->f = fopen(path, "wb");
        if (!o->f) return tb_fail(TB_ERR_IO, "%s: cannot write: %s", path, strerror(errno));
        o->direct = 1;
        return TB_OK;
    }
    // Through a symbolic link: replace the file it points to, not the link.
    struct stat lsb;
    char *real = lstat(path, &lsb) == 0 && S_ISLNK(lsb.st_mode) ? realpath(path, NULL) : NULL;
    if (real && strlen(real) < sizeof o->path) strcpy(o->path, real);
    free(real);
    path = o->path;
    snprintf(o->tmp, sizeof o->tmp, "%s.tmp.%ld", path, (long)getpid());
    o->f = fopen(o->tmp, "wb");
    if (!o->f) return tb_fail(TB_ERR_IO, "%s: cannot write: %s", path, strerror(errno));
    return TB_OK;
}

tb_status tb_out_finish(tb_outfile *o)
{
    if (o->finished) return TB_OK;
    if (!o->f) return tb_fail(TB_ERR_USAGE, "output file not open");
    if (o->f == stdout) {
        o->f = NULL;
        o->finished = 1;
        return fflush(stdout) == 0 ? TB_OK : tb_fail(TB_ERR_IO, "stdout: write failed");
    }
    int bad = ferror(o->f);
    if (fclose(o->f) != 0) bad = 1;
    o->f = NULL;
    if (bad) {
        if (!o->direct) remove(o->tmp);
        return tb_fail(TB_ERR_IO, "%s: write failed", o->path);
    }
    o->finished = 1;
    return TB_OK;
}

tb_status tb_out_commit(tb_outfile *o)
{
    tb_status st = tb_out_finish(o);
    if (st) return st;
    o->finished = 0;
    if (o->direct || strcmp(o->path, "-") == 0) return TB_OK;
    if (rename(o->tmp, o->path) != 0) {
        int e = errno;
        remove(o->tmp);
        return tb_fail(TB_ERR_IO, "%s: cannot rename into place: %s", o->path, strerror(e));
    }
    return TB_OK;
}

void tb_out_abort(tb_outfile *o)
{
    if (!o) return;
    if (o->finished && !o->direct && strcmp(o->path, "-") != 0) remove(o->tmp);
    o->finished = 0;
    if (!o->f) return;
    if (o->f != stdout) {
        fclose(o->f);
        if (!o->direct) remove(o->tmp);
    }
    o->f = NULL;
}
