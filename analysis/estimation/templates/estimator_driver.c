/* Command-line driver of the generated estimator (factsdse).
 *
 *   PFX_driver FRAMES.csv OUT.csv [--mode exact|fast] [--x0 FILE] [--flags FILE] [--lambda FILE]
 *
 * FRAMES.csv: one frame per line, PFX_N_MEAS comma-separated numbers in channel order;
 * "nan" or an empty field is a missing channel; lines starting with '#' are skipped.
 * OUT.csv: header, then per frame: k, disturbance, no_data, refreshed, n_flagged,
 * n_replaced, step_us (wall time of the step, microseconds), x_hat (PFX_N_STATES values).
 * --x0 FILE: PFX_N_STATES numbers (any whitespace or commas) instead of the built-in x0.
 * --flags FILE: per frame one line of PFX_N_MEAS codes: 0 ok, 1 flagged, 2 flagged and
 * replaced, -1 missing.
 * --alpha A, --beta B: Holt parameters instead of the built-in ones.
 * --lambda FILE: per frame one line of PFX_N_MEAS normalised innovations (eq. 3.22; nan if missing).
 * Exit codes: 0 ok, 2 bad input (message names file, line and field), 3 numerical failure.
 */
#define _POSIX_C_SOURCE 199309L
#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "PFX_.h"

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
}

/* parse one CSV line into z (PFX_N_MEAS); returns the field count found or -1 on a bad number */
static int parse_line(char *line, double *z, int cap, int *bad_field)
{
    int count = 0;
    char *p = line;
    for (;;) {
        char *end, *q = p;
        while (*q == ' ' || *q == '\t') q++;
        if (*q == ',' || *q == '\n' || *q == '\r' || *q == '\0') {
            if (count < cap) z[count] = NAN;
            end = q;
        } else {
            double v = strtod(q, &end);
            while (*end == ' ' || *end == '\t') end++;
            if (end == q || (*end != ',' && *end != '\n' && *end != '\r' && *end != '\0')) {
                *bad_field = count + 1;
                return -1;
            }
            if (count < cap) z[count] = v;
        }
        count++;
        if (*end != ',') break;
        p = end + 1;
    }
    return count;
}

int main(int argc, char **argv)
{
    const char *frames_path, *out_path, *x0_path = NULL, *flags_path = NULL, *lambda_path = NULL;
    FILE *fin, *fout, *fflags = NULL, *flam = NULL;
    PFX_config cfg;
    PFX_state *s;
    PFX_step_info info;
    double *z, *x0;
    char *line;
    size_t cap = 64 + 32 * (size_t)PFX_N_MEAS;
    int i, lineno = 0, frame = 0, rc;
    if (argc < 3) {
        fprintf(stderr, "usage: %s FRAMES.csv OUT.csv [--mode exact|fast] [--x0 FILE] [--flags FILE] [--lambda FILE]\n", argv[0]);
        return 2;
    }
    frames_path = argv[1];
    out_path = argv[2];
    PFX_default_config(&cfg);
    for (i = 3; i < argc; ++i) {
        if (!strcmp(argv[i], "--mode") && i + 1 < argc) {
            ++i;
            if (!strcmp(argv[i], "fast")) cfg.fast = 1;
            else if (!strcmp(argv[i], "exact")) cfg.fast = 0;
            else { fprintf(stderr, "error: --mode %s, must be exact or fast\n", argv[i]); return 2; }
        } else if (!strcmp(argv[i], "--x0") && i + 1 < argc) x0_path = argv[++i];
        else if (!strcmp(argv[i], "--flags") && i + 1 < argc) flags_path = argv[++i];
        else if (!strcmp(argv[i], "--lambda") && i + 1 < argc) lambda_path = argv[++i];
        else if (!strcmp(argv[i], "--alpha") && i + 1 < argc) cfg.alpha = atof(argv[++i]);
        else if (!strcmp(argv[i], "--beta") && i + 1 < argc) cfg.beta = atof(argv[++i]);
        else { fprintf(stderr, "error: unknown argument %s\n", argv[i]); return 2; }
    }
    z = malloc(sizeof(double) * PFX_N_MEAS);
    x0 = malloc(sizeof(double) * PFX_N_STATES);
    line = malloc(cap);
    if (!z || !x0 || !line) { fprintf(stderr, "error: out of memory\n"); return 3; }
    memcpy(x0, PFX_default_x0, sizeof(double) * PFX_N_STATES);
    if (x0_path) {
        FILE *fx = fopen(x0_path, "r");
        if (!fx) { fprintf(stderr, "error: %s: cannot open\n", x0_path); return 2; }
        for (i = 0; i < PFX_N_STATES; ++i) {
            int ch;
            while ((ch = fgetc(fx)) != EOF && (isspace(ch) || ch == ',')) {}
            if (ch == EOF || ungetc(ch, fx) == EOF || fscanf(fx, "%lf", &x0[i]) != 1) {
                fprintf(stderr, "error: %s: x0 entry %d missing or not a number, need %d states\n",
                        x0_path, i + 1, PFX_N_STATES);
                return 2;
            }
        }
        fclose(fx);
    }
    s = PFX_create(&cfg);
    if (!s) { fprintf(stderr, "error: invalid configuration or out of memory\n"); return 2; }
    if (PFX_init(s, x0, PFX_default_p0)) { fprintf(stderr, "error: x0 or P0 not finite/positive\n"); return 2; }
    fin = fopen(frames_path, "r");
    if (!fin) { fprintf(stderr, "error: %s: cannot open\n", frames_path); return 2; }
    fout = fopen(out_path, "w");
    if (!fout) { fprintf(stderr, "error: %s: cannot write\n", out_path); return 2; }
    if (flags_path && !(fflags = fopen(flags_path, "w"))) {
        fprintf(stderr, "error: %s: cannot write\n", flags_path);
        return 2;
    }
    if (lambda_path && !(flam = fopen(lambda_path, "w"))) {
        fprintf(stderr, "error: %s: cannot write\n", lambda_path);
        return 2;
    }
    fprintf(fout, "k,disturbance,no_data,refreshed,n_flagged,n_replaced,step_us");
    for (i = 0; i < PFX_N_STATES; ++i) fprintf(fout, ",%s", PFX_state_names[i]);
    fprintf(fout, "\n");
    while (fgets(line, (int)cap, fin)) {
        int width, bad = 0;
        double t0;
        lineno++;
        if (strlen(line) == cap - 1 && line[cap - 2] != '\n') {
            fprintf(stderr, "error: %s line %d: longer than %zu characters\n", frames_path, lineno, cap - 2);
            return 2;
        }
        if (line[0] == '#' || line[strspn(line, " \t\r\n")] == '\0') continue;
        width = parse_line(line, z, PFX_N_MEAS, &bad);
        if (width < 0) {
            fprintf(stderr, "error: %s line %d field %d: not a number\n", frames_path, lineno, bad);
            return 2;
        }
        if (width != PFX_N_MEAS) {
            fprintf(stderr, "error: %s line %d: frame has %d fields, expected %d channels\n",
                    frames_path, lineno, width, PFX_N_MEAS);
            return 2;
        }
        t0 = now_us();
        rc = PFX_step(s, z, &info);
        t0 = now_us() - t0;
        if (rc == PFX_EINPUT) {
            fprintf(stderr, "error: %s line %d: channel %d (%s) is infinite; use nan for a missing value\n",
                    frames_path, lineno, info.failed_channel + 1, PFX_channel_names[info.failed_channel]);
            return 2;
        }
        if (rc == PFX_ENOTPD) {
            fprintf(stderr, "numerical failure: %s line %d: innovation covariance not positive definite "
                    "at channel %s\n", frames_path, lineno, PFX_channel_names[info.failed_channel]);
            return 3;
        }
        fprintf(fout, "%d,%d,%d,%d,%d,%d,%.3f", ++frame, info.disturbance, info.no_data, info.refreshed,
                info.n_flagged, info.n_replaced, t0);
        {
            const double *x = PFX_x(s);
            for (i = 0; i < PFX_N_STATES; ++i) fprintf(fout, ",%.17g", x[i]);
        }
        fprintf(fout, "\n");
        if (fflags) {
            const unsigned char *fl = PFX_flagged(s), *rp = PFX_replaced(s);
            for (i = 0; i < PFX_N_MEAS; ++i)
                fprintf(fflags, i ? ",%d" : "%d", isnan(z[i]) ? -1 : (rp[i] ? 2 : (fl[i] ? 1 : 0)));
            fprintf(fflags, "\n");
        }
        if (flam) {
            const double *lam = PFX_lambda(s);
            for (i = 0; i < PFX_N_MEAS; ++i) fprintf(flam, i ? ",%.17g" : "%.17g", lam[i]);
            fprintf(flam, "\n");
        }
    }
    fclose(fin);
    fclose(fout);
    if (fflags) fclose(fflags);
    if (flam) fclose(flam);
    PFX_free(s);
    free(z); free(x0); free(line);
    return 0;
}
