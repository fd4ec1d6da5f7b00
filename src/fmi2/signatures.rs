//! The compiler checks each exported function against its `fmi2FunctionTypes.h` type, the one
//! the host calls it through: a parameter or return type that drifts from the standard's is a
//! build error here, not a crash in a host.

use super::*; // the functions and, through `types`, their types

const _: Fmi2GetTypesPlatformFn = fmi2GetTypesPlatform;
const _: Fmi2GetVersionFn = fmi2GetVersion;
const _: Fmi2SetDebugLoggingFn = fmi2SetDebugLogging;
const _: Fmi2InstantiateFn = fmi2Instantiate;
const _: Fmi2FreeInstanceFn = fmi2FreeInstance;
const _: Fmi2SetupExperimentFn = fmi2SetupExperiment;
const _: Fmi2ComponentFn = fmi2EnterInitializationMode;
const _: Fmi2ComponentFn = fmi2ExitInitializationMode;
const _: Fmi2ComponentFn = fmi2Terminate;
const _: Fmi2ComponentFn = fmi2Reset;
const _: Fmi2GetRealFn = fmi2GetReal;
const _: Fmi2GetIntegerFn = fmi2GetInteger;
const _: Fmi2GetBooleanFn = fmi2GetBoolean;
const _: Fmi2GetStringFn = fmi2GetString;
const _: Fmi2SetRealFn = fmi2SetReal;
const _: Fmi2SetIntegerFn = fmi2SetInteger;
const _: Fmi2SetBooleanFn = fmi2SetBoolean;
const _: Fmi2SetStringFn = fmi2SetString;
const _: Fmi2GetFmuStateFn = fmi2GetFMUstate;
const _: Fmi2SetFmuStateFn = fmi2SetFMUstate;
const _: Fmi2FreeFmuStateFn = fmi2FreeFMUstate;
const _: Fmi2SerializedFmuStateSizeFn = fmi2SerializedFMUstateSize;
const _: Fmi2SerializeFmuStateFn = fmi2SerializeFMUstate;
const _: Fmi2DeSerializeFmuStateFn = fmi2DeSerializeFMUstate;
const _: Fmi2GetDirectionalDerivativeFn = fmi2GetDirectionalDerivative;
const _: Fmi2SetRealInputDerivativesFn = fmi2SetRealInputDerivatives;
const _: Fmi2GetRealOutputDerivativesFn = fmi2GetRealOutputDerivatives;
const _: Fmi2DoStepFn = fmi2DoStep;
const _: Fmi2ComponentFn = fmi2CancelStep;
const _: Fmi2GetStatusFn = fmi2GetStatus;
const _: Fmi2GetRealStatusFn = fmi2GetRealStatus;
const _: Fmi2GetIntegerStatusFn = fmi2GetIntegerStatus;
const _: Fmi2GetBooleanStatusFn = fmi2GetBooleanStatus;
const _: Fmi2GetStringStatusFn = fmi2GetStringStatus;
