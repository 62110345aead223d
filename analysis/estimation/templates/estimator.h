/* Tracking state estimator for one network and PMU set (factsdse generated header).
 *
 * State x = [theta_1..theta_N, V_1..V_N] (rad, pu) of all buses in bus-table order;
 * measurements z (length PFX_N_MEAS) in the channel order of analysis.pmu.MeasurementModel:
 * [theta@p..., V@p..., Ir@p-q..., Ii@p-q...] (rad, pu).  NaN = missing channel.
 *
 * Usage:
 *     PFX_config cfg; PFX_default_config(&cfg);   (edit cfg: alpha, beta, fast, ...)
 *     PFX_state *s = PFX_create(&cfg);            (NULL: invalid config or out of memory)
 *     PFX_init(s, PFX_default_x0, PFX_default_p0);
 *     for each frame: rc = PFX_step(s, z, &info); x = PFX_x(s);
 *     PFX_free(s);
 * Arrays in cfg are borrowed (must outlive s).  Q and P0 are diagonal here.
 */
#ifndef PFX_H_INCLUDED
#define PFX_H_INCLUDED

#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif

#define PFX_N_STATES @N@
#define PFX_N_MEAS @M@
#define PFX_NNZ @NNZ@
#define PFX_EINPUT 1     /* an infinite channel in a frame, or a bad x0 / P0 */
#define PFX_ENOTPD 2     /* innovation covariance not positive definite (numerical failure) */

typedef struct PFX_config {
    double alpha, beta;            /* Holt parameters in [0, 1] (eqs. 3.2-3.5) */
    const double *q;               /* diag Q, PFX_N_STATES entries > 0 (eq. 3.7) */
    const double *r;               /* diag R = sigma^2, PFX_N_MEAS entries > 0 (eq. 3.8) */
    const double *lambda_max;      /* thresholds of eq. 3.24 (INFINITY: off), PFX_N_MEAS */
    int disturbance_count;         /* flagged V channels that declare a large disturbance */
    double disturbance_variance;   /* added to diag P- in a disturbance step (0: none) */
    int block_size;                /* channels per sequential block; 0: one Cholesky of all S */
    int fast;                      /* 0 exact, 1 frozen gain between refreshes */
    int refresh_every;             /* fast: max steps between exact refreshes */
    double jacobian_tol;           /* fast: refresh when ||H - H_ref||_F > tol ||H_ref||_F (<0: off) */
    int jacobian_check_every;      /* fast: check H drift every this many fast steps */
} PFX_config;

typedef struct PFX_step_info {
    int disturbance, no_data, refreshed;
    int n_flagged, n_replaced, n_dropped;
    int failed_channel;            /* channel index on PFX_ENOTPD / PFX_EINPUT, else -1 */
} PFX_step_info;

typedef struct PFX_state PFX_state;

extern const double PFX_default_alpha, PFX_default_beta, PFX_default_disturbance_variance;
extern const double PFX_default_jacobian_tol;
extern const int PFX_default_disturbance_count, PFX_default_block_size, PFX_default_refresh_every;
extern const int PFX_default_jacobian_check_every;
extern const double PFX_default_q[], PFX_default_r[], PFX_default_lambda_max[];
extern const double PFX_default_x0[], PFX_default_p0[];
extern const unsigned char PFX_v_channel[], PFX_theta_channel[];
extern const int PFX_polar_state;   /* 1: wrap angle innovations, keep V > 0 (as analysis.estimator) */
extern const casadi_int PFX_jac_colptr[], PFX_jac_row[];
extern const char *const PFX_state_names[], *const PFX_channel_names[];

void PFX_default_config(PFX_config *cfg);
PFX_state *PFX_create(const PFX_config *cfg);
void PFX_free(PFX_state *s);
int PFX_init(PFX_state *s, const double *x0, const double *p0_diag);
int PFX_step(PFX_state *s, const double *z, PFX_step_info *info);
const double *PFX_x(const PFX_state *s);
const double *PFX_x_tilde(const PFX_state *s);
const double *PFX_P(const PFX_state *s);           /* row-major, symmetric */
const double *PFX_lambda(const PFX_state *s);      /* normalised innovations, NaN if dropped */
const unsigned char *PFX_flagged(const PFX_state *s);
const unsigned char *PFX_replaced(const PFX_state *s);

/* CasADi-generated h(x) and nonzeros of H(x) (column-major pattern PFX_jac_colptr/row) */
int PFX_h(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int PFX_jac_x(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

#endif
