/* The fake DAQmx device's stage: what happens between the AO it is given and the AI it
 * returns (the ai_echo word = AI_STAGE; words in fake_daqmx.h, SI_* and SF_*).
 *
 * Per sample clock, the AO value the device holds (the last write, or the watchdog's
 * expiration state) is held over the sample (zero-order hold):
 *
 *   u ─ DAC (SI_DAC_BITS over [SF_DAC_LO, SF_DAC_HI] V: nearest level, clipped)
 *     ─ amplifier input limits (clamp to [SF_AMP_LO, SF_AMP_HI] V)            = u_a
 *   mode i (1, 2):  x_i'' + a1_i x_i' + a0_i x_i = b0_i u_a,    x = x1 + x2     (µm)
 *   x ─ + noise (Gaussian, SF_NOISE_UM RMS, seeded by SI_SEED)
 *     ─ ADC (SI_ADC_BITS over [SF_ADC_LO, SF_ADC_HI] V, in µm through the calibration)
 *     ─ delay line (SI_DELAY whole samples), then the Thiran all-pass η (SI_ALLPASS)
 *     ─ AI volts = (y − SF_OFFSET_UM) / SF_UM_PER_V
 *
 * the same chain, in the same order, as pea_stage's RealisticStage with those parts on
 * (hysteresis, creep, slew and the disturbance off; a second mode in parallel).
 * Integration: exact between samples: each mode's zero-order-hold discretisation
 * (Φ, Γ) = the matrix exponential of [[0, 1, 0], [−a0, −a1, b0], [0, 0, 0]]·dt,
 * computed here in C when the AI task starts (scaling and squaring of a Taylor series,
 * within 1.3e-12 of scipy.linalg.expm, the package's) at dt = SF_DT or 1 / the AI task's rate;
 * they are written back to the state (SF_PHI1, SF_PHI2) for the test to check.
 * Clock 0 (the first wait after the AI task starts) is the stage at rest (SF_X0,
 * SF_V0) with no sample advanced, as the offline loop's first sample.
 */
#include <math.h>
#include <string.h>

#include "fake_daqmx.h"

static double phi[2][4], gam[2][2];  /* per mode: Φ row-major, Γ */
static double xs[2], vs[2];          /* per mode: position, velocity */
static double line[MAX_DELAY + 1];   /* the sensor's delay line (a ring) */
static int line_head;
static double ap_in, ap_out;         /* the all-pass's last input and output */
static uint64_t rng;                 /* splitmix64 */
static double spare_normal;
static int have_spare;

/* -- the matrix exponential (3x3) ------------------------------------------------------ */
static void matmul3(const double a[3][3], const double b[3][3], double out[3][3]) {
    double r[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0.0;
            for (int k = 0; k < 3; k++) s += a[i][k] * b[k][j];
            r[i][j] = s;
        }
    memcpy(out, r, sizeof(r));
}

static void expm3(const double m[3][3], double out[3][3]) {
    double norm = 0.0;
    for (int i = 0; i < 3; i++) {
        double row = fabs(m[i][0]) + fabs(m[i][1]) + fabs(m[i][2]);
        if (row > norm) norm = row;
    }
    int squarings = norm > 0.5 ? (int)ceil(log2(norm)) + 1 : 0;
    if (squarings < 0) squarings = 0;
    double scale = ldexp(1.0, -squarings), scaled[3][3], term[3][3], result[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            scaled[i][j] = m[i][j] * scale;
            term[i][j] = result[i][j] = (i == j) ? 1.0 : 0.0;
        }
    for (int order = 1; order < 20; order++) {
        matmul3(term, scaled, term);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                term[i][j] /= order;
                result[i][j] += term[i][j];
            }
    }
    for (int s = 0; s < squarings; s++) matmul3(result, result, result);
    memcpy(out, result, sizeof(result));
}

static void discretise(int mode, double a0, double a1, double b0, double dt) {
    double m[3][3] = {{0.0, dt, 0.0}, {-a0 * dt, -a1 * dt, b0 * dt}, {0.0, 0.0, 0.0}}, e[3][3];
    expm3(m, e);
    phi[mode][0] = e[0][0]; phi[mode][1] = e[0][1];
    phi[mode][2] = e[1][0]; phi[mode][3] = e[1][1];
    gam[mode][0] = e[0][2]; gam[mode][1] = e[1][2];
    double *out = &state->stage_f[mode == 0 ? SF_PHI1 : SF_PHI2];
    memcpy(out, phi[mode], 4 * sizeof(double));
    memcpy(out + 4, gam[mode], 2 * sizeof(double));
}

/* -- the sensor's noise: splitmix64 uniforms, Box-Muller normals ------------------------- */
static double uniform(void) { /* in (0, 1) */
    uint64_t z = (rng += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return ((double)(z >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

static double normal(void) {
    if (have_spare) {
        have_spare = 0;
        return spare_normal;
    }
    double r = sqrt(-2.0 * log(uniform())), angle = 2.0 * M_PI * uniform();
    spare_normal = r * sin(angle);
    have_spare = 1;
    return r * cos(angle);
}

/* -- the chain ----------------------------------------------------------------------- */
static double um_per_v(void) {
    double g = state->stage_f[SF_UM_PER_V];
    return g != 0.0 ? g : 10.0;
}

static double quantise(double value, double lo, double hi, int64_t bits) {
    double lsb = (hi - lo) / (double)((1LL << bits) - 1);
    double code = floor((value - lo) / lsb + 0.5), top = (double)((1LL << bits) - 1);
    code = code < 0.0 ? 0.0 : (code > top ? top : code);
    return lo + code * lsb;
}

static double position(void) {
    return xs[0] + (state->stage_i[SI_MODES] >= 2 ? xs[1] : 0.0);
}

/* the sensor's value now (noise, ADC), µm: RealisticStage._sense */
static double sense(void) {
    double *f = state->stage_f, y = position();
    if (f[SF_NOISE_UM] > 0.0) y += f[SF_NOISE_UM] * normal();
    int64_t bits = state->stage_i[SI_ADC_BITS];
    if (bits > 0) {
        double lo = f[SF_ADC_LO], hi = f[SF_ADC_HI];
        if (!(hi > lo)) lo = f[SF_AI_LO], hi = f[SF_AI_HI];
        double g = um_per_v(), a = f[SF_OFFSET_UM] + g * lo, b = f[SF_OFFSET_UM] + g * hi;
        y = g > 0 ? quantise(y, a, b, bits) : quantise(y, b, a, bits);
    }
    return y;
}

/* the AO value through the DAC and the amplifier's input limits, V */
static double applied(double u) {
    double *f = state->stage_f;
    int64_t bits = state->stage_i[SI_DAC_BITS];
    if (bits > 0) {
        double lo = f[SF_DAC_LO], hi = f[SF_DAC_HI];
        if (!(hi > lo)) lo = f[SF_AO_LO], hi = f[SF_AO_HI];
        u = quantise(u, lo, hi, bits);
    }
    if (state->stage_i[SI_CLAMP]) {
        if (u < f[SF_AMP_LO]) u = f[SF_AMP_LO];
        if (u > f[SF_AMP_HI]) u = f[SF_AMP_HI];
    }
    return u;
}

static void measured(double y) {
    state->stage_f[SF_Y_UM] = y;
}

void stage_start(double rate_hz) {
    double *f = state->stage_f;
    int64_t *s = state->stage_i;
    double dt = f[SF_DT] > 0.0 ? f[SF_DT] : 1.0 / rate_hz;
    discretise(0, f[SF_M1_A0], f[SF_M1_A1], f[SF_M1_B0], dt);
    discretise(1, f[SF_M2_A0], f[SF_M2_A1], f[SF_M2_B0], dt);
    xs[0] = f[SF_X0], vs[0] = f[SF_V0], xs[1] = vs[1] = 0.0;
    rng = (uint64_t)s[SI_SEED];
    have_spare = 0;
    if (s[SI_DELAY] < 0) s[SI_DELAY] = 0;
    if (s[SI_DELAY] > MAX_DELAY) s[SI_DELAY] = MAX_DELAY;
    double y = sense(); /* the delay line and the all-pass at rest on it */
    for (int i = 0; i <= MAX_DELAY; i++) line[i] = y;
    line_head = 0;
    ap_in = ap_out = y;
    s[SI_CLOCKS] = 0;
    f[SF_X] = position();
    f[SF_V] = vs[0] + vs[1];
    f[SF_U_APPLIED] = applied(state->ao_value);
    measured(y);
}

void stage_advance(void) {
    double *f = state->stage_f;
    int64_t *s = state->stage_i;
    double u = applied(state->ao_value);
    int modes = s[SI_MODES] >= 2 ? 2 : 1;
    for (int i = 0; i < modes; i++) {
        double x = xs[i], v = vs[i];
        xs[i] = phi[i][0] * x + phi[i][1] * v + gam[i][0] * u;
        vs[i] = phi[i][2] * x + phi[i][3] * v + gam[i][1] * u;
    }
    double y = sense();
    int64_t delay = s[SI_DELAY];
    if (delay > 0) { /* line[head] is the oldest of delay + 1 values: y delayed */
        line[line_head] = y;
        line_head = (line_head + 1) % (int)(delay + 1);
        y = line[line_head];
    }
    if (s[SI_ALLPASS]) {
        double eta = f[SF_ETA], out = eta * y + ap_in - eta * ap_out;
        ap_in = y, ap_out = out;
        y = out;
    }
    s[SI_CLOCKS]++;
    f[SF_X] = position();
    f[SF_V] = vs[0] + (modes == 2 ? vs[1] : 0.0);
    f[SF_U_APPLIED] = u;
    measured(y);
}

double stage_ai_volts(void) {
    double *f = state->stage_f;
    return (f[SF_Y_UM] - f[SF_OFFSET_UM]) / um_per_v();
}
