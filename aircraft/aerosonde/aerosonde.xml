<?xml version="1.0"?>
<!--
  Aerosonde-class small fixed-wing UAV for isjc-cosim, written for this project.

  Source of every number: R. W. Beard and T. W. McLain, "Small Unmanned Aircraft:
  Theory and Practice", Princeton University Press, 2012, Appendix E (Aerosonde UAV)
  and Ch. 4, with the parameter set of the book's mavsim supplement (2nd edition):
  mass 11.0 kg, Jx 0.824, Jy 1.135, Jz 1.759, Jxz 0.120 kg m^2, S 0.55 m^2,
  b 2.8956 m, c 0.18994 m, e 0.9, and the stability and control derivatives below.
  Beard's sign conventions match JSBSim's (positive elevator trailing edge down,
  positive aileron rolls right, positive rudder yaws the nose left; C_Y_dr > 0 and
  C_n_dr < 0 as in JSBSim's c172x).  Body rates enter non-dimensionally through
  aero/bi2vel = b/(2V) and aero/ci2vel = c/(2V), exactly as in the book's eq. (4.14)-(4.15).

  This file is generated: edit aerosonde.xml.in and run make_aerosonde.py (which
  tabulates the nonlinear lift and drag curves).  See docs/model.md.
-->
<fdm_config name="aerosonde" version="2.0" release="ALPHA">
  <fileheader>
    <author>isjc-cosim</author>
    <filecreationdate>2026-12-14</filecreationdate>
    <version>1.0</version>
    <description>Aerosonde-class E-UAV (Beard and McLain 2012, App. E), electric propulsion</description>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.55 </wingarea>
    <wingspan unit="M"> 2.8956 </wingspan>
    <chord unit="M"> 0.18994 </chord>
    <htailarea unit="M2"> 0.10 </htailarea>
    <htailarm unit="M"> 1.0 </htailarm>
    <vtailarea unit="M2"> 0.06 </vtailarea>
    <vtailarm unit="M"> 1.0 </vtailarm>
    <location name="AERORP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> -0.3 </x> <y> 0.0 </y> <z> 0.05 </z> </location>
    <location name="VRP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </metrics>

  <mass_balance>
    <!-- J = [[Jx, 0, -Jxz], [0, Jy, 0], [-Jxz, 0, Jz]]: JSBSim takes ixz = +Jxz. -->
    <ixx unit="KG*M2"> 0.824 </ixx>
    <iyy unit="KG*M2"> 1.135 </iyy>
    <izz unit="KG*M2"> 1.759 </izz>
    <ixz unit="KG*M2"> 0.120 </ixz>
    <emptywt unit="KG"> 11.0 </emptywt>
    <location name="CG" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- Structure points only: the E-UAV starts airborne and must never touch the ground. -->
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> -0.6 </x> <y> 0.0 </y> <z> -0.15 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 500 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WING_TIP">
      <location unit="M"> <x> 0.0 </x> <y> -1.45 </y> <z> 0.0 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 500 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WING_TIP">
      <location unit="M"> <x> 0.0 </x> <y> 1.45 </y> <z> 0.0 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 500 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL">
      <location unit="M"> <x> 1.2 </x> <y> 0.0 </y> <z> -0.1 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 500 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- Beard's brushless DC motor (K_V 145 rpm/V, R 0.042 ohm, i0 1.5 A, 12 cells = 44.4 V)
         driving his 20-inch propeller fit; throttle = fraction of the battery voltage. -->
    <engine file="bldc_aerosonde">
      <thruster file="prop_beard_20in">
        <location unit="M"> <x> -0.5 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 0 </pitch> <yaw> 0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <flight_control name="aerosonde-fcs">
    <!-- Normalised commands (-1..1) -> surface angles through a first-order servo.
         The autopilot (isjc_cosim/flight/autopilot.py) writes fcs/*-cmd-norm. -->
    <channel name="Pitch">
      <summer name="fcs/pitch-trim-sum">
        <input> fcs/elevator-cmd-norm </input>
        <input> fcs/pitch-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/elevator-control">
        <input> fcs/pitch-trim-sum </input>
        <range> <min> -0.6109 </min> <max> 0.6109 </max> </range>
      </aerosurface_scale>
      <actuator name="fcs/elevator-actuator">
        <input> fcs/elevator-control </input>
        <lag> 40 </lag>
        <rate_limit> 6.0 </rate_limit>
        <clipto> <min> -0.6109 </min> <max> 0.6109 </max> </clipto>
        <output> fcs/elevator-pos-rad </output>
      </actuator>
    </channel>
    <channel name="Roll">
      <summer name="fcs/roll-trim-sum">
        <input> fcs/aileron-cmd-norm </input>
        <input> fcs/roll-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/aileron-control">
        <input> fcs/roll-trim-sum </input>
        <range> <min> -0.4363 </min> <max> 0.4363 </max> </range>
      </aerosurface_scale>
      <actuator name="fcs/aileron-actuator">
        <input> fcs/aileron-control </input>
        <lag> 40 </lag>
        <rate_limit> 6.0 </rate_limit>
        <clipto> <min> -0.4363 </min> <max> 0.4363 </max> </clipto>
        <output> fcs/aileron-pos-rad </output>
      </actuator>
    </channel>
    <channel name="Yaw">
      <summer name="fcs/yaw-trim-sum">
        <input> fcs/rudder-cmd-norm </input>
        <input> fcs/yaw-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/rudder-control">
        <input> fcs/yaw-trim-sum </input>
        <range> <min> -0.4363 </min> <max> 0.4363 </max> </range>
      </aerosurface_scale>
      <actuator name="fcs/rudder-actuator">
        <input> fcs/rudder-control </input>
        <lag> 40 </lag>
        <rate_limit> 6.0 </rate_limit>
        <clipto> <min> -0.4363 </min> <max> 0.4363 </max> </clipto>
        <output> fcs/rudder-pos-rad </output>
      </actuator>
    </channel>
  </flight_control>

  <aerodynamics>
    <axis name="LIFT">
      <function name="aero/force/lift_alpha">
        <description> C_L(alpha) with stall blending, Beard and McLain eq. (4.9) </description>
        <product>
          <property> aero/qbar-area </property>
          <table>
            <independentVar> aero/alpha-rad </independentVar>
            <tableData>
             -1.57000   -0.00159
             -1.20000   -0.62956
             -0.90000   -0.76284
             -0.70000   -0.63488
             -0.60000   -0.53019
             -0.58000   -0.51269
             -0.56000   -0.50486
             -0.54000   -0.52221
             -0.52000   -0.59985
             -0.50000   -0.79957
             -0.48000   -1.16527
             -0.46000   -1.59650
             -0.44000   -1.88995
             -0.42000   -1.98794
             -0.40000   -1.96315
             -0.38000   -1.88371
             -0.36000   -1.78326
             -0.34000   -1.67520
             -0.32000   -1.56444
             -0.30000   -1.45274
             -0.28000   -1.34071
             -0.26000   -1.22857
             -0.24000   -1.11639
             -0.22000   -1.00420
             -0.20000   -0.89200
             -0.18000   -0.77980
             -0.16000   -0.66760
             -0.14000   -0.55540
             -0.12000   -0.44320
             -0.10000   -0.33100
             -0.08000   -0.21880
             -0.06000   -0.10660
             -0.04000    0.00560
             -0.02000    0.11780
              0.00000    0.23000
              0.02000    0.34220
              0.04000    0.45440
              0.06000    0.56660
              0.08000    0.67880
              0.10000    0.79100
              0.12000    0.90320
              0.14000    1.01540
              0.16000    1.12760
              0.18000    1.23980
              0.20000    1.35200
              0.22000    1.46419
              0.24000    1.57639
              0.26000    1.68856
              0.28000    1.80068
              0.30000    1.91264
              0.32000    2.02418
              0.34000    2.13451
              0.36000    2.24139
              0.38000    2.33866
              0.40000    2.40967
              0.42000    2.41305
              0.44000    2.26603
              0.46000    1.88283
              0.48000    1.33894
              0.50000    0.88349
              0.52000    0.63475
              0.54000    0.53570
              0.56000    0.50991
              0.58000    0.51456
              0.60000    0.53088
              0.70000    0.63488
              0.90000    0.76284
              1.20000    0.62956
              1.57000    0.00159
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/force/lift_q">
        <description> C_L_q = 7.95 </description>
        <product> <property> aero/qbar-area </property> <property> aero/ci2vel </property>
          <property> velocities/q-aero-rad_sec </property> <value> 7.95 </value> </product>
      </function>
      <function name="aero/force/lift_de">
        <description> C_L_delta_e = 0.13 </description>
        <product> <property> aero/qbar-area </property> <property> fcs/elevator-pos-rad </property>
          <value> 0.13 </value> </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/drag_alpha">
        <description> C_D(alpha): C_D_p + C_L^2/(pi e AR), blended to a flat plate past stall </description>
        <product>
          <property> aero/qbar-area </property>
          <table>
            <independentVar> aero/alpha-rad </independentVar>
            <tableData>
             -1.57000    2.04300
             -1.20000    1.78039
             -0.90000    1.27020
             -0.70000    0.87303
             -0.60000    0.68003
             -0.58000    0.64208
             -0.56000    0.60328
             -0.54000    0.56150
             -0.52000    0.51203
             -0.50000    0.44690
             -0.48000    0.36159
             -0.46000    0.27161
             -0.44000    0.20423
             -0.42000    0.16515
             -0.40000    0.14324
             -0.38000    0.12901
             -0.36000    0.11801
             -0.34000    0.10851
             -0.32000    0.09992
             -0.30000    0.09201
             -0.28000    0.08472
             -0.26000    0.07802
             -0.24000    0.07192
             -0.22000    0.06640
             -0.20000    0.06146
             -0.18000    0.05711
             -0.16000    0.05334
             -0.14000    0.05016
             -0.12000    0.04756
             -0.10000    0.04554
             -0.08000    0.04411
             -0.06000    0.04326
             -0.04000    0.04300
             -0.02000    0.04332
              0.00000    0.04423
              0.02000    0.04572
              0.04000    0.04779
              0.06000    0.05045
              0.08000    0.05369
              0.10000    0.05752
              0.12000    0.06193
              0.14000    0.06692
              0.16000    0.07250
              0.18000    0.07866
              0.20000    0.08541
              0.22000    0.09274
              0.24000    0.10065
              0.26000    0.10915
              0.28000    0.11824
              0.30000    0.12792
              0.32000    0.13821
              0.34000    0.14916
              0.36000    0.16094
              0.38000    0.17401
              0.40000    0.18973
              0.42000    0.21163
              0.44000    0.24731
              0.46000    0.30590
              0.48000    0.38329
              0.50000    0.45782
              0.52000    0.51675
              0.54000    0.56340
              0.56000    0.60402
              0.58000    0.64236
              0.60000    0.68014
              0.70000    0.87303
              0.90000    1.27020
              1.20000    1.78039
              1.57000    2.04300
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/force/drag_beta">
        <description> sideslip drag 0.1 beta^2 (ours; Beard has none) </description>
        <product> <property> aero/qbar-area </property> <property> aero/beta-rad </property>
          <property> aero/beta-rad </property> <value> 0.1 </value> </product>
      </function>
      <function name="aero/force/drag_de">
        <description> C_D_delta_e = 0.0135 applied to |delta_e| (drag never negative) </description>
        <product> <property> aero/qbar-area </property> <abs> <property> fcs/elevator-pos-rad </property> </abs>
          <value> 0.0135 </value> </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side_beta">
        <description> C_Y_beta = -0.98 </description>
        <product> <property> aero/qbar-area </property> <property> aero/beta-rad </property>
          <value> -0.98 </value> </product>
      </function>
      <function name="aero/force/side_da">
        <description> C_Y_delta_a = 0.075 </description>
        <product> <property> aero/qbar-area </property> <property> fcs/aileron-pos-rad </property>
          <value> 0.075 </value> </product>
      </function>
      <function name="aero/force/side_dr">
        <description> C_Y_delta_r = 0.19 </description>
        <product> <property> aero/qbar-area </property> <property> fcs/rudder-pos-rad </property>
          <value> 0.19 </value> </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll_beta">
        <description> C_ell_beta = -0.13 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property> <value> -0.13 </value> </product>
      </function>
      <function name="aero/moment/roll_p">
        <description> C_ell_p = -0.51 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property>
          <value> -0.51 </value> </product>
      </function>
      <function name="aero/moment/roll_r">
        <description> C_ell_r = 0.25 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property>
          <value> 0.25 </value> </product>
      </function>
      <function name="aero/moment/roll_da">
        <description> C_ell_delta_a = 0.17 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> fcs/aileron-pos-rad </property> <value> 0.17 </value> </product>
      </function>
      <function name="aero/moment/roll_dr">
        <description> C_ell_delta_r = 0.0024 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> fcs/rudder-pos-rad </property> <value> 0.0024 </value> </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch_0">
        <description> C_m_0 = 0.0135 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/cbarw-ft </property>
          <value> 0.0135 </value> </product>
      </function>
      <function name="aero/moment/pitch_alpha">
        <description> C_m_alpha = -2.74 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/cbarw-ft </property>
          <property> aero/alpha-rad </property> <value> -2.74 </value> </product>
      </function>
      <function name="aero/moment/pitch_q">
        <description> C_m_q = -38.21 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/cbarw-ft </property>
          <property> aero/ci2vel </property> <property> velocities/q-aero-rad_sec </property>
          <value> -38.21 </value> </product>
      </function>
      <function name="aero/moment/pitch_de">
        <description> C_m_delta_e = -0.99 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/cbarw-ft </property>
          <property> fcs/elevator-pos-rad </property> <value> -0.99 </value> </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw_beta">
        <description> C_n_beta = 0.073 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property> <value> 0.073 </value> </product>
      </function>
      <function name="aero/moment/yaw_p">
        <description> C_n_p = -0.069 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property>
          <value> -0.069 </value> </product>
      </function>
      <function name="aero/moment/yaw_r">
        <description> C_n_r = -0.095 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property>
          <value> -0.095 </value> </product>
      </function>
      <function name="aero/moment/yaw_da">
        <description> C_n_delta_a = -0.011 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> fcs/aileron-pos-rad </property> <value> -0.011 </value> </product>
      </function>
      <function name="aero/moment/yaw_dr">
        <description> C_n_delta_r = -0.069 </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <property> fcs/rudder-pos-rad </property> <value> -0.069 </value> </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
