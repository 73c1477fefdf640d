/* The FMI 3.0 functions a TruckCab co-simulation FMU does not support, with the reason each gives:
   one list for both FMI 3.0 fronts (fmu_src/fmi3_bridge.c of the Python FMUs and
   fmu_src/native/fmi3_native.c of the native one).  The including front defines
   NOT_SUPPORTED(NAME, WHY, PARAMS) (a function NAME PARAMS that refuses with WHY, its instance
   parameter named i), UNUSED and MODEL_IDENTIFIER first; PARAMS are the standard's parameter lists. */
#ifndef TRUCKCAB_FMI3_UNSUPPORTED_H
#define TRUCKCAB_FMI3_UNSUPPORTED_H

#define WHY_EVENTS "it has no event mode"
#define WHY_CLOCKS "it has no clocks"
#define WHY_ME "it is a co-simulation FMU"
#define WHY_STRUCTURAL "it has no structural parameters"
#define WHY_DEPENDENCIES "the model description lists the dependencies"

NOT_SUPPORTED(fmi3EnterEventMode, WHY_EVENTS, (fmi3Instance i))
NOT_SUPPORTED(fmi3EnterConfigurationMode, WHY_STRUCTURAL, (fmi3Instance i))
NOT_SUPPORTED(fmi3ExitConfigurationMode, WHY_STRUCTURAL, (fmi3Instance i))
NOT_SUPPORTED(fmi3GetNumberOfVariableDependencies, WHY_DEPENDENCIES,
              (fmi3Instance i, UNUSED fmi3ValueReference vr, UNUSED size_t *n))
NOT_SUPPORTED(fmi3GetVariableDependencies, WHY_DEPENDENCIES,
              (fmi3Instance i, UNUSED fmi3ValueReference dependent, UNUSED size_t elementIndicesOfDependent[],
               UNUSED fmi3ValueReference independents[], UNUSED size_t elementIndicesOfIndependents[],
               UNUSED fmi3DependencyKind dependencyKinds[], UNUSED size_t nDependencies))
NOT_SUPPORTED(fmi3GetDirectionalDerivative, "providesDirectionalDerivatives is false",
              (fmi3Instance i, UNUSED const fmi3ValueReference unknowns[], UNUSED size_t nUnknowns,
               UNUSED const fmi3ValueReference knowns[], UNUSED size_t nKnowns, UNUSED const fmi3Float64 seed[],
               UNUSED size_t nSeed, UNUSED fmi3Float64 sensitivity[], UNUSED size_t nSensitivity))
NOT_SUPPORTED(fmi3GetAdjointDerivative, "providesAdjointDerivatives is false",
              (fmi3Instance i, UNUSED const fmi3ValueReference unknowns[], UNUSED size_t nUnknowns,
               UNUSED const fmi3ValueReference knowns[], UNUSED size_t nKnowns, UNUSED const fmi3Float64 seed[],
               UNUSED size_t nSeed, UNUSED fmi3Float64 sensitivity[], UNUSED size_t nSensitivity))

/* clocks */
NOT_SUPPORTED(fmi3GetIntervalDecimal, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED fmi3Float64 intervals[], UNUSED fmi3IntervalQualifier qualifiers[]))
NOT_SUPPORTED(fmi3GetIntervalFraction, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED fmi3UInt64 counters[], UNUSED fmi3UInt64 resolutions[],
               UNUSED fmi3IntervalQualifier qualifiers[]))
NOT_SUPPORTED(fmi3GetShiftDecimal, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr, UNUSED fmi3Float64 shifts[]))
NOT_SUPPORTED(fmi3GetShiftFraction, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED fmi3UInt64 counters[], UNUSED fmi3UInt64 resolutions[]))
NOT_SUPPORTED(fmi3SetIntervalDecimal, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED const fmi3Float64 intervals[]))
NOT_SUPPORTED(fmi3SetIntervalFraction, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED const fmi3UInt64 counters[], UNUSED const fmi3UInt64 resolutions[]))
NOT_SUPPORTED(fmi3SetShiftDecimal, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED const fmi3Float64 shifts[]))
NOT_SUPPORTED(fmi3SetShiftFraction, WHY_CLOCKS,
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED const fmi3UInt64 counters[], UNUSED const fmi3UInt64 resolutions[]))
NOT_SUPPORTED(fmi3ActivateModelPartition, "scheduled execution is not supported",
              (fmi3Instance i, UNUSED fmi3ValueReference clockReference, UNUSED fmi3Float64 activationTime))

/* event mode */
NOT_SUPPORTED(fmi3EvaluateDiscreteStates, WHY_EVENTS, (fmi3Instance i))
NOT_SUPPORTED(fmi3UpdateDiscreteStates, WHY_EVENTS,
              (fmi3Instance i, UNUSED fmi3Boolean *discreteStatesNeedUpdate, UNUSED fmi3Boolean *terminateSimulation,
               UNUSED fmi3Boolean *nominalsOfContinuousStatesChanged,
               UNUSED fmi3Boolean *valuesOfContinuousStatesChanged, UNUSED fmi3Boolean *nextEventTimeDefined,
               UNUSED fmi3Float64 *nextEventTime))
NOT_SUPPORTED(fmi3EnterStepMode, WHY_EVENTS " (fmi3ExitInitializationMode enters Step Mode)", (fmi3Instance i))

/* model exchange only */
NOT_SUPPORTED(fmi3EnterContinuousTimeMode, WHY_ME, (fmi3Instance i))
NOT_SUPPORTED(fmi3CompletedIntegratorStep, WHY_ME,
              (fmi3Instance i, UNUSED fmi3Boolean noSetFMUStatePriorToCurrentPoint,
               UNUSED fmi3Boolean *enterEventMode, UNUSED fmi3Boolean *terminateSimulation))
NOT_SUPPORTED(fmi3SetTime, WHY_ME, (fmi3Instance i, UNUSED fmi3Float64 time))
NOT_SUPPORTED(fmi3SetContinuousStates, WHY_ME, (fmi3Instance i, UNUSED const fmi3Float64 c[], UNUSED size_t n))
NOT_SUPPORTED(fmi3GetContinuousStateDerivatives, WHY_ME, (fmi3Instance i, UNUSED fmi3Float64 d[], UNUSED size_t n))
NOT_SUPPORTED(fmi3GetEventIndicators, WHY_ME, (fmi3Instance i, UNUSED fmi3Float64 e[], UNUSED size_t n))
NOT_SUPPORTED(fmi3GetContinuousStates, WHY_ME, (fmi3Instance i, UNUSED fmi3Float64 c[], UNUSED size_t n))
NOT_SUPPORTED(fmi3GetNominalsOfContinuousStates, WHY_ME, (fmi3Instance i, UNUSED fmi3Float64 v[], UNUSED size_t n))
NOT_SUPPORTED(fmi3GetNumberOfEventIndicators, WHY_ME, (fmi3Instance i, UNUSED size_t *n))
NOT_SUPPORTED(fmi3GetNumberOfContinuousStates, WHY_ME, (fmi3Instance i, UNUSED size_t *n))
NOT_SUPPORTED(fmi3GetOutputDerivatives, "maxOutputDerivativeOrder = 0",
              (fmi3Instance i, UNUSED const fmi3ValueReference vr[], UNUSED size_t nvr,
               UNUSED const fmi3Int32 orders[], UNUSED fmi3Float64 values[], UNUSED size_t nValues))

/* Model Exchange and Scheduled Execution: refused at instantiation, said through the host's logger. */
fmi3Instance fmi3InstantiateModelExchange(UNUSED fmi3String instanceName, UNUSED fmi3String instantiationToken,
                                          UNUSED fmi3String resourcePath, UNUSED fmi3Boolean visible,
                                          UNUSED fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               MODEL_IDENTIFIER " supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(UNUSED fmi3String instanceName, UNUSED fmi3String instantiationToken,
                                               UNUSED fmi3String resourcePath, UNUSED fmi3Boolean visible,
                                               UNUSED fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               UNUSED fmi3ClockUpdateCallback clockUpdate,
                                               UNUSED fmi3LockPreemptionCallback lockPreemption,
                                               UNUSED fmi3UnlockPreemptionCallback unlockPreemption) {
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               MODEL_IDENTIFIER " supports co-simulation only");
    return NULL;
}

#endif
