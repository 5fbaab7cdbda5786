<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="lag"
  guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
  description="First-order lag dy/dt = (K u - y) / T, integrated exactly over each communication step"
  generationTool="dem-cosim tests/resources"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="lag"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="u" valueReference="0" causality="input" variability="continuous" description="input">
      <Real start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated" description="output, y(0) = y0">
      <Real/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="K" valueReference="2" causality="parameter" variability="fixed" initial="exact" description="static gain">
      <Real start="1"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="T" valueReference="3" causality="parameter" variability="fixed" initial="exact" description="time constant (> 0)">
      <Real start="0.1" unit="s"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="y0" valueReference="4" causality="parameter" variability="fixed" initial="exact" description="initial output">
      <Real start="0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="fail_at" valueReference="5" causality="parameter" variability="fixed" initial="exact" description="doStep fails from this time on (negative: never)">
      <Real start="-1" unit="s"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="n_steps" valueReference="6" causality="output" variability="discrete" initial="exact" description="doStep calls so far">
      <Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="7" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies="5"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
