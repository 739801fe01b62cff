<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="valve_cylinder" guid="{5b0e3f6c-hydrahil-test-valve-cylinder-c}"
  description="Valve-controlled symmetric cylinder: orifice flow, two chamber pressures, piston with load"
  generationTool="hand-written C, built by fmpy.build" numberOfEventIndicators="0" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="valve_cylinder" canGetAndSetFMUstate="true" canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true">
    <SourceFiles><File name="valve_cylinder.c"/></SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="valve_cylinder" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">
    <SourceFiles><File name="valve_cylinder.c"/></SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="Pa"><BaseUnit kg="1" m="-1" s="-2"/><DisplayUnit name="bar" factor="1e-5"/></Unit>
    <Unit name="Pa/s"><BaseUnit kg="1" m="-1" s="-3"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="m2"><BaseUnit m="2"/></Unit>
    <Unit name="m3"><BaseUnit m="3"/></Unit>
    <Unit name="kg/m3"><BaseUnit kg="1" m="-3"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="0.2" stepSize="1e-3"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="spool" valueReference="0" causality="input" variability="continuous" description="spool position command, clipped to +-xv_max"><Real start="0" unit="m"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="load_force" valueReference="1" causality="input" variability="continuous" description="external load force against the piston"><Real start="0" unit="N"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="position" valueReference="2" causality="output" variability="continuous" description="piston position"><Real unit="m"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="velocity" valueReference="3" causality="output" variability="continuous" description="piston velocity"><Real unit="m/s"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="pressure_a" valueReference="4" causality="output" variability="continuous" description="chamber A pressure"><Real unit="Pa" displayUnit="bar"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="pressure_b" valueReference="5" causality="output" variability="continuous" description="chamber B pressure"><Real unit="Pa" displayUnit="bar"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="x" valueReference="6" causality="local" variability="continuous" initial="exact" description="piston position state"><Real start="0.05" unit="m"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="v" valueReference="7" causality="local" variability="continuous" initial="exact" description="piston velocity state"><Real start="0" unit="m/s"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="p1" valueReference="8" causality="local" variability="continuous" initial="exact" description="chamber A pressure state"><Real start="9684834.123222748" unit="Pa"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="p2" valueReference="9" causality="local" variability="continuous" initial="exact" description="chamber B pressure state"><Real start="7315165.876777251" unit="Pa"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="der(x)" valueReference="10" causality="local" variability="continuous"><Real derivative="7" unit="m/s"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="der(v)" valueReference="11" causality="local" variability="continuous"><Real derivative="8" unit="m/s2"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="der(p1)" valueReference="12" causality="local" variability="continuous"><Real derivative="9" unit="Pa/s"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="der(p2)" valueReference="13" causality="local" variability="continuous"><Real derivative="10" unit="Pa/s"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="Ps" valueReference="14" causality="parameter" variability="fixed" description="supply pressure"><Real start="17e6" unit="Pa" displayUnit="bar"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="Pt" valueReference="15" causality="parameter" variability="fixed" description="tank pressure"><Real start="0" unit="Pa" displayUnit="bar"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="m" valueReference="16" causality="parameter" variability="fixed" description="moving mass"><Real start="12.3" unit="kg"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="d" valueReference="17" causality="parameter" variability="fixed" description="viscous friction"><Real start="250" unit="N.s/m"/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="beta" valueReference="18" causality="parameter" variability="fixed" description="bulk modulus of the oil"><Real start="689e6" unit="Pa"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="k" valueReference="19" causality="parameter" variability="fixed" description="load stiffness"><Real start="30e3" unit="N/m"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="A" valueReference="20" causality="parameter" variability="fixed" description="piston area, both sides"><Real start="6.33e-4" unit="m2"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="V0" valueReference="21" causality="parameter" variability="fixed" description="line volume per side"><Real start="88.7e-6" unit="m3"/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="rho" valueReference="22" causality="parameter" variability="fixed" description="oil density"><Real start="847" unit="kg/m3"/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="Cd" valueReference="23" causality="parameter" variability="fixed" description="discharge coefficient"><Real start="0.6"/></ScalarVariable>
    <!-- 25 --><ScalarVariable name="w" valueReference="24" causality="parameter" variability="fixed" description="orifice area gradient"><Real start="20.75e-3" unit="m"/></ScalarVariable>
    <!-- 26 --><ScalarVariable name="L" valueReference="25" causality="parameter" variability="fixed" description="stroke"><Real start="0.5" unit="m"/></ScalarVariable>
    <!-- 27 --><ScalarVariable name="dp_lam" valueReference="26" causality="parameter" variability="fixed" description="laminar transition of the orifice"><Real start="1e5" unit="Pa"/></ScalarVariable>
    <!-- 28 --><ScalarVariable name="xv_max" valueReference="27" causality="parameter" variability="fixed" description="rated spool opening"><Real start="1e-3" unit="m"/></ScalarVariable>
    <!-- 29 --><ScalarVariable name="max_step" valueReference="28" causality="parameter" variability="fixed" description="longest RK4 substep of the Co-Simulation"><Real start="1e-5" unit="s"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies="7" dependenciesKind="fixed"/>
      <Unknown index="4" dependencies="8" dependenciesKind="fixed"/>
      <Unknown index="5" dependencies="9" dependenciesKind="fixed"/>
      <Unknown index="6" dependencies="10" dependenciesKind="fixed"/>
    </Outputs>
    <Derivatives>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
