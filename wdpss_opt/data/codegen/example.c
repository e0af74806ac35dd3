/* example.c: wire lengths and tension distribution for poses read from standard input.
 *
 * Each input line holds 12 numbers: a pose X (x, y, z in m; roll, pitch, yaw in rad), then an
 * extra wrench to balance besides gravity (fx, fy, fz in N; mx, my, mz in N m about the reference
 * point, fixed frame). Blank lines and lines starting with '#' are skipped.
 * For each pose it prints one line per wire, "length tension" (m, N), or the single line
 * "infeasible" when no tension set within the limits balances the wrench (also when the
 * structure matrix has lost rank). A malformed line stops the program with exit code 2.
 *
 *   echo "0 0 1 0 0 0  0 0 0 0 0 0" | ./example
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wdpss.h"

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
    char line[4096];
    long lineno = 0;
    while (fgets(line, sizeof line, stdin) != NULL) {
        double v[12], l[WDPSS_N_WIRES], t[WDPSS_N_WIRES];
        wdpss_qp_info info;
        int i, rc;
        ++lineno;
        if (strchr(line, '\n') == NULL && !feof(stdin)) {
            fprintf(stderr, "error: line %ld: longer than %d characters\n", lineno,
                    (int)sizeof line - 1);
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
