// The manual's commands run, so that the manual cannot rot.
//
// Convention (README.md and docs/*.md): a fenced block opened with ```sh
// holds commands; a line starting with `$ ` is a command (a line ending in
// `\` goes on with the next), every other line is output shown to the
// reader and not compared. `<!-- notest: REASON -->` on the line before the
// fence leaves the block out (it needs ../shared/real, or takes minutes).
// The commands of one page run in order, each with `sh` from a scratch
// directory of that page holding a copy of sample-data/ and a link to
// scripts/, with the built binary first on PATH as `tailbeat`: a command may
// read what an earlier one on the same page wrote. A command fails when it
// exits non-zero; the failure names the page, the line and the command.
#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <unistd.h>

#include "harness.h"

#define DOCS_MAX_CMDS 256

typedef struct docs_cmd {
    int line;       // 1-based line of the `$ ` in the page
    char *text;     // the command, continuation lines joined
} docs_cmd;

typedef struct docs_page {
    docs_cmd cmd[DOCS_MAX_CMDS];
    int n;
    int skipped_blocks;
} docs_page;

static void docs_page_free(docs_page *p)
{
    for (int i = 0; i < p->n; i++) free(p->cmd[i].text);
    p->n = 0;
}

static int docs_starts(const char *s, const char *prefix) { return strncmp(s, prefix, strlen(prefix)) == 0; }

// The commands of a page's ```sh blocks. Returns 0, or -1 with a message in
// err (too many commands, an unterminated block or continuation).
static int docs_extract(const char *text, docs_page *p, char *err, size_t errcap)
{
    memset(p, 0, sizeof *p);
    int lineno = 0, in_block = 0, block_sh = 0, block_skip = 0, block_line = 0, prev_notest = 0;
    char *cont = NULL;  // a command still continuing
    size_t cont_len = 0;
    const char *s = text;
    while (*s) {
        const char *e = strchr(s, '\n');
        size_t len = e ? (size_t)(e - s) : strlen(s);
        char line[4096];
        if (len >= sizeof line) len = sizeof line - 1;
        memcpy(line, s, len);
        line[len] = '\0';
        if (len && line[len - 1] == '\r') line[--len] = '\0';
        lineno++;
        s = e ? e + 1 : s + strlen(s);

        const char *t = line;
        while (*t == ' ') t++;
        if (docs_starts(t, "```")) {
            if (cont) {
                snprintf(err, errcap, "line %d: the command of line %d ends in '\\' at the end of its block", lineno,
                         p->cmd[p->n].line);
                free(cont);
                docs_page_free(p);
                return -1;
            }
            if (!in_block) {
                const char *tag = t + 3;
                in_block = 1, block_line = lineno;
                block_sh = strcmp(tag, "sh") == 0;
                block_skip = prev_notest;
                if (block_sh && block_skip) p->skipped_blocks++;
            } else in_block = 0;
            prev_notest = 0;
            continue;
        }
        if (!in_block) {
            if (*t) prev_notest = docs_starts(t, "<!-- notest");
            continue;
        }
        if (!block_sh || block_skip) continue;
        const char *body = NULL;
        if (cont) body = t;
        else if (docs_starts(t, "$ ")) body = t + 2;
        if (!body) continue;  // output shown to the reader
        size_t bl = strlen(body);
        int more = bl && body[bl - 1] == '\\';
        if (!cont) {
            if (p->n == DOCS_MAX_CMDS) {
                snprintf(err, errcap, "line %d: more than %d commands in one page", lineno, DOCS_MAX_CMDS);
                docs_page_free(p);
                return -1;
            }
            p->cmd[p->n].line = lineno;
            cont_len = 0;
        }
        char *grown = realloc(cont, cont_len + bl + 2);
        if (!grown) {
            free(cont);
            docs_page_free(p);
            snprintf(err, errcap, "out of memory");
            return -1;
        }
        cont = grown;
        memcpy(cont + cont_len, body, bl);
        cont_len += bl;
        cont[cont_len++] = '\n';
        cont[cont_len] = '\0';
        if (!more) {
            p->cmd[p->n++].text = cont;
            cont = NULL;
        }
    }
    if (in_block) {
        snprintf(err, errcap, "line %d: the block opened here is never closed", block_line);
        free(cont);
        docs_page_free(p); // not half-read
        return -1;
    }
    return 0;
}

// Runs the page's commands in dir (which exists) with bindir first on PATH;
// appends a message per failure to msg. Returns the number of failures (a
// page stops at its first failing command: the later ones read its outputs).
static int docs_run_page(const char *page, const docs_page *p, const char *dir, const char *bindir, char *msg,
                         size_t cap)
{
    for (int i = 0; i < p->n; i++) {
        char script[PATH_MAX], log[PATH_MAX];
        snprintf(script, sizeof script, "%s/.cmd%03d.sh", dir, i);
        snprintf(log, sizeof log, "%s/.cmd%03d.log", dir, i);
        FILE *f = fopen(script, "w");
        if (!f) {
            snprintf(msg + strlen(msg), cap - strlen(msg), "%s: cannot write %s\n", page, script);
            return 1;
        }
        fputs(p->cmd[i].text, f);
        fclose(f);
        int rc = tb_test_sh("cd '%s' && PATH='%s':\"$PATH\" timeout 600 sh '%s' > '%s' 2>&1", dir, bindir, script,
                            log);
        if (rc != 0) {
            size_t l = strlen(msg);
            char cmd1[512];
            snprintf(cmd1, sizeof cmd1, "%s", p->cmd[i].text);
            char *nl = strchr(cmd1, '\n');
            if (nl && nl[1]) strcpy(nl, " ...");
            else if (nl) *nl = '\0';
            snprintf(msg + l, cap - l, "%s:%d: `%s` exited %d; its output ends:\n", page, p->cmd[i].line, cmd1, rc);
            char tail[2048];
            tb_test_capture(tail, sizeof tail, "tail -n 12 '%s'", log);
            l = strlen(msg);
            snprintf(msg + l, cap - l, "%s\n", tail);
            return 1;
        }
    }
    return 0;
}

// The scratch directory of a page: a copy of sample-data/, a link to
// scripts/, and bindir/tailbeat running the binary under test.
static int docs_scratch(const char *root, const char *name, const char *bin, char *dir, size_t dcap, char *bindir,
                        size_t bcap)
{
    snprintf(dir, dcap, "%s/%s", tb_test_tmpdir(), name);
    snprintf(bindir, bcap, "%s/.bin", tb_test_tmpdir());
    if (tb_test_sh("mkdir -p '%s' '%s' && cp -R '%s/sample-data' '%s/' && ln -sfn '%s/scripts' '%s/scripts'", dir,
                   bindir, root, dir, root, dir) != 0)
        return -1;
    return tb_test_sh("printf '#!/bin/sh\\nexec \"%s\" \"$@\"\\n' > '%s/tailbeat' && chmod +x '%s/tailbeat'", bin,
                      bindir, bindir);
}

static int test_docs_extract(void)
{
    const char *md = "# page\n"                              // 1
                     "```sh\n"                               // 2
                     "$ tailbeat steady --bias-deg 20 \\\n"  // 3
                     "    --amp-deg 15 --freq-hz 0.9\n"      // 4
                     "radius_m: 0.2746\n"                    // 5
                     "$ echo two   # a comment\n"            // 6
                     "```\n"                                 // 7
                     "text\n"                                // 8
                     "<!-- notest: needs ../shared/real -->\n" // 9
                     "```sh\n"                               // 10
                     "$ tailbeat import tanlab X -o y\n"     // 11
                     "```\n"                                 // 12
                     "```text\n"                             // 13
                     "$ not a command\n"                     // 14
                     "```\n"                                 // 15
                     "  ```sh\n"                             // 16
                     "  $ echo three\n"                      // 17
                     "  ```\n";                              // 18
    docs_page p;
    char err[256] = "";
    CHECK(docs_extract(md, &p, err, sizeof err) == 0);
    CHECK(p.n == 3);
    CHECK(p.skipped_blocks == 1);
    CHECK(p.cmd[0].line == 3);
    CHECK(strcmp(p.cmd[0].text, "tailbeat steady --bias-deg 20 \\\n--amp-deg 15 --freq-hz 0.9\n") == 0);
    CHECK(p.cmd[1].line == 6 && strcmp(p.cmd[1].text, "echo two   # a comment\n") == 0);
    CHECK(p.cmd[2].line == 17 && strcmp(p.cmd[2].text, "echo three\n") == 0);
    docs_page_free(&p);

    // Broken pages are named, not half-read.
    CHECK(docs_extract("```sh\n$ echo a\n", &p, err, sizeof err) == -1);
    CHECK(strstr(err, "line 1") != NULL);
    CHECK(docs_extract("```sh\n$ echo a \\\n```\n", &p, err, sizeof err) == -1);
    CHECK(strstr(err, "line 3") != NULL);
    return 0;
}

// A failing command is reported with its page, line and text, and the page
// stops there.
static int test_docs_runner_reports_failure(void)
{
    const char *md = "x\n```sh\n$ echo ok > a.txt\n$ test -s a.txt && tailbeat --help | grep -q steady\n"
                     "$ sh -c 'echo boom >&2; exit 3'\n$ touch never-run\n```\n";
    docs_page p;
    char err[256] = "", dir[PATH_MAX], bindir[PATH_MAX], cwd[PATH_MAX];
    CHECK(getcwd(cwd, sizeof cwd) != NULL);
    CHECK(docs_extract(md, &p, err, sizeof err) == 0);
    CHECK(p.n == 4);
    CHECK(docs_scratch(cwd, "fake", tb_test_bin(), dir, sizeof dir, bindir, sizeof bindir) == 0);
    static char msg[16384];
    msg[0] = '\0';
    CHECK(docs_run_page("fake.md", &p, dir, bindir, msg, sizeof msg) == 1);
    docs_page_free(&p);
    CHECK(strstr(msg, "fake.md:5: `sh -c 'echo boom >&2; exit 3'` exited 3") != NULL);
    CHECK(strstr(msg, "boom") != NULL);
    CHECK(tb_test_sh("test -s '%s/a.txt' && test -d '%s/sample-data/campaign' && ! test -e '%s/never-run'", dir, dir,
                     dir) == 0);
    return 0;
}

static int docs_cmp(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

// The pages of the manual: README.md and docs/*.md, sorted.
static int docs_pages(char names[][64], int cap)
{
    int n = 0;
    snprintf(names[n++], 64, "README.md");
    DIR *d = opendir("docs");
    if (!d) return n;
    struct dirent *de;
    while ((de = readdir(d)) && n < cap) {
        size_t l = strlen(de->d_name);
        if (l > 3 && l < 60 && strcmp(de->d_name + l - 3, ".md") == 0) snprintf(names[n++], 64, "docs/%.58s", de->d_name);
    }
    closedir(d);
    char *ptr[64];
    for (int i = 1; i < n; i++) ptr[i - 1] = names[i];
    qsort(ptr, (size_t)(n - 1), sizeof *ptr, docs_cmp);
    char sorted[64][64];
    for (int i = 1; i < n; i++) snprintf(sorted[i], 64, "%s", ptr[i - 1]);
    for (int i = 1; i < n; i++) memcpy(names[i], sorted[i], 64);
    return n;
}

// Every command of the manual that runs on sample-data runs here.
static int test_slow_docs_commands(void)
{
    if (tb_test_san())
        SKIP("under the sanitizers: the manual's commands (video tracking, discovery) run in the normal build only");
    char cwd[PATH_MAX];
    CHECK(getcwd(cwd, sizeof cwd) != NULL);
    if (tb_test_sh("test -f README.md && test -d sample-data") != 0) SKIP("not run from the repository root");
    char names[64][64];
    int npages = docs_pages(names, 64), failed = 0, ncmds = 0, nskipped = 0;
    static char msg[65536];
    msg[0] = '\0';
    for (int i = 0; i < npages; i++) {
        char *text = tb_test_slurp(names[i]);
        CHECK(text != NULL);
        docs_page p;
        char err[256] = "";
        if (docs_extract(text, &p, err, sizeof err) != 0) {
            fprintf(stderr, "  %s: %s\n", names[i], err);
            free(text);
            failed++;
            continue;
        }
        free(text);
        ncmds += p.n, nskipped += p.skipped_blocks;
        if (p.n) {
            char dir[PATH_MAX], bindir[PATH_MAX], sub[64];
            snprintf(sub, sizeof sub, "page%02d", i);
            CHECK(docs_scratch(cwd, sub, tb_test_bin(), dir, sizeof dir, bindir, sizeof bindir) == 0);
            failed += docs_run_page(names[i], &p, dir, bindir, msg, sizeof msg);
        }
        docs_page_free(&p);
    }
    fprintf(stderr, "  %d pages, %d commands, %d blocks marked notest\n", npages, ncmds, nskipped);
    if (failed) fprintf(stderr, "%s", msg);
    CHECK(failed == 0);
    CHECK(ncmds >= 10);  // the README's tour alone has more: an empty count means the convention broke
    return 0;
}

// The manual describes the tool as it is: no page narrates when or how it was
// made (sessions, rounds, issue numbers) or names a commit, except the line
// of docs/benchmarks.md that records the commit `make bench` measured.
static int test_docs_no_history(void)
{
    char names[64][64];
    int npages = docs_pages(names, 64), bad = 0;
    static const char *words[] = {"session", "round of work", "issue #", "issue 1", "issue 2", "commit "};
    for (int i = 0; i < npages; i++) {
        char *text = tb_test_slurp(names[i]);
        if (!text) continue;
        int lineno = 0;
        for (char *s = text; *s;) {
            char *e = strchr(s, '\n');
            if (e) *e = '\0';
            lineno++;
            int bench_commit = strstr(names[i], "benchmarks.md") && docs_starts(s, "- Commit: ");
            for (size_t w = 0; w < sizeof words / sizeof *words && !bench_commit; w++) {
                char low[4096];
                size_t k = 0;
                for (; s[k] && k < sizeof low - 1; k++) low[k] = (char)((s[k] >= 'A' && s[k] <= 'Z') ? s[k] + 32 : s[k]);
                low[k] = '\0';
                if (strstr(low, words[w])) {
                    fprintf(stderr, "  %s:%d: '%s': %s\n", names[i], lineno, words[w], s);
                    bad++;
                }
            }
            // A hexadecimal word of 7-12 characters with a digit and a letter: a commit hash.
            for (char *q = s; *q && !bench_commit;) {
                while (*q && !((*q >= '0' && *q <= '9') || (*q >= 'a' && *q <= 'f'))) q++;
                if (!*q) break;
                char *w0 = q;
                int dig = 0, let = 0;
                while ((*q >= '0' && *q <= '9') || (*q >= 'a' && *q <= 'f')) dig += *q <= '9', let += *q >= 'a', q++;
                int len = (int)(q - w0);
                int word_edge = (w0 == s || !((w0[-1] >= 'a' && w0[-1] <= 'z') || (w0[-1] >= 'A' && w0[-1] <= 'Z') ||
                                              w0[-1] == '_' || w0[-1] == '.' || (w0[-1] >= '0' && w0[-1] <= '9'))) &&
                                !((*q >= 'g' && *q <= 'z') || (*q >= 'A' && *q <= 'Z') || *q == '_');
                if (len >= 7 && len <= 12 && dig && let && word_edge) {
                    fprintf(stderr, "  %s:%d: a commit hash? '%.*s'\n", names[i], lineno, len, w0);
                    bad++;
                }
                if (q == w0) q++;
            }
            s = e ? e + 1 : s + strlen(s);
        }
        free(text);
    }
    CHECK(bad == 0);
    return 0;
}

// The README is the manual's opening: what the tool does, how to start, a
// tour, the commands; reference belongs in docs/. 350 lines at most.
static int test_docs_readme_short(void)
{
    char *text = tb_test_slurp("README.md");
    if (!text) SKIP("not run from the repository root");
    int lines = 0;
    for (const char *s = text; *s; s++) lines += *s == '\n';
    free(text);
    if (lines > 350) fprintf(stderr, "  README.md: %d lines, more than 350\n", lines);
    CHECK(lines <= 350);
    return 0;
}

// make bench's page writer: every printed figure becomes a row, under the
// machine, the date and (in a git tree) the commit measured.
static int test_docs_bench_writer(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("printf 'steady-state solve (bias 10-40 deg): median 1.01 ms, max 1.61 ms\\n"
                     "start-up, wall (CPU) time:\\n  tailbeat --help      7.5 (6.0) ms\\n"
                     "  decode, a | b:   3122 frames/s\\n' > '%s/bench.txt'", d) == 0);
    CHECK(tb_test_sh("sh scripts/bench-doc.sh '%s/bench.txt' '%s/bench.md'", d, d) == 0);
    char *md = NULL;
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/bench.md", d);
    md = tb_test_slurp(path);
    CHECK(md != NULL);
    int ok = strstr(md, "| steady-state solve (bias 10-40 deg) | median 1.01 ms, max 1.61 ms |") &&
             strstr(md, "| start-up, wall (CPU) time: tailbeat --help | 7.5 (6.0) ms |") &&
             strstr(md, "| start-up, wall (CPU) time: decode, a \\| b | 3122 frames/s |") &&
             strstr(md, "- Machine: ") && strstr(md, " cores (nproc)") && strstr(md, "- Date: 20");
    if (!ok) fprintf(stderr, "%s", md);
    free(md);
    CHECK(ok);
    // A failed write leaves the old page: the page is written to a temporary first.
    CHECK(tb_test_sh("sh scripts/bench-doc.sh '%s/missing.txt' '%s/bench.md' 2>/dev/null", d, d) != 0);
    CHECK(tb_test_sh("grep -q 'steady-state solve' '%s/bench.md'", d) == 0);
    return 0;
}
