<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="accumulator_charger" guid="{9d41c2aa-hydrahil-test-accumulator-charger-c}"
  description="Accumulator charged by a pump under a pressure switch with hysteresis, enabled by a timer"
  generationTool="hand-written C, built by fmpy.build" numberOfEventIndicators="1" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="accumulator_charger" canGetAndSetFMUstate="true" canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true">
    <SourceFiles><File name="accumulator_charger.c"/></SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="accumulator_charger" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">
    <SourceFiles><File name="accumulator_charger.c"/></SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="Pa"><BaseUnit kg="1" m="-1" s="-2"/><DisplayUnit name="bar" factor="1e-5"/></Unit>
    <Unit name="Pa/s"><BaseUnit kg="1" m="-1" s="-3"/></Unit>
    <Unit name="m3"><BaseUnit m="3"/></Unit>
    <Unit name="m3/s"><BaseUnit m="3" s="-1"/><DisplayUnit name="l/min" factor="60000"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="1e-3"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="demand" valueReference="0" causality="input" variability="continuous" description="flow drawn by the consumer"><Real start="0" unit="m3/s" displayUnit="l/min"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="pressure" valueReference="1" causality="output" variability="continuous" description="accumulator pressure"><Real unit="Pa" displayUnit="bar"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="net_flow" valueReference="2" causality="output" variability="continuous" description="pump flow less demand: direct feedthrough of the input"><Real unit="m3/s" displayUnit="l/min"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="p" valueReference="3" causality="local" variability="continuous" initial="exact" description="accumulator pressure state"><Real start="5.25e6" unit="Pa"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="der(p)" valueReference="4" causality="local" variability="continuous"><Real derivative="4" unit="Pa/s"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="beta" valueReference="5" causality="parameter" variability="fixed" description="bulk modulus of the charged volume"><Real start="1e9" unit="Pa"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="V" valueReference="6" causality="parameter" variability="fixed" description="charged volume"><Real start="1e-3" unit="m3"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="pump_flow" valueReference="7" causality="parameter" variability="fixed" description="flow of the running pump"><Real start="2e-5" unit="m3/s" displayUnit="l/min"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="p_low" valueReference="8" causality="parameter" variability="fixed" description="pressure switch: pump on at or below"><Real start="10e6" unit="Pa" displayUnit="bar"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="p_high" valueReference="9" causality="parameter" variability="fixed" description="pressure switch: pump off at or above"><Real start="12e6" unit="Pa" displayUnit="bar"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="t_enable" valueReference="10" causality="parameter" variability="fixed" description="time the pump controller is enabled"><Real start="0.1" unit="s"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="max_step" valueReference="11" causality="parameter" variability="fixed" description="longest RK4 substep of the Co-Simulation"><Real start="1e-3" unit="s"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="starts" valueReference="0" causality="output" variability="discrete" description="pump starts counted"><Integer/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="pump_on" valueReference="0" causality="output" variability="discrete" description="pump running"><Boolean/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="enabled" valueReference="1" causality="local" variability="discrete" initial="exact" description="pump controller enabled (from t_enable)"><Boolean start="false"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies="4" dependenciesKind="fixed"/>
      <Unknown index="3" dependencies="1" dependenciesKind="constant"/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="5" dependencies="1" dependenciesKind="constant"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="5"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
