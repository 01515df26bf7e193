<!--Pololu Maestro servo controller settings file, http://www.pololu.com/catalog/product/1350-->
<UscSettings version="1">
  <NeverSuspend>false</NeverSuspend>
  <SerialMode>UART_FIXED_BAUD_RATE</SerialMode>
  <FixedBaudRate>200000</FixedBaudRate>
  <SerialTimeout>10</SerialTimeout>
  <EnableCrc>false</EnableCrc>
  <SerialDeviceNumber>12</SerialDeviceNumber>
  <SerialMiniSscOffset>0</SerialMiniSscOffset>
  <Channels MiniMaestroServoPeriod="12000" ServoMultiplier="1">
    <Channel name="esc1" mode="Servo" min="3968" max="8000" homemode="Goto" home="4000" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="esc2" mode="Servo" min="3968" max="8000" homemode="Goto" home="4000" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="esc3" mode="Servo" min="3968" max="8000" homemode="Goto" home="4000" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="esc4" mode="Servo" min="3968" max="8000" homemode="Goto" home="4000" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="esc5" mode="Servo" min="3968" max="8000" homemode="Goto" home="4000" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="esc6" mode="Servo" min="3968" max="8000" homemode="Goto" home="4000" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="alpha1" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="alpha2" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="alpha3" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="alpha4" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="alpha5" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="alpha6" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="beta1" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="beta2" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="beta3" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="beta4" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="beta5" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
    <Channel name="beta6" mode="Servo" min="1984" max="10048" homemode="Ignore" home="0" speed="0" acceleration="0" neutral="6000" range="1905" />
  </Channels>
  <Sequences />
  <Script ScriptDone="true" />
</UscSettings>
