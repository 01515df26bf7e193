<?xml version="1.0"?>
<!-- arcflight's MAVLink dialect: common.xml plus the compact setpoints of the radio uplink (the tilt-rotor's,
     and the vector-thrust vehicle's state and 6-DOF reference).
     Generated into Python with pymavlink's mavgen by params.mavlink_dialect (see docs/radio.md for the budget). -->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="ARCFLIGHT_SETPOINT_FLAGS" bitmask="true">
      <description>Flags of ARCFLIGHT_TILT_SETPOINT.</description>
      <entry value="1" name="ARCFLIGHT_SETPOINT_YAW_VALID"><description>yaw_mocap holds a fresh motion-capture yaw.</description></entry>
      <entry value="2" name="ARCFLIGHT_SETPOINT_SATURATED"><description>A field was clamped to its encodable range.</description></entry>
      <entry value="4" name="ARCFLIGHT_SETPOINT_HOLD"><description>The ground holds position (no operator input, dead-man).</description></entry>
    </enum>
    <enum name="ARCFLIGHT_VT_FLAGS" bitmask="true">
      <description>Flags of ARCFLIGHT_VT_STATE and ARCFLIGHT_VT_REFERENCE.</description>
      <entry value="1" name="ARCFLIGHT_VT_YAW_VALID"><description>yaw_mocap holds a fresh motion-capture yaw.</description></entry>
      <entry value="2" name="ARCFLIGHT_VT_SATURATED"><description>A field was beyond its encodable range: the message must not be used.</description></entry>
      <entry value="4" name="ARCFLIGHT_VT_ADAPT"><description>The vehicle is airborne: the onboard ARC may adapt its estimates.</description></entry>
      <entry value="8" name="ARCFLIGHT_VT_ATTITUDE"><description>ARCFLIGHT_VT_REFERENCE of a quadcopter (family quad, seed 3.4): its roll and pitch are held and x, y are free (the teleop's attitude mode); without it x, y are held and roll, pitch are 0.</description></entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="50130" name="MAV_CMD_ARCFLIGHT_WORK_TARGET" hasLocation="false" isDestination="false">
        <description>Chapter 5's work target (a tool vehicle over the registered board): fly to its align pose, then the push of the tool channel (DO_SET_ACTUATOR actuator 2) is the selective impedance law's force. Refused off the board, out of the tool's reach at the roll, or not flying.</description>
        <param index="1" label="u" units="m">Face coordinate along the board's u axis from the face centre (the scene file's marks); NaN clears the target (the tool backs off).</param>
        <param index="2" label="v" units="m">Face coordinate along v (up on a vertical board).</param>
        <param index="3" label="Roll" units="deg">The vehicle's roll while it works (its independent roll, seed 5.3.1).</param>
        <param index="4">Empty</param>
        <param index="5">Empty</param>
        <param index="6">Empty</param>
        <param index="7">Empty</param>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="50100" name="ARCFLIGHT_TILT_SETPOINT">
      <description>The ground's 120 Hz setpoint for the onboard attitude ARC and allocation (seed 4.4.1): the body
        thrust components F_py, F_pz, the desired attitude eta_d = [phi_d, theta_d, psi_d] with its first two
        derivatives, and the motion-capture yaw relayed to the vehicle (4.5.1). Scaled integers keep the message at
        30 payload bytes (42 bytes on the wire with MAVLink 2's 10-byte header and CRC), 5040 B/s at 120 Hz: 44 percent of a 115200 baud radio (11520 B/s).</description>
      <field type="uint32_t" name="time_us" units="us">Ground time of the mocap sample this setpoint answers (low 32 bits).</field>
      <field type="int16_t" name="f_py" units="cN">F_py^b, body-frame thrust along Y^b, 0.01 N.</field>
      <field type="int16_t" name="f_pz" units="cN">F_pz^b, body-frame thrust along Z^b, 0.01 N.</field>
      <field type="int16_t[3]" name="eta_d">phi_d, theta_d, psi_d in units of 1e-4 rad.</field>
      <field type="int16_t[3]" name="eta_d_dot">Their rates in units of 1e-3 rad/s.</field>
      <field type="int16_t[3]" name="eta_d_ddot">Their accelerations in units of 0.05 rad/s^2.</field>
      <field type="int16_t" name="yaw_mocap">Measured yaw from motion capture in units of 1e-4 rad.</field>
      <field type="uint8_t" name="flags" enum="ARCFLIGHT_SETPOINT_FLAGS" display="bitmask">Flags.</field>
      <field type="uint8_t" name="seq">Sequence number, wraps at 256.</field>
      <extensions/>
      <field type="int16_t" name="manipulator">Angle of the 1-DOF manipulator (4.5.3) in units of 1e-4 rad; 0 when the vehicle has none (2 more bytes, trimmed by MAVLink 2 when 0).</field>
      <field type="int8_t" name="spindle" units="%">The tool's spindle motor (seed 5.2: the drill or the screwdriver), -100..100 percent of its supply voltage, positive drilling / driving in; the firmware runs it only while armed with fresh setpoints (1 more byte, trimmed by MAVLink 2 when 0).</field>
    </message>
    <message id="50101" name="ARCFLIGHT_VT_STATE">
      <description>The motion-capture state of a vector-thrust vehicle (seed chapter 2) for its onboard 6-DOF ARC
        (2.19)-(2.28), 120 Hz: position and velocity of O_b in {e} (Z up) and the yaw, at the capture time on the
        vehicle's clock (the firmware predicts them to its own cycle). 20 payload bytes, 32 on the wire (45 signed).</description>
      <field type="uint32_t" name="time_us" units="us">Capture time of the sample on the vehicle's clock (low 32 bits).</field>
      <field type="int16_t[3]" name="position">lambda: position of O_b in {e}, units of 0.2 mm (+-6.55 m).</field>
      <field type="int16_t[3]" name="velocity">lambda_dot in {e}, units of 1 mm/s.</field>
      <field type="int16_t" name="yaw_mocap">psi from motion capture, units of 1e-4 rad.</field>
      <field type="uint8_t" name="flags" enum="ARCFLIGHT_VT_FLAGS" display="bitmask">Flags.</field>
      <field type="uint8_t" name="seq">Sequence number, wraps at 256.</field>
    </message>
    <message id="50102" name="ARCFLIGHT_VT_REFERENCE">
      <description>The 6-DOF reference chi_d = [lambda_d; eta_d] of a vector-thrust vehicle with its first two derivatives
        at one time on the vehicle's clock, 20 Hz: the firmware follows it at 300 Hz with constant acceleration from
        that time. 42 payload bytes, 54 on the wire (67 signed).</description>
      <field type="uint32_t" name="time_us" units="us">Time of the reference sample on the vehicle's clock (low 32 bits).</field>
      <field type="int16_t[3]" name="lambda_d">Desired position in {e}, units of 0.2 mm (+-6.55 m).</field>
      <field type="int16_t[3]" name="lambda_d_dot">Its velocity, units of 1 mm/s.</field>
      <field type="int16_t[3]" name="lambda_d_ddot">Its acceleration, units of 1e-3 m/s^2.</field>
      <field type="int16_t[3]" name="eta_d">Desired ZYX Euler angles phi_d, theta_d, psi_d of R_b^e, units of 1e-4 rad.</field>
      <field type="int16_t[3]" name="eta_d_dot">Their rates, units of 1e-3 rad/s.</field>
      <field type="int16_t[3]" name="eta_d_ddot">Their accelerations, units of 1e-3 rad/s^2.</field>
      <field type="uint8_t" name="flags" enum="ARCFLIGHT_VT_FLAGS" display="bitmask">Flags.</field>
      <field type="uint8_t" name="seq">Sequence number, wraps at 256.</field>
    </message>
  </messages>
</mavlink>
