<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="cylinder" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
  description="Valve-controlled symmetric cylinder: orifice flow, two chamber pressures, piston"
  generationTool="hydrahil test FMUs" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="cylinder" canGetAndSetFMUstate="true" canSerializeFMUstate="true">
    <SourceFiles>
      <File name="cylinder.c"/>
    </SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="cylinder" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true">
    <SourceFiles>
      <File name="cylinder.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit name="Pa">
      <BaseUnit kg="1" m="-1" s="-2"/>
      <DisplayUnit name="bar" factor="1e-05"/>
    </Unit>
    <Unit name="Pa/s">
      <BaseUnit kg="1" m="-1" s="-3"/>
    </Unit>
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2"/>
    </Unit>
    <Unit name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit name="N.s/m">
      <BaseUnit kg="1" s="-1"/>
    </Unit>
    <Unit name="N/m">
      <BaseUnit kg="1" s="-2"/>
    </Unit>
    <Unit name="m2">
      <BaseUnit m="2"/>
    </Unit>
    <Unit name="m3">
      <BaseUnit m="3"/>
    </Unit>
    <Unit name="kg/m3">
      <BaseUnit kg="1" m="-3"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
    <Unit name="1">
      <BaseUnit />
    </Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="calculated" description="piston position">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="v" valueReference="1" causality="output" variability="continuous" initial="calculated" description="piston velocity">
      <Real unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="p_a" valueReference="2" causality="output" variability="continuous" initial="calculated" description="pressure of chamber A">
      <Real unit="Pa" displayUnit="bar"/>
    </ScalarVariable>
    <ScalarVariable name="p_b" valueReference="3" causality="output" variability="continuous" initial="calculated" description="pressure of chamber B">
      <Real unit="Pa" displayUnit="bar"/>
    </ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="4" causality="local" variability="continuous" initial="calculated" description="rate of piston position">
      <Real unit="m/s" derivative="1"/>
    </ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="5" causality="local" variability="continuous" initial="calculated" description="rate of piston velocity">
      <Real unit="m/s2" derivative="2"/>
    </ScalarVariable>
    <ScalarVariable name="der(p_a)" valueReference="6" causality="local" variability="continuous" initial="calculated" description="rate of pressure of chamber A">
      <Real unit="Pa/s" derivative="3"/>
    </ScalarVariable>
    <ScalarVariable name="der(p_b)" valueReference="7" causality="local" variability="continuous" initial="calculated" description="rate of pressure of chamber B">
      <Real unit="Pa/s" derivative="4"/>
    </ScalarVariable>
    <ScalarVariable name="u" valueReference="8" causality="input" variability="continuous" description="spool command, fraction of the rated opening">
      <Real unit="1" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="F_load" valueReference="9" causality="input" variability="continuous" description="load force">
      <Real unit="N" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_s" valueReference="10" causality="input" variability="continuous" description="supply pressure">
      <Real unit="Pa" displayUnit="bar" start="17000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="A" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="piston area, both sides">
      <Real unit="m2" start="0.000633"/>
    </ScalarVariable>
    <ScalarVariable name="m" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="load mass">
      <Real unit="kg" start="12.3"/>
    </ScalarVariable>
    <ScalarVariable name="d" valueReference="13" causality="parameter" variability="fixed" initial="exact" description="viscous damping">
      <Real unit="N.s/m" start="250.0"/>
    </ScalarVariable>
    <ScalarVariable name="k" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="load stiffness">
      <Real unit="N/m" start="30000.0"/>
    </ScalarVariable>
    <ScalarVariable name="beta" valueReference="15" causality="parameter" variability="fixed" initial="exact" description="bulk modulus">
      <Real unit="Pa" start="689000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="V0" valueReference="16" causality="parameter" variability="fixed" initial="exact" description="line volume per side">
      <Real unit="m3" start="8.87e-05"/>
    </ScalarVariable>
    <ScalarVariable name="L" valueReference="17" causality="parameter" variability="fixed" initial="exact" description="stroke">
      <Real unit="m" start="0.5"/>
    </ScalarVariable>
    <ScalarVariable name="rho" valueReference="18" causality="parameter" variability="fixed" initial="exact" description="oil density">
      <Real unit="kg/m3" start="847.0"/>
    </ScalarVariable>
    <ScalarVariable name="Cd" valueReference="19" causality="parameter" variability="fixed" initial="exact" description="discharge coefficient">
      <Real unit="1" start="0.6"/>
    </ScalarVariable>
    <ScalarVariable name="w" valueReference="20" causality="parameter" variability="fixed" initial="exact" description="orifice area gradient">
      <Real unit="m" start="0.02075"/>
    </ScalarVariable>
    <ScalarVariable name="xv_max" valueReference="21" causality="parameter" variability="fixed" initial="exact" description="rated spool opening">
      <Real unit="m" start="0.001"/>
    </ScalarVariable>
    <ScalarVariable name="p_t" valueReference="22" causality="parameter" variability="fixed" initial="exact" description="tank pressure">
      <Real unit="Pa" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="dp_lam" valueReference="23" causality="parameter" variability="fixed" initial="exact" description="laminar transition of the orifice">
      <Real unit="Pa" start="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="x0" valueReference="24" causality="parameter" variability="fixed" initial="exact" description="initial piston position, at rest">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="h_max" valueReference="25" causality="parameter" variability="fixed" initial="exact" description="largest RK4 substep of doStep">
      <Real unit="s" start="1e-05"/>
    </ScalarVariable>
    <ScalarVariable name="fail_at" valueReference="26" causality="parameter" variability="fixed" initial="exact" description="doStep fails from this time on (negative: never)">
      <Real unit="s" start="-1.0"/>
    </ScalarVariable>
    <ScalarVariable name="nan_at" valueReference="27" causality="parameter" variability="fixed" initial="exact" description="outputs are NaN from this time on (negative: never)">
      <Real unit="s" start="-1.0"/>
    </ScalarVariable>
    <ScalarVariable name="spool" valueReference="28" causality="output" variability="continuous" initial="calculated" description="spool position, fraction of the rated opening">
      <Real unit="1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1"/>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="29"/>
    </Outputs>
    <Derivatives>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="1"/>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="29"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
