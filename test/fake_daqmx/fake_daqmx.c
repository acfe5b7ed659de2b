/* A fake NI-DAQmx C library for the tests: the NI-DAQmx C signatures pea_stage's
 * compiled loop and nidaqmx-python call, backed by a memory-mapped state file instead
 * of a device, with a simulated stage between the AO and the AI (fake_stage.c).
 * THIS IS NOT NI'S DRIVER AND TALKS TO NO HARDWARE.
 *
 * Built by the tests (test/fake_daq.py: `cc -shared -fPIC` of the .c files here). The
 * state file (environment variable FAKE_DAQMX_STATE, created if missing) is the whole
 * interface for the test: it sets the sample clock's period, the injected late samples
 * and errors, the AI source (a constant, an echo of the AO, or the stage) and the
 * stage's parameters, and reads the AO writes, the stage's true position and the
 * watchdog's state, from its own process or after the loop's process died. Layout:
 * struct fake_state (fake_daqmx.h).
 *
 * Emulated: tasks as handles; a sample clock counter that DAQmxWaitForNextSampleClock
 * advances (free run when period_ns = 0, else an absolute CLOCK_MONOTONIC sleep to the
 * next tick; a tick missed by the caller sets isLate); a read with no Wait before it
 * waits for the next clock itself (hardware-timed single point); per clock the stage
 * advances one sample with the AO held; injected late samples (isLate, or the status
 * -209802); an injected error code from one call, once, at a chosen sample; a removed
 * device (every call fails with a chosen code from a chosen clock on); the hardware
 * watchdog as a forked process that writes the AO expiration state into the file when
 * the timer is not reset in time (whether the loop's process stalled, died, or lost
 * the device). Not emulated: channel names, terminals, clock routing, buffered
 * (finite/continuous) acquisition, the AO range check of a write, the real driver's
 * error texts except a few, the errors a task returns after its watchdog expired.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "fake_daqmx.h"

struct fake_state *state;
static char attached[4096];
static int kinds[MAX_TASKS + 1];
static int64_t next_tick_ns;
static char last_error[512];
static int first_clock; /* the next clock is the AI task's first: nothing to advance */
static int waited;      /* a Wait took this sample's clock: the read does not wait again */

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

/* the state file named by FAKE_DAQMX_STATE, mapped again when the name changed */
static int attach(void) {
    const char *path = getenv("FAKE_DAQMX_STATE");
    if (path == NULL) return -1;
    if (state != NULL && strcmp(path, attached) == 0) return 0;
    if (state != NULL) munmap(state, sizeof(struct fake_state));
    state = NULL;
    snprintf(attached, sizeof(attached), "%s", path);
    int fd = open(path, O_RDWR | O_CREAT, 0600);
    if (fd < 0) return -1;
    struct stat st;
    if (fstat(fd, &st) != 0 || (st.st_size < (off_t)sizeof(struct fake_state)
                                && ftruncate(fd, sizeof(struct fake_state)) != 0)) {
        close(fd);
        return -1;
    }
    void *p = mmap(NULL, sizeof(struct fake_state), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    close(fd);
    if (p == MAP_FAILED) return -1;
    state = p;
    if (state->magic != 0x46414b45) { /* a new file: the defaults */
        memset(state, 0, sizeof(*state));
        state->late_at = state->late_code_at = state->error_at = -1;
        state->echo_gain = 1.0;
        state->magic = 0x46414b45;
    }
    return 0;
}

const char *fake_code_text(int32 code) {
    switch (code) {
    case -201003:
        return "Device cannot be accessed.\nPossible causes:\nDevice is no longer present in "
               "the system.\nDevice is not powered.\nDevice is powered, but was temporarily "
               "without power.\nDevice and/or chassis driver support may have been removed.";
    case -88705: return "The specified device is not present or is not active in the system.";
    case -200220: return "Device identifier is invalid.";
    case -200197: return "Requested value is not a supported value for this property.";
    case -200077: return "Requested value is not a supported value for this property.";
    case -200284: return "Some or all of the samples requested have not yet been acquired.";
    case -209802:
        return "DAQmx Wait for Next Sample Clock detected one or more missed sample clocks.";
    case -200088: return "Task specified is invalid or does not exist.";
    case -200279: return "The application is not able to keep up with the hardware acquisition.";
    default: return "Injected error.";
    }
}

int32 fake_fail(int32 code, const char *call) {
    snprintf(last_error, sizeof(last_error), "%s\nStatus Code: %d (fake DAQmx: %s, sample %lld)",
             fake_code_text(code), (int)code, call, state ? (long long)state->sample - 1 : -1LL);
    return code;
}

static int32 injected(int call, const char *name) {
    if (state->error_call != call || state->error_at < 0 || state->sample - 1 < state->error_at)
        return 0;
    state->error_at = -1; /* once */
    return fake_fail((int32)state->error_code, name);
}

/* a removed device: every call fails from the clock SI_REMOVED_AT on */
static int32 removed(const char *name) {
    if (state == NULL || state->stage_i[SI_REMOVED_CODE] == 0
        || state->sample - 1 < state->stage_i[SI_REMOVED_AT])
        return 0;
    return fake_fail((int32)state->stage_i[SI_REMOVED_CODE], name);
}

static int kind_of(TaskHandle task) {
    intptr_t index = (intptr_t)task;
    return (index > 0 && index <= MAX_TASKS) ? kinds[index] : KIND_FREE;
}

int fake_kind_of(TaskHandle task) { return kind_of(task); }

static int32 new_task(TaskHandle *task, int kind) {
    if (attach() != 0) return fake_fail(-200088, "no FAKE_DAQMX_STATE file");
    for (intptr_t i = 1; i <= MAX_TASKS; i++) {
        if (kinds[i] == KIND_FREE) {
            kinds[i] = kind;
            *task = (TaskHandle)i;
            return 0;
        }
    }
    return fake_fail(-200088, "DAQmxCreateTask: no free task");
}

int32 DAQmxCreateTask(const char taskName[], TaskHandle *taskHandle) {
    (void)taskName;
    return new_task(taskHandle, KIND_AI); /* its kind is set by the first channel */
}

int32 DAQmxCreateAIVoltageChan(TaskHandle taskHandle, const char physicalChannel[],
                               const char nameToAssignToChannel[], int32 terminalConfig,
                               float64 minVal, float64 maxVal, int32 units,
                               const char customScaleName[]) {
    (void)physicalChannel; (void)nameToAssignToChannel; (void)terminalConfig; (void)units;
    (void)customScaleName;
    if (kind_of(taskHandle) == KIND_FREE) return fake_fail(-200088, "DAQmxCreateAIVoltageChan");
    int32 status = removed("DAQmxCreateAIVoltageChan");
    if (status) return status;
    kinds[(intptr_t)taskHandle] = KIND_AI;
    state->stage_f[SF_AI_LO] = minVal, state->stage_f[SF_AI_HI] = maxVal;
    return 0;
}

int32 DAQmxCreateAOVoltageChan(TaskHandle taskHandle, const char physicalChannel[],
                               const char nameToAssignToChannel[], float64 minVal,
                               float64 maxVal, int32 units, const char customScaleName[]) {
    (void)physicalChannel; (void)nameToAssignToChannel; (void)units; (void)customScaleName;
    if (kind_of(taskHandle) == KIND_FREE) return fake_fail(-200088, "DAQmxCreateAOVoltageChan");
    int32 status = removed("DAQmxCreateAOVoltageChan");
    if (status) return status;
    kinds[(intptr_t)taskHandle] = KIND_AO;
    state->stage_f[SF_AO_LO] = minVal, state->stage_f[SF_AO_HI] = maxVal;
    return 0;
}

int32 DAQmxCfgSampClkTiming(TaskHandle taskHandle, const char source[], float64 rate,
                            int32 activeEdge, int32 sampleMode, uInt64 sampsPerChan) {
    (void)source; (void)activeEdge; (void)sampsPerChan;
    if (kind_of(taskHandle) == KIND_FREE) return fake_fail(-200088, "DAQmxCfgSampClkTiming");
    if (sampleMode != 12522)
        return fake_fail(-200077, "DAQmxCfgSampClkTiming: only HWTimedSinglePoint");
    /* the pacing is the state file's period_ns (the test sets it); the stage's dt is
       1 / the AI task's rate unless the state file says otherwise */
    if (kind_of(taskHandle) == KIND_AI) state->stage_f[SF_RATE_HZ] = rate;
    return 0;
}

/* -- the watchdog: a forked process watching the reset counter ------------------------ */
static void watchdog_process(void) {
    int64_t timeout_ns = (int64_t)(state->wd_timeout_s * 1e9);
    int64_t seen = state->wd_resets, last = now_ns();
    struct timespec nap = {0, timeout_ns / 4 > 1000000 ? timeout_ns / 4 : 1000000};
    while (state->wd_armed) {
        nanosleep(&nap, NULL);
        int64_t resets = __atomic_load_n(&state->wd_resets, __ATOMIC_SEQ_CST);
        int64_t t = now_ns();
        if (resets != seen) {
            seen = resets;
            last = t;
        } else if (t - last > timeout_ns) {
            state->ao_value = state->wd_expir_state;
            state->ao_ring[state->ao_writes % AO_RING] = state->wd_expir_state;
            __atomic_store_n(&state->wd_expired, 1, __ATOMIC_SEQ_CST);
            break;
        }
    }
    _exit(0);
}

int32 DAQmxCreateWatchdogTimerTaskEx(const char deviceName[], const char taskName[],
                                     TaskHandle *taskHandle, float64 timeout) {
    (void)deviceName; (void)taskName;
    int32 status = new_task(taskHandle, KIND_WATCHDOG);
    if (status == 0) state->wd_timeout_s = timeout;
    return status;
}

int32 DAQmxCfgWatchdogAOExpirStates(TaskHandle taskHandle, const char channelNames[],
                                    const float64 expirStateArray[],
                                    const int32 outputTypeArray[], uInt32 arraySize) {
    (void)channelNames;
    if (kind_of(taskHandle) != KIND_WATCHDOG)
        return fake_fail(-200088, "DAQmxCfgWatchdogAOExpirStates");
    if (arraySize < 1 || outputTypeArray[0] != 10322)
        return fake_fail(-200077, "DAQmxCfgWatchdogAOExpirStates: one voltage state");
    state->wd_expir_state = expirStateArray[0];
    return 0;
}

int32 DAQmxControlWatchdogTask(TaskHandle taskHandle, int32 action) {
    if (kind_of(taskHandle) != KIND_WATCHDOG) return fake_fail(-200088, "DAQmxControlWatchdogTask");
    int32 status = injected(CALL_WATCHDOG, "DAQmxControlWatchdogTask");
    if (!status) status = removed("DAQmxControlWatchdogTask");
    if (status) return status;
    if (action == 0) __atomic_add_fetch(&state->wd_resets, 1, __ATOMIC_SEQ_CST);
    else if (action == 1) state->wd_expired = 0;
    return 0;
}

static void stop_watchdog(void) {
    if (!state->wd_armed) return;
    state->wd_armed = 0;
    if (state->wd_pid > 0) waitpid((pid_t)state->wd_pid, NULL, 0);
    state->wd_pid = 0;
}

int32 DAQmxStartTask(TaskHandle taskHandle) {
    int kind = kind_of(taskHandle);
    if (kind == KIND_FREE) return fake_fail(-200088, "DAQmxStartTask");
    int32 status = removed("DAQmxStartTask");
    if (status) return status;
    if (kind == KIND_AI) {
        next_tick_ns = now_ns() + state->period_ns;
        first_clock = 1, waited = 0;
        if (state->ai_echo == AI_STAGE) stage_start(state->stage_f[SF_RATE_HZ]);
    }
    if (kind == KIND_WATCHDOG && !state->wd_armed) {
        state->wd_expired = 0;
        state->wd_armed = 1;
        pid_t pid = fork();
        if (pid < 0) {
            state->wd_armed = 0;
            return fake_fail(-200088, "DAQmxStartTask: fork of the watchdog failed");
        }
        if (pid == 0) watchdog_process();
        state->wd_pid = pid;
    }
    return 0;
}

int32 DAQmxStopTask(TaskHandle taskHandle) {
    int kind = kind_of(taskHandle);
    if (kind == KIND_FREE) return fake_fail(-200088, "DAQmxStopTask");
    int32 status = removed("DAQmxStopTask");
    if (status) return status;
    if (kind == KIND_WATCHDOG) stop_watchdog();
    return 0;
}

int32 DAQmxClearTask(TaskHandle taskHandle) {
    int kind = kind_of(taskHandle);
    if (kind == KIND_FREE) return fake_fail(-200088, "DAQmxClearTask");
    int32 status = removed("DAQmxClearTask");
    if (status) return status;
    if (kind == KIND_WATCHDOG) stop_watchdog();
    kinds[(intptr_t)taskHandle] = KIND_FREE;
    return 0;
}

int32 DAQmxGetExtendedErrorInfo(char errorString[], uInt32 bufferSize) {
    if (bufferSize == 0 || errorString == NULL) return (int32)strlen(last_error) + 1;
    snprintf(errorString, bufferSize, "%s", last_error);
    return 0;
}

/* -- the hot calls ------------------------------------------------------------------- */
/* The next sample clock: paced on CLOCK_MONOTONIC (period_ns > 0) or at once (free
   run); the stage advances one sample per clock edge passed with the AO held (a caller
   that missed ticks finds the stage that many samples on, unless SI_LOCKSTEP). Sets
   *late. */
static void next_clock(bool32 *late) {
    int64_t ticks = 1;
    *late = 0;
    if (state->period_ns > 0) {
        int64_t t = now_ns();
        if (t > next_tick_ns + state->period_ns) { /* the caller missed a tick: skip to now */
            *late = 1;
            int64_t missed = (t - next_tick_ns) / state->period_ns;
            next_tick_ns += missed * state->period_ns;
            ticks += missed;
        } else if (t < next_tick_ns) {
            struct timespec ts = {next_tick_ns / 1000000000, next_tick_ns % 1000000000};
            while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {}
        }
        next_tick_ns += state->period_ns;
    }
    if (first_clock) { /* clock 0: the stage as it started */
        ticks--;
        first_clock = 0;
    }
    if (state->ai_echo == AI_STAGE) {
        if (state->stage_i[SI_LOCKSTEP] && ticks > 1) ticks = 1;
        for (int64_t i = 0; i < ticks; i++) stage_advance();
        state->x_ring[state->sample % X_RING] = state->stage_f[SF_X];
    }
    state->sample++;
}

int32 DAQmxWaitForNextSampleClock(TaskHandle taskHandle, float64 timeout, bool32 *isLate) {
    (void)timeout;
    if (kind_of(taskHandle) != KIND_AI) return fake_fail(-200088, "DAQmxWaitForNextSampleClock");
    int64_t k = state->sample; /* this clock's index */
    bool32 late;
    next_clock(&late);
    waited = 1;
    int32 status = injected(CALL_WAIT, "DAQmxWaitForNextSampleClock");
    if (!status) status = removed("DAQmxWaitForNextSampleClock");
    if (status) return status;
    if (k == state->late_at) late = 1;
    if (isLate != NULL) *isLate = late;
    if (k == state->late_code_at) {
        if (isLate != NULL) *isLate = 1;
        state->late_seen++;
        return fake_fail(-209802, "DAQmxWaitForNextSampleClock");
    }
    state->late_seen += late;
    return 0;
}

/* The AI sample of this clock. A read not preceded by a Wait for this sample waits for
   the next clock itself (hardware-timed single point: nidaqmx's read_one_sample). */
int32 DAQmxReadAnalogScalarF64(TaskHandle taskHandle, float64 timeout, float64 *value,
                               bool32 *reserved) {
    (void)timeout; (void)reserved;
    if (kind_of(taskHandle) != KIND_AI) return fake_fail(-200088, "DAQmxReadAnalogScalarF64");
    if (!waited) {
        bool32 late;
        next_clock(&late);
        state->stage_i[SI_IMPLIED_WAITS]++;
        state->late_seen += late;
    }
    waited = 0;
    int32 status = injected(CALL_READ, "DAQmxReadAnalogScalarF64");
    if (!status) status = removed("DAQmxReadAnalogScalarF64");
    if (status) return status;
    state->stage_i[SI_READS]++;
    switch (state->ai_echo) {
    case AI_ECHO: *value = state->echo_gain * state->ao_value + state->echo_offset; break;
    case AI_STAGE: *value = stage_ai_volts(); break;
    default: *value = state->ai_value;
    }
    return 0;
}

int32 DAQmxWriteAnalogScalarF64(TaskHandle taskHandle, bool32 autoStart, float64 timeout,
                                float64 value, bool32 *reserved) {
    (void)autoStart; (void)timeout; (void)reserved;
    if (kind_of(taskHandle) != KIND_AO) return fake_fail(-200088, "DAQmxWriteAnalogScalarF64");
    int32 status = injected(CALL_WRITE, "DAQmxWriteAnalogScalarF64");
    if (!status) status = removed("DAQmxWriteAnalogScalarF64");
    if (status) return status;
    if (state->wd_expired) return 0; /* the device holds the expiration state */
    state->ao_value = value;
    state->ao_ring[state->ao_writes % AO_RING] = value;
    state->ao_writes++;
    return 0;
}
