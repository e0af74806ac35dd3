/* example.c: wire lengths and tension distribution for poses read from standard input.
 *
 * Each input line holds 12 numbers: a pose X (x, y, z in m; roll, pitch, yaw in rad), then an
 * extra wrench to balance besides gravity (fx, fy, fz in N; mx, my, mz in N m about the reference
 * point, fixed frame). Blank lines and lines starting with '#' are skipped.
 * For each pose it prints one line per wire, "length tension" (m, N), or the single line
 * "infeasible" when no tension set within the limits balances the wrench (also when the
 * structure matrix has lost rank). A malformed line stops the program with exit code 2.
 * Lines hold at most MAX_LINE (4095) characters, not counting the line end ("\n" or "\r\n");
 * the last line may lack it. A longer line, or one holding a NUL byte, is malformed.
 *
 *   echo "0 0 1 0 0 0  0 0 0 0 0 0" | ./example
 */
#include <stdio.h>
#include <stdlib.h>

#include "wdpss.h"

#define MAX_LINE 4095 /* characters per line, without the line end */

enum { LINE_OK, LINE_EOF, LINE_TOO_LONG, LINE_NUL };

/* Reads one line into buf (MAX_LINE + 2 chars: the line, a '\r' before the '\n', the NUL).
 * The line end is dropped; *nul_at is the 1-based column of the first NUL byte, if any. */
static int read_line(FILE *in, char buf[MAX_LINE + 2], long *nul_at)
{
    int c, n = 0;
    *nul_at = 0;
    while ((c = getc(in)) != EOF && c != '\n') {
        if (c == '\0' && *nul_at == 0) {
            *nul_at = n + 1;
        }
        if (n == MAX_LINE + 1) { /* only a '\r' before the '\n' may follow MAX_LINE chars */
            return LINE_TOO_LONG;
        }
        buf[n++] = (char)c;
    }
    if (c == EOF && n == 0) {
        return LINE_EOF;
    }
    if (n > 0 && buf[n - 1] == '\r') {
        --n;
    }
    buf[n] = '\0';
    if (n > MAX_LINE) {
        return LINE_TOO_LONG;
    }
    return *nul_at != 0 ? LINE_NUL : LINE_OK;
}

static int parse_line(const char *line, double v[12])
{
    const char *p = line;
    char *end;
    int k;
    for (k = 0; k < 12; ++k) {
        v[k] = strtod(p, &end);
        if (end == p) {
            return 0;
        }
        p = end;
    }
    while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') {
        ++p;
    }
    return *p == '\0';
}

static int blank(const char *line)
{
    while (*line == ' ' || *line == '\t' || *line == '\r' || *line == '\n') {
        ++line;
    }
    return *line == '\0' || *line == '#';
}

int main(void)
{
    char line[MAX_LINE + 2];
    long lineno = 0, nul_at;
    int got;
    while ((got = read_line(stdin, line, &nul_at)) != LINE_EOF) {
        double v[12], l[WDPSS_N_WIRES], t[WDPSS_N_WIRES];
        wdpss_qp_info info;
        int i, rc;
        ++lineno;
        if (got == LINE_TOO_LONG) {
            fprintf(stderr, "error: line %ld: longer than %d characters\n", lineno, MAX_LINE);
            return 2;
        }
        if (got == LINE_NUL) {
            fprintf(stderr, "error: line %ld: NUL byte at column %ld\n", lineno, nul_at);
            return 2;
        }
        if (blank(line)) {
            continue;
        }
        if (!parse_line(line, v)) {
            fprintf(stderr, "error: line %ld: expected 12 numbers (pose X, extra wrench)\n",
                    lineno);
            return 2;
        }
        rc = wdpss_distribute(v, v + 6, l, t, &info);
        if (rc == WDPSS_INFEASIBLE || rc == WDPSS_SINGULAR) {
            printf("infeasible\n");
            continue;
        }
        if (rc != WDPSS_OK) {
            fprintf(stderr, "error: line %ld: %s\n", lineno, wdpss_status_name(rc));
            return 2;
        }
        for (i = 0; i < WDPSS_N_WIRES; ++i) {
            printf("%.17g %.17g\n", l[i], t[i]);
        }
    }
    return 0;
}
