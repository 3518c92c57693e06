<?xml version="1.0"?>
<!-- Beard and McLain (2nd ed., Sec. 4.3.2) brushless DC motor of the Aerosonde model:
     K_V = 145 rpm/V, R = 0.042 ohm, i0 = 1.5 A, 12 Li-ion cells -> 44.4 V at full throttle.
     JSBSim's FGBrushLessDCMotor implements the same torque-speed law:
     Q = K_Q ((V_in - Omega/K_V)/R - i0), V_in = throttle * maxvolts. -->
<brushless_dc_motor name="bldc_aerosonde">
  <velocityconstant> 145 </velocityconstant>
  <coilresistance> 0.042 </coilresistance>
  <noloadcurrent> 1.5 </noloadcurrent>
  <maxvolts> 44.4 </maxvolts>
</brushless_dc_motor>
