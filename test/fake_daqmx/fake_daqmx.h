/* The fake NI-DAQmx library's shared declarations: NIDAQmx.h's types, the layout of the
 * memory-mapped state file (the test's whole interface, mirrored word by word in
 * test/fake_daq.py), and the calls between the three C files:
 *
 *   fake_daqmx.c   tasks, the sample clock, injected faults, the watchdog, the hot calls
 *   fake_stage.c   the stage between the AO and the AI (dynamics, delay, noise, ADC/DAC)
 *   fake_queries.c what nidaqmx-python asks besides (attributes, error strings)
 *
 * Layout: int64 words 0..15, float64 words 16..31 (the original fake's), the AO ring
 * (4096 float64), then the stage's block: int64 words STAGE_I, float64 words STAGE_F,
 * and the true position at every sample clock the loop waited for (X_RING float64).
 */
#ifndef FAKE_DAQMX_H
#define FAKE_DAQMX_H

#include <stdint.h>

typedef int32_t int32;
typedef uint32_t uInt32;
typedef uint64_t uInt64;
typedef double float64;
typedef uInt32 bool32;
typedef void *TaskHandle;

#define AO_RING 4096
#define X_RING 65536
#define MAX_TASKS 64
#define MAX_DELAY 64
#define FAKE_MAGIC 0x46414b45

enum { CALL_NONE, CALL_WAIT, CALL_READ, CALL_WRITE, CALL_WATCHDOG };
enum { KIND_FREE, KIND_AI, KIND_AO, KIND_WATCHDOG };
enum { AI_CONSTANT = 0, AI_ECHO = 1, AI_STAGE = 2 }; /* the ai_echo word */

/* the stage's int64 words (stage_i[]) */
enum {
    SI_MODES,         /* 1 or 2 modes */
    SI_DELAY,         /* whole samples of the sensor's delay line (< MAX_DELAY) */
    SI_ALLPASS,       /* 1: the fractional rest of the delay, a Thiran all-pass (SF_ETA) */
    SI_ADC_BITS,      /* 0: no ADC quantisation */
    SI_DAC_BITS,      /* 0: no DAC quantisation */
    SI_SEED,          /* the noise generator's seed */
    SI_CLAMP,         /* 1: clamp the AO to the amplifier's input limits */
    SI_CLOCKS,        /* out: stage samples advanced since the AI task started */
    SI_REMOVED_AT,    /* with SI_REMOVED_CODE != 0: every call fails with that code from */
    SI_REMOVED_CODE,  /*   the clock of index SI_REMOVED_AT on (a device gone) */
    SI_READS,         /* out: AI reads answered */
    SI_IMPLIED_WAITS, /* out: reads that waited for the clock themselves (no Wait call) */
    SI_LOCKSTEP,      /* 1: one stage sample per wait even when the caller missed clocks
                         (the paced clock then only paces); 0: the stage runs on the clock,
                         a late caller finds it the missed samples on */
    SI_WORDS = 32
};

/* the stage's float64 words (stage_f[]) */
enum {
    SF_M1_A0, SF_M1_A1, SF_M1_B0,   /* mode 1: x'' + a1 x' + a0 x = b0 u (1/s², 1/s, µm/(V s²)) */
    SF_M2_A0, SF_M2_A1, SF_M2_B0,   /* mode 2, same form; the position is x1 + x2 */
    SF_DT,                          /* s per sample; 0: 1 / the AI task's rate */
    SF_ETA,                         /* the all-pass coefficient (SI_ALLPASS) */
    SF_NOISE_UM,                    /* sensor noise RMS, µm (Gaussian, seeded) */
    SF_ADC_LO, SF_ADC_HI,           /* ADC range, V; hi <= lo: the AI channel's range */
    SF_DAC_LO, SF_DAC_HI,           /* DAC range, V; hi <= lo: the AO channel's range */
    SF_AMP_LO, SF_AMP_HI,           /* the amplifier's input limits, V (SI_CLAMP) */
    SF_OFFSET_UM, SF_UM_PER_V,      /* AI = (position - offset) / um_per_v (0: 10 µm/V) */
    SF_X0, SF_V0,                   /* mode 1's state when the AI task starts (µm, µm/s) */
    SF_X, SF_V,                     /* out: the true position and velocity now */
    SF_U_APPLIED,                   /* out: the input the stage holds (after DAC, clamp) */
    SF_Y_UM,                        /* out: the measurement now (before AI volts), µm */
    SF_AI_LO, SF_AI_HI,             /* out: the AI channel's range, from its creation */
    SF_AO_LO, SF_AO_HI,             /* out: the AO channel's range */
    SF_RATE_HZ,                     /* out: the AI task's sample clock rate */
    SF_PHI1,                        /* out: mode 1's Φ (4 words, row-major), Γ (2) */
    SF_PHI2 = SF_PHI1 + 6,          /* out: mode 2's */
    SF_MAX_RATE_HZ = SF_PHI2 + 6,   /* the device's highest sample clock (0: 1 MHz) */
    SF_WORDS = 64
};

struct fake_state {
    int64_t magic;         /* 0 */
    int64_t period_ns;     /* 1: sample clock period; 0: free run */
    int64_t sample;        /* 2: sample clocks waited for (the last one's index + 1) */
    int64_t late_at;       /* 3: the wait for clock index late_at sets isLate (-1: none) */
    int64_t late_code_at;  /* 4: the wait for this clock returns -209802 (-1: none) */
    int64_t error_at;      /* 5: the sample at which error_call fails (-1: none) */
    int64_t error_call;    /* 6: CALL_* */
    int64_t error_code;    /* 7 */
    int64_t ao_writes;     /* 8 */
    int64_t ai_echo;       /* 9: AI_CONSTANT (ai_value), AI_ECHO (echo_gain * AO +
                                 echo_offset) or AI_STAGE (the simulated stage) */
    int64_t wd_armed;      /* 10 */
    int64_t wd_expired;    /* 11 */
    int64_t wd_resets;     /* 12 */
    int64_t wd_pid;        /* 13: the watchdog process */
    int64_t late_seen;     /* 14: waits that reported a late sample */
    int64_t spare_i;       /* 15 */
    double ao_value;       /* 16: the output now (the last write, or the expiration state) */
    double ai_value;       /* 17 */
    double echo_gain;      /* 18 */
    double echo_offset;    /* 19 */
    double wd_expir_state; /* 20 */
    double wd_timeout_s;   /* 21 */
    double spare_f[10];    /* 22..31 */
    double ao_ring[AO_RING];
    int64_t stage_i[SI_WORDS];
    double stage_f[SF_WORDS];
    double x_ring[X_RING]; /* the true position at the clock of wait k: x_ring[k % X_RING] */
};

extern struct fake_state *state;

/* fake_daqmx.c */
int32 fake_fail(int32 code, const char *call);
const char *fake_code_text(int32 code);
int fake_kind_of(TaskHandle task);

/* fake_stage.c */
void stage_start(double rate_hz);      /* the AI task starts: the stage at rest, clock 0 */
void stage_advance(void);              /* one sample clock, the AO held */
double stage_ai_volts(void);           /* the AI sample of the current clock, V */

#endif
