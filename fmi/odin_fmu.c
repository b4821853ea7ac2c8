/* FMI 2.0 co-simulation plumbing shared by the ODIN controller and plant FMUs.
 *
 * Built by odin/fmu.py (python -m odin.fmu) with one of -DODIN_FMU_CONTROLLER or
 * -DODIN_FMU_PLANT, against the FMI 2.0 headers of the installed FMPy and the variable table
 * odin_fmu_vars.h that odin/fmu.py writes from generated/manifest.json. Every variable lives
 * in one array per type indexed by its value reference. A failed check is logged and returns
 * fmi2Error; the instance then accepts only fmi2Reset, fmi2FreeInstance and the getters.
 * The FMU state is the instance's plain data, so fmi2GetFMUstate/fmi2SetFMUstate copy it and
 * serialization writes its bytes.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "odin_fmu_vars.h"
#if defined(ODIN_FMU_CONTROLLER)
#include "controller_model.h"
#elif defined(ODIN_FMU_PLANT)
#include "plant_model.h"
#endif

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } Phase;

typedef struct {
  fmi2Real r[NR > 0 ? NR : 1];
  fmi2Integer i[NI > 0 ? NI : 1];
  fmi2Boolean b[NB > 0 ? NB : 1];
  fmi2Real time;
  Phase phase;
  ModelState ms;
} Data;

typedef struct {
  Data d;
  fmi2CallbackFunctions cb;
  char name[256];
  int logging;
  int quiet;   /* while outputs are computed during initialization */
} Instance;

static void logmsg(Instance* c, fmi2Status s, const char* category, const char* fmt, ...) {
  char buf[1024];
  va_list ap;
  if (!c->cb.logger || c->quiet) return;
  if (s == fmi2OK && !c->logging) return;
  va_start(ap, fmt);
  vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  c->cb.logger(c->cb.componentEnvironment, c->name, s, category, "%s", buf);
}

static fmi2Status fail(Instance* c, const char* fmt, const char* what) {
  logmsg(c, fmi2Error, "logStatusError", fmt, what);
  c->d.phase = ST_ERROR;
  return fmi2Error;
}

#define ERRF(c, ...) do { char m_[768]; snprintf(m_, sizeof m_, __VA_ARGS__); \
  return fail((c), "%s", m_); } while (0)

static void set_defaults(Data* d) {
  int k;
  for (k = 0; k < NR; ++k) d->r[k] = START_R[k];
  for (k = 0; k < NI; ++k) d->i[k] = START_I[k];
  for (k = 0; k < NB; ++k) d->b[k] = START_B[k];
  d->time = 0.0;
  d->phase = ST_INSTANTIATED;
  memset(&d->ms, 0, sizeof d->ms);
}

/* the model: controller_model.c or plant_model.c */
#if defined(ODIN_FMU_CONTROLLER)
#include "controller_model.c"
#elif defined(ODIN_FMU_PLANT)
#include "plant_model.c"
#else
#error "define ODIN_FMU_CONTROLLER or ODIN_FMU_PLANT"
#endif

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
  Instance* c;
  (void)fmuResourceLocation; (void)visible;
  if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
  if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
    if (functions->logger)
      functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                        "logStatusError", "%s", fmuType != fmi2CoSimulation ?
                        "this FMU supports co-simulation only" :
                        "GUID does not match this FMU's modelDescription.xml");
    return NULL;
  }
  c = (Instance*)functions->allocateMemory(1, sizeof(Instance));
  if (!c) return NULL;
  c->cb = *functions;
  snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "odin");
  c->logging = loggingOn;
  c->quiet = 0;
  set_defaults(&c->d);
  return c;
}

void fmi2FreeInstance(fmi2Component c) {
  Instance* x = (Instance*)c;
  if (x) x->cb.freeMemory(x);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[]) {
  (void)n; (void)categories;
  ((Instance*)c)->logging = loggingOn;
  return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  Instance* x = (Instance*)c;
  (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
  if (x->d.phase != ST_INSTANTIATED) return fail(x, "%s", "fmi2SetupExperiment out of order");
  if (!isfinite(startTime)) return fail(x, "%s", "start time is not finite");
  x->d.time = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  Instance* x = (Instance*)c;
  if (x->d.phase != ST_INSTANTIATED)
    return fail(x, "%s", "fmi2EnterInitializationMode out of order");
  x->d.phase = ST_INIT;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  Instance* x = (Instance*)c;
  fmi2Status s;
  if (x->d.phase != ST_INIT) return fail(x, "%s", "fmi2ExitInitializationMode out of order");
  s = model_init(x);
  if (s != fmi2OK) return s;
  x->d.phase = ST_STEP;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  ((Instance*)c)->d.phase = ST_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  set_defaults(&((Instance*)c)->d);
  return fmi2OK;
}

static int settable(Instance* x, int causality_input) {
  return causality_input ? x->d.phase != ST_ERROR && x->d.phase != ST_TERMINATED
                         : x->d.phase == ST_INSTANTIATED || x->d.phase == ST_INIT;
}

/* In initialization mode the outputs follow the parameters and inputs set so far (FMI 2.0:
 * outputs with initial="calculated" can be read there): run the initialization quietly on
 * the current values and keep only its outputs; a failure leaves them as they were and is
 * reported, loudly, by fmi2ExitInitializationMode. */
static void outputs_in_initialization(Instance* x) {
  Data keep = x->d;
  fmi2Status s;
  x->quiet = 1;
  s = model_init(x);
  x->quiet = 0;
  if (s != fmi2OK) {
    x->d = keep;
  } else {
    keep.ms = x->d.ms;
    memcpy(keep.r, x->d.r, sizeof keep.r);
    x->d = keep;
  }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
  Instance* x = (Instance*)c;
  size_t k;
  if (x->d.phase == ST_INIT) outputs_in_initialization(x);
  for (k = 0; k < n; ++k) {
    if ((size_t)vr[k] + 1 > (size_t)NR) ERRF(x, "fmi2GetReal: no real variable %u",
                                              (unsigned)vr[k]);
    value[k] = x->d.r[vr[k]];
  }
  return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
  Instance* x = (Instance*)c;
  size_t k;
  for (k = 0; k < n; ++k) {
    if ((size_t)vr[k] + 1 > (size_t)NI) ERRF(x, "fmi2GetInteger: no integer variable %u",
                                              (unsigned)vr[k]);
    value[k] = x->d.i[vr[k]];
  }
  return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
  Instance* x = (Instance*)c;
  size_t k;
  for (k = 0; k < n; ++k) {
    if ((size_t)vr[k] + 1 > (size_t)NB) ERRF(x, "fmi2GetBoolean: no boolean variable %u",
                                              (unsigned)vr[k]);
    value[k] = x->d.b[vr[k]];
  }
  return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
  (void)vr; (void)value;
  if (n) return fail((Instance*)c, "%s", "this FMU has no string variables");
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
  Instance* x = (Instance*)c;
  size_t k;
  for (k = 0; k < n; ++k) {
    if ((size_t)vr[k] + 1 > (size_t)NR || !CAN_SET_R[vr[k]])
      ERRF(x, "fmi2SetReal: real variable %u is not settable", (unsigned)vr[k]);
    if (!settable(x, IS_INPUT_R[vr[k]]))
      ERRF(x, "fmi2SetReal: %s can be set only before initialization ends",
           NAME_R[vr[k]]);
    x->d.r[vr[k]] = value[k];
  }
  return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
  Instance* x = (Instance*)c;
  size_t k;
  for (k = 0; k < n; ++k) {
    if ((size_t)vr[k] + 1 > (size_t)NI || !settable(x, 0))
      ERRF(x, "fmi2SetInteger: integer variable %u is not settable now", (unsigned)vr[k]);
    x->d.i[vr[k]] = value[k];
  }
  return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
  Instance* x = (Instance*)c;
  size_t k;
  for (k = 0; k < n; ++k) {
    if ((size_t)vr[k] + 1 > (size_t)NB || !settable(x, 0))
      ERRF(x, "fmi2SetBoolean: boolean variable %u is not settable now", (unsigned)vr[k]);
    x->d.b[vr[k]] = value[k];
  }
  return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
  (void)vr; (void)value;
  if (n) return fail((Instance*)c, "%s", "this FMU has no string variables");
  return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) {
  Instance* x = (Instance*)c;
  Data* d = *state ? (Data*)*state : (Data*)x->cb.allocateMemory(1, sizeof(Data));
  if (!d) return fail(x, "%s", "fmi2GetFMUstate: out of memory");
  *d = x->d;
  *state = d;
  return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
  Instance* x = (Instance*)c;
  if (!state) return fail(x, "%s", "fmi2SetFMUstate: no state");
  x->d = *(Data*)state;
  return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) {
  Instance* x = (Instance*)c;
  if (state && *state) {
    x->cb.freeMemory(*state);
    *state = NULL;
  }
  return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
  (void)c; (void)state;
  *size = sizeof(Data);
  return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
  if (size < sizeof(Data)) return fail((Instance*)c, "%s", "serialization buffer too small");
  memcpy(bytes, state, sizeof(Data));
  return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate* state) {
  Instance* x = (Instance*)c;
  if (size != sizeof(Data)) return fail(x, "%s", "serialized state has the wrong size");
  if (!*state) *state = x->cb.allocateMemory(1, sizeof(Data));
  if (!*state) return fail(x, "%s", "out of memory");
  memcpy(*state, bytes, sizeof(Data));
  return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vU[],
                                        size_t nU, const fmi2ValueReference vK[], size_t nK,
                                        const fmi2Real dvK[], fmi2Real dvU[]) {
  (void)vU; (void)nU; (void)vK; (void)nK; (void)dvK; (void)dvU;
  return fail((Instance*)c, "%s", "directional derivatives are not provided");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
  (void)vr; (void)n; (void)order; (void)value;
  return fail((Instance*)c, "%s", "input derivatives are not used (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
  (void)vr; (void)n; (void)order; (void)value;
  return fail((Instance*)c, "%s", "output derivatives are not provided");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  Instance* x = (Instance*)c;
  fmi2Status s;
  int k;
  (void)noSetFMUStatePriorToCurrentPoint;
  if (x->d.phase != ST_STEP) return fail(x, "%s", "fmi2DoStep before initialization ended, "
                                         "after an error or after fmi2Terminate");
  if (!(h > 0) || !isfinite(h)) ERRF(x, "fmi2DoStep: step size %g is not positive", h);
  if (fabs(t - x->d.time) > 1e-9 * (1.0 + fabs(t)))
    ERRF(x, "fmi2DoStep: communication point %.17g s differs from the FMU's time %.17g s",
         t, x->d.time);
  for (k = 0; k < N_INPUTS_R; ++k) {
    if (!isfinite(x->d.r[INPUTS_R[k]]))
      ERRF(x, "fmi2DoStep at t = %g s: input %s is %g", t, NAME_R[INPUTS_R[k]],
           x->d.r[INPUTS_R[k]]);
    if (fabs(x->d.r[INPUTS_R[k]]) > ODIN_MAX_MAGNITUDE)   /* odin.params.MAX_MAGNITUDE */
      ERRF(x, "fmi2DoStep at t = %g s: input %s must be at most %g in magnitude: got %g", t,
           NAME_R[INPUTS_R[k]], ODIN_MAX_MAGNITUDE, x->d.r[INPUTS_R[k]]);
  }
  s = model_step(x, t, h);
  if (s != fmi2OK) return s;
  x->d.time = t + h;
  return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
  return fail((Instance*)c, "%s", "fmi2DoStep is synchronous; nothing to cancel");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
  (void)c; (void)s;
  *value = fmi2OK;
  return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
  Instance* x = (Instance*)c;
  if (s != fmi2LastSuccessfulTime) return fail(x, "%s", "no such real status");
  *value = x->d.time;
  return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* v) {
  (void)s; (void)v;
  return fail((Instance*)c, "%s", "no integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v) {
  (void)s;
  *v = fmi2False;
  (void)c;
  return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* v) {
  (void)s; (void)v;
  return fail((Instance*)c, "%s", "no string status");
}
