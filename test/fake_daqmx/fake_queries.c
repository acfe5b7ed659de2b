/* The fake DAQmx library's answers to what nidaqmx-python (1.7) asks besides the tasks'
 * calls in fake_daqmx.c, for NidaqmxPort (pea_stage/backends/nidaqmx_port.py):
 *
 *   DAQmxGetSystemInfoAttribute         the driver's version (24.0.0: nidaqmx asks first)
 *   DAQmxGetErrorString                 a warning's or error's text
 *   DAQmxGetTaskAttribute               the task's name (Task() reads it back)
 *   DAQmxGetDeviceAttribute             product type, AO and AI voltage ranges
 *   DAQmxGetTimingAttribute             the sample clock's highest rate
 *
 * The attribute getters are variadic in NIDAQmx.h (value pointer, then a buffer size
 * for strings and arrays); an attribute not listed here returns -200197, as the driver
 * does for a property a device does not support. Also FakeDaqmxLayout, for
 * test/fake_daq.py to check its copy of the state file's layout.
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fake_daqmx.h"

#define ATTR_SYS_MAJOR 0x1272
#define ATTR_SYS_MINOR 0x1923
#define ATTR_SYS_UPDATE 0x2f22
#define ATTR_TASK_NAME 0x1276
#define ATTR_DEV_PRODUCT_TYPE 0x0631
#define ATTR_DEV_AO_VOLTAGE_RNGS 0x299b
#define ATTR_DEV_AI_VOLTAGE_RNGS 0x2990
#define ATTR_SAMP_CLK_MAX_RATE 0x22c8
#define UNSUPPORTED -200197
#define PRODUCT_TYPE "PCIe-6361 (fake DAQmx library, no hardware)"

static const double ao_ranges[] = {-10.0, 10.0, -5.0, 5.0};
static const double ai_ranges[] = {-10.0, 10.0, -5.0, 5.0, -2.0, 2.0, -1.0, 1.0,
                                   -0.5, 0.5, -0.2, 0.2, -0.1, 0.1};

int32 DAQmxGetSystemInfoAttribute(int32 attribute, void *value, ...) {
    uInt32 version;
    switch (attribute) {
    case ATTR_SYS_MAJOR: version = 24; break;
    case ATTR_SYS_MINOR: version = 0; break;
    case ATTR_SYS_UPDATE: version = 0; break;
    default: return fake_fail(UNSUPPORTED, "DAQmxGetSystemInfoAttribute");
    }
    *(uInt32 *)value = version;
    return 0;
}

int32 DAQmxGetErrorString(int32 errorCode, char errorString[], uInt32 bufferSize) {
    const char *text = fake_code_text(errorCode);
    if (bufferSize == 0 || errorString == NULL) return (int32)strlen(text) + 1;
    snprintf(errorString, bufferSize, "%s", text);
    return 0;
}

/* a string into (buffer, size): size 0 asks for the size needed */
static int32 put_string(const char *text, char *buffer, uInt32 size) {
    if (size == 0 || buffer == NULL) return (int32)strlen(text) + 1;
    snprintf(buffer, size, "%s", text);
    return 0;
}

static int32 put_doubles(const double *values, uInt32 count, double *buffer, uInt32 size) {
    if (size == 0 || buffer == NULL) return (int32)count;
    memcpy(buffer, values, (size < count ? size : count) * sizeof(double));
    return 0;
}

int32 DAQmxGetTaskAttribute(TaskHandle taskHandle, int32 attribute, void *value, ...) {
    if (fake_kind_of(taskHandle) == KIND_FREE) return fake_fail(-200088, "DAQmxGetTaskAttribute");
    if (attribute != ATTR_TASK_NAME) return fake_fail(UNSUPPORTED, "DAQmxGetTaskAttribute");
    va_list args;
    va_start(args, value);
    uInt32 size = va_arg(args, uInt32);
    va_end(args);
    char name[32];
    snprintf(name, sizeof(name), "_unnamedTask<%d>", (int)(intptr_t)taskHandle);
    return put_string(name, value, size);
}

int32 DAQmxGetDeviceAttribute(const char deviceName[], int32 attribute, void *value, ...) {
    (void)deviceName;
    va_list args;
    va_start(args, value);
    uInt32 size = attribute == ATTR_DEV_PRODUCT_TYPE || attribute == ATTR_DEV_AO_VOLTAGE_RNGS
                  || attribute == ATTR_DEV_AI_VOLTAGE_RNGS ? va_arg(args, uInt32) : 0;
    va_end(args);
    switch (attribute) {
    case ATTR_DEV_PRODUCT_TYPE: return put_string(PRODUCT_TYPE, value, size);
    case ATTR_DEV_AO_VOLTAGE_RNGS:
        return put_doubles(ao_ranges, sizeof(ao_ranges) / sizeof(double), value, size);
    case ATTR_DEV_AI_VOLTAGE_RNGS:
        return put_doubles(ai_ranges, sizeof(ai_ranges) / sizeof(double), value, size);
    default: return fake_fail(UNSUPPORTED, "DAQmxGetDeviceAttribute");
    }
}

int32 DAQmxGetTimingAttribute(TaskHandle taskHandle, int32 attribute, void *value, ...) {
    if (fake_kind_of(taskHandle) == KIND_FREE)
        return fake_fail(-200088, "DAQmxGetTimingAttribute");
    if (attribute != ATTR_SAMP_CLK_MAX_RATE)
        return fake_fail(UNSUPPORTED, "DAQmxGetTimingAttribute");
    double rate = state->stage_f[SF_MAX_RATE_HZ];
    *(double *)value = rate > 0.0 ? rate : 1.0e6;
    return 0;
}

/* the layout, in 8-byte words: [total, stage_i, stage_f, x_ring, X_RING, SI_WORDS, SF_WORDS] */
int32 FakeDaqmxLayout(int64_t out[7]) {
    out[0] = (int64_t)(sizeof(struct fake_state) / 8);
    out[1] = (int64_t)(offsetof(struct fake_state, stage_i) / 8);
    out[2] = (int64_t)(offsetof(struct fake_state, stage_f) / 8);
    out[3] = (int64_t)(offsetof(struct fake_state, x_ring) / 8);
    out[4] = X_RING;
    out[5] = SI_WORDS;
    out[6] = SF_WORDS;
    return 0;
}
